"""How much delay the loop tolerates, in the ROS-free simulator (lockstep).

    python bench/timing.py [--jobs 2] [--duration 20] [--seeds 5]

The reference cell of bench/accuracy.py (4 cm, 0.3 Hz circle at 0.45 m, paper controller, x̂(0)
on the first ray at the true depth), with each command reaching the plant ``actuation delay``
after its sample (0, 5, 10, 12, 15, 20 ms), camera latency 0, 1, 2 frames, and timer jitter 0
or half a period (a random phase of each tick, uniform in [0, 5 ms], added to the delay); exact
and 0.5× parameters. Runs without jitter are deterministic (one run); with
jitter, ``--seeds`` seeds. A run succeeds when it did not diverge and its image error after
settling (t ≥ duration / 2) is ≤ 2 px RMS. The realtime rows of the matrix (the ROS bridge
on the wall clock) are bench/realtime.py's. Writes docs/data/timing.json
(bench/templates/timing.py makes its table and goals).
"""

from __future__ import annotations

import argparse
import sys
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace

from results import Run

from vtrack_ros.closed_loop import run
from vtrack_ros.sim_config import SimSettings, load_config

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


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--duration", type=float, default=20.0)
    p.add_argument("--seeds", type=int, default=5)
    p.add_argument("--config", default=None, help="YAML (default: config/controller.yaml)")
    args = p.parse_args(argv)
    jobs = [(*c, args.duration, args.config) for c in cells(args.seeds)]
    run_ = Run("timing")
    with ProcessPoolExecutor(args.jobs) as pool:
        rows = []
        for i, row in enumerate(pool.map(one, jobs), 1):
            rows.append(row)
            print(f"\r{i}/{len(jobs)} runs", end="", file=sys.stderr, flush=True)
    print(file=sys.stderr)
    run_.write({
        "duration_s": args.duration, "settle_s": args.duration / 2, "seeds": args.seeds,
        "jobs": args.jobs, "config": args.config or "config/controller.yaml",
        "jitter_s": JITTER, "success_rms_px": SUCCESS_RMS_PX, "delays_s": list(DELAYS),
        "param_scales": list(PARAM_SCALES), "rows": rows,
    })  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
