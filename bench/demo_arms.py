"""Every serial arm of example-robot-data through the whole ROS 2 stack, against the ROS-free
loop over the same window.

    python bench/demo_arms.py [--arms all|ur3,ur5,...] [--duration 20] [--runs runs/bench-arms]

For each named arm (the config/robots/ descriptions on example-robot-data's URDFs, as
installed: bench/any_arm.py's list), runs ``vtrack demo --robot NAME`` in lockstep (PyBullet
bridge, rendered camera, vision, controller and recorder as processes) and ``vtrack simulate
--robot NAME`` with the same duration, settle time (half the run), config/controller.yaml and
the default circle, exact parameters; the RMS image error after settling of both, and whether
the demo is within ``--within`` of the simulation. Writes docs/data/demo_arms.json
(bench/templates/demo_arms.py words it).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from any_arm import named_arms  # noqa: E402
from demo_run import run_demo, shown  # noqa: E402
from results import Run  # noqa: E402
from ros_vs_sim import simulate  # noqa: E402

KEEP = ("image_error_rms_px", "image_error_max_px", "diverged", "recording_complete",
        "real_time_factor", "lost")  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--arms", default="all", help="all or a comma-separated list")
    p.add_argument("--duration", type=float, default=20.0, help="sim s per run")
    p.add_argument("--within", type=float, default=0.10, help="allowed |ROS − sim| / sim")
    p.add_argument("--runs", default=str(ROOT / "runs/bench-arms"), help="run directories")
    args = p.parse_args(argv)
    arms = named_arms() if args.arms == "all" else args.arms.split(",")
    runs = Path(args.runs)
    run_ = Run("demo_arms")
    rows = []
    for arm in arms:
        print(f"{arm} ...", file=sys.stderr, flush=True)
        options = ["--robot", arm, "--duration", f"{args.duration:g}",
                   "--settle", f"{args.duration / 2:g}"]  # fmt: skip
        ros, _, status = run_demo(runs / f"{arm}-ros", options)
        sim = simulate(runs / f"{arm}-sim", "paper", "circle", args.duration, arm)
        rows.append({
            "arm": arm, "ros_exit": status,
            "ros": None if ros is None else {k: ros.get(k) for k in KEEP},
            "sim": {k: sim.get(k) for k in KEEP},
        })  # fmt: skip
    run_.write({"duration_s": args.duration, "settle_s": args.duration / 2,
                "within": args.within, "runs_dir": shown(runs), "rows": rows})  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
