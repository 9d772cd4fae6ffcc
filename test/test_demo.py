"""End to end: ``vtrack demo`` as a user runs it (four node processes, lockstep sim time).

Short runs on the fast renderer: the default trajectory (convergence, complete bag, figure),
a relative CSV trajectory (the ground truth is the file's motion) and Ctrl-C in the middle
(readable bag, exit 130, no process left).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
import yaml
from rclpy.executors import SingleThreadedExecutor
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore
from rosgraph_msgs.msg import Clock

from vtrack_ros import topics
from vtrack_ros.analysis.bag import Recording, Series
from vtrack_ros.commands.demo import EXIT_INTERRUPTED, EXIT_USAGE
from vtrack_ros.commands.demo_nodes import (
    AUTOGROUP,
    Monitor,
    autogroup_nice,
    child_setup,
    free_domain,
    priority_missing,
)
from vtrack_ros.commands.demo_params import REALTIME_NICE, realtime_nice
from vtrack_ros.commands.demo_results import joint_limit_excess
from vtrack_ros.core.description import load_description
from vtrack_ros.core.trajectories import TrajectorySpec, make_trajectory
from vtrack_ros.nodes.runtime import seconds
from vtrack_ros.paths import config_path

pytestmark = [pytest.mark.ros, pytest.mark.slow]
ROOT = Path(__file__).resolve().parent.parent
PERIOD = 0.01  # s, config/sim.yaml's control_period
PER_PERIOD = [t for t in topics.RECORDED if t != topics.DIAGNOSTICS]  # one message a period


def demo(processes, out: Path, *args: str) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "vtrack_ros.cli", "demo", "--out", str(out), "--renderer", "fast"]
    return processes.start([*cmd, *args], log="demo")


def finish(processes, proc: subprocess.Popen, timeout: float) -> int:
    try:
        return proc.wait(timeout)
    except subprocess.TimeoutExpired:
        pytest.fail(f"vtrack demo still running after {timeout} s:\n{processes.log(proc)}")


def read_back(bag: Path) -> tuple[dict[str, int], dict[str, list]]:
    """Messages per topic, counted by reading and deserializing every one, and the messages
    (header stamps are exact; the analysis maps zero stamps through the log time)."""
    counts: dict[str, int] = {}
    messages: dict[str, list] = {}
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        for conn, _, data in reader.messages():
            messages.setdefault(conn.topic, []).append(reader.deserialize(data, conn.msgtype))
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
    return counts, messages


def stamps(messages: list) -> np.ndarray:
    return np.array([m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in messages])


def wait_for_sim_time(processes, proc: subprocess.Popen, domain: int, t: float) -> None:
    """Wait until the demo's /clock (in its domain) reaches ``t`` [s]."""
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    node = rclpy.create_node("clock_probe", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    now = [0.0]
    node.create_subscription(
        Clock, topics.CLOCK, lambda m: now.__setitem__(0, seconds(m.clock)), 10
    )
    deadline = time.monotonic() + 90
    try:
        while now[0] < t:
            assert proc.poll() is None, processes.log(proc)
            assert time.monotonic() < deadline, processes.log(proc)
            executor.spin_once(timeout_sec=0.1)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)


def alive_with(text: str) -> list[str]:
    """Command lines of running processes that mention ``text`` (e.g. the run's directory)."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode()
            state = next(
                line for line in (entry / "status").read_text().splitlines() if line[:6] == "State:"
            )
        except (OSError, StopIteration):
            continue
        if text in cmdline and "zombie" not in state:
            found.append(cmdline)
    return found


@pytest.mark.timeout(180)
def test_default_demo_converges_and_its_bag_reads_back(processes, tmp_path: Path) -> None:
    out = tmp_path / "run"
    duration = 8.0
    started = time.monotonic()
    proc = demo(processes, out, "--duration", str(duration))
    assert finish(processes, proc, 150) == 0, processes.log(proc)
    wall = time.monotonic() - started

    s = json.loads((out / "summary.json").read_text())
    assert not s["diverged"]
    assert s["image_error_rms_px"] < 1.0  # the ROS-free simulator: 0.12 px
    assert s["image_error_max_px"] < 2.0
    assert s["settle_time_s"] is not None and s["settle_time_s"] < 1.0
    assert s["settle_s"] == pytest.approx(duration / 2, abs=0.02)
    # the real-time factor is the sim time over the wall time of the run proper (first to
    # last image error the demo saw), which lies within the demo's own wall time: measured RTF
    # 0.81-0.97 over 8.2-9.9 wall s, sim span 7.97-7.98 s (the first sample is polled late)
    assert 0 < s["run_wall_s"] < wall
    assert s["real_time_factor"] * s["run_wall_s"] == pytest.approx(duration, abs=0.1)
    assert s["control_periods_missed"] == 0
    assert (s["time_mode"], s["trajectory"], s["interrupted"]) == ("lockstep", "circle", False)
    # the bag reads back whole; the periods it holds are consecutive, to the last one
    counts, messages = read_back(out / "bag")
    assert counts == s["message_counts"]
    t = stamps(messages[topics.IMAGE_ERROR])
    assert np.allclose(np.diff(t), PERIOD, atol=1e-9)
    assert t[-1] == pytest.approx(duration, abs=1e-9)
    assert s["message_counts"][topics.DIAGNOSTICS] > 0

    png = (out / "figure.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 50_000
    assert "converged" in (out / "summary.md").read_text()
    for name in ("sim_bridge", "vision", "controller", "recorder"):
        assert (out / "logs" / f"{name}.log").is_file()
    assert alive_with(str(out)) == []


@pytest.mark.timeout(120)
def test_lockstep_bag_holds_every_period(processes, tmp_path: Path) -> None:
    out = tmp_path / "run"
    proc = demo(processes, out, "--duration", "2")
    assert finish(processes, proc, 100) == 0, processes.log(proc)
    s = json.loads((out / "summary.json").read_text())
    periods = round(2.0 / PERIOD) + 1
    assert {t: s["message_counts"].get(t) for t in PER_PERIOD} == dict.fromkeys(PER_PERIOD, periods)
    assert s["recording_complete"] is True
    _, messages = read_back(out / "bag")
    for topic in (topics.JOINT_STATES, topics.IMAGE_ERROR, topics.GROUND_TRUTH):
        assert np.allclose(stamps(messages[topic]), PERIOD * np.arange(periods), atol=1e-9)


@pytest.mark.timeout(150)
def test_csv_trajectory_relative_is_tracked(processes, tmp_path: Path) -> None:
    out = tmp_path / "run"
    csv = ROOT / "config" / "trajectories" / "wave.csv"
    proc = demo(
        processes, out, "--duration", "5", "--trajectory", str(csv), "--trajectory-relative"
    )
    assert finish(processes, proc, 120) == 0, processes.log(proc)

    s = json.loads((out / "summary.json").read_text())
    assert s["trajectory"] == "wave.csv"
    assert not s["diverged"]
    assert s["image_error_rms_px"] < 1.0  # the ROS-free simulator: 0.14 px over 6 s
    # the target moved as the file says, as offsets from sim.yaml's centre
    _, messages = read_back(out / "bag")
    truth = messages[topics.GROUND_TRUTH]
    sim = yaml.safe_load(config_path("sim.yaml").read_text())["sim_bridge"]["ros__parameters"]
    center = tuple(sim["trajectory"]["center"])
    wave = make_trajectory(TrajectorySpec(kind=str(csv), center=center, relative=True))
    expected = np.array([wave.position(t) for t in stamps(truth)])
    actual = np.array([[m.point.x, m.point.y, m.point.z] for m in truth])
    assert len(truth) >= 100  # of 501 periods (see test_lockstep_bag_holds_every_period)
    np.testing.assert_allclose(actual, expected, atol=1e-9)
    assert np.ptp(actual[:, 1]) > 0.02  # it did move


@pytest.mark.timeout(120)
def test_ctrl_c_leaves_a_readable_bag_and_no_process(processes, tmp_path: Path) -> None:
    out = tmp_path / "run"
    proc = demo(processes, out, "--duration", "60")
    wait_for_sim_time(processes, proc, int(processes.env["ROS_DOMAIN_ID"]), 1.0)
    os.kill(proc.pid, signal.SIGINT)  # Ctrl-C: the terminal signals the demo, not its nodes
    assert finish(processes, proc, 60) == EXIT_INTERRUPTED, processes.log(proc)
    assert alive_with(str(out)) == []

    counts, messages = read_back(out / "bag")
    assert counts[topics.JOINT_STATES] >= 10
    # the bridge's last periods are in the bag on each of its topics (the signal can land
    # between two publishes of one period: then that period's ground truth was never sent);
    # the controller answered the last joint state or was stopped just before
    last = {t: stamps(messages[t])[-1] for t in (topics.JOINT_STATES, topics.GROUND_TRUTH)}
    lag = last[topics.JOINT_STATES] - last[topics.GROUND_TRUTH]
    assert -1e-9 <= lag <= PERIOD + 1e-9
    answered = stamps(messages[topics.EFFORT_COMMAND])[-1]
    assert last[topics.JOINT_STATES] - PERIOD - 1e-9 <= answered <= last[topics.JOINT_STATES]
    s = json.loads((out / "summary.json").read_text())
    assert s["interrupted"] is True
    assert s["message_counts"] == counts
    assert (out / "figure.png").is_file()


@pytest.mark.timeout(150)
def test_demo_on_the_panda_from_its_description(processes, tmp_path: Path) -> None:
    """--robot panda: bridge and controller get the description (7 joints, fingers locked,
    camera on the hand); it tracks (measured: 0.145 px RMS over 6 s) and no joint leaves
    its limits (checked from the bag)."""
    out = tmp_path / "run"
    proc = demo(processes, out, "--robot", "panda", "--duration", "4")
    assert finish(processes, proc, 120) == 0, processes.log(proc)
    s = json.loads((out / "summary.json").read_text())
    assert s["robot"] == "panda" and s["joint_limit_excess_rad"] == {}
    assert not s["diverged"] and s["image_error_rms_px"] < 0.5
    _, messages = read_back(out / "bag")
    names = [f"panda_joint{i}" for i in range(1, 8)]
    assert all(list(m.name) == names for m in messages[topics.JOINT_STATES])
    q0 = load_description("panda").q0
    np.testing.assert_allclose(messages[topics.JOINT_STATES][0].position, q0)


def test_joint_limit_excess_from_a_recording(tmp_path: Path) -> None:
    robot = load_description("arm3dof")  # joint2 limits [-1.6, 1.6]
    t = np.arange(4) * 0.01
    q = np.array([[0.0, 0.0, 0.0], [0.1, 1.7, 0.0], [0.0, 1.65, 0.0], [0.0, 0.0, 0.0]])
    rec = Recording(tmp_path, 0.0, {"joint_position": Series(t, q, tuple(robot.joints))}, [], {})
    assert joint_limit_excess(rec, robot) == {"joint2": pytest.approx(0.1)}
    other = Recording(tmp_path, 0.0, {"joint_position": Series(t, q, ("a", "b", "c"))}, [], {})
    assert joint_limit_excess(other, robot) is None  # not this robot's joints


@pytest.mark.timeout(150)
def test_demo_video(processes, tmp_path: Path) -> None:
    """--video: camera.mp4 beside the figure, one frame per 1/25 sim s over the span of the
    image errors in the bag (2 s: 51 frames; 50 when the first error is at t = 0.01 s)."""
    import imageio.v2 as imageio

    out = tmp_path / "run"
    proc = demo(processes, out, "--duration", "2", "--video")
    assert finish(processes, proc, 120) == 0, processes.log(proc)
    _, messages = read_back(out / "bag")
    t = stamps(messages[topics.IMAGE_ERROR])
    frames = int(np.floor((t[-1] - t[0]) * 25 + 1e-9)) + 1
    assert frames in (50, 51)
    reader = imageio.get_reader(out / "camera.mp4")
    assert reader.count_frames() == frames
    assert tuple(reader.get_meta_data()["size"]) == (640, 400)


def test_two_demos_never_share_a_domain_they_chose() -> None:
    """free_domain locks its id: a second demo with the same start (pids 100 apart) gets the
    next id while the first runs, and the first's id again once it is gone."""
    first, lock = free_domain(37)
    second, other = free_domain(37)
    assert 100 <= first < 200 and second == 100 + (first - 99) % 100
    lock.close()
    again, lock = free_domain(37)
    assert again == first
    lock.close()
    other.close()


@pytest.mark.skipif(not AUTOGROUP.exists(), reason="kernel without sched_autogroup")
def test_realtime_priority_reaches_the_session_autogroup() -> None:
    """A node started with ``nice`` (the realtime loop's -10) runs in a session of its own;
    with sched_autogroup only the session's autogroup nice orders it against other sessions
    (a lockstep demo beside it), so both must carry the value (needs CAP_SYS_NICE: else the
    child keeps 0, which is what an unprivileged user gets)."""
    probe = "import os; print(os.nice(0)); print(open('/proc/self/autogroup').read())"
    own, group = subprocess.run(
        [sys.executable, "-c", probe], start_new_session=True, preexec_fn=child_setup(-3),
        capture_output=True, text=True, check=True,
    ).stdout.split("\n", 1)  # fmt: skip
    if own == "0":
        pytest.skip("no permission to raise the priority (CAP_SYS_NICE)")
    if autogroup_nice(group) is None:
        pytest.skip(f"an autogroup file without a nice value: {group!r}")
    assert (int(own), autogroup_nice(group)) == (-3, -3), (own, group)


def test_a_priority_not_granted_is_named() -> None:
    """The demo warns when a realtime node does not run at the nice value it asked for (no
    CAP_SYS_NICE): this process runs at its own nice, not at one 5 lower."""
    own = os.getpriority(os.PRIO_PROCESS, 0)
    assert priority_missing(os.getpid(), own - 5) is not None
    assert "instead of" in priority_missing(os.getpid(), own - 5)


def test_an_autogroup_file_without_a_nice_value_is_no_autogroup() -> None:
    """CI's kernel gives an empty ``/proc/PID/autogroup``; that read as a list index error
    and failed the priority check. Such a file means no autogroup, not a crash."""
    assert autogroup_nice("/autogroup-12 nice -5\n") == -5
    assert autogroup_nice("") is None
    assert autogroup_nice("/autogroup-12 nice x") is None


def test_in_realtime_the_simulator_yields_to_the_loop() -> None:
    """The bridge asks for 10 nice levels below what the loop got: 0 beside a loop at -10, 10
    beside one that could not be raised (a bridge at the loop's priority starves the vision
    node on two cores); others keep 0."""
    assert realtime_nice("vision", 0) == realtime_nice("controller", 0) == REALTIME_NICE < 0
    assert realtime_nice("sim_bridge", -10) == 0
    assert realtime_nice("sim_bridge", 0) == 10
    assert realtime_nice("recorder", -10) == 0


@pytest.mark.parametrize("args", [["--real-time-factor", "0.5"],
                                  ["--realtime", "--real-time-factor", "1.5"],
                                  ["--realtime", "--real-time-factor", "0"]])  # fmt: skip
def test_a_real_time_factor_needs_realtime_and_a_value_up_to_1(args, tmp_path: Path) -> None:
    out = subprocess.run(
        [sys.executable, "-m", "vtrack_ros.cli", "demo", "--out", str(tmp_path), *args],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert out.returncode == EXIT_USAGE, out.stderr
    assert "--real-time-factor needs --realtime and a value in (0, 1]" in out.stderr


@pytest.mark.timeout(30)
def test_the_monitor_reads_the_newest_image_error_at_its_reception_time(context) -> None:
    """The demo's monitor takes image errors when it polls, not by a callback each (a
    callback per sample costs the demo's process CPU every period), and times each by its
    reception: a sample taken 0.5 s after it came still counts where it came. Two errors 1
    sim s apart, published 0.3 wall s apart, are a real-time factor of 1/0.3 whatever the
    poll times (0.05 s, 0.5 s)."""
    from geometry_msgs.msg import Vector3Stamped
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    monitor = Monitor(context)
    peer = Node("error_peer", context=context)
    pub = peer.create_publisher(
        Vector3Stamped,
        topics.IMAGE_ERROR,
        QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE),
    )
    try:
        deadline = time.monotonic() + 10
        while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
            time.sleep(0.01)

        def error(t: float, x: float, y: float) -> Vector3Stamped:
            msg = Vector3Stamped()
            msg.header.stamp.sec, msg.header.stamp.nanosec = int(t), round(t % 1 * 1e9)
            msg.vector.x, msg.vector.y = x, y
            return msg

        def poll_until(t: float) -> None:
            end = time.monotonic() + 5
            while monitor.error_stamp != t and time.monotonic() < end:
                time.sleep(0.01)
                monitor.poll()

        pub.publish(error(1.0, 0.0, 1.0))
        time.sleep(0.05)
        poll_until(1.0)
        time.sleep(0.25)
        pub.publish(error(2.0, 3.0, 4.0))
        time.sleep(0.5)
        poll_until(2.0)
        assert (monitor.sim_time, monitor.error_px) == (2.0, 5.0)
        # measured 3.21 (0.311 s between the receptions, 3 runs); on poll times it is 1.3
        assert 2.5 < monitor.real_time_factor() < 3.4
        for k in range(1, 6):  # depth 1: the newest is what one poll shows
            pub.publish(error(2.0 + 0.1 * k, 0.0, 1.0))
        time.sleep(0.1)
        monitor.poll()
        assert (monitor.error_stamp, monitor.error_px) == (2.5, 1.0)
    finally:
        monitor.destroy_node()
        peer.destroy_node()
