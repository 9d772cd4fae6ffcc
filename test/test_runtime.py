"""runtime.run: what every node process gets besides rclpy's spin."""

from __future__ import annotations

import os
import subprocess
import sys

PROBE = """
import gc
from rclpy.node import Node
from vtrack_ros.nodes.runtime import run

class Probe(Node):
    def __init__(self):
        super().__init__("freeze_probe")
        self.create_timer(0.01, self.tick)

    def tick(self):
        print("frozen", gc.get_freeze_count(), flush=True)
        raise SystemExit(0)

print("before", gc.get_freeze_count(), flush=True)
run(Probe, ["probe"])
"""


def test_objects_of_the_start_up_are_frozen_before_the_spin(ros_env) -> None:
    out = subprocess.run(
        [sys.executable, "-c", PROBE],
        env={**os.environ, **ros_env},
        capture_output=True,
        text=True,
        timeout=60,
    )
    counts = dict(line.split() for line in out.stdout.splitlines() if line)
    assert counts["before"] == "0", out.stderr
    # measured: 31 800 objects frozen (rclpy, numpy and the probe node)
    assert int(counts["frozen"]) > 16_000, out.stderr


STOP_PROBE = """
import threading, time
from rclpy.node import Node
from vtrack_ros.nodes import runtime

# what a SIGINT that rclpy's handler did not turn into the end of the spin leaves: only the
# Python-level handler's flag (a node with nothing to wake its wait, as the idle vision node)
threading.Timer(0.5, runtime._no_keyboard_interrupt, (2, None)).start()
start = time.monotonic()
status = runtime.run(lambda: Node("idle_probe"), ["probe"])
print("exited", status, round(time.monotonic() - start, 2), flush=True)
"""


def test_the_stop_flag_ends_a_spin_that_nothing_wakes(ros_env) -> None:
    """An idle node must not stay in the executor's wait after SIGINT: the spin wakes every
    WAKE s and ends once the Python-level handler ran (here without rclpy's handler having
    seen a signal: a spin that only waits would spin for ever)."""
    out = subprocess.run(
        [sys.executable, "-c", STOP_PROBE], env={**os.environ, **ros_env}, capture_output=True,
        text=True,
        timeout=30,
    )  # fmt: skip
    words = out.stdout.split()
    assert words[:2] == ["exited", "0"], (out.stdout, out.stderr)
    assert float(words[2]) < 2.0  # measured 0.7-0.9 s (0.5 s, a wake, the linger)


def test_the_executor_parameter_picks_the_executor(context) -> None:
    """Nodes spin on rclpy's EventsExecutor unless ``executor`` says single_threaded; a value
    that names neither is refused naming the parameter."""
    import pytest
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
    from rclpy.node import Node
    from rclpy.parameter import Parameter

    from vtrack_ros.nodes.params import EXECUTOR, ParameterError, declare
    from vtrack_ros.nodes.runtime import make_executor

    def node(name: str, value: str | None) -> Node:
        over = [] if value is None else [Parameter("executor", value=value)]
        n = Node(name, context=context, parameter_overrides=over)
        declare(n, (EXECUTOR,))
        return n

    events = make_executor(node("events_node", None))
    assert isinstance(events, _rclpy.EventsExecutor)
    assert isinstance(make_executor(node("single_node", "single_threaded")), SingleThreadedExecutor)
    assert not isinstance(events, SingleThreadedExecutor)
    with pytest.raises(ParameterError, match="parameter 'executor'"):
        node("bad_node", "multi_threaded")
