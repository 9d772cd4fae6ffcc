"""The bridge as a process: topics, rates per sim second, camera_info, commands, time modes."""

from __future__ import annotations

import time
from types import SimpleNamespace

import numpy as np
import pytest
from rcl_interfaces.msg import ParameterType, ParameterValue
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from sim_bridge.node import SimBridge
from sim_bridge.world import World
from vtrack_ros import topics
from vtrack_ros.core.trajectories import TrajectorySpec, make_trajectory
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
def test_realtime_mode_applies_the_latest_array_command(processes, probe_factory):
    probe = probe_factory()
    proc = processes.node("sim_bridge", *FAST, "-p", "time_mode:=realtime", "-p", "duration:=3.0")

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


@pytest.mark.filterwarnings("ignore:link link1. URDF inertia")
def test_realtime_command_acts_from_the_physics_step_it_arrived_at():
    """Realtime physics over one 10 ms tick: the held command for the 4 steps before a
    command arrived at 4.3 ms, that command for the other 6 (not for all 10, as if it had
    come before the period began; nor only from the next tick)."""
    old, new = np.array([0.0, -0.3, 0.0]), np.array([0.5, 0.2, -0.1])
    with World() as world, World() as reference:
        bridge = SimpleNamespace(
            world=world, wall_start=100.0, params={"command_timeout": 0.1},
            held=(old, 99.999), arrivals=[(new, 100.0043)],
        )  # fmt: skip
        bridge._held_torque = lambda at: SimBridge._held_torque(bridge, at)
        SimBridge._physics_until(bridge, 10, 100.0101)
        reference.step(old, 0.004)
        reference.step(new, 0.006)
        q, dq, tau = world.state()
        q_ref, dq_ref, _ = reference.state()
        assert world.steps == 10 and bridge.arrivals == [] and bridge.held[0] is new
        assert list(tau) == list(new)
        assert np.array_equal(q, q_ref) and np.array_equal(dq, dq_ref)
        reference.step(new, 0.010)  # no command within command_timeout: zero torque
        SimBridge._physics_until(bridge, 20, 100.2)
        assert list(world.state()[2]) == [0.0, 0.0, 0.0]
        assert not np.array_equal(world.state()[0], reference.state()[0])
