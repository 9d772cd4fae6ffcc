"""The speed figures of the stack, one command: ``python bench/speed.py``.

    python bench/speed.py [--frames 300] [--repeat 3] [--demo 20] [--jitter 60]
                          [--runs runs/bench-speed]

Writes docs/data/speed.json (bench/templates/speed.py makes the tables), with the date, the
CPU and the load average at the start and the end (other programs share the machine, so
the micro benches keep the best of ``--repeat`` runs, the least disturbed one):

- vision ms per frame at 640x400 and 1280x800, prediction window and full image, and the
  vision node's latency (``bench/vision_speed.py``);
- renderer frames/s, physics steps/s, real-time factor of the world and of the bridge node
  in lockstep (``bench/bridge_speed.py``);
- ``vtrack demo`` in lockstep (``--demo`` sim s): its real-time factor (summary.json), and
  the peak memory (VmHWM) of each node process, sampled from /proc by command line;
- ``vtrack demo --realtime`` (``--jitter`` sim s): the period of the controller's 100 Hz
  loop from /vtrack/timing in its bag (p50, p99, max, missed periods), its peak memory,
  and whether it tracked.

The controller core's step per arm is bench/controller_speed.py's (``--data``).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import bridge_speed  # noqa: E402
import vision_speed  # noqa: E402
from demo_run import run_demo, shown  # noqa: E402
from results import Run  # noqa: E402

from sim_bridge.world import ImageOptions  # noqa: E402
from vtrack_ros.analysis.bag import BagError, load  # noqa: E402
from vtrack_ros.analysis.metrics import periods_missed  # noqa: E402
from vtrack_ros.nodes.runtime import use_default_dds_profile  # noqa: E402

PERIOD = 0.01  # s, the controller's 100 Hz loop
GOAL_FPS, GOAL_BRIDGE_RTF = 300.0, 3.0  # fast renderer frames/s, bridge real-time factor


# --- the parts measured by the other benches ---------------------------------------------


def vision(frames: int, node_seconds: float, repeat: int) -> dict[str, Any]:
    trials = [vision_speed.detector_rows(frames) for _ in range(repeat)]
    best = [min(row, key=lambda r: float(r[4])) for row in zip(*trials, strict=True)]
    detector = [
        {"image": size, "diameter_px": float(diam), "search": mode, "median_ms": float(med),
         "p99_ms": float(p99)}
        for size, diam, encoding, mode, med, p99, _ in best
        if encoding == "rgb8"
    ]  # fmt: skip
    inside, trip, sent, got = vision_speed.node_latency(node_seconds, 100.0)
    return {
        "frames": frames, "repeat": repeat, "node_seconds": node_seconds,
        "detector": detector, "goals_ms": vision_speed.GOALS, "images_sent": sent,
        "features_received": got,
        "callback_to_publish_ms": vision_speed.percentiles(inside),
        "publish_to_receipt_ms": vision_speed.percentiles(trip),
    }  # fmt: skip


def bridge(seconds: float, repeat: int) -> dict[str, Any]:
    rtf, timeouts = bridge_speed.bridge_rtf(seconds, False)
    rtf_img, timeouts_img = max(bridge_speed.bridge_rtf(seconds, True) for _ in range(repeat))
    return {
        "seconds": seconds, "repeat": repeat,
        "fast_fps": max(bridge_speed.renderer_fps("fast", 2000) for _ in range(repeat)),
        "fast_noise_fps": bridge_speed.renderer_fps("fast", 1000, ImageOptions(noise_sigma=3.0)),
        "fast_blur_fps": bridge_speed.renderer_fps("fast", 1000, ImageOptions(motion_blur=True)),
        "tiny_fps": bridge_speed.renderer_fps("tiny", 40),
        "physics_steps_per_s": bridge_speed.physics_rate(5000),
        "world_rtf": bridge_speed.world_rtf(seconds),
        "bridge_rtf": rtf, "bridge_timeouts": timeouts,
        "bridge_image_rtf": rtf_img, "bridge_image_timeouts": timeouts_img,
        "goal_fps": GOAL_FPS, "goal_bridge_rtf": GOAL_BRIDGE_RTF,
    }  # fmt: skip


# --- whole demo runs ---------------------------------------------------------------------


def jitter(bag: Path) -> tuple[np.ndarray, int] | None:
    """Periods [ms] of the controller's loop in a recorded run and the periods missed."""
    try:
        timing = load(bag).get("timing")
    except BagError:
        return None
    if timing is None:
        return None
    period = timing.v[:, 1]
    period = period[np.isfinite(period) & (period > 0)]
    return 1e3 * period, periods_missed(period, PERIOD)


def demos(runs: Path, demo_s: float, jitter_s: float) -> dict[str, Any]:
    stamp = time.strftime("%Y%m%d-%H%M%S")
    lock_out, rt_out = runs / f"{stamp}-lockstep", runs / f"{stamp}-realtime"
    lock, lock_mem, lock_status = run_demo(lock_out, ["--duration", f"{demo_s:g}"])
    rt, rt_mem, rt_status = run_demo(rt_out, ["--realtime", "--duration", f"{jitter_s:g}"])
    keep = ("real_time_factor", "run_wall_s", "startup_wall_s", "image_error_rms_px",
            "image_error_max_px", "settle_s", "recording_complete", "diverged")  # fmt: skip
    periods = jitter(rt_out / "bag")
    timer = None
    if periods is not None and len(periods[0]):
        p, missed = periods
        timer = {"periods": len(p), "p50_ms": np.median(p), "p99_ms": np.percentile(p, 99),
                 "max_ms": p.max(), "missed": missed}  # fmt: skip
    return {
        "demo_s": demo_s, "jitter_s": jitter_s,
        "lockstep": {"exit": lock_status, "out": shown(lock_out),
                     "summary": None if lock is None else {k: lock.get(k) for k in keep}},
        "realtime": {"exit": rt_status, "timer": timer,
                     "summary": None if rt is None else {k: rt.get(k) for k in keep}},
        "peak_mib": {n: [lock_mem.get(n), rt_mem.get(n)] for n in sorted({*lock_mem, *rt_mem})},
    }  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--frames", type=int, default=300, help="frames per detector row")
    p.add_argument("--repeat", type=int, default=3, help="runs of each micro bench (best kept)")
    p.add_argument("--bridge", type=float, default=5.0, help="sim s per bridge RTF run")
    p.add_argument("--demo", type=float, default=20.0, help="sim s of the lockstep demo")
    p.add_argument("--jitter", type=float, default=60.0, help="s of the realtime demo")
    p.add_argument("--runs", default=str(ROOT / "runs/bench-speed"), help="demo out dirs")
    args = p.parse_args(argv)
    os.environ.setdefault("ROS_DOMAIN_ID", str(200 + os.getpid() % 30))
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    use_default_dds_profile()
    run_ = Run("speed")
    data: dict[str, Any] = {}
    for name, measure in (
        ("vision", lambda: vision(args.frames, 5.0, args.repeat)),
        ("bridge", lambda: bridge(args.bridge, max(1, args.repeat - 1))),
        ("demos", lambda: demos(Path(args.runs).resolve(), args.demo, args.jitter)),
    ):
        print(f"[{run_.elapsed():5.0f} s] {name} ...", file=sys.stderr, flush=True)
        data[name] = measure()
    run_.write(data)
    return 0


if __name__ == "__main__":
    sys.exit(main())
