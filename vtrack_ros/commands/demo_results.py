"""The results of a ``vtrack demo`` run from its bag: summary.json, summary.md, figure.png.

The figure is :func:`vtrack_ros.analysis.plot.figure`, the summary
:func:`vtrack_ros.analysis.report.summary` plus what the orchestration observed
(:class:`RunResult`: real-time factor, start-up time, failures), the run's settings, the
robot and the joints that left their URDF limits (:func:`joint_limit_excess`).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from vtrack_ros import topics
from vtrack_ros.analysis.bag import BagError, Recording, load
from vtrack_ros.analysis.plot import figure
from vtrack_ros.analysis.report import markdown, summary, text
from vtrack_ros.analysis.video import render_video
from vtrack_ros.core.description import RobotDescription, load_description

FIGURE_DPI = 130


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


def joint_limit_excess(rec: Recording, robot: RobotDescription) -> dict[str, float] | None:
    """The joints of ``robot`` that left their URDF limits in the bag's joint states, and by
    how much [rad or m]; None when the bag has no joint states of all its joints."""
    series = rec.get("joint_position")
    if series is None or not len(series.t) or not set(robot.joints) <= set(series.labels):
        return None
    q = series.v[:, [series.labels.index(j) for j in robot.joints]]
    return robot.limit_excess(q[np.all(np.isfinite(q), axis=1)])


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
    if run.end_s is not None and not (args.realtime or args.wallclock):
        period = configured(files["sim_bridge"], "sim_bridge", "control_period")
        missing = missing_messages(rec, run.end_s, period)
        complete = not missing
        for topic, n in missing.items():
            what = f"{n} periods missing" if n > 0 else f"{-n} messages more than periods"
            print(f"vtrack demo: warning: {topic}: {what} in the bag", file=sys.stderr)
    bridge = [d for d in rec.diagnostics if d.name == "vtrack/sim_bridge"]
    robot = load_description(args.robot or "arm3dof")
    excess = joint_limit_excess(rec, robot)
    if excess:
        print(f"vtrack demo: warning: joints beyond their URDF limits [rad]: {excess}")
    s.update(
        robot=robot.name,
        joint_limit_excess_rad=excess,
        recording_complete=complete,
        real_time_factor=run.real_time_factor,
        bridge_slipped_s=float(bridge[-1].values["slipped_s"]) if bridge else None,
        startup_wall_s=run.startup_s,
        run_wall_s=run.run_wall_s,
        time_mode="wallclock" if args.wallclock else "realtime" if args.realtime else "lockstep",
        controller_trigger="timer" if args.timer or args.wallclock else "sync",
        controller=configured(files["controller"], "controller", "controller_type"),
        trajectory=trajectory,
        param_scale=configured(files["controller"], "controller", "phi0_scale") or 1.0,
        interrupted=run.interrupted,
        failure=run.failure.splitlines()[0] if run.failure else None,
    )
    s = {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in s.items()}
    (out / "summary.json").write_text(json.dumps(s, indent=2, allow_nan=False) + "\n")
    (out / "summary.md").write_text(markdown(s))
    title = (
        f"vtrack demo: {s['robot']}, {s['controller']} controller, {s['trajectory']} "
        f"({s['time_mode']})"
    )
    figure(rec, settle, title).savefig(out / "figure.png", dpi=FIGURE_DPI)
    if args.video:
        try:
            video = render_video(bag, out / "camera.mp4", fps=25.0, progress=True)
            print(f"vtrack demo: {video.path}: {video.frames} frames")
        except BagError as exc:
            print(f"vtrack demo: no video: {exc}", file=sys.stderr)
    print(text(s))
    return s
