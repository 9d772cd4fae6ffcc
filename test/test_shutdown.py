"""Node processes' ends: node names under a ``__node`` remap, a second signal (launch forwards
SIGINT and the process group gets one too) during shutdown, and no FATAL or Traceback on any
end (SIGINT, SIGTERM, the bridge's ``duration``)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import unclean_lines
from geometry_msgs.msg import PointStamped
from rclpy.node import Node
from rosbags.highlevel import AnyReader
from system import PERIOD, System
from test_recorder import _wait, node  # noqa: F401  (node: a fixture)

from vtrack_ros import topics

pytestmark = pytest.mark.ros


def _names(observer: Node) -> Counter:
    return Counter(f"{ns.rstrip('/')}/{n}" for n, ns in observer.get_node_names_and_namespaces())


@pytest.mark.timeout(60)
def test_node_remap_leaves_one_node_per_name(processes, node: Node, tmp_path: Path) -> None:  # noqa: F811
    """``ros2 launch`` / ``ros2 run ... -r __node:=recorder`` remap every node of the process;
    the recorder's internal subscriber node must keep its own name, and topic remaps must still
    apply to its subscriptions."""
    rec = processes.node(
        "recorder",
        "-r", "__node:=recorder",
        "-r", "/t/a:=/t/b",
        "-p", f"output:={tmp_path / 'bag'}",
        "-p", "topics:=[/t/a]",
        "-p", "poll_period:=0.1",
    )  # fmt: skip
    pub = node.create_publisher(PointStamped, "/t/b", 10)
    _wait(lambda: pub.get_subscription_count() > 0, what="the recorder on the remapped topic")
    names = _names(node)
    assert names["/recorder"] == 1, names
    assert [n for n, c in names.items() if c > 1] == [], names
    assert names["/recorder_io"] == 1, names
    assert node.get_subscriptions_info_by_topic("/t/a") == []  # the remap applied
    assert processes.stop(rec) == 0, processes.log(rec)
    assert "already exist" not in processes.log(rec), processes.log(rec)


def signal_twice(proc: subprocess.Popen, first: int, second: int, timeout: float = 20.0) -> int:
    """``first`` to the process group, then ``second`` every 20 ms until it exits (as a launch
    forwarding SIGINT plus the group's own, or Ctrl-C pressed again): some land while the node
    is in ``destroy_node``, some during rclpy's and Python's shutdown. Its exit status."""
    os.killpg(proc.pid, first)
    deadline = time.monotonic() + timeout
    while proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
        try:
            os.killpg(proc.pid, second)
        except ProcessLookupError:
            break
    try:
        return proc.wait(5)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        raise AssertionError(f"still running {timeout} s after {first!r}") from None


@pytest.mark.slow  # the whole system twice: 20 s each on 2 loaded cores
@pytest.mark.timeout(120)
@pytest.mark.parametrize("second", [signal.SIGINT, signal.SIGTERM], ids=["INT-INT", "INT-TERM"])
def test_second_signal_during_shutdown(processes, tmp_path: Path, second: int) -> None:
    """All four nodes in lockstep; each stopped (demo order, recorder last) by SIGINT followed
    by ``second``: every one exits 0 without a traceback, and the recorder still closes its bag
    with every period the bridge published."""
    system = System(processes, tmp_path)
    try:
        system.start(60.0)
        system.until(1.0)
        for name in ("sim_bridge", "controller", "vision", "recorder"):
            proc = system.procs[name]
            code = signal_twice(proc, signal.SIGINT, second)
            log = system.log(name)
            assert code == 0, f"{name} exited {code}:\n{log}"
            assert "Traceback" not in log, f"{name}:\n{log}"
    finally:
        system.close()
    info = yaml.safe_load((system.bag / "metadata.yaml").read_text())
    info = info["rosbag2_bagfile_information"]
    with AnyReader([system.bag]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        conns = [c for c in reader.connections if c.topic == topics.JOINT_STATES]
        stamps = np.array(
            [
                (m := reader.deserialize(raw, c.msgtype)).header.stamp.sec
                + 1e-9 * m.header.stamp.nanosec
                for c, _, raw in reader.messages(conns)
            ]
        )
    meta = {
        t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]
    }
    assert meta == counts
    # every period from 0 to the bridge's last: nothing lost at the end or in between
    assert stamps[-1] >= 1.0 - PERIOD - 1e-9  # /clock reached 1 s before the signal
    np.testing.assert_allclose(stamps, PERIOD * np.arange(len(stamps)), atol=1e-6)
    # the recorder's closing report counts what the bag holds
    log = system.log("recorder")
    assert f"{topics.JOINT_STATES}: {counts[topics.JOINT_STATES]}" in log, log


@pytest.mark.slow
@pytest.mark.timeout(120)
def test_demo_double_ctrl_c_leaves_a_finalised_bag(processes, tmp_path: Path) -> None:
    """Ctrl-C pressed twice on ``vtrack demo`` (the terminal signals the demo, whose nodes run
    in sessions of their own): exit 130 and a bag closed by the recorder, not killed."""
    from test_demo import demo, finish, wait_for_sim_time

    from vtrack_ros.commands.demo import EXIT_INTERRUPTED

    out = tmp_path / "run"
    proc = demo(processes, out, "--duration", "60")
    wait_for_sim_time(processes, proc, int(processes.env["ROS_DOMAIN_ID"]), 1.0)
    os.kill(proc.pid, signal.SIGINT)
    time.sleep(0.2)
    os.kill(proc.pid, signal.SIGINT)
    assert finish(processes, proc, 60) == EXIT_INTERRUPTED, processes.log(proc)
    log = processes.log(proc)
    assert "had to kill" not in log, log
    assert (out / "bag" / "metadata.yaml").is_file(), log
    with AnyReader([out / "bag"]) as reader:
        assert {c.topic for c in reader.connections} >= {topics.JOINT_STATES, topics.IMAGE_ERROR}


@pytest.mark.timeout(60)
def test_sigusr1_dumps_the_stacks_of_a_running_node(processes, node: Node) -> None:  # noqa: F811
    """``kill -USR1`` (what the test harness sends a node that does not exit in time, before
    SIGKILL) writes every thread's Python stack into the node's log; the node runs on and
    still exits 0 on SIGINT."""
    proc = processes.node("vision")
    _wait(lambda: node.count_publishers(topics.FEATURE) > 0, what="the vision node")
    os.kill(proc.pid, signal.SIGUSR1)
    _wait(lambda: "most recent call first" in processes.log(proc), what="the stack dump")
    # the main thread's stack down from the entry point (not necessarily in rclpy's spin: a
    # dump once caught the node finishing its start-up, garbage-collecting)
    assert "vtrack_ros/cli.py" in processes.log(proc)
    assert proc.poll() is None
    assert processes.stop(proc) == 0, processes.log(proc)


SIGNAL_PROBE = """
import os, sys, time
from rclpy.node import Node
from std_msgs.msg import Empty
from vtrack_ros.nodes.runtime import run

class Probe(Node):
    def __init__(self):
        super().__init__("signal_probe")
        self.pub = self.create_publisher(Empty, "/signal_probe", 10)
        self.ticks = 0
        self.create_timer(0.02, self.tick)

    def tick(self):
        self.ticks += 1
        if self.ticks == 3:  # a signal that lands in the middle of a callback
            os.kill(os.getpid(), SIGNAL)
            time.sleep(0.5)
        self.pub.publish(Empty())
        print("published", self.ticks, flush=True)

sys.exit(run(Probe, ["probe"]))
"""


@pytest.mark.timeout(60)
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["INT", "TERM"])
def test_a_signal_in_a_callback_leaves_its_publishers_valid(ros_env, sig: int) -> None:
    """A callback running when the signal comes finishes, publishing included, and the spin
    ends after it: no ``Failed to publish: publisher's context is invalid`` (a FATAL the
    bridge once logged on SIGINT, its period's publishing cut by rclpy's shutdown)."""
    out = subprocess.run(
        [sys.executable, "-c", SIGNAL_PROBE.replace("SIGNAL", str(int(sig)))],
        env=ros_env,
        capture_output=True,
        text=True,
        timeout=50,
    )
    log = out.stdout + out.stderr
    assert out.returncode == 0, log
    assert "published 3" in out.stdout, log
    assert "FATAL" not in log and "Traceback" not in log, log


@pytest.mark.timeout(120)
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["INT", "TERM"])
def test_every_node_ends_cleanly_on_a_signal(processes, tmp_path: Path, sig: int) -> None:
    """The four nodes in a wall-clock run (the bridge publishing every period, the controller
    commanding, vision detecting, the recorder writing), each stopped by ``sig``: exit 0, and
    no FATAL or Traceback in any log (the ``processes`` fixture's check, here explicit)."""
    procs = {
        "recorder": processes.node(
            "recorder", "-p", f"output:={tmp_path / 'bag'}", "-p", "poll_period:=0.1"
        ),
        "vision": processes.node("vision"),
        "controller": processes.node("controller"),
        "sim_bridge": processes.node(
            "sim_bridge", "-p", "time_mode:=wallclock", "-p", "startup_timeout:=0.0"
        ),
    }
    _wait(
        lambda: "recording /joint_states" in processes.log(procs["recorder"]),
        timeout=60,
        what="the recorder's first joint state",
    )
    time.sleep(1.0)
    for name in ("sim_bridge", "controller", "vision", "recorder"):
        code = processes.stop(procs[name], sig)
        assert code == 0, f"{name} exited {code}:\n{processes.log(procs[name])}"
    assert unclean_lines(tmp_path) == []


@pytest.mark.timeout(60)
def test_the_bridge_ends_its_duration_cleanly(processes, tmp_path: Path) -> None:
    """``duration`` reached: the bridge exits 0 by itself, with no FATAL or Traceback (it
    logged ``Exception in 'timers' callback: 0`` and a SystemExit traceback)."""
    proc = processes.node(
        "sim_bridge", "-p", "time_mode:=wallclock", "-p", "startup_timeout:=0.0",
        "-p", "duration:=0.3",
    )  # fmt: skip
    assert proc.wait(50) == 0, processes.log(proc)
    assert "duration 0.3 s reached" in processes.log(proc)
    assert unclean_lines(tmp_path) == [], processes.log(proc)


def test_the_log_check_finds_fatal_and_traceback_lines(tmp_path: Path) -> None:
    (tmp_path / "logs").mkdir()
    (tmp_path / "logs" / "bridge.log").write_text(
        "[INFO] [1.0] [sim_bridge]: ok\n[FATAL] [2.0] [sim_bridge]: Exception in 'timers'\n"
    )
    (tmp_path / "vision-1.log").write_text("Traceback (most recent call last):\n  File x\n")
    (tmp_path / "clean-2.log").write_text("[WARN] [3.0] [controller]: waiting\n")
    assert unclean_lines(tmp_path) == [
        "logs/bridge.log:2: [FATAL] [2.0] [sim_bridge]: Exception in 'timers'",
        "vision-1.log:1: Traceback (most recent call last):",
    ]
