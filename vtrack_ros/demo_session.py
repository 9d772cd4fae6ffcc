"""One ``vtrack demo`` run: start the nodes in order, follow the run, stop every node.

Start-up, so that neither the bag nor the controller misses the first periods: the recorder
(subscribed to the package's topics from its start), vision and the controller start first;
the bridge starts once the recorder has matched every publisher there is and vision and the
controller are subscribed to their inputs; it begins period 0 as soon as it sees the controller.
The processes and the demo's own node are :mod:`vtrack_ros.demo_nodes`; what the run observed
comes back as a :class:`~vtrack_ros.demo_results.RunResult`.
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions
from rich.progress import BarColumn, Progress, SpinnerColumn, TextColumn, TimeElapsedColumn

from vtrack_ros.demo_nodes import (
    DemoError,
    Monitor,
    NodeProcess,
    priority_missing,
    ros_environment,
    stop_all,
)
from vtrack_ros.demo_params import paced, realtime_nice
from vtrack_ros.demo_results import RunResult
from vtrack_ros.nodes.runtime import use_default_dds_profile

START_ORDER = ("recorder", "vision", "controller")  # the bridge follows once they are ready
START_TIMEOUT = 60.0  # wall s for the nodes to come up
PROGRESS_PERIOD = 0.1  # wall s between progress-bar updates (not every spin: CPU per period)
DRAIN_TIMEOUT = 2.0  # wall s to wait for the controller's answer to the last period


class StopRequest:
    """SIGINT/SIGTERM handler: the first asks for a clean stop, the third for a quick one."""

    def __init__(self) -> None:
        self.count = 0
        self.previous = {s: signal.signal(s, self._handle) for s in (signal.SIGINT, signal.SIGTERM)}

    def _handle(self, signum: int, frame: Any) -> None:
        self.count += 1

    def __bool__(self) -> bool:
        return self.count > 0

    def restore(self) -> None:
        for s, handler in self.previous.items():
            signal.signal(s, handler)


def _progress() -> Progress:
    return Progress(
        SpinnerColumn(),
        TextColumn("{task.description}"),
        BarColumn(),
        TextColumn("sim {task.completed:5.1f}/{task.total:g} s"),
        TextColumn("RTF {task.fields[rtf]}"),
        TextColumn("|Δy| {task.fields[dy]} px"),
        TimeElapsedColumn(),
    )


class Session:
    """The nodes of one run, the demo's own node and the progress bar."""

    def __init__(self, args: argparse.Namespace, out: Path, stop: StopRequest) -> None:
        self.args, self.out, self.stop = args, out, stop
        self.env, self.domain, self.chosen, self.domain_lock = ros_environment()
        # the demo's own node discovers and transports like the nodes do
        os.environ.setdefault(
            "ROS_AUTOMATIC_DISCOVERY_RANGE", self.env["ROS_AUTOMATIC_DISCOVERY_RANGE"]
        )
        use_default_dds_profile()
        self.logdir = out / "logs"
        self.logdir.mkdir(parents=True, exist_ok=True)
        self.env.setdefault("ROS_LOG_DIR", str(self.logdir / "ros"))
        self.context = Context()
        rclpy.init(
            args=["--ros-args", "--disable-external-lib-logs"],
            context=self.context,
            domain_id=self.domain,
            signal_handler_options=SignalHandlerOptions.NO,
        )
        self.nodes: dict[str, NodeProcess] = {}
        self.monitor: Monitor | None = None
        self.executor = SingleThreadedExecutor(context=self.context)
        self.progress = _progress()
        self.task = self.progress.add_task("starting", total=args.duration, rtf="–", dy="–")

    def start(self, name: str, files: list[Path]) -> None:
        nice = realtime_nice(name, self._loop_nice()) if paced(self.args) else 0
        self.nodes[name] = NodeProcess.start(name, files, self.env, self.logdir, nice)
        missing = priority_missing(self.nodes[name].proc.pid, nice) if nice < 0 else None
        if missing:
            self.progress.console.print(
                f"vtrack demo: warning: {name} runs at {missing}: on a loaded machine the "
                "realtime loop then shares the CPU with everything else"
            )
        self.progress.update(self.task, description=f"starting {name}")

    def _loop_nice(self) -> int:
        """The nice value the controller got (0 before it runs, or where it is gone)."""
        node = self.nodes.get("controller")
        try:
            return os.getpriority(os.PRIO_PROCESS, node.proc.pid) if node else 0
        except OSError:
            return 0

    def spin_until(
        self, done: Callable[[], bool], timeout: float, exited: tuple[str, ...] = ()
    ) -> str:
        """Spin until ``done()``: "done", "stop" (signal) or "timeout".

        Raises DemoError when a node other than ``exited`` is no longer running.
        """
        deadline = time.monotonic() + timeout
        monitor = self.monitor
        shown = 0.0  # wall time the progress bar was last updated
        while not done():
            if self.stop:
                return "stop"
            for node in self.nodes.values():
                if node.name not in exited and not node.running():
                    raise node.failure(f"exited with status {node.proc.returncode}")
            if time.monotonic() > deadline:
                return "timeout"
            self.executor.spin_once(timeout_sec=0.05)
            monitor.poll()
            if time.monotonic() < shown + PROGRESS_PERIOD:
                continue
            shown = time.monotonic()
            rtf = monitor.real_time_factor()
            # wall-clock stamps (--wallclock): the time since the first sample
            start = monitor.first[1] if self.args.wallclock and monitor.first else 0.0
            self.progress.update(
                self.task,
                completed=min(monitor.sim_time - start, self.args.duration),
                rtf="–" if math.isnan(rtf) else f"{rtf:.2f}",
                dy="–" if math.isnan(monitor.error_px) else f"{monitor.error_px:6.2f}",
            )
        return "done"

    def run(self, files: dict[str, list[Path]], recorded: list[str]) -> RunResult:
        """Start the nodes in order, follow the run to its end, stop every node."""
        result = RunResult()
        self.monitor = monitor = Monitor(self.context)
        self.executor.add_node(monitor)
        t_start = time.monotonic()
        own = "set by you" if self.chosen else "the demo's own; set ROS_DOMAIN_ID to choose"
        self.progress.console.print(f"ROS_DOMAIN_ID={self.domain} ({own}); results in {self.out}")
        try:
            with self.progress:
                status = self._run(files, recorded, result, t_start)
            result.interrupted = status == "stop"
        except DemoError as exc:
            result.failure = str(exc)
        finally:
            result.real_time_factor = monitor.real_time_factor()
            if monitor.first and monitor.last:
                result.run_wall_s = monitor.last[0] - monitor.first[0]
            # a second Ctrl-C (an impatient user) changes nothing: the nodes are stopping and
            # the recorder closes the bag, which a kill would leave unfinalised; a third kills
            result.killed = stop_all(self.nodes, hurry=lambda: self.stop.count > 2)
            self.executor.shutdown()
            monitor.destroy_node()
            rclpy.try_shutdown(context=self.context)
        return result

    def _run(
        self, files: dict[str, list[Path]], recorded: list[str], result: RunResult, t_start: float
    ) -> str:
        monitor = self.monitor
        for name in START_ORDER:
            self.start(name, files[name])
        self.progress.update(self.task, description="starting nodes")
        status = self.spin_until(lambda: not monitor.waiting_for(recorded), START_TIMEOUT)
        if status == "timeout":
            waiting = "; ".join(monitor.waiting_for(recorded))
            raise DemoError(f"nodes not ready after {START_TIMEOUT:g} s; waiting for {waiting}")
        if status == "stop":
            return status
        self.start("sim_bridge", files["sim_bridge"])
        status = self.spin_until(lambda: monitor.started, START_TIMEOUT)
        if status == "timeout":
            raise self.nodes["sim_bridge"].failure(f"published nothing in {START_TIMEOUT:g} s")
        if status == "stop":
            return status
        result.startup_s = time.monotonic() - t_start
        self.progress.update(self.task, description="running")
        bridge = self.nodes["sim_bridge"]
        status = self.spin_until(lambda: not bridge.running(), math.inf, exited=("sim_bridge",))
        if status == "stop":
            return status
        if bridge.proc.returncode != 0:
            raise bridge.failure(f"exited with status {bridge.proc.returncode}")
        # the controller's answer to the last period, before the controller is stopped (in
        # lockstep the last period is at the duration; in realtime sim time also ran while
        # the bridge held the arm at the start, so the last error seen is all there is)
        last = monitor.last[1] if monitor.last else 0.0
        end = result.end_s = last if paced(self.args) else self.args.duration
        self.progress.update(self.task, description="finishing")
        return self.spin_until(
            lambda: monitor.error_stamp is not None and monitor.error_stamp >= end - 1e-9,
            DRAIN_TIMEOUT,
            exited=("sim_bridge",),
        )
