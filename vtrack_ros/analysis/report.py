"""``vtrack report BAG [--settle S] [--json out.json] [--md out.md]``: metrics of a recorded run.

The keys of :func:`vtrack_ros.analysis.metrics.summarize` (the same as ``vtrack simulate``),
computed from ``/vtrack/image_error`` and ``/vtrack/effort_command``, plus what only a bag
has: control periods missed (from ``/vtrack/timing``), compute time, diagnostics by level,
per-topic message counts, and how long before the end the image errors stop (a run whose
image errors stop more than 1 s early counts as diverged: the target was lost at the end).
Each span without tracking (``lost``) takes its cause from the controller's event that began
it (``tracking -> hold: target lost ...``) where the bag has one.
The real-time factor is not in a sim-time bag; ``vtrack demo`` adds it.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from vtrack_ros.analysis.bag import BagError, Recording, open_run
from vtrack_ros.analysis.metrics import (
    LOST_GAP_S,
    SETTLE_THRESHOLD_PX,
    lost_spans,
    periods_missed,
    summarize,
)

LEVELS = ("ok", "warn", "error", "stale")
LOST_AT_END_S = 1.0  # image errors ending longer than this before the recording: diverged
STOPPED = ("tracking -> hold", "tracking -> fault")  # the controller's events that stop tracking


def stop_events(rec: Recording) -> list[tuple[float, str]]:
    """(t [s, the recording's], reason) of the controller's events that ended tracking, in
    order; from every report's ``last_event``, so that an event report lost still counts."""
    found = {
        (float(d.values["last_event_stamp"]) - rec.t0, d.values["last_event"])
        for d in rec.diagnostics
        if d.name == "vtrack/controller" and "last_event" in d.values
    }
    return sorted((t, event.split(": ", 1)[-1]) for t, event in found if event.startswith(STOPPED))


def with_causes(spans: list[dict[str, Any]], events: list[tuple[float, str]]) -> None:
    """Give each span the reason of the controller's stop event in it (up to ``LOST_GAP_S``
    before it: the controller holds once the feature is older than its feature_timeout)."""
    for span in spans:
        start, stop = span["start_s"] - LOST_GAP_S, span["start_s"] + span["length_s"]
        reasons = [why for t, why in events if start <= t <= stop]
        if reasons:
            span["cause"] = reasons[0]


def run_end(rec: Recording) -> float:
    """The end of the tracked run [s]: the arm's last joint state where the bag has them (on
    the wall clock the controller's hold commands go on after the driver or bridge stopped),
    else the recording's end."""
    joints = rec.get("joint_position")
    return float(joints.t[-1]) if joints is not None and len(joints.t) else rec.end()


def summary(
    rec: Recording, settle: float | None = None, threshold_px: float = SETTLE_THRESHOLD_PX
) -> dict[str, Any]:
    """Summary of a recording, JSON-ready.

    ``settle`` None: half-way through the recording. Also diverged: image errors that stop
    more than :data:`LOST_AT_END_S` before the run ends (:func:`run_end`: the target was lost).
    """
    err, tau = rec.get("image_error"), rec.get("effort_command")
    t = err.t if err is not None else np.empty(0)
    dy = err.v if err is not None else np.empty((0, 2))
    settle = rec.default_settle() if settle is None else settle
    out = summarize(t, dy, tau.v if tau is not None else None, settle, threshold_px)
    out["duration_s"] = rec.end()
    end = run_end(rec)
    gap = max(0.0, end - float(t[-1])) if len(t) else end
    out["image_error_gap_at_end_s"] = gap
    out["diverged"] = bool(out["diverged"] or gap > LOST_AT_END_S)
    out["lost"] = lost_spans(t, dy, end)
    with_causes(out["lost"], stop_events(rec))
    timing = rec.get("timing")
    if timing is not None and len(timing.t):
        compute_ms = 1e3 * timing.v[:, 0]
        out["control_periods_missed"] = periods_missed(timing.v[:, 1])
        out["control_period_s"] = float(np.nanmedian(timing.v[:, 1]))
        out["compute_time_p50_ms"] = float(np.nanpercentile(compute_ms, 50))
        out["compute_time_p99_ms"] = float(np.nanpercentile(compute_ms, 99))
    levels = [min(d.level, 3) for d in rec.diagnostics]
    out["diagnostics"] = {name: levels.count(i) for i, name in enumerate(LEVELS) if i}
    out["message_counts"] = dict(sorted(rec.counts.items()))
    out["bag"] = str(rec.path)
    return {k: (None if isinstance(v, float) and not np.isfinite(v) else v) for k, v in out.items()}


def _fmt(value: Any) -> str:
    if value is None:
        return "–"
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


UNITS = {
    "image_error_rms_px": "px",
    "image_error_max_px": "px",
    "settle_time_s": "s",
    "torque_peak_nm": "N m",
    "settle_s": "s",
    "settle_threshold_px": "px",
    "duration_s": "s",
    "image_error_gap_at_end_s": "s",
    "control_period_s": "s",
    "compute_time_p50_ms": "ms",
    "compute_time_p99_ms": "ms",
}


def text(s: dict[str, Any]) -> str:
    """Plain-text table for the terminal."""
    lines = [f"run {s['bag']}"]
    scalars = [(k, v) for k, v in s.items() if not isinstance(v, dict | list) and k != "bag"]
    lines += [f"  {k:<22} {_fmt(v):>10} {UNITS.get(k, '')}" for k, v in scalars]
    lines.append(f"  target lost            {len(s['lost']):>10} times")
    lines += [f"    {span_text(span)}" for span in s["lost"]]
    lines.append(
        "  diagnostics            " + ", ".join(f"{k} {v}" for k, v in s["diagnostics"].items())
    )
    lines.append("  messages per topic")
    lines += [f"    {topic:<32} {n:>8}" for topic, n in s["message_counts"].items()]
    return "\n".join(lines)


def span_text(span: dict[str, Any]) -> str:
    """One lost span for people: when, how long, why."""
    return f"at {span['start_s']:.3f} s for {span['length_s']:.3f} s: {span['cause']}"


def markdown(s: dict[str, Any]) -> str:
    """The summary for people: metrics table, diagnostics, message counts."""
    verdict = "**diverged**" if s["diverged"] else "converged"
    lines = [
        f"# Run summary: `{s['bag']}`",
        "",
        f"Result: {verdict}. Image error over t ≥ {_fmt(s['settle_s'])} s; settled when |Δy| "
        f"stays below {_fmt(s['settle_threshold_px'])} px.",
        "",
        "| metric | value | unit |",
        "|---|---:|---|",
    ]
    skip = {"bag", "diverged", "diagnostics", "message_counts", "lost"}
    lines += [f"| {k} | {_fmt(v)} | {UNITS.get(k, '')} |" for k, v in s.items() if k not in skip]
    lines += ["", f"Target lost {len(s['lost'])} times."]
    lines += [f"- {span_text(span)}" for span in s["lost"]]
    lines += ["", "| diagnostics level | statuses |", "|---|---:|"]
    lines += [f"| {k} | {v} |" for k, v in s["diagnostics"].items()]
    lines += ["", "| topic | messages |", "|---|---:|"]
    lines += [f"| `{topic}` | {n} |" for topic, n in s["message_counts"].items()]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="vtrack report", description=__doc__.splitlines()[0])
    parser.add_argument(
        "bag", type=Path, help="rosbag2 bag directory (or vtrack simulate --out DIR)"
    )
    parser.add_argument(
        "--settle", type=float, help="metrics over t >= S [s] (default: half the run)"
    )
    parser.add_argument(
        "--threshold",
        type=float,
        default=SETTLE_THRESHOLD_PX,
        help=f"settled when |dy| stays below this [px] (default {SETTLE_THRESHOLD_PX:g})",
    )
    parser.add_argument("--json", type=Path, help="write the summary as JSON here")
    parser.add_argument("--md", type=Path, help="write the summary as Markdown here")
    args = parser.parse_args(argv)
    try:
        s = summary(open_run(args.bag), args.settle, args.threshold)
    except BagError as exc:
        print(f"vtrack report: {exc}", file=sys.stderr)
        return 2
    print(text(s))
    if args.json:
        args.json.write_text(json.dumps(s, indent=2, allow_nan=False) + "\n")
    if args.md:
        args.md.write_text(markdown(s))
    return 0
