"""Shared test fixtures: isolated ROS 2 domains and processes that always get cleaned up."""

from __future__ import annotations

import itertools
import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from vtrack_ros.commands.demo_nodes import child_setup
from vtrack_ros.nodes.runtime import use_default_dds_profile

ROOT = Path(__file__).resolve().parent.parent

# In-process rclpy tests use this process's own domain; discovery never leaves the host.
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ["ROS_DOMAIN_ID"] = str(1 + os.getpid() % 100)
use_default_dds_profile()  # before any rclpy.init, here and in child processes
_domains = itertools.count(start=101 + os.getpid() % 50)


# a test that asks for one of these starts ROS processes or rclpy nodes: marked `ros`, so that
# `pytest -m "not ros and not slow"` (the README's fast tier) leaves it out
ROS_FIXTURES = frozenset({"ros_env", "processes", "probe_factory", "context"})


# long runs, marked `slow` here besides the modules that mark themselves: the closed-loop
# files (the brake's included), the colcon build and the videos whole, and the longest single
# tests of other files
SLOW_FILES = frozenset(
    {"test_closed_loop.py", "test_core_arms.py", "test_simulate.py", "test_coulomb.py",
     "test_video.py", "test_colcon_layout.py", "test_brake.py"}
)  # fmt: skip
SLOW_TESTS = frozenset(
    {"test_observer_error_decays_at_the_rate_K4",
     "test_physical_projection_keeps_the_lyapunov_function_non_increasing",
     "test_two_runs_with_the_same_seed_are_identical"}
)  # fmt: skip


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        if ROS_FIXTURES & set(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.ros)
        if item.path.name in SLOW_FILES or getattr(item, "originalname", "") in SLOW_TESTS:
            item.add_marker(pytest.mark.slow)


@pytest.fixture
def ros_env() -> dict[str, str]:
    """Environment for child ROS processes: a domain of their own, localhost discovery."""
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(next(_domains) % 230 + 1)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["PYTHONUNBUFFERED"] = "1"
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")])
    return env


class Processes:
    """Starts ``vtrack node NAME`` (or any command) in its own process group; kills at exit."""

    def __init__(self, env: dict[str, str], logdir: Path) -> None:
        self.env = env
        self.logdir = logdir
        self.procs: list[subprocess.Popen] = []

    def node(self, name: str, *ros_args: str, nice: int = 0) -> subprocess.Popen:
        """Start node ``name`` with ``--ros-args *ros_args``; output goes to a log file;
        ``nice`` > 0 lowers its priority (as the demo's realtime bridge, no privilege needed)."""
        cmd = [sys.executable, "-m", "vtrack_ros.cli", "node", name, "--ros-args", *ros_args]
        return self.start(cmd, log=name, nice=nice)

    def start(self, cmd: list[str], log: str = "proc", nice: int = 0) -> subprocess.Popen:
        out = open(self.logdir / f"{log}-{len(self.procs)}.log", "w")  # noqa: SIM115
        proc = subprocess.Popen(
            cmd,
            env=self.env,
            stdout=out,
            stderr=subprocess.STDOUT,
            start_new_session=True,
            preexec_fn=child_setup(nice),
        )
        self.procs.append(proc)
        return proc

    def log(self, proc: subprocess.Popen) -> str:
        """What a started process printed so far."""
        i = self.procs.index(proc)
        matches = sorted(self.logdir.glob(f"*-{i}.log"))
        return matches[0].read_text() if matches else ""

    def stop(self, proc: subprocess.Popen, sig: int = signal.SIGINT, timeout: float = 10) -> int:
        """Signal a process and wait for it; kill it if it does not exit in time."""
        if proc.poll() is None:
            os.killpg(proc.pid, sig)
            try:
                proc.wait(timeout)
            except subprocess.TimeoutExpired:
                # where it hangs, into its log (runtime.run registers SIGUSR1 to dump stacks)
                os.kill(proc.pid, signal.SIGUSR1)
                time.sleep(1.0)
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(5)
        return proc.returncode

    def close(self) -> None:
        for proc in self.procs:
            self.stop(proc, signal.SIGINT, timeout=5)


# what no node may print, on any end (a signal, ``duration``, a bad input): rclpy's executors
# log an exception escaping a callback as FATAL, Python prints a Traceback
UNCLEAN = re.compile(r"\[FATAL\]|Traceback \(most recent call last\)")


def unclean_lines(logdir: Path) -> list[str]:
    """``file:line: text`` of every FATAL or Traceback in the logs under ``logdir`` (the
    processes' own and those a ``vtrack demo`` writes for its nodes)."""
    found = []
    for log in sorted(logdir.rglob("*.log")):
        for number, line in enumerate(log.read_text(errors="replace").splitlines(), 1):
            if UNCLEAN.search(line):
                found.append(f"{log.relative_to(logdir)}:{number}: {line}")
    return found


@pytest.fixture
def processes(ros_env: dict[str, str], tmp_path: Path) -> Iterator[Processes]:
    """Start ROS processes in an isolated domain; all of them are stopped after the test,
    which then fails if any log under ``tmp_path`` holds a FATAL or a Traceback."""
    procs = Processes(ros_env, tmp_path)
    try:
        yield procs
    finally:
        procs.close()
    unclean = unclean_lines(tmp_path)
    assert not unclean, "FATAL or Traceback in a node's log:\n" + "\n".join(unclean)


@pytest.fixture
def probe_factory(ros_env: dict[str, str]) -> Iterator:
    """Make :class:`ros_probe.Probe` nodes in the child processes' domain; closed after."""
    from ros_probe import Probe

    probes: list[Probe] = []

    def make(answer=None, record=None) -> Probe:
        kw = {} if record is None else {"record": record}
        probes.append(Probe(int(ros_env["ROS_DOMAIN_ID"]), answer, **kw))
        return probes[-1]

    yield make
    for p in probes:
        p.close()


@pytest.fixture
def context() -> Iterator[object]:
    """An rclpy context of its own in this process's domain, shut down after the test."""
    import rclpy

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        yield ctx
    finally:
        rclpy.try_shutdown(context=ctx)
