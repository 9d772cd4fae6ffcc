"""``vtrack demo``: the simulated arm, the vision node, the controller and a recorder over ROS 2.

Each node runs as its own process (``python -m vtrack_ros.cli node NAME --ros-args
--params-file ...``) with the package's config files, then any ``--config`` overrides, then
``OUT/params.yaml``: what the demo's options set (written out, so the run can be repeated).
By default the bridge runs in lockstep on sim time (``use_sim_time`` for every node, the
controller with ``sync_inputs``), so a run is deterministic and independent of CPU load.
With ``--realtime`` the bridge runs on the wall clock and the controller still steps on each
joint state (``sync_inputs``; its ``sync_wait`` is wall time): its timer mode adds up to a
period of actuation delay, which the tuned gains do not tolerate (the loop diverged).

Start-up, so that neither the bag nor the controller misses the first periods: the recorder
(subscribed to the package's topics from its start), vision and the controller start first;
the bridge starts once the recorder has matched every publisher there is and vision and the
controller are subscribed to their inputs; it begins period 0 as soon as it sees the controller.

The run ends when the bridge reaches ``--duration`` (or on Ctrl-C / SIGTERM): the bridge
first, then the controller and vision, the recorder last (it finalises the bag); each gets
SIGINT to its process group, SIGKILL after a timeout. The out dir (default
``runs/<timestamp>``) then holds ``bag/``, ``figure.png`` (:func:`vtrack_ros.analysis.plot.figure`),
``summary.json`` and ``summary.md`` (:func:`vtrack_ros.analysis.report.summary`, plus
``real_time_factor`` and the run's settings), ``params.yaml`` and ``logs/`` (one per node).

ROS environment: an existing ``ROS_DOMAIN_ID`` is respected, else the demo takes a domain of
its own (printed), so that it neither disturbs nor is disturbed by other ROS 2 programs;
``ROS_AUTOMATIC_DISCOVERY_RANGE`` defaults to ``LOCALHOST``.

Exit status: 0 the run converged; 1 it diverged (as ``vtrack simulate``); 2 bad options;
3 a node failed to start or died (its name and last log lines are printed); 130 interrupted.
Results are written whenever the bag is readable, also after a failure or an interruption.
"""

from __future__ import annotations

import argparse
import contextlib
import ctypes
import json
import math
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import rclpy
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Vector3Stamped
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rich.progress import BarColumn, Progress, SpinnerColumn, TextColumn, TimeElapsedColumn
from rosgraph_msgs.msg import Clock as ClockMsg

from vtrack_ros import topics
from vtrack_ros.analysis.bag import BagError, Recording, load
from vtrack_ros.analysis.plot import figure
from vtrack_ros.analysis.report import markdown, summary, text
from vtrack_ros.core.gains import CONTROLLER_TYPES
from vtrack_ros.core.trajectories import KINDS
from vtrack_ros.nodes.runtime import seconds, use_default_dds_profile
from vtrack_ros.paths import config_path

CONFIG_FILES = {"sim_bridge": "sim.yaml", "vision": "vision.yaml", "controller": "controller.yaml"}
START_ORDER = ("recorder", "vision", "controller")  # the bridge follows once they are ready
STOP_ORDER = (("sim_bridge",), ("controller", "vision"), ("recorder",))
START_TIMEOUT = 60.0  # wall s for the nodes to come up
STOP_TIMEOUT = 10.0  # wall s between SIGINT and SIGKILL
DRAIN_TIMEOUT = 2.0  # wall s to wait for the controller's answer to the last period
LOG_LINES = 15  # lines of a failed node's log to show
FIGURE_DPI = 130
EXIT_OK, EXIT_DIVERGED, EXIT_USAGE, EXIT_NODE, EXIT_INTERRUPTED = 0, 1, 2, 3, 130


class DemoError(Exception):
    """A node failed; ``str`` says which and why."""


# --- options -> parameters ---------------------------------------------------------------


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="vtrack demo",
        description=__doc__.split("\n\n")[0],
        epilog="Exit status: 0 converged, 1 diverged, 2 bad options, 3 a node failed, "
        "130 interrupted.",
    )
    p.add_argument("--duration", type=float, default=12.0, help="sim seconds (default 12)")
    p.add_argument(
        "--trajectory", help=f"target motion: {'|'.join(KINDS)} or FILE.csv (default: sim.yaml)"
    )
    p.add_argument(
        "--trajectory-relative", action="store_true", help="the CSV holds offsets from the centre"
    )
    p.add_argument("--controller", choices=CONTROLLER_TYPES, help="controller_type")
    p.add_argument(
        "--param-scale", type=float, help="controller's initial dynamic parameters x F (phi0_scale)"
    )
    p.add_argument(
        "--config",
        action="append",
        default=[],
        metavar="DIR|YAML",
        help="overrides: a directory with sim.yaml/vision.yaml/controller.yaml, or a ROS "
        "parameter file with sections per node (repeatable; later wins)",
    )
    p.add_argument("--realtime", action="store_true", help="free-running bridge on the wall clock")
    p.add_argument("--renderer", help="camera renderer of the bridge: fast or tiny")
    p.add_argument(
        "--settle", type=float, help="metrics over t >= S [s] (default: half the duration)"
    )
    p.add_argument("--seed", type=int, help="seed of the random trajectory and image noise")
    p.add_argument("--out", type=Path, help="output directory (default runs/<timestamp>)")
    p.add_argument(
        "--record-images", action="store_true", help="also record /camera/image_raw (large)"
    )
    return p


def _nested(flat: dict[str, Any]) -> dict[str, Any]:
    """``{"a.b": 1}`` -> ``{"a": {"b": 1}}``, the layout of ROS parameter files."""
    out: dict[str, Any] = {}
    for key, value in flat.items():
        *parents, leaf = key.split(".")
        node = out
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
    return out


def trajectory_parameters(name: str, relative: bool) -> dict[str, Any]:
    """Bridge parameters for ``--trajectory NAME|FILE.csv``; raises ValueError if unknown.

    A file is looked for as given, then under the package's config/ and config/trajectories/.
    """
    if name in KINDS:
        return {"trajectory.kind": name, "trajectory.relative": relative}
    path = Path(name)
    if not path.is_file():
        for candidate in (name.removeprefix("config/"), f"trajectories/{name}"):
            try:
                path = config_path(candidate)
                break
            except FileNotFoundError:
                continue
        else:
            raise ValueError(f"trajectory {name!r}: not one of {', '.join(KINDS)} nor a file")
    return {
        "trajectory.kind": "csv",
        "trajectory.csv": str(path.resolve()),
        "trajectory.relative": relative,
    }


def node_parameters(args: argparse.Namespace, bag: Path) -> dict[str, dict[str, Any]]:
    """What the options set, per node (``OUT/params.yaml``); unset options leave the config's."""
    lockstep = not args.realtime
    bridge: dict[str, Any] = {
        "use_sim_time": lockstep,
        "time_mode": "lockstep" if lockstep else "realtime",
        "duration": args.duration,
        # period 0 once the controller, vision and the recorder are matched (see sim_bridge)
        "startup_subscribers": {
            "joint_states": 2,
            "image": 2 if args.record_images else 1,
            "camera_info": 3,
            "ground_truth": 1,
        },
    }
    if args.trajectory:
        bridge.update(trajectory_parameters(args.trajectory, args.trajectory_relative))
    elif args.trajectory_relative:
        bridge["trajectory.relative"] = True
    if args.renderer:
        bridge["renderer"] = args.renderer
    if args.seed is not None:
        bridge.update({"trajectory.seed": args.seed, "image.seed": args.seed})
    controller: dict[str, Any] = {"use_sim_time": lockstep, "sync_inputs": True}
    if args.controller:
        controller["controller_type"] = args.controller
    if args.param_scale is not None:
        controller["phi0_scale"] = args.param_scale
    recorder: dict[str, Any] = {
        "use_sim_time": lockstep,
        "output": str(bag),
        "poll_period": 0.1,
        "diagnostics_period": 0.25,  # its matched-publisher counts tell when to start the bridge
    }
    if args.record_images:
        recorder["topics"] = [*topics.RECORDED, topics.IMAGE]
    return {
        "sim_bridge": bridge,
        "vision": {"use_sim_time": lockstep},
        "controller": controller,
        "recorder": recorder,
    }


def parameter_files(overrides: list[str]) -> dict[str, list[Path]]:
    """Per node: the package's config file, then the ``--config`` overrides that apply."""
    files = {name: [config_path(f)] for name, f in CONFIG_FILES.items()}
    files["recorder"] = []
    for item in overrides:
        path = Path(item)
        if path.is_dir():
            for name, f in CONFIG_FILES.items():
                if (path / f).is_file():
                    files[name].append((path / f).resolve())
            if (path / "recorder.yaml").is_file():
                files["recorder"].append((path / "recorder.yaml").resolve())
        elif path.is_file():
            data = yaml.safe_load(path.read_text())
            if not isinstance(data, dict):
                raise ValueError(
                    f"--config {path}: not a ROS parameter file (node: ros__parameters)"
                )
            for name in files:
                if name in data or "/**" in data:
                    files[name].append(path.resolve())
            unknown = set(data) - set(files) - {"/**"}
            if unknown:
                print(f"vtrack demo: {path}: no node named {sorted(unknown)}", file=sys.stderr)
        else:
            raise ValueError(f"--config {item}: no such file or directory")
    return files


def ros_environment() -> tuple[dict[str, str], int, bool]:
    """Environment of the nodes, its domain id and whether the user chose it."""
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    use_default_dds_profile(env)
    env["PYTHONUNBUFFERED"] = "1"
    env.setdefault("RCUTILS_COLORIZED_OUTPUT", "0")
    chosen = env.get("ROS_DOMAIN_ID", "").strip()
    domain = int(chosen) if chosen else 100 + os.getpid() % 100
    env["ROS_DOMAIN_ID"] = str(domain)
    return env, domain, bool(chosen)


# --- processes ---------------------------------------------------------------------------


def _die_with_parent() -> None:
    """In the child: SIGTERM when the demo dies without cleaning up (Linux)."""
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL(None).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG


@dataclass
class NodeProcess:
    """One node's process, in a process group of its own, with its output in ``log``."""

    name: str
    proc: subprocess.Popen
    log: Path
    output: IO[str] = field(repr=False)

    @classmethod
    def start(cls, name: str, files: list[Path], env: dict[str, str], logdir: Path) -> NodeProcess:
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
            preexec_fn=_die_with_parent,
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


def stop_all(nodes: dict[str, NodeProcess], hurry: Callable[[], bool]) -> list[str]:
    """Stop the nodes group by group (:data:`STOP_ORDER`): SIGINT, SIGKILL after
    :data:`STOP_TIMEOUT` (or at once when ``hurry()``); returns the names that were killed."""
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
    """Watches the run: sim time, |Δy|, the recorder's matched publishers.

    ``sim_clock``: progress from /clock (lockstep), else from the image error stamps (realtime).
    """

    def __init__(self, context: Context, sim_clock: bool) -> None:
        super().__init__("vtrack_demo", context=context)
        self.sim_clock = sim_clock
        self.started = False  # the bridge is up
        self.first: tuple[float, float] | None = None  # (wall, sim) of the first sample > 0
        self.last: tuple[float, float] | None = None
        self.error_px = math.nan
        self.error_stamp: float | None = None
        self.recorder: dict[str, str] | None = None  # the recorder's last diagnostic values
        self.create_subscription(ClockMsg, topics.CLOCK, self._on_clock, 10)
        self.create_subscription(Vector3Stamped, topics.IMAGE_ERROR, self._on_error, 10)
        self.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, self._on_diagnostics, 10)

    def _sample(self, sim: float) -> None:
        now = time.monotonic()
        if self.first is None:
            if sim <= 0:
                return
            self.first = (now, sim)
        self.last = (now, sim)

    def _on_clock(self, msg: ClockMsg) -> None:
        self.started = True
        if self.sim_clock:
            self._sample(seconds(msg.clock))

    def _on_error(self, msg: Vector3Stamped) -> None:
        self.error_px = math.hypot(msg.vector.x, msg.vector.y)
        self.error_stamp = seconds(msg.header.stamp)
        if not self.sim_clock:
            self.started = True
            self._sample(self.error_stamp)

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name == "vtrack/recorder":
                self.recorder = {kv.key: kv.value for kv in status.values}

    @property
    def sim_time(self) -> float:
        """Sim seconds run so far (since the first sample in realtime mode)."""
        if self.last is None:
            return 0.0
        return self.last[1] - (0.0 if self.sim_clock else self.first[1])

    def real_time_factor(self) -> float:
        """Sim seconds per wall second between the first and the last sample."""
        if self.first is None or self.last is None or self.last[0] <= self.first[0]:
            return math.nan
        return (self.last[1] - self.first[1]) / (self.last[0] - self.first[0])

    def waiting_for(self, recorded: list[str]) -> list[str]:
        """What is missing before the bridge may start; empty when ready."""
        return missing_for_start(self, self.recorder, recorded)


# --- the run ------------------------------------------------------------------------------


class StopRequest:
    """SIGINT/SIGTERM handler: the first asks for a clean stop, the next for a quick one."""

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


@dataclass
class RunResult:
    """What the orchestration observed, for the summary."""

    real_time_factor: float = math.nan
    startup_s: float = math.nan  # wall s until the bridge published
    run_wall_s: float = math.nan  # wall s of the run proper (first to last sample)
    end_s: float | None = None  # sim time of the last period, when the run ended by itself
    failure: str | None = None
    interrupted: bool = False
    killed: list[str] = field(default_factory=list)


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
        self.env, self.domain, self.chosen = ros_environment()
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
        self.nodes[name] = NodeProcess.start(name, files, self.env, self.logdir)
        self.progress.update(self.task, description=f"starting {name}")

    def spin_until(
        self, done: Callable[[], bool], timeout: float, exited: tuple[str, ...] = ()
    ) -> str:
        """Spin until ``done()``: "done", "stop" (signal) or "timeout".

        Raises DemoError when a node other than ``exited`` is no longer running.
        """
        deadline = time.monotonic() + timeout
        monitor = self.monitor
        while not done():
            if self.stop:
                return "stop"
            for node in self.nodes.values():
                if node.name not in exited and not node.running():
                    raise node.failure(f"exited with status {node.proc.returncode}")
            if time.monotonic() > deadline:
                return "timeout"
            self.executor.spin_once(timeout_sec=0.05)
            rtf = monitor.real_time_factor()
            self.progress.update(
                self.task,
                completed=min(monitor.sim_time, self.args.duration),
                rtf="–" if math.isnan(rtf) else f"{rtf:.2f}",
                dy="–" if math.isnan(monitor.error_px) else f"{monitor.error_px:6.2f}",
            )
        return "done"

    def run(self, files: dict[str, list[Path]], recorded: list[str]) -> RunResult:
        """Start the nodes in order, follow the run to its end, stop every node."""
        result = RunResult()
        self.monitor = monitor = Monitor(self.context, sim_clock=not self.args.realtime)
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
            result.killed = stop_all(self.nodes, hurry=lambda: self.stop.count > 1)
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
        # the controller's answer to the last period, before the controller is stopped
        end = result.end_s = monitor.last[1] if monitor.last else 0.0
        self.progress.update(self.task, description="finishing")
        return self.spin_until(
            lambda: monitor.error_stamp is not None and monitor.error_stamp >= end - 1e-9,
            DRAIN_TIMEOUT,
            exited=("sim_bridge",),
        )


# --- results ------------------------------------------------------------------------------


def configured(files: list[Path], node: str, key: str) -> Any:
    """The value of parameter ``key`` (dotted) of ``node`` that the last of ``files`` sets."""
    value = None
    for path in files:
        data = yaml.safe_load(path.read_text()) or {}
        for section in ("/**", node):
            params = (data.get(section) or {}).get("ros__parameters") or {}
            for part in key.split("."):
                params = params.get(part) if isinstance(params, dict) else None
            if params is not None:
                value = params
    return value


def missing_messages(rec: Recording, end_s: float, period: float) -> dict[str, int]:
    """Lockstep: per topic that carries one message a period, how many of 0 .. end_s are not
    in the bag (the bridge's joint states and ground truth, the controller's commands)."""
    expected = round(end_s / period) + 1
    per_period = (topics.JOINT_STATES, topics.GROUND_TRUTH, topics.EFFORT_COMMAND)
    counts = {t: rec.counts.get(t, 0) for t in per_period}
    return {t: expected - n for t, n in counts.items() if n != expected}


def write_results(
    out: Path, args: argparse.Namespace, files: dict[str, list[Path]], run: RunResult
) -> dict[str, Any] | None:
    """figure.png, summary.json and summary.md from the bag, as ``vtrack plot``/``report``."""
    bag = out / "bag"
    try:
        rec = load(bag)
    except BagError as exc:
        print(f"vtrack demo: no results: {exc}", file=sys.stderr)
        return None
    if rec.get("image_error") is None:
        print(f"vtrack demo: no results: {bag} holds no image error", file=sys.stderr)
        return None
    settle = args.duration / 2 if args.settle is None else args.settle
    s = summary(rec, settle)
    s.setdefault("control_periods_missed", None)
    trajectory = configured(files["sim_bridge"], "sim_bridge", "trajectory.kind")
    if trajectory == "csv":
        trajectory = Path(configured(files["sim_bridge"], "sim_bridge", "trajectory.csv")).name
    complete = None
    if run.end_s is not None and not args.realtime:
        period = configured(files["sim_bridge"], "sim_bridge", "control_period")
        missing = missing_messages(rec, run.end_s, period)
        complete = not missing
        for topic, n in missing.items():
            what = f"{n} periods missing" if n > 0 else f"{-n} messages more than periods"
            print(f"vtrack demo: warning: {topic}: {what} in the bag", file=sys.stderr)
    s.update(
        recording_complete=complete,
        real_time_factor=run.real_time_factor,
        startup_wall_s=run.startup_s,
        run_wall_s=run.run_wall_s,
        time_mode="realtime" if args.realtime else "lockstep",
        controller=configured(files["controller"], "controller", "controller_type"),
        trajectory=trajectory,
        param_scale=configured(files["controller"], "controller", "phi0_scale") or 1.0,
        interrupted=run.interrupted,
        failure=run.failure.splitlines()[0] if run.failure else None,
    )
    s = {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in s.items()}
    (out / "summary.json").write_text(json.dumps(s, indent=2, allow_nan=False) + "\n")
    (out / "summary.md").write_text(markdown(s))
    title = f"vtrack demo: {s['controller']} controller, {s['trajectory']} ({s['time_mode']})"
    figure(rec, settle, title).savefig(out / "figure.png", dpi=FIGURE_DPI)
    print(text(s))
    return s


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    out = args.out or Path("runs") / time.strftime("%Y%m%d-%H%M%S")
    out = out.resolve()
    try:
        if args.duration <= 0:
            raise ValueError("--duration must be > 0")
        if args.settle is not None and not 0 <= args.settle < args.duration:
            raise ValueError("--settle must be in [0, duration)")
        if (out / "bag").exists():
            raise ValueError(f"{out / 'bag'} exists already: choose another --out")
        files = parameter_files(args.config)
        params = node_parameters(args, out / "bag")
    except (ValueError, OSError, yaml.YAMLError) as exc:
        print(f"vtrack demo: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    out.mkdir(parents=True, exist_ok=True)
    (out / "params.yaml").write_text(
        "# set by vtrack demo's options; given last to every node\n"
        + yaml.safe_dump({n: {"ros__parameters": _nested(p)} for n, p in params.items()})
    )
    for name in files:
        files[name].append(out / "params.yaml")
    recorded = list(params["recorder"].get("topics", topics.RECORDED))

    stop = StopRequest()
    try:
        session = Session(args, out, stop)
        result = session.run(files, recorded)
    finally:
        stop.restore()
    if result.failure:
        print(f"vtrack demo: {result.failure}", file=sys.stderr)
    if result.killed:
        print(f"vtrack demo: had to kill {', '.join(result.killed)}", file=sys.stderr)
    s = write_results(out, args, files, result)
    print(f"vtrack demo: results in {out}")
    if result.failure:
        return EXIT_NODE
    if result.interrupted:
        return EXIT_INTERRUPTED
    return EXIT_DIVERGED if s is None or s["diverged"] else EXIT_OK
