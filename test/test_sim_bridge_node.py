"""The bridge as a process: topics, rates per sim second, camera_info, commands, time modes."""

from __future__ import annotations

import os
import signal
import time
from types import SimpleNamespace

import numpy as np
import pytest
import yaml
from damped_arm import CAMERA, JOINTS, write_damped_arm
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped
from rcl_interfaces.msg import ParameterType, ParameterValue
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from sim_bridge.brake import Brake
from sim_bridge.node import SimBridge
from sim_bridge.pacing import Pacer
from sim_bridge.world import World
from vtrack_ros import topics
from vtrack_ros.core.description import load_description
from vtrack_ros.core.plant import Actuator
from vtrack_ros.core.trajectories import TrajectorySpec, make_trajectory
from vtrack_ros.demo_params import robot_parameters
from vtrack_ros.nodes.runtime import seconds

pytestmark = pytest.mark.ros
FAST = ("-p", "renderer:=fast", "-p", "startup_timeout:=20.0")
NAMES = ["joint1", "joint2", "joint3"]


def command(stamp, efforts, names=NAMES) -> JointState:
    msg = JointState(name=list(names), effort=[float(e) for e in efforts])
    msg.header.stamp = stamp
    return msg


def lockstep_answer(msg: JointState) -> list:
    """Zero effort, except: bad commands first at t = 0.10 s, an over-limit one at 0.20 s,
    an unstamped array before the stamped command at 0.30 s."""
    k = round(seconds(msg.header.stamp) / 0.01)
    stamp = msg.header.stamp
    if k == 10:
        return [
            command(stamp, [0, 0, 0], ["joint1", "joint2", "elbow"]),  # unknown name
            command(stamp, [0, 0], ["joint1", "joint2", "joint3"]),  # wrong length
            command(stamp, [0, np.nan, 0]),  # not finite
            command(stamp, [0, 0, 0]),
        ]
    if k == 20:  # names in another order; joint1's 5 N m is clipped to its 1 N m limit
        return [command(stamp, [0.0, 0.0, 5.0], ["joint3", "joint2", "joint1"])]
    if k == 30:  # with stamped commands coming, an array does not answer the period
        return [Float64MultiArray(data=[0.5, 0.0, 0.0]), command(stamp, [0, 0, 0])]
    return [command(stamp, [0, 0, 0])]


@pytest.mark.timeout(90)
def test_lockstep_publishes_every_topic_each_period_and_rejects_bad_commands(
    processes, probe_factory
):
    probe = probe_factory(lockstep_answer)
    proc = processes.node("sim_bridge", *FAST, "-p", "duration:=1.5")
    probe.spin_while_running(proc, 60.0)
    log = processes.log(proc)
    assert proc.returncode == 0, log

    states = probe.got[topics.JOINT_STATES]
    ks = [round(seconds(m.header.stamp) / 0.01) for m in states]
    assert ks == list(range(len(ks))) and len(ks) >= 150  # t = 0, 0.01, ... 1.5: none lost
    assert all(m.name == NAMES and len(m.position) == len(m.velocity) == 3 for m in states)
    assert list(states[0].position) == pytest.approx([0.05, 0.0, 0.0])
    assert list(states[21].effort) == [1.0, 0.0, 0.0]  # the command of t = 0.20 s, clipped
    assert list(states[11].effort) == [0.0, 0.0, 0.0]  # the bad ones at 0.10 s were dropped
    assert list(states[31].effort) == [0.0, 0.0, 0.0]  # the stamped command, not the array
    assert np.all(np.isfinite([m.position for m in states]))
    assert "rejected" in log and "elbow" in log

    for topic in (topics.IMAGE, topics.CAMERA_INFO, topics.GROUND_TRUTH):
        stamps = [round(seconds(m.header.stamp) / 0.01) for m in probe.got[topic]]
        assert stamps == ks[: len(stamps)] and len(stamps) >= len(ks) - 1, topic
    # rates per sim second: 100 joint states, 100 frames (camera every period)
    assert sum(1 for k in ks if k < 100) == 100
    assert sum(1 for m in probe.got[topics.IMAGE] if seconds(m.header.stamp) < 1.0) == 100
    clock = [seconds(m.clock) for m in probe.got[topics.CLOCK]]
    assert clock == sorted(clock) and clock[-1] == pytest.approx(1.5)

    image = probe.got[topics.IMAGE][0]
    assert (image.width, image.height, image.encoding, image.step) == (640, 400, "rgb8", 1920)
    assert len(image.data) == 640 * 400 * 3 and image.header.frame_id == "camera_optical_frame"
    pixels = np.frombuffer(bytes(image.data), dtype=np.uint8).reshape(400, 640, 3)
    assert (pixels == (220, 30, 30)).all(axis=2).sum() > 1000  # the target is in view
    info = probe.got[topics.CAMERA_INFO][0]
    assert list(info.k) == [2182.0, 0.0, 340.0, 0.0, 2186.0, 199.0, 0.0, 0.0, 1.0]
    assert list(info.p) == [2182.0, 0.0, 340.0, 0.0, 0.0, 2186.0, 199.0, 0.0, 0.0, 0.0, 1.0, 0.0]
    assert (info.width, info.height, info.header.frame_id) == (640, 400, "camera_optical_frame")

    trajectory = make_trajectory(TrajectorySpec())
    for m in probe.got[topics.GROUND_TRUTH][::25]:
        assert m.header.frame_id == "base_link"
        p = [m.point.x, m.point.y, m.point.z]
        assert p == pytest.approx(trajectory.position(seconds(m.header.stamp)).tolist())


@pytest.mark.timeout(60)
def test_lockstep_without_a_controller_times_out_to_zero_torque(processes, probe_factory):
    probe = probe_factory()  # connects (the bridge waits for that), never answers
    proc = processes.node(
        "sim_bridge",
        *("-p", "startup_timeout:=20.0", "-p", "lockstep_timeout:=0.05"),
        *("-p", "duration:=0.3", "-p", "camera_rate:=50.0"),
        *("-p", "command_timeout_action:=zero"),  # test_brake.py has the hold
    )
    probe.spin_while_running(proc, 40.0)
    log = processes.log(proc)
    assert proc.returncode == 0, log
    assert "no effort command" in log and "zero torque" in log
    states = probe.got[topics.JOINT_STATES]
    assert states and all(list(m.effort) == [0.0, 0.0, 0.0] for m in states)
    assert states[-1].position[1] > 0.01  # joint 2 sags under gravity without torque
    images = [round(seconds(m.header.stamp) / 0.01) for m in probe.got[topics.IMAGE]]
    assert images and all(k % 2 == 0 for k in images)  # 50 frames/s: every other period


@pytest.mark.timeout(60)
def test_pause_withholds_joint_states_but_keeps_the_clock(processes, probe_factory):
    probe = probe_factory(lambda m: [command(m.header.stamp, [0, 0, 0])])
    proc = processes.node("sim_bridge", *FAST, "-p", "duration:=1.0")
    probe.spin_until(lambda: len(probe.got[topics.JOINT_STATES]) >= 20, 30.0)
    duration = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=5.0)
    assert not probe.set_parameter("duration", duration)  # only `paused` changes at run time
    assert probe.set_paused(True)
    n_states, n_clock = len(probe.got[topics.JOINT_STATES]), len(probe.got[topics.CLOCK])
    probe.spin_until(lambda: len(probe.got[topics.CLOCK]) >= n_clock + 20, 10.0)
    paused_states = len(probe.got[topics.JOINT_STATES]) - n_states
    assert paused_states <= 1  # at most one in flight when the pause began
    assert len(probe.got[topics.CLOCK]) >= n_clock + 20  # sim time goes on
    assert probe.set_paused(False)
    probe.spin_while_running(proc, 30.0)
    assert proc.returncode == 0, processes.log(proc)
    stamps = [seconds(m.header.stamp) for m in probe.got[topics.JOINT_STATES]]
    assert stamps[-1] == pytest.approx(1.0)
    gaps = np.diff(stamps)
    assert gaps.max() >= 0.19  # the pause left a hole of 20 periods or more


@pytest.mark.timeout(60)
def test_wallclock_mode_applies_the_latest_array_command(processes, probe_factory):
    probe = probe_factory()
    proc = processes.node("sim_bridge", *FAST, "-p", "time_mode:=wallclock", "-p", "duration:=3.0")

    def push() -> bool:
        probe.array.publish(Float64MultiArray(data=[5.0, 0.0, 0.0]))
        states = probe.got[topics.JOINT_STATES]
        return bool(states) and states[-1].effort[0] == 1.0

    probe.spin_until(push, 30.0)
    probe.array.publish(Float64MultiArray(data=[0.0, 0.0]))  # wrong length: rejected
    probe.spin_while_running(proc, 30.0)
    log = processes.log(proc)
    assert proc.returncode == 0, log
    states = probe.got[topics.JOINT_STATES]
    assert any(m.effort[0] == 1.0 for m in states)  # 5 N m clipped to the limit
    assert "rejected" in log
    assert abs(seconds(states[-1].header.stamp) - time.time()) < 30.0  # wall-clock stamps
    assert not probe.got[topics.CLOCK]


@pytest.mark.timeout(30)
@pytest.mark.parametrize(
    ("setting", "named"),
    [
        ("camera_rate:=30.0", "camera_rate"),  # not a whole number of 10 ms periods
        ("initial_positions:=[0.1, 0.2]", "initial_positions"),  # the arm has 3 joints
        ("trajectory.kind:=csv", "trajectory.csv"),  # no file given
    ],
)
def test_bad_parameters_exit_2_naming_the_parameter(processes, setting, named):
    proc = processes.node("sim_bridge", "-p", setting)
    assert proc.wait(20) == 2
    assert f"parameter '{named}'" in processes.log(proc)


@pytest.mark.timeout(60)
def test_realtime_mode_holds_the_arm_still_until_the_first_command(processes, probe_factory):
    probe = probe_factory()  # subscribed from the start, commands only later
    proc = processes.node("sim_bridge", *FAST, "-p", "time_mode:=realtime", "-p", "duration:=1.0")
    probe.spin_until(lambda: len(probe.got[topics.JOINT_STATES]) >= 30, 30.0)
    held = list(probe.got[topics.JOINT_STATES])
    assert len(held) >= 30  # 0.3 s or more without a command
    assert all(list(m.position) == pytest.approx([0.05, 0.0, 0.0], abs=1e-12) for m in held)
    assert all(list(m.velocity) == [0.0, 0.0, 0.0] for m in held)  # no fall under gravity
    start = make_trajectory(TrajectorySpec()).position(0.0).tolist()
    truth = [[m.point.x, m.point.y, m.point.z] for m in probe.got[topics.GROUND_TRUTH]]
    assert truth and all(p == pytest.approx(start) for p in truth)  # the target waits too

    def push() -> bool:  # zero torque: once physics runs, joint 2 sags
        probe.array.publish(Float64MultiArray(data=[0.0, 0.0, 0.0]))
        return probe.got[topics.JOINT_STATES][-1].position[1] > 0.01

    probe.spin_until(push, 20.0)
    probe.spin_while_running(proc, 30.0)
    log = processes.log(proc)
    assert proc.returncode == 0, log
    assert "first command and a camera subscriber: physics starts" in log
    assert probe.got[topics.JOINT_STATES][-1].position[1] > 0.01


@pytest.mark.timeout(60)
def test_realtime_mode_starts_physics_on_the_command_it_held_the_arm_with(processes, probe_factory):
    """The gravity compensation of the start pose, answered to every joint state: the arm
    stays still from the first physics step on. Commands received while the bridge held the
    arm, spread over the first period by their arrival time with zero torque before them,
    would kick the arm (in a realtime demo joint 2 at 0.149 rad/s, the image feature 36 px
    off before tracking began)."""
    hold = [0.0, -0.37770952, -0.08824095]  # g(q0) of config/arm3dof.urdf [N m]
    probe = probe_factory(lambda m: [command(m.header.stamp, hold)])
    proc = processes.node("sim_bridge", *FAST, "-p", "time_mode:=realtime", "-p", "duration:=0.5")
    probe.spin_while_running(proc, 40.0)
    log = processes.log(proc)
    assert proc.returncode == 0, log
    assert "first command and a camera subscriber: physics starts" in log
    assert "duration 0.5 s reached" in log  # 0.5 s of physics
    states = probe.got[topics.JOINT_STATES]
    velocity = np.abs([m.velocity for m in states]).max()
    assert velocity < 1e-3, velocity  # exact gravity compensation all along: measured 1e-6


@pytest.mark.timeout(60)
def test_realtime_mode_waits_for_a_camera_subscriber_before_physics(processes, probe_factory):
    controller = probe_factory(record=(topics.JOINT_STATES,))  # commands, sees no images
    proc = processes.node("sim_bridge", *FAST, "-p", "time_mode:=realtime", "-p", "duration:=0.5")

    def push() -> bool:
        controller.array.publish(Float64MultiArray(data=[0.0, 0.0, 0.0]))
        return len(controller.got[topics.JOINT_STATES]) >= 40

    controller.spin_until(push, 30.0)
    held = controller.got[topics.JOINT_STATES]
    assert len(held) >= 40  # commanded for 0.3 s or more, but nobody watches the camera
    assert all(list(m.velocity) == [0.0, 0.0, 0.0] for m in held)
    camera = probe_factory(record=(topics.IMAGE,))
    end = time.monotonic() + 30.0
    while proc.poll() is None and time.monotonic() < end:
        push()
        camera.spin_until(lambda: False, 0.02)
        controller.spin_until(lambda: False, 0.02)
    assert proc.returncode == 0, processes.log(proc)
    assert controller.got[topics.JOINT_STATES][-1].position[1] > 0.01  # then physics ran
    assert camera.got[topics.IMAGE]


def bridge_diagnostics(probe) -> list[dict[str, str]]:
    return [
        {kv.key: kv.value for kv in status.values}
        for msg in probe.got[topics.DIAGNOSTICS]
        for status in msg.status
        if status.name == "vtrack/sim_bridge"
    ]


@pytest.mark.timeout(90)
@pytest.mark.parametrize("mode", ["realtime", "wallclock"])
def test_a_stalled_bridge_slows_down_in_realtime_and_jumps_in_wallclock(
    processes, probe_factory, mode
):
    """SIGSTOP the bridge for 0.3 s. realtime: /clock and the joint-state stamps go on in
    steps of one period (no jump), the 0.3 s show up as slipped time on /diagnostics;
    wallclock: the stamps jump by the stall and the physics backlog is dropped."""
    probe = probe_factory(lambda m: [Float64MultiArray(data=[0.0, 0.0, 0.0])])
    probe.subscriptions["diag"] = probe.node.create_subscription(
        DiagnosticArray, topics.DIAGNOSTICS, probe.got[topics.DIAGNOSTICS].append, 10
    )
    proc = processes.node(
        "sim_bridge", *FAST, "-p", f"time_mode:={mode}", "-p", "duration:=3.0",
        "-p", "diagnostics_period:=0.5",
    )  # fmt: skip
    probe.spin_until(lambda: len(probe.got[topics.JOINT_STATES]) >= 100, 30.0)
    os.kill(proc.pid, signal.SIGSTOP)
    time.sleep(0.3)
    os.kill(proc.pid, signal.SIGCONT)
    probe.spin_while_running(proc, 40.0)
    log = processes.log(proc)
    assert proc.returncode == 0, log
    stamps = np.array([seconds(m.header.stamp) for m in probe.got[topics.JOINT_STATES]])
    gaps = np.diff(stamps)
    slipped = max(float(d["slipped_s"]) for d in bridge_diagnostics(probe))
    if mode == "realtime":
        np.testing.assert_allclose(gaps, 0.01, atol=1e-9)  # sim time, one period apart
        clock = np.array([seconds(m.clock) for m in probe.got[topics.CLOCK]])
        # sim time also ran (the arm held) while the bridge waited for the first command
        assert np.diff(clock).max() <= 0.01 + 1e-9 and clock[-1] == pytest.approx(stamps[-1])
        # the stall is 0.3 s; a loaded machine slips more besides (measured 0.94 s at load 11)
        assert 0.25 < slipped < 2.0
        assert "slower than real time" in log
    else:
        assert gaps.max() > 0.25  # wall-clock stamps jump over the stall
        assert not probe.got[topics.CLOCK] and slipped == 0.0
        assert "dropping it" in log


@pytest.mark.timeout(60)
def test_lockstep_actuation_delay_is_deterministic(processes, probe_factory):
    """actuation_delay 0.005 s in lockstep: the arm moves as the world does when each
    period's command acts 5 physics steps after the period began (exactly, deterministic)."""
    tau = np.array([0.2, 0.5, 0.1])
    probe = probe_factory(lambda m: [command(m.header.stamp, tau)])
    proc = processes.node(
        "sim_bridge", *FAST, "-p", "actuation_delay:=0.005", "-p", "duration:=0.2"
    )
    probe.spin_while_running(proc, 40.0)
    assert proc.returncode == 0, processes.log(proc)
    q = np.array([m.position for m in probe.got[topics.JOINT_STATES]])
    with World() as reference:
        reference.step(np.zeros(3), 0.005)  # period 0: zero torque until its command acts
        reference.step(tau, 0.005)
        expected = []  # q at t = 0.01, 0.02, ... 0.2
        for _ in range(20):
            expected.append(reference.state()[0])
            reference.step(tau, 0.010)
    assert len(q) == 21
    np.testing.assert_array_equal(q[1:], np.array(expected))


@pytest.mark.timeout(60)
def test_a_late_frame_carries_its_capture_time(processes, probe_factory):
    """image.latency_frames 2 in lockstep: the frame published with the joint state of t_k is
    the one rendered at t_(k-2), and it is stamped t_(k-2), as a camera driver stamps it (once
    stamped t_k, a delay the controller could not compensate: in realtime one frame of it left
    the arm 84-104 px off the target in 10 of 10 runs). Same pixels as a world without
    latency at that time; its camera_info has the same stamp."""
    tau = np.array([0.0, -0.3, -0.1])
    probe = probe_factory(lambda m: [command(m.header.stamp, tau)])
    proc = processes.node(
        "sim_bridge", *FAST, "-p", "image.latency_frames:=2", "-p", "duration:=0.1"
    )
    probe.spin_while_running(proc, 40.0)
    assert proc.returncode == 0, processes.log(proc)
    joints = [round(seconds(m.header.stamp) / 0.01) for m in probe.got[topics.JOINT_STATES]]
    images = [round(seconds(m.header.stamp) / 0.01) for m in probe.got[topics.IMAGE]]
    infos = [round(seconds(m.header.stamp) / 0.01) for m in probe.got[topics.CAMERA_INFO]]
    assert joints == list(range(11)) and images == list(range(9)) and infos == images
    with World() as reference:  # no latency: frame k is the image at t_k
        frames = []
        for _ in range(9):
            frames.append(reference.capture())
            reference.step(tau, 0.01)
    for k in (0, 4, 8):
        got = np.frombuffer(bytes(probe.got[topics.IMAGE][k].data), np.uint8)
        np.testing.assert_array_equal(got.reshape(frames[k].shape), frames[k])


def realtime_bridge(world: World, **state) -> SimpleNamespace:
    """The state _physics_until works on, for a world, wall time 100.0 s at step 0."""
    defaults = {"held": None, "arrivals": [], "delay_steps": 0, "sampled": {}, "failed": False}
    bridge = SimpleNamespace(
        world=world, pacer=Pacer(0.01, 0.05, start=100.0, last=100.0),
        params={"command_timeout": 0.1},
        actuator=Actuator(3), brake=Brake(world, "zero"), **{**defaults, **state},
    )  # fmt: skip
    bridge._time_out = lambda *args: SimBridge._time_out(bridge, *args)
    bridge._send = lambda *args: SimBridge._send(bridge, *args)
    bridge._drive = lambda *args: SimBridge._drive(bridge, *args)
    return bridge


def test_a_real_time_factor_paces_one_period_every_period_over_factor():
    """real_time_factor 0.5: ticks every 20 ms wall, one 10 ms period each, on schedule;
    an early tick waits; a 0.3 s stall slips the schedule by the wall time lost."""
    pacer = Pacer(0.01, 0.05, factor=0.5)
    assert pacer.tick == pytest.approx(0.02)
    pacer.restart(10.0, 1.0)  # sim 1.0 s due at wall 10.0 s
    sim, ran = 1.0, []
    for now in (10.0, 10.02, 10.028, 10.04):
        n = pacer.periods_due(now, sim)
        sim += n * 0.01
        ran.append(n)
    assert ran == [1, 1, 0, 1]  # 10.028: 6 ms (sim) ahead of the schedule, waits
    assert pacer.lag(10.06, sim) == pytest.approx(0.0)  # 3 periods in 60 ms of wall time
    assert pacer.periods_due(10.36, sim) == 1  # after a 0.3 s stall
    assert pacer.slipped == pytest.approx(0.30)  # wall s lost: sim 0.15 s behind at 0.5x
    assert pacer.lag(10.38, sim + 0.01) == pytest.approx(0.0)


@pytest.mark.filterwarnings("ignore:link link1. URDF inertia")
def test_realtime_command_acts_from_the_physics_step_it_arrived_at():
    """Realtime physics over one 10 ms tick: the held command for the 4 steps before a
    command arrived at 4.3 ms, that command for the other 6 (not for all 10, as if it had
    come before the period began; nor only from the next tick)."""
    old, new = np.array([0.0, -0.3, 0.0]), np.array([0.5, 0.2, -0.1])
    with World() as world, World() as reference:
        bridge = realtime_bridge(world, held=99.999)
        bridge.actuator.send(0, old)
        bridge.arrivals.append((new, 100.0043, None))
        SimBridge._physics_until(bridge, 10, 100.0101)
        reference.step(old, 0.004)
        reference.step(new, 0.006)
        q, dq, tau = world.state()
        q_ref, dq_ref, _ = reference.state()
        assert world.steps == 10 and bridge.arrivals == [] and bridge.held == 100.0043
        assert list(tau) == list(new)
        assert np.array_equal(q, q_ref) and np.array_equal(dq, dq_ref)
        # no command within command_timeout (0.1 s after 100.0043): zero torque from then on
        reference.step(new, 0.094)
        reference.step(np.zeros(3), 0.096)
        SimBridge._physics_until(bridge, 200, 100.2)
        assert list(world.state()[2]) == [0.0, 0.0, 0.0]
        assert np.array_equal(world.state()[0], reference.state()[0])


@pytest.mark.filterwarnings("ignore:link link1. URDF inertia")
def test_realtime_actuation_delay_counts_from_the_sample_of_the_command():
    """actuation_delay 7 ms: a command stamped with the joint state sampled at step 10, which
    arrived at step 13, acts from step 17; an array (no stamp) from its arrival + 7 steps;
    one that arrived later than its sample + delay from its arrival."""
    stamp = SimpleNamespace(sec=0, nanosec=10_000_000)
    late = SimpleNamespace(sec=0, nanosec=20_000_000)
    a, b, c = np.array([0.3, 0.0, 0.0]), np.array([0.0, 0.4, 0.0]), np.array([0.0, 0.0, 0.2])
    with World() as world, World() as reference:
        bridge = realtime_bridge(world, delay_steps=7)
        bridge.sampled = {(0, 10_000_000): 10, (0, 20_000_000): 20}
        SimBridge._physics_until(bridge, 10, 100.010)
        bridge.arrivals += [(a, 100.013, stamp)]
        SimBridge._physics_until(bridge, 20, 100.020)
        bridge.arrivals += [(b, 100.021, None), (c, 100.029, late)]
        SimBridge._physics_until(bridge, 40, 100.040)
        for tau, duration in ((np.zeros(3), 0.017), (a, 0.011), (b, 0.001), (c, 0.011)):
            reference.step(tau, duration)
        assert world.steps == reference.steps == 40
        assert np.array_equal(world.state()[0], reference.state()[0])


def test_pacer_runs_at_most_real_time_and_slips_instead_of_jumping():
    """Ticks every 10 ms: one period each, also after a late tick (no burst of two); after a
    0.3 s stall the schedule slips by the lag (sim time ran slower) instead of catching up."""
    pacer = Pacer(0.01, 0.05, start=0.0)
    sim = 0.0
    ran = []
    for now in (0.0, 0.01, 0.02, 0.042, 0.05, 0.35, 0.36, 0.37):
        n = pacer.periods_due(now, sim)
        sim += n * 0.01
        ran.append(n)
    assert ran == [1] * 8
    assert pacer.slipped == pytest.approx(0.30)
    assert pacer.lag(0.37, sim) == pytest.approx(-0.01)  # on schedule, not behind
    assert pacer.periods_due(0.374, sim) == 0  # an early tick (6 ms ahead) waits
    # a command's step within the span since the previous tick, however late the tick
    pacer.last = 5.0
    assert [pacer.step_in(w, 5.02, 100, 110) for w in (4.9, 5.0, 5.011, 5.02, 5.3)] == [
        100, 100, 106, 110, 110,
    ]  # fmt: skip


@pytest.mark.timeout(90)
@pytest.mark.parametrize("robot", ["ur5", "panda"])
def test_any_robot_description_through_the_bridge_parameters(
    processes, probe_factory, robot, tmp_path
):
    """The description's urdf, joints, camera_link, hand_eye, initial_positions and target
    centre as bridge parameters: joint states name the controlled joints, gravity
    compensation from the description's model holds the arm at q0, and the target is imaged
    at the principal point (the camera is mounted as the controller mounts it)."""
    d = load_description(robot)
    model = d.robot_model()
    params = {**robot_parameters(d)["sim_bridge"], "trajectory.kind": "static"}
    path = tmp_path / "bridge.yaml"
    path.write_text(yaml.safe_dump({"sim_bridge": {"ros__parameters": params}}))

    def hold(msg: JointState) -> list:
        q = np.array([msg.position[msg.name.index(j)] for j in d.joints])
        return [command(msg.header.stamp, model.gravity(q), d.joints)]

    probe = probe_factory(hold)
    proc = processes.node("sim_bridge", *FAST, "--params-file", str(path), "-p", "duration:=0.5")
    probe.spin_while_running(proc, 60.0)
    assert proc.returncode == 0, processes.log(proc)
    states = probe.got[topics.JOINT_STATES]
    assert len(states) == 51 and all(list(m.name) == list(d.joints) for m in states)
    q = np.array([m.position for m in states])
    np.testing.assert_allclose(q[0], d.q0)
    assert np.abs(q - d.q0).max() < 1e-9  # measured in the world: 6e-15 (ur5), 3e-13 rad (panda)
    image = probe.got[topics.IMAGE][-1]
    assert image.header.frame_id == d.camera_link
    pixels = np.frombuffer(bytes(image.data), dtype=np.uint8).reshape(400, 640, 3)
    rows, cols = np.nonzero((pixels == (220, 30, 30)).all(axis=2))
    # the disc's centroid at the principal point (340, 199); measured: 0.0 px off (exact disc)
    assert abs(cols.mean() - 340.0) < 0.01 and abs(rows.mean() - 199.0) < 0.01
    truth = probe.got[topics.GROUND_TRUTH][0]
    assert [truth.point.x, truth.point.y, truth.point.z] == pytest.approx(d.target_center.tolist())


@pytest.mark.timeout(60)
def test_realtime_startup_feature_holds_physics_until_a_feature(processes, probe_factory):
    """With startup_feature, commands and a camera subscriber are not enough: physics waits
    for the vision's first feature (in a realtime demo vision's first frame can come well
    over a second after the controller's first command, the target moved on meanwhile)."""
    probe = probe_factory(lambda m: [command(m.header.stamp, [0.0, 0.0, 0.0])])
    feature = probe.node.create_publisher(PointStamped, topics.FEATURE, 10)
    proc = processes.node(
        "sim_bridge", *FAST, "-p", "time_mode:=realtime", "-p", "duration:=0.3",
        "-p", "startup_feature:=true",
    )  # fmt: skip
    probe.spin_until(lambda: len(probe.got[topics.JOINT_STATES]) >= 40, 30.0)
    held = probe.got[topics.JOINT_STATES]
    assert all(list(m.velocity) == [0.0, 0.0, 0.0] for m in held)  # commanded, still held
    end = time.monotonic() + 30.0
    while proc.poll() is None and time.monotonic() < end:
        feature.publish(PointStamped())
        probe.spin_until(lambda: False, 0.02)
    log = processes.log(proc)
    assert proc.returncode == 0, log
    assert probe.got[topics.JOINT_STATES][-1].position[1] > 0.01  # then physics ran (sags)


@pytest.mark.timeout(60)
def test_a_physics_state_that_is_not_finite_stops_the_bridge_naming_the_joint(processes, tmp_path):
    """A generated arm whose wrist has no inertia or damping (armature on its base joint: the
    bridge computes q̈ with pinocchio, 0/0 there): one error naming the time and the joint,
    then the node ends, exit 1, without a traceback."""
    path = write_damped_arm(
        tmp_path, damping=0.0, wrist_mass=0.0, camera_mass=0.0, armature=(0.01, 0.0, 0.0)
    )
    proc = processes.node(
        "sim_bridge", "-p", "renderer:=fast", "-p", "startup_timeout:=1.0",
        "-p", "lockstep_timeout:=0.2", "-p", f"urdf:={path}", "-p", f"camera_link:={CAMERA}",
        "-p", f"joints:=[{', '.join(JOINTS)}]", "-p", "initial_positions:=[0.0, 0.0, 0.0]",
    )  # fmt: skip
    proc.wait(timeout=40)
    log = processes.log(proc)
    assert proc.returncode == 1, log
    errors = [line for line in log.splitlines() if "[ERROR]" in line]
    assert len(errors) == 1, log
    assert "Bullet: state not finite at t = 0.001 s (joint wrist_roll: no inertia" in errors[0]
    assert "FATAL" not in log and "Traceback" not in log
