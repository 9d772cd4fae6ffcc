"""``vtrack demo``: the simulated arm, the vision node, the controller and a recorder over ROS 2.

Each node runs as its own process (``python -m vtrack_ros.cli node NAME --ros-args
--params-file ...``) with the package's config files, then any ``--config`` overrides, then
``OUT/params.yaml``: what the demo's options set (written out, so the run can be repeated).
By default the bridge runs in lockstep on sim time (``use_sim_time`` for every node, the
controller with ``sync_inputs``), so a run is deterministic and independent of CPU load.
With ``--realtime`` the bridge paces sim time to the wall clock at ≤ 1× (it runs slower than
real time when the machine cannot keep up, and never jumps; every node still on sim time)
and the controller still steps on each joint state (``sync_inputs``; its ``sync_wait`` is
wall time), or with ``--timer`` on its own timer at ``rate_hz`` (as with a hardware
driver). The summary gives the achieved real-time factor and the sim time the bridge slipped
behind the wall clock. ``--wallclock`` is the real arm's arrangement, as ``ros2 launch
vtrack_ros tracking.launch.py sim:=false`` with the bridge started as the arm's driver: no sim
time (every node on the wall clock, ``use_sim_time`` false), the bridge in ``time_mode``
wallclock (wall-clock stamps, physics that falls behind drops its backlog, as time goes on for
a real arm), the controller on its own timer. ``--thread-priority P`` runs the loop's nodes
(controller, vision) at ``thread_priority`` P (SCHED_FIFO where permitted), in any mode.
``--robot NAME|FILE.yaml`` hands a robot description (:mod:`vtrack_ros.core.description`) to
the bridge and the controller as their own parameters (:func:`robot_parameters`); without it
the config files' arm runs (arm3dof).

Start-up, so that neither the bag nor the controller misses the first periods: the recorder
(subscribed to the package's topics from its start), vision and the controller start first;
the bridge starts once the recorder has matched every publisher there is and vision and the
controller are subscribed to their inputs; it begins period 0 as soon as it sees the controller.

The run ends when the bridge reaches ``--duration`` (or on Ctrl-C / SIGTERM): the bridge
first, then the controller and vision, the recorder last (it finalises the bag); each gets
SIGINT to its process group, SIGKILL after a timeout (or at a third Ctrl-C; a second one
changes nothing, so that the bag is finalised). The out dir (default
``runs/<timestamp>``) then holds ``bag/``, ``figure.png`` (:func:`vtrack_ros.analysis.plot.figure`),
``summary.json`` and ``summary.md`` (:func:`vtrack_ros.analysis.report.summary`, plus
``real_time_factor`` and the run's settings), ``params.yaml``, ``logs/`` (one per node) and,
with ``--video``, ``camera.mp4`` (:func:`vtrack_ros.analysis.video.render_video`).

ROS environment: an existing ``ROS_DOMAIN_ID`` is respected, else the demo takes a domain of
its own (printed), so that it neither disturbs nor is disturbed by other ROS 2 programs;
``ROS_AUTOMATIC_DISCOVERY_RANGE`` defaults to ``LOCALHOST``.

Exit status: 0 the run converged; 1 it diverged (as ``vtrack simulate``); 2 bad options;
3 a node failed to start or died (its name and last log lines are printed); 130 interrupted.
Results are written whenever the bag is readable, also after a failure or an interruption.
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import rclpy
import yaml
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions
from rich.progress import BarColumn, Progress, SpinnerColumn, TextColumn, TimeElapsedColumn

from vtrack_ros import topics
from vtrack_ros.check_robot import start_warnings
from vtrack_ros.core.description import RobotDescription, load_description
from vtrack_ros.core.gains import CONTROLLER_TYPES
from vtrack_ros.core.trajectories import KINDS
from vtrack_ros.demo_nodes import (
    DemoError,
    Monitor,
    NodeProcess,
    priority_missing,
    ros_environment,
    stop_all,
)
from vtrack_ros.demo_results import RunResult, write_results
from vtrack_ros.nodes import recorder_node
from vtrack_ros.nodes.runtime import use_default_dds_profile
from vtrack_ros.paths import config_path

CONFIG_FILES = {"sim_bridge": "sim.yaml", "vision": "vision.yaml", "controller": "controller.yaml"}
START_ORDER = ("recorder", "vision", "controller")  # the bridge follows once they are ready
START_TIMEOUT = 60.0  # wall s for the nodes to come up
PROGRESS_PERIOD = 0.1  # wall s between progress-bar updates (not every spin: CPU per period)
DRAIN_TIMEOUT = 2.0  # wall s to wait for the controller's answer to the last period
EXIT_OK, EXIT_DIVERGED, EXIT_USAGE, EXIT_NODE, EXIT_INTERRUPTED = 0, 1, 2, 3, 130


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
        "--robot",
        help="robot description: NAME (config/robots/) or FILE.yaml (default: the config "
        "files' arm, arm3dof)",
    )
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
    p.add_argument(
        "--realtime",
        action="store_true",
        help="bridge paced to the wall clock (sim time at <= 1x real time) instead of lockstep",
    )
    p.add_argument(
        "--real-time-factor",
        type=float,
        metavar="F",
        help="with --realtime: pace sim time to F x the wall clock (0 < F <= 1; default 1), for a "
        "machine that cannot run the loop at 1x",
    )
    p.add_argument(
        "--wallclock",
        action="store_true",
        help="the real arm's arrangement: every node on the wall clock, the bridge as the arm's "
        "driver (time_mode wallclock), the controller on its own timer",
    )
    p.add_argument(
        "--thread-priority",
        type=int,
        metavar="P",
        help="SCHED_FIFO priority of the controller and vision (their thread_priority, 1-99, as "
        "ros2_control's; default: the config's, 0: none)",
    )
    p.add_argument(
        "--timer",
        action="store_true",
        help="controller on its own rate_hz timer (sync_inputs false, as with a hardware "
        "driver) instead of stepping on each joint state",
    )
    p.add_argument("--renderer", help="camera renderer of the bridge: fast or tiny")
    p.add_argument(
        "--settle", type=float, help="metrics over t >= S [s] (default: half the duration)"
    )
    p.add_argument("--seed", type=int, help="seed of the random trajectory and image noise")
    p.add_argument("--out", type=Path, help="output directory (default runs/<timestamp>)")
    p.add_argument(
        "--record-images", action="store_true", help="also record /camera/image_raw (large)"
    )
    p.add_argument(
        "--video",
        action="store_true",
        help="also write camera.mp4 (the recorded images with --record-images, else a "
        "synthetic view from the features)",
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


def robot_parameters(robot: RobotDescription) -> dict[str, dict[str, Any]]:
    """A robot description as the bridge's and the controller's own parameters (issue 11):
    the same URDF, controlled joints and camera mount for both; the start pose and where the
    target moves for the bridge (the controller's posture is the first joint state)."""

    def mount() -> dict[str, Any]:  # fresh lists per node: YAML anchors break ROS's parser
        return {"joints": list(robot.joints), "hand_eye": robot.hand_eye_list}

    return {
        "sim_bridge": {
            "urdf": str(robot.urdf_path),
            "camera_link": robot.camera_link,
            "initial_positions": robot.q0.tolist(),
            "trajectory.center": robot.target_center.tolist(),
            "trajectory.plane": robot.target_plane.tolist(),
            **mount(),
        },
        "controller": {
            "urdf_path": str(robot.urdf_path),
            "camera_frame": robot.camera_link,
            **mount(),
        },
    }


# s: the fixed part of the controller's prediction in realtime (prediction_measured adds the
# joint state's age at each step): a command acts from the physics step it reaches the bridge,
# the joint state's and the command's transport plus the compute after the joint state came.
REALTIME_PREDICTION = 0.003
# In realtime the nodes of the control loop run at a higher priority (nice -10 where
# permitted), as a robot's control stack does: on a machine loaded by other work (another
# demo, a test suite) their 1 core was shared evenly with it, the controller then stalled
# 30-50 ms, holding a corrective torque that long, and the loop diverged.
REALTIME_LOOP = ("vision", "controller")
REALTIME_NICE = -10
# The simulator runs SIM_YIELD nice levels below the loop (nice 0 beside a loop at -10, 10
# when the loop could not be raised: lowering needs no privilege). Where the machine cannot
# run the loop and the simulation at 1x, the bridge falls behind the wall clock and slows
# down (its pacing), instead of taking the CPU from the vision node: on a 2-core AMD EPYC,
# with the bridge at the loop's priority, the vision node got no CPU for 0.1 s at a time.
SIM_YIELD = 10


def realtime_nice(name: str, loop_nice: int) -> int:
    """The nice value node ``name`` asks for in realtime, ``loop_nice`` being what the loop
    nodes got (0 without CAP_SYS_NICE)."""
    if name in REALTIME_LOOP:
        return REALTIME_NICE
    return loop_nice + SIM_YIELD if name == "sim_bridge" else 0


def realtime_parameters(timer: bool) -> dict[str, dict[str, Any]]:
    """What realtime sets per node, beyond the bridge's ``time_mode`` (``--realtime``, and
    test_stalls): the bridge starts physics at the vision's first feature (its first frames
    take longest); the controller
    predicts its measured delay (a command acts when it reaches the bridge, not at its
    sample's time) and, stepping on joint states, steps at once (sync_wait 0: waiting for a
    frame 5-30 ms late on a loaded machine left every other joint state unanswered)."""
    controller: dict[str, Any] = {
        "prediction": REALTIME_PREDICTION,
        "prediction_measured": True,
        **({} if timer else {"sync_wait": 0.0}),
    }
    return {
        "sim_bridge": {"time_mode": "realtime", "startup_feature": True},
        "controller": controller,
    }


def paced(args: argparse.Namespace) -> bool:
    """Whether the bridge follows the wall clock (``--realtime`` or ``--wallclock``)."""
    return bool(args.realtime or args.wallclock)


def time_mode(args: argparse.Namespace) -> str:
    return "wallclock" if args.wallclock else "realtime" if args.realtime else "lockstep"


def node_parameters(args: argparse.Namespace, bag: Path) -> dict[str, dict[str, Any]]:
    """What the options set, per node (``OUT/params.yaml``); unset options leave the config's."""
    sim_time = not args.wallclock  # the bridge's /clock, also in realtime (paced at <= 1x)
    timer = bool(args.timer or args.wallclock)
    bridge: dict[str, Any] = {
        "use_sim_time": sim_time,
        "time_mode": time_mode(args),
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
    controller: dict[str, Any] = {"use_sim_time": sim_time, "sync_inputs": not timer}
    vision: dict[str, Any] = {"use_sim_time": sim_time}
    if paced(args):
        realtime = realtime_parameters(timer)
        bridge.update({**realtime["sim_bridge"], "time_mode": time_mode(args)})
        controller.update(realtime["controller"])
        if args.real_time_factor is not None:
            bridge["real_time_factor"] = args.real_time_factor
    if args.controller:
        controller["controller_type"] = args.controller
    if args.param_scale is not None:
        controller["phi0_scale"] = args.param_scale
    if args.robot:
        robot = robot_parameters(load_description(args.robot))
        bridge.update(robot["sim_bridge"])
        controller.update(robot["controller"])
    if args.thread_priority is not None:
        controller["thread_priority"] = vision["thread_priority"] = args.thread_priority
    recorder: dict[str, Any] = {
        "use_sim_time": sim_time,
        "output": str(bag),
        "poll_period": 0.1,
        "diagnostics_period": 0.25,  # its matched-publisher counts tell when to start the bridge
    }
    if args.record_images:
        recorder["topics"] = [*recorder_node.RECORDED, topics.IMAGE]
    return {
        "sim_bridge": bridge,
        "vision": vision,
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


# --- the run ------------------------------------------------------------------------------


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


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    out = args.out or Path("runs") / time.strftime("%Y%m%d-%H%M%S")
    out = out.resolve()
    try:
        if args.duration <= 0:
            raise ValueError("--duration must be > 0")
        if args.timer and not paced(args):
            raise ValueError("--timer needs --realtime (in lockstep, sim time waits for commands)")
        if args.realtime and args.wallclock:
            raise ValueError("--realtime and --wallclock: choose one (sim time or the wall clock)")
        if args.thread_priority is not None and not 0 <= args.thread_priority <= 99:
            raise ValueError("--thread-priority must be in [0, 99]")
        if args.real_time_factor is not None and not (
            args.realtime and 0 < args.real_time_factor <= 1
        ):
            raise ValueError("--real-time-factor needs --realtime and a value in (0, 1]")
        if args.settle is not None and not 0 <= args.settle < args.duration:
            raise ValueError("--settle must be in [0, duration)")
        if (out / "bag").exists():
            raise ValueError(f"{out / 'bag'} exists already: choose another --out")
        files = parameter_files(args.config)
        params = node_parameters(args, out / "bag")
    except (ValueError, OSError, yaml.YAMLError) as exc:  # DescriptionError is a ValueError
        print(f"vtrack demo: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    for line in start_warnings(args.robot) if args.robot else ():
        print(f"vtrack demo: {line}", file=sys.stderr)
    out.mkdir(parents=True, exist_ok=True)
    (out / "params.yaml").write_text(
        "# set by vtrack demo's options; given last to every node\n"
        + yaml.safe_dump({n: {"ros__parameters": _nested(p)} for n, p in params.items()})
    )
    for name in files:
        files[name].append(out / "params.yaml")
    recorded = list(params["recorder"].get("topics", recorder_node.RECORDED))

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
