"""What every node's executable shares: start-up, clean shutdown, diagnostics, stamps."""

from __future__ import annotations

import os
import re
import sys
from collections.abc import Callable, Mapping

import rclpy
from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.executors import ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node

from vtrack_ros.nodes.params import ParameterError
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


def run(make_node: Callable[[], Node], argv: list[str] | None = None) -> int:
    """Init rclpy with ``argv`` (``--ros-args`` included), build the node and spin it.

    A :class:`ParameterError` at start-up prints one line naming the parameter and exits 2,
    as do arguments rcl refuses (a missing or unparsable ``--params-file``).
    SIGINT/SIGTERM shut down cleanly (``destroy_node`` runs, so nodes can finalise files).
    """
    use_default_dds_profile()
    try:
        rclpy.init(args=sys.argv if argv is None else argv)
    except RCLError as exc:
        text = re.sub(r",? at \S+:\d+", "", str(exc)).splitlines()[0]
        print(f"error: {text}", file=sys.stderr)
        return 2
    node: Node | None = None
    try:
        node = make_node()
        rclpy.spin(node)
    except ParameterError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RCLError:
        # a signal can invalidate the context between two waits of the executor
        if rclpy.ok():
            raise
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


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
