"""How much delay the loop tolerates, in the ROS-free simulator (lockstep).

    python bench/timing.py [--jobs 2] [--duration 20] [--seeds 5] [--out docs/results.md]

The reference cell of bench/accuracy.py (4 cm, 0.3 Hz circle at 0.45 m, paper controller, x̂(0)
on the first ray at the true depth), with each command reaching the plant ``actuation delay``
after its sample (0, 5, 10, 12, 15, 20 ms), camera latency 0, 1, 2 frames, and timer jitter 0
or half a period (a random phase of each tick, uniform in [0, 5 ms], added to the delay); exact
and 0.5× parameters. Runs without jitter are deterministic (one run); with
jitter, ``--seeds`` seeds. A run succeeds when it did not diverge and its image error after
settling (t ≥ duration / 2) is ≤ 2 px RMS. The realtime rows of the matrix (the ROS bridge
on the wall clock) are bench/realtime.py's. Writes the ``timing`` section of docs/results.md.
"""

from __future__ import annotations

import argparse
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path

import numpy as np
from provenance import code_version
from results import load_average, machine, write_section

from vtrack_ros.simulate import SimSettings, load_config, run

DELAYS = (0.0, 0.005, 0.01, 0.012, 0.015, 0.02)  # s: 0-20 ms, with 12, 15 ms to find the edge
LATENCIES = (0, 1, 2)  # frames (control periods)
JITTER = 0.005  # s
PARAM_SCALES = (1.0, 0.5)
SUCCESS_RMS_PX = 2.0


def one(args: tuple[float, float, int, float, int, float, str | None]) -> dict:
    scale, delay, latency, jitter, seed, duration, config = args
    gains, sim = load_config(config)
    settings = replace(
        SimSettings(**sim),
        duration=duration,
        settle=duration / 2,
        depth_scale=1.0,
        param_scale=scale,
        actuation_delay=delay,
        latency_steps=latency,
        timer_jitter=jitter,
        seed=seed,
    )
    s = run(settings, gains).summary
    rms = s["image_error_rms_px"]
    ok = not s["diverged"] and rms is not None and rms <= SUCCESS_RMS_PX
    return {"scale": scale, "delay": delay, "latency": latency, "jitter": jitter, "seed": seed,
            "rms": rms, "max": s["image_error_max_px"], "diverged": s["diverged"],
            "ok": ok}  # fmt: skip


def cells(seeds: int) -> list[tuple[float, float, int, float, int]]:
    out = []
    for scale in PARAM_SCALES:
        for delay in DELAYS:
            for latency in LATENCIES:
                out.append((scale, delay, latency, 0.0, 0))
                out += [(scale, delay, latency, JITTER, seed) for seed in range(seeds)]
    return out


def _fmt(values: list[float | None], digits: int = 2) -> str:
    """One value, or min–max over seeds; diverged runs (None or huge) shown as such."""
    vals = [v for v in values if v is not None]
    if not vals:
        return "—"
    lo, hi = min(vals), max(vals)
    return f"{lo:.{digits}f}" if len(vals) == 1 or lo == hi else f"{lo:.{digits}f}–{hi:.{digits}f}"


def table(rows: list[dict]) -> str:
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault((r["scale"], r["delay"], r["latency"], r["jitter"]), []).append(r)
    lines = [
        "| params | actuation delay ms | camera latency frames | jitter ms | runs | success | "
        "RMS px | max px | diverged |",
        "|" + "---|" * 9,
    ]
    for (scale, delay, latency, jitter), rs in groups.items():
        lines.append(
            f"| {scale:g}× | {delay * 1000:g} | {latency} | {jitter * 1000:g} | {len(rs)} | "
            f"{sum(r['ok'] for r in rs)}/{len(rs)} | {_fmt([r['rms'] for r in rs], 3)} | "
            f"{_fmt([r['max'] for r in rs])} | {sum(r['diverged'] for r in rs)} |"
        )
    return "\n".join(lines)


def goals(rows: list[dict]) -> list[str]:
    def worst(scale: float, delay: float, latency: int, jitter: float) -> tuple[float, bool]:
        key = (scale, delay, latency, jitter)
        rs = [r for r in rows if (r["scale"], r["delay"], r["latency"], r["jitter"]) == key]
        rms = [np.inf if r["rms"] is None or r["diverged"] else r["rms"] for r in rs]
        return max(rms), any(r["diverged"] for r in rs)

    out = []
    for scale, bound in ((1.0, 1.0), (0.5, 2.0)):
        rms, _ = worst(scale, 0.01, 2, JITTER)
        verdict = "met" if rms <= bound else "NOT met"
        out.append(
            f"- 10 ms actuation delay + 2 frames latency + jitter, {scale:g}× parameters, "
            f"≤ {bound:g} px RMS on every seed: {verdict} "
            + (f"(worst {rms:.3g} px)" if np.isfinite(rms) else "(a run diverged)")
        )
    for scale in PARAM_SCALES:
        fine = [d for d in DELAYS if all(r["ok"] for r in rows
                                         if r["scale"] == scale and r["delay"] <= d)]  # fmt: skip
        out.append(
            f"- {scale:g}× parameters: every run succeeds up to an actuation delay of "
            + (f"{max(fine) * 1000:g} ms" if fine else "— (not even without delay)")
            + " (all latencies, with and without jitter)"
        )
    div = [r for r in rows if r["delay"] == 0.02 and r["diverged"]]
    out.append(
        f"- 20 ms actuation delay does not diverge: {'met' if not div else 'NOT met'} "
        f"({len(div)} of {sum(r['delay'] == 0.02 for r in rows)} runs diverged)"
    )
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--duration", type=float, default=20.0)
    p.add_argument("--seeds", type=int, default=5)
    p.add_argument("--config", default=None, help="YAML (default: config/controller.yaml)")
    p.add_argument("--out", default="docs/results.md")
    args = p.parse_args(argv)
    jobs = [(*c, args.duration, args.config) for c in cells(args.seeds)]
    version, t0, load0 = code_version(), time.perf_counter(), load_average()
    with ProcessPoolExecutor(args.jobs) as pool:
        rows = []
        for i, row in enumerate(pool.map(one, jobs), 1):
            rows.append(row)
            print(f"\r{i}/{len(jobs)} runs", end="", file=sys.stderr, flush=True)
    print(file=sys.stderr)
    wall = time.perf_counter() - t0
    text = "\n".join([
        "## Delay tolerance (ROS-free simulator, lockstep)",
        "",
        f"{machine()}, {version}; {args.jobs} processes, {wall:.0f} s wall, load average "
        f"{load0} at the start, {load_average()} at the end. `python bench/timing.py`: the "
        f"reference cell (4 cm, 0.3 Hz circle, paper controller, x̂(0) on the ray at the true "
        f"depth), {args.duration:g} s runs, errors over t ≥ {args.duration / 2:g} s; a command "
        "acts on the plant `actuation delay` + jitter after its sample (physics-step "
        f"resolution, 1 ms), jitter uniform in [0, {JITTER * 1000:g} ms] per tick, "
        f"{args.seeds} seeds where jittered. Success: not diverged and ≤ {SUCCESS_RMS_PX:g} px "
        "RMS. Gains: config/controller.yaml. The realtime (ROS bridge) rows are not measured "
        "here.",
        "",
        table(rows),
        "",
        "Goals:",
        *goals(rows),
    ])  # fmt: skip
    print(text)
    write_section(Path(args.out), "timing", text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
