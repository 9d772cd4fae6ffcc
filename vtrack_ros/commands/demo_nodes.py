"""The processes of ``vtrack demo`` and its own ROS node (:mod:`vtrack_ros.commands.demo`
runs them).

Each node runs as its own process in a process group of its own, with its output in a log
file; :func:`stop_all` stops them group by group. :class:`Monitor` watches a run (sim time,
image error, the recorder's matched publishers) and :func:`missing_for_start` says what is
still missing before the bridge may start.
"""

from __future__ import annotations

import contextlib
import ctypes
import fcntl
import math
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Vector3Stamped
from rclpy.context import Context
from rclpy.node import Node

from vtrack_ros import topics
from vtrack_ros.nodes.runtime import (
    polled,
    seconds,
    side_node,
    take_newest,
    use_default_dds_profile,
)

STOP_ORDER = (("sim_bridge",), ("controller", "vision"), ("recorder",))
STOP_TIMEOUT = 10.0  # wall s between SIGINT and SIGKILL
LOG_LINES = 15  # lines of a failed node's log to show


class DemoError(Exception):
    """A node failed; ``str`` says which and why."""


def ros_environment() -> tuple[dict[str, str], int, bool, IO[str] | None]:
    """Environment of the nodes, its domain id, whether the user chose it, and the domain's
    lock (keep it open while the nodes run; None if another demo holds the chosen id)."""
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    use_default_dds_profile(env)
    env["PYTHONUNBUFFERED"] = "1"
    env.setdefault("RCUTILS_COLORIZED_OUTPUT", "0")
    chosen = env.get("ROS_DOMAIN_ID", "").strip()
    domain, lock = (int(chosen), lock_domain(int(chosen))) if chosen else free_domain(os.getpid())
    env["ROS_DOMAIN_ID"] = str(domain)
    return env, domain, bool(chosen), lock


def lock_domain(domain: int) -> IO[str] | None:
    """The lock of ``domain`` (a file in the temp dir, released when the process ends), or
    None when another demo holds it."""
    lock = open(Path(tempfile.gettempdir()) / f"vtrack_ros_domain_{domain}.lock", "w")  # noqa: SIM115
    try:
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        lock.close()
        return None
    return lock


def free_domain(start: int) -> tuple[int, IO[str]]:
    """A domain id in [100, 200) that no other demo on this machine holds, from 100 + start
    mod 100 on, and its lock (:func:`lock_domain`).
    Two demos started at once with ids from their pids met in one domain (pids 100 apart):
    each then got the other's joint states and both diverged."""
    for i in range(100):
        domain = 100 + (start + i) % 100
        lock = lock_domain(domain)
        if lock is not None:
            return domain, lock
    raise DemoError("no free ROS domain id in 100-199: set ROS_DOMAIN_ID")


# --- processes ---------------------------------------------------------------------------


def _die_with_parent() -> None:
    """In the child: SIGTERM when the demo dies without cleaning up (Linux)."""
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL(None).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG


AUTOGROUP = Path("/proc/self/autogroup")


def child_setup(nice: int) -> Callable[[], None]:
    """What the child runs before exec: :func:`_die_with_parent`, then its nice value raised
    by ``nice`` (negative: a higher priority) where permitted (CAP_SYS_NICE), else kept.

    With ``kernel.sched_autogroup_enabled`` (the default of most distributions) a nice value
    only orders the threads of one session, and each node has a session of its own (its
    process group), shared with nobody: the CPU goes to sessions in equal parts whatever
    their nice, and a nice value alone leaves a realtime node starved beside a lockstep demo.
    So the session's autogroup gets the same nice value (``/proc/self/autogroup``, after the
    setsid of ``start_new_session``)."""

    def setup() -> None:
        _die_with_parent()
        if nice:
            with contextlib.suppress(OSError):
                value = os.nice(nice)
                AUTOGROUP.write_text(str(value))

    return setup


def autogroup_nice(text: str) -> int | None:
    """The nice value in a ``/proc/PID/autogroup`` file (``/autogroup-12 nice -5``), or None
    where the kernel gives no such line (seen in CI: the file exists and is empty)."""
    fields = text.split()
    if len(fields) != 3 or fields[1] != "nice":
        return None
    try:
        return int(fields[2])
    except ValueError:
        return None


def priority_missing(pid: int, nice: int) -> str | None:
    """Why process ``pid`` does not run at ``nice`` (its own nice value, and its session's
    autogroup where the kernel has autogroups), or None when it does."""
    try:
        own = os.getpriority(os.PRIO_PROCESS, pid)
        group = Path(f"/proc/{pid}/autogroup")
        shared = autogroup_nice(group.read_text()) if group.exists() else None
    except OSError:
        return None  # gone already, or not Linux: nothing to say
    shared = nice if shared is None else shared
    if own == nice and shared == nice:
        return None
    return f"nice {own}, autogroup nice {shared} instead of {nice} (needs CAP_SYS_NICE)"


@dataclass
class NodeProcess:
    """One node's process, in a process group of its own, with its output in ``log``."""

    name: str
    proc: subprocess.Popen
    log: Path
    output: IO[str] = field(repr=False)

    @classmethod
    def start(
        cls, name: str, files: list[Path], env: dict[str, str], logdir: Path, nice: int = 0
    ) -> NodeProcess:
        """Start node ``name`` with its parameter ``files``; ``nice``: see :func:`child_setup`."""
        cmd = [sys.executable, "-m", "vtrack_ros.cli", "node", name, "--ros-args"]
        for f in files:
            cmd += ["--params-file", str(f)]
        log = logdir / f"{name}.log"
        out = log.open("w")
        proc = subprocess.Popen(
            cmd,
            env=env,
            stdin=subprocess.DEVNULL,
            stdout=out,
            stderr=subprocess.STDOUT,
            start_new_session=True,
            preexec_fn=child_setup(nice),
        )
        return cls(name, proc, log, out)

    def running(self) -> bool:
        return self.proc.poll() is None

    def tail(self, lines: int = LOG_LINES) -> str:
        text = self.log.read_text(errors="replace").rstrip().splitlines()
        return "\n".join(f"  | {line}" for line in text[-lines:])

    def failure(self, what: str) -> DemoError:
        return DemoError(f"{self.name} {what}; last lines of {self.log}:\n{self.tail()}")

    def signal(self, sig: int) -> None:
        if self.running():
            with contextlib.suppress(ProcessLookupError):
                os.killpg(self.proc.pid, sig)


def stop_all(nodes: dict[str, NodeProcess], hurry: Callable[[tuple[str, ...]], bool]) -> list[str]:
    """Stop the nodes group by group (:data:`STOP_ORDER`): SIGINT, SIGKILL after
    :data:`STOP_TIMEOUT` (or at once when ``hurry(group)``); returns the names killed."""
    killed = []
    for group in STOP_ORDER:
        members = [nodes[n] for n in group if n in nodes]
        for node in members:
            node.signal(signal.SIGINT)
        deadline = time.monotonic() + STOP_TIMEOUT
        while any(n.running() for n in members) and time.monotonic() < deadline and not hurry():
            time.sleep(0.05)
        for node in members:
            if node.running():
                node.signal(signal.SIGKILL)
                killed.append(node.name)
            node.proc.wait()
            node.output.close()
    return killed


# --- the demo's own node ------------------------------------------------------------------

# (node, topic, kind) that must be in the graph before the bridge starts
NEEDED = (
    ("vision", topics.IMAGE, "subscription"),
    ("vision", topics.FEATURE, "publisher"),
    ("controller", topics.JOINT_STATES, "subscription"),
    ("controller", topics.FEATURE, "subscription"),
    ("controller", topics.EFFORT_COMMAND, "publisher"),
)


def missing_for_start(
    node: Node,
    recorder: dict[str, str] | None,
    recorded: Iterable[str],
    needed: Iterable[tuple[str, str, str]] = NEEDED,
) -> list[str]:
    """What is missing before the bridge may start (empty when ready): the ``needed``
    (node, topic, subscription|publisher) ends, and the recorder (its last diagnostics'
    values, None before any) matching every publisher of the ``recorded`` topics."""
    missing = []
    for name, topic, kind in needed:
        infos = (
            node.get_subscriptions_info_by_topic(topic)
            if kind == "subscription"
            else node.get_publishers_info_by_topic(topic)
        )
        if not any(i.node_name == name for i in infos):
            missing.append(f"a {kind} of {name} on {topic}")
    if recorder is None:
        return [*missing, "the recorder's diagnostics"]
    for topic in recorded:
        offered = len(node.get_publishers_info_by_topic(topic))
        if offered and int(recorder.get(f"{topic} publishers", 0)) < offered:
            missing.append(f"the recorder matching the {offered} publishers of {topic}")
    return missing


class Monitor(Node):
    """Watches the run: sim time and |Δy| from the image errors, the bridge's and the
    recorder's /diagnostics. Not /clock: four nodes take it each period already, and a fifth
    subscription costs the bridge and this process CPU every period.

    The image errors (100 per sim second) are not a callback each: their subscription, depth
    1, belongs to a second node that is never spun, and :meth:`poll` (called by the demo's
    spin loop, every 0.05 s at most) takes the newest. Times of samples are the messages'
    reception times (wall clock), so the real-time factor does not depend on when they were
    taken. Polling the newest keeps the demo's own CPU per period small (docs/results.md,
    "Speed").
    """

    def __init__(self, context: Context) -> None:
        super().__init__("vtrack_demo", context=context)
        self.started = False  # the bridge is up (its diagnostics or a first image error)
        self.first: tuple[float, float] | None = None  # (wall, sim) of the first sample > 0
        self.last: tuple[float, float] | None = None
        self.error_px = math.nan
        self.error_stamp: float | None = None
        self.recorder: dict[str, str] | None = None  # the recorder's last diagnostic values
        self.io = side_node(self)
        self._errors = polled(self, self.io, Vector3Stamped, topics.IMAGE_ERROR, 1)
        self.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, self._on_diagnostics, 10)

    def poll(self) -> None:
        """Take the newest image error, if one came since the last poll."""
        newest = take_newest(self._errors)
        if newest is not None:
            msg, info = newest
            received = info.get("received_timestamp") or time.time_ns()
            self.started = True
            self.error_px = math.hypot(msg.vector.x, msg.vector.y)
            self.error_stamp = seconds(msg.header.stamp)
            self._sample(1e-9 * received, self.error_stamp)

    def _sample(self, wall: float, sim: float) -> None:
        if self.first is None:
            if sim <= 0:
                return
            self.first = (wall, sim)
        self.last = (wall, sim)

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name == "vtrack/recorder":
                self.recorder = {kv.key: kv.value for kv in status.values}
            elif status.name == "vtrack/sim_bridge":
                self.started = True

    def destroy_node(self) -> None:
        self.io.destroy_node()
        super().destroy_node()

    @property
    def sim_time(self) -> float:
        """Sim seconds run so far."""
        return 0.0 if self.last is None else self.last[1]

    def real_time_factor(self) -> float:
        """Sim seconds per wall second between the first and the last sample."""
        if self.first is None or self.last is None or self.last[0] <= self.first[0]:
            return math.nan
        return (self.last[1] - self.first[1]) / (self.last[0] - self.first[0])

    def waiting_for(self, recorded: list[str]) -> list[str]:
        """What is missing before the bridge may start; empty when ready."""
        return missing_for_start(self, self.recorder, recorded)
