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
the bridge and the controller as their own parameters
(:func:`~vtrack_ros.demo_params.robot_parameters`); without it the config files' arm runs
(arm3dof).

The nodes start in the order :mod:`vtrack_ros.demo_session` gives. The run ends when the
bridge reaches ``--duration`` (or on Ctrl-C / SIGTERM): the bridge first, then the controller
and vision, the recorder last (it finalises the bag); each gets SIGINT to its process group,
SIGKILL after a timeout (or at a third Ctrl-C; a second one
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
import sys
import time
from pathlib import Path

import yaml

from vtrack_ros.check_robot import start_warnings
from vtrack_ros.core.gains import CONTROLLER_TYPES
from vtrack_ros.core.trajectories import KINDS
from vtrack_ros.demo_params import nested, node_parameters, paced, parameter_files
from vtrack_ros.demo_results import write_results
from vtrack_ros.demo_session import Session, StopRequest
from vtrack_ros.nodes import recorder_node

EXIT_OK, EXIT_DIVERGED, EXIT_USAGE, EXIT_NODE, EXIT_INTERRUPTED = 0, 1, 2, 3, 130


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
        + yaml.safe_dump({n: {"ros__parameters": nested(p)} for n, p in params.items()})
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
