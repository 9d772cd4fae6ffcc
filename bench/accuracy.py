"""Accuracy and robustness table of the ROS-free simulator (issue 7).

    python bench/accuracy.py [--jobs 2] [--duration 20] [--out docs/results.md]

Runs `vtrack simulate`'s closed loop over a one-factor-at-a-time matrix around the reference
cell (4 cm, 0.3 Hz circle at 0.45 m; exact parameters; x̂(0) at the true depth; ideal
measurement), for every controller, prints the table and writes it into the results file
between markers, with the date and the machine's CPU. Also checks the issue's goals.
"""

from __future__ import annotations

import argparse
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path

from results import load_average, machine, write_section

from vtrack_ros.core.gains import CONTROLLER_TYPES
from vtrack_ros.core.trajectories import TrajectorySpec
from vtrack_ros.paths import config_path
from vtrack_ros.simulate import SimSettings, load_config, run

CSV = str(config_path("trajectories/wave.csv"))
# (cell name, factor, changes to the reference settings)
CELLS: list[tuple[str, str, dict]] = [
    ("static", "motion", {"trajectory": TrajectorySpec(kind="static")}),
    ("circle 0.3 Hz (ref)", "motion", {}),
    ("circle 0.6 Hz", "motion", {"trajectory": TrajectorySpec(kind="circle", frequency=0.6)}),
    ("figure-eight", "motion", {"trajectory": TrajectorySpec(kind="figure8", frequency=0.3)}),
    ("random smooth", "motion", {"trajectory": TrajectorySpec(kind="random", frequency=0.5)}),
    ("steps 4 cm", "motion", {"trajectory": TrajectorySpec(kind="steps")}),
    ("CSV wave (relative)", "motion", {"trajectory": TrajectorySpec(kind=CSV, relative=True)}),
    ("params 0.5x", "model", {"param_scale": 0.5}),
    ("params 1.5x", "model", {"param_scale": 1.5}),
    ("payload 50 g", "model", {"payload_kg": 0.05}),
    ("depth 0.5x", "depth", {"depth_scale": 0.5}),
    ("depth 2x", "depth", {"depth_scale": 2.0}),
    ("noise 0.5 px", "measurement", {"noise_px": 0.5}),
    ("latency 10 ms", "measurement", {"latency_steps": 1}),
    ("noise + latency", "measurement", {"noise_px": 0.5, "latency_steps": 1}),
]
MOVING = {
    "circle 0.3 Hz (ref)",
    "circle 0.6 Hz",
    "figure-eight",
    "random smooth",
    "CSV wave (relative)",
}


def one(args: tuple[str, str, dict, str, float, str | None]) -> dict:
    cell, factor, changes, controller, duration, config = args
    gains, sim = load_config(config)
    base = SimSettings(**sim)
    fixed = {"duration": duration, "settle": duration / 2, "controller_type": controller}
    settings = replace(base, **{**fixed, "depth_scale": 1.0, **changes})
    t0 = time.perf_counter()
    summary = run(settings, gains).summary
    return {"cell": cell, "factor": factor, "controller": controller,
            "wall_s": time.perf_counter() - t0, **summary}  # fmt: skip


def fmt(x: float | None, digits: int = 2) -> str:
    return "—" if x is None else f"{x:.{digits}f}"


def table(rows: list[dict]) -> str:
    head = "| cell | controller | RMS px | max px | settle s | torque peak N m | diverged |"
    lines = [head, "|" + "---|" * 7]
    for r in rows:
        lines.append(
            f"| {r['cell']} | {r['controller']} | {fmt(r['image_error_rms_px'], 3)} | "
            f"{fmt(r['image_error_max_px'])} | {fmt(r['settle_time_s'])} | "
            f"{fmt(r['torque_peak_nm'])} | {'**yes**' if r['diverged'] else 'no'} |"
        )
    return "\n".join(lines)


def goals(rows: list[dict]) -> list[str]:
    by = {(r["cell"], r["controller"]): r for r in rows}

    def rms(cell: str, ctrl: str) -> float:
        return by[(cell, ctrl)]["image_error_rms_px"]

    out = []
    bad = [r["cell"] for r in rows if r["controller"] == "paper" and r["diverged"]]
    out.append(
        f"- paper converges in every cell: {'met' if not bad else 'NOT met: ' + ', '.join(bad)}"
    )
    ratios = {c: rms(c, "kinematic_ibvs") / max(rms(c, "paper"), 1e-9) for c in MOVING}
    worst = min(ratios, key=ratios.get)
    out.append(
        f"- moving targets, paper ≥ 20× below kinematic IBVS: "
        f"{'met' if ratios[worst] >= 20 else 'NOT met'} "
        f"(smallest ratio {ratios[worst]:.0f}× on {worst})"
    )
    ref = rms("circle 0.3 Hz (ref)", "paper")
    for cell in ("params 0.5x", "params 1.5x"):
        p, n = rms(cell, "paper") / ref, rms(cell, "no_adaptation") / ref
        out.append(
            f"- {cell}: paper within 2× of exact ({p:.2f}×): {'met' if p <= 2 else 'NOT met'}; "
            f"no_adaptation {n:.1f}× ({'outside 2× as expected' if n > 2 else 'NOT outside 2×'})"
        )
    nl = rms("noise + latency", "paper")
    verdict = "met" if nl <= 2 else "NOT met"
    out.append(f"- noise + latency on the 0.3 Hz circle ≤ 2 px RMS: {verdict} ({nl:.2f} px)")
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--duration", type=float, default=20.0)
    p.add_argument("--config", default=None, help="YAML (default: config/controller.yaml)")
    p.add_argument("--out", default="docs/results.md")
    args = p.parse_args(argv)
    jobs = [
        (c, f, ch, ctrl, args.duration, args.config)
        for c, f, ch in CELLS
        for ctrl in CONTROLLER_TYPES
    ]
    t0, load0 = time.perf_counter(), load_average()
    with ProcessPoolExecutor(args.jobs) as pool:
        rows = []
        for i, row in enumerate(pool.map(one, jobs), 1):
            rows.append(row)
            print(f"\r{i}/{len(jobs)} runs", end="", file=sys.stderr, flush=True)
    print(file=sys.stderr)
    wall = time.perf_counter() - t0
    text = "\n".join([
        "## Accuracy and robustness (ROS-free simulator)",
        "",
        f"{machine()}, {args.jobs} processes, {wall:.0f} s wall, load average (1/5/15 min) "
        f"{load0} at the start, {load_average()} at the end. "
        f"`python bench/accuracy.py`: each run {args.duration:g} s at 100 Hz control, 1 kHz "
        f"plant; errors over t ≥ {args.duration / 2:g} s; one factor changed at a time from the "
        "reference cell (4 cm, 0.3 Hz circle at 0.45 m, exact parameters, x̂(0) on the first ray "
        "at the true depth, ideal measurement). Gains: config/controller.yaml for every "
        "controller (kinematic IBVS uses λ and ibvs_kv).",
        "",
        table(rows),
        "",
        "Goals:",
        *goals(rows),
    ])  # fmt: skip
    print(text)
    write_section(Path(args.out), "accuracy", text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
