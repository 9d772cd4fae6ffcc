"""What every node's executable shares: start-up, clean shutdown, diagnostics, stamps."""

from __future__ import annotations

import faulthandler
import gc
import os
import re
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator, Mapping
from typing import Any

import rclpy
from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.executors import Executor, SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.signals import SignalHandlerOptions

from vtrack_ros.nodes.params import EXECUTOR, THREAD_PRIORITY, ParameterError
from vtrack_ros.paths import config_path

RCLError = _rclpy.RCLError

OK = DiagnosticStatus.OK
WARN = DiagnosticStatus.WARN
ERROR = DiagnosticStatus.ERROR
STALE = DiagnosticStatus.STALE


def use_default_dds_profile(environ: dict[str, str] | os._Environ = os.environ) -> None:
    """Use the package's Fast DDS profile unless one is chosen (FASTRTPS_DEFAULT_PROFILES_FILE).

    Its large shared-memory segment lets a process receive 768 kB images at 100 frames/s
    without stalling its other topics (see config/fastdds.xml). Must happen before rclpy.init.
    """
    environ.setdefault("FASTRTPS_DEFAULT_PROFILES_FILE", str(config_path("fastdds.xml")))


def freeze_startup_objects() -> int:
    """Move every object alive now (modules, the node, its models) out of the cyclic garbage
    collector's reach; returns how many. Later collections scan only what the spin allocates.

    A node process holds hundreds of thousands of objects after start-up (rclpy, numpy,
    pinocchio, pybullet); without the freeze each full collection scans them all, costs CPU
    in every process and pauses the lockstep chain (docs/results.md, section 'Speed').
    """
    gc.collect()
    gc.freeze()
    return gc.get_freeze_count()


SIGNALS = (signal.SIGINT, signal.SIGTERM)
# s a node's writers stay after the spin, before destroy_node: long enough for the reliable
# writers' heartbeat (50 ms, config/fastdds.xml) to have a reader that missed the last samples
# ask for them again
LINGER = 0.15
# s the shutdown after the spin may take (linger, destroy_node, rclpy shutdown; the recorder
# finalises its bag in destroy_node) before the process dumps every thread's stack to stderr
# and exits 1: a hung shutdown (a node still there seconds after SIGINT, with nothing in its
# log) is then a logged failure with the place it hung, not a process left behind.
# ``kill -USR1 PID`` dumps the stacks of a running node the same way.
SHUTDOWN_LIMIT = 20.0


# s: the longest the spin waits without looking at the stop flag (no signal and no message
# wakes the executor's wait: rclpy's own handler, which would, is not installed, see run)
WAKE = 0.2
_stop = threading.Event()
_status = [0]  # the exit status :func:`run` returns after :func:`stop`


def _no_keyboard_interrupt(signum: int, frame: object) -> None:
    """Python-level SIGINT/SIGTERM handler: no KeyboardInterrupt (see :func:`run`), only the
    stop flag the spin loop checks every ``WAKE`` s."""
    _stop.set()


def stop(status: int = 0) -> None:
    """End the node's spin as a signal does: the callback running now finishes, then the spin
    ends within ``WAKE`` s and :func:`run` shuts down and returns ``status`` (1: the node
    failed). The way for a node to end itself (a ``SystemExit`` raised in a callback is
    logged by rclpy's executors as FATAL)."""
    _status[0] = status
    _stop.set()


def make_executor(node: Node) -> Executor:
    """The executor the node's ``executor`` parameter names (its default where undeclared).

    ``events``: rclpy's EventsExecutor (experimental in Jazzy), which dispatches from a C++
    event queue. rclpy's SingleThreadedExecutor rebuilds a wait set in Python on every wake
    (each subscription, timer, parameter service and guard condition of the node), the
    largest item of the controller's CPU with it (docs/results.md, section 'Speed'). The
    whole test suite passes with either.
    """
    kind = node.get_parameter(EXECUTOR.name).value if node.has_parameter(EXECUTOR.name) else None
    if (kind or EXECUTOR.default) == "events":
        return EventsExecutor(context=node.context)
    return SingleThreadedExecutor(context=node.context)


# how to permit SCHED_FIFO where it is refused, as ros2_control's documentation tells it
RT_HOW = (
    "grant CAP_SYS_NICE (sudo setcap cap_sys_nice+ep {python}) or an rtprio limit (a line "
    "'@realtime - rtprio 99' in /etc/security/limits.conf, your user in group realtime, then "
    "log in again); or set thread_priority 0"
)


def fifo_priority(priority: int) -> str | None:
    """SCHED_FIFO at ``priority`` (1-99) for the calling thread; 0 leaves the scheduler alone.

    None when done (or nothing to do), else the one warning that says why not and how to
    permit it. The thread that spins the node is the one that gets it (ros2_control raises its
    update thread the same way); the middleware's threads, started before, stay as they are.
    """
    if priority <= 0:
        return None
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except OSError as exc:
        return (
            f"thread_priority {priority}: SCHED_FIFO refused ({exc.strerror or exc}), running "
            "at normal priority; to permit it, " + RT_HOW.format(python=sys.executable)
        )
    return None


def apply_thread_priority(node: Node) -> None:
    """The node's ``thread_priority`` (where it declares one) for the thread that spins it."""
    if not node.has_parameter(THREAD_PRIORITY.name):
        return
    priority = node.get_parameter(THREAD_PRIORITY.name).value
    problem = fifo_priority(priority)
    if problem:
        node.get_logger().warning(problem)
    elif priority > 0:
        node.get_logger().info(f"thread_priority {priority}: SCHED_FIFO")


def run(make_node: Callable[[], Node], argv: list[str] | None = None) -> int:
    """Init rclpy with ``argv`` (``--ros-args`` included), build the node and spin it.

    A :class:`ParameterError` at start-up prints one line naming the parameter and exits 2,
    as do arguments rcl refuses (a missing or unparsable ``--params-file``).
    SIGINT/SIGTERM (and :func:`stop`) shut down cleanly: the callback in progress finishes,
    the spin ends, ``destroy_node`` runs, so nodes can finalise files, and the exit status is
    0. Once the spin has ended, further SIGINT/SIGTERM are ignored until the process exits:
    shutdown is never cut short (a hung one needs SIGKILL). For a process's main only.

    Why: rclpy's signal handler (``rclpy.init``'s default) shuts the context down from its own
    thread at once, in the middle of whatever callback runs: its next publish fails ("publisher's
    context is invalid", logged FATAL by the executor). So rclpy's handler is not installed;
    the Python-level one only sets the stop flag, and the context is shut down after the spin,
    the node destroyed. Python's default handler would raise KeyboardInterrupt, again on each
    later signal: a launch forwarding SIGINT plus the process group's own, or a second
    Ctrl-C, broke ``destroy_node`` (exit -2, a bag without ``metadata.yaml``). Python's
    finalisation resets its handlers to the default (a signal then killed the process,
    -2/-15); SIG_IGN is the one disposition finalisation leaves alone.
    Before ``destroy_node`` the node lingers ``LINGER`` s, its writers still there, so that a
    reader that missed its last messages gets them repaired (a bag would lack the bridge's
    last period that the controller had answered). A shutdown longer than ``SHUTDOWN_LIMIT``
    dumps the threads' stacks and exits 1; SIGUSR1 dumps them at any time.
    """
    use_default_dds_profile()
    faulthandler.register(signal.SIGUSR1, all_threads=True)
    for sig in SIGNALS:
        signal.signal(sig, _no_keyboard_interrupt)
    try:
        rclpy.init(
            args=sys.argv if argv is None else argv,
            signal_handler_options=SignalHandlerOptions.NO,
        )
    except RCLError as exc:
        text = re.sub(r",? at \S+:\d+", "", str(exc)).splitlines()[0]
        print(f"error: {text}", file=sys.stderr)
        return 2
    node: Node | None = None
    try:
        node = make_node()
        apply_thread_priority(node)
        freeze_startup_objects()
        executor = make_executor(node)  # spun as rclpy.spin does, but never waiting unbounded
        executor.add_node(node)
        while executor.context.ok() and not _stop.is_set():
            executor.spin_once(timeout_sec=WAKE)
    except ParameterError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    finally:
        faulthandler.dump_traceback_later(SHUTDOWN_LIMIT, exit=True)
        for sig in SIGNALS:
            signal.signal(sig, signal.SIG_IGN)
        if node is not None:
            time.sleep(LINGER)
            node.destroy_node()
        rclpy.try_shutdown()
        faulthandler.cancel_dump_traceback_later()
    return _status[0]


def side_node(node: Node) -> Node:
    """A companion of ``node`` (``<name>_io``, same context) that no executor spins.

    Subscriptions on it (:func:`polled`) are never run by an executor: their owner takes
    their messages when it needs them (:func:`take_newest`, the recorder's drain), which
    costs no executor wake and no callback per message. (A callback group that refuses to
    run, the first way of doing this, holds only under rclpy's Python executors; the
    EventsExecutor ran its callback, and the vision node lost every camera_info.) Without
    the process-wide arguments: a ``-r __node:=x`` (as ``ros2 launch`` gives) would name it
    ``x`` too; :func:`polled` resolves topics with ``node``'s remaps instead.
    """
    return Node(
        f"{node.get_name()}_io",
        namespace=node.get_namespace(),
        context=node.context,
        use_global_arguments=False,
        start_parameter_services=False,
        enable_rosout=False,
    )


def _never(_msg: Any) -> None:
    """The callback of a :func:`polled` subscription (no executor runs it)."""


def polled(
    node: Node, side: Node, msg_type: type, topic: str, qos: QoSProfile | int, raw: bool = False
) -> Any:
    """A subscription of ``side`` (:func:`side_node` of ``node``) to ``topic`` as ``node``
    resolves it (its namespace and remaps)."""
    return side.create_subscription(msg_type, node.resolve_topic_name(topic), _never, qos, raw=raw)


def take_all(subscription: Any, raw: bool = False) -> Iterator[tuple[Any, dict]]:
    """Take the messages the subscription holds, oldest first, as rclpy's executors take
    one: each (message or its bytes with ``raw``, info with ``received_timestamp`` [wall ns])."""
    while True:
        with subscription.handle:
            taken = subscription.handle.take_message(subscription.msg_type, raw)
        if taken is None:
            return
        yield taken


def take_newest(subscription: Any, raw: bool = False) -> tuple[Any, dict] | None:
    """Take every message the subscription holds (:func:`take_all`); the newest, or None when
    none came."""
    newest = None
    for taken in take_all(subscription, raw):
        newest = taken
    return newest


def seconds(stamp: TimeMsg) -> float:
    """A message stamp in seconds."""
    return stamp.sec + 1e-9 * stamp.nanosec


def stamp(t: float) -> TimeMsg:
    """Seconds to a message stamp (rounded to the nearest nanosecond)."""
    sec, nanosec = divmod(round(t * 1e9), 1_000_000_000)
    return TimeMsg(sec=sec, nanosec=nanosec)


def diagnostic(
    node: Node,
    level: bytes | int,
    message: str,
    values: Mapping[str, object] | None = None,
    name: str | None = None,
) -> DiagnosticArray:
    """A one-status DiagnosticArray stamped with the node's clock."""
    status = DiagnosticStatus(
        level=level if isinstance(level, bytes) else bytes([level]),
        name=name or f"vtrack/{node.get_name()}",
        message=message,
        hardware_id=node.get_name(),
        values=[KeyValue(key=k, value=str(v)) for k, v in (values or {}).items()],
    )
    array = DiagnosticArray(status=[status])
    array.header.stamp = node.get_clock().now().to_msg()
    return array
