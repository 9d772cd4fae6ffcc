"""The full ROS stack against the ROS-free simulator on the same runs.

    python bench/ros_vs_sim.py [--robot NAME|FILE.yaml] [--duration 20] [--runs runs/bench-ros]

For the paper's controller and kinematic IBVS on the 0.3 Hz circle and the figure-eight,
runs ``vtrack demo`` (lockstep: PyBullet bridge, rendered camera, vision, controller and
recorder as processes) and ``vtrack simulate`` (the same core in one loop, ideal
projection, midpoint (RK2) plant at 1 kHz) with the same duration, settle time (half the run), gains
(config/controller.yaml) and target motion, and writes the RMS and max image error after
settling of both to docs/data/ros_vs_sim.json (``ros_vs_sim_NAME.json`` for a robot other
than the default arm3dof; bench/templates/ros_vs_sim.py makes the table).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from demo_run import run_demo, shown  # noqa: E402
from results import Run  # noqa: E402

from vtrack_ros.core.description import load_description  # noqa: E402

CASES = [(c, t) for c in ("paper", "kinematic_ibvs") for t in ("circle", "figure8")]


def simulate(
    out: Path, controller: str, trajectory: str, duration: float, robot: str
) -> dict[str, Any]:
    """summary.json of ``vtrack simulate`` with the demo's settings."""
    cmd = [sys.executable, "-m", "vtrack_ros.cli", "simulate", "--robot", robot,
           "--controller", controller,
           "--trajectory", trajectory, "--duration", f"{duration:g}",
           "--settle", f"{duration / 2:g}", "--out", str(out)]  # fmt: skip
    subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)
    return json.loads((out / "summary.json").read_text())


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--robot", default="arm3dof", help="NAME (config/robots/) or FILE.yaml")
    p.add_argument("--duration", type=float, default=20.0, help="sim s per run")
    p.add_argument("--runs", default=str(ROOT / "runs/bench-ros"), help="run directories")
    args = p.parse_args(argv)
    runs = Path(args.runs).resolve() / time.strftime("%Y%m%d-%H%M%S")
    robot = load_description(args.robot).name
    run_ = Run("ros_vs_sim" + ("" if robot == "arm3dof" else f"_{robot}"), template="ros_vs_sim")
    keep = ("image_error_rms_px", "image_error_max_px", "diverged", "recording_complete",
            "real_time_factor")  # fmt: skip
    rows = []
    for controller, trajectory in CASES:
        name = f"{controller}-{trajectory}"
        print(f"{name} ...", file=sys.stderr, flush=True)
        timing = ["--duration", f"{args.duration:g}", "--settle", f"{args.duration / 2:g}"]
        options = ["--robot", args.robot, "--controller", controller, "--trajectory", trajectory]
        options += timing
        ros, _, status = run_demo(runs / f"{name}-ros", options)
        sim = simulate(runs / f"{name}-sim", controller, trajectory, args.duration, args.robot)
        rows.append({
            "controller": controller, "trajectory": trajectory, "ros_exit": status,
            "ros": None if ros is None else {k: ros.get(k) for k in keep},
            "sim": {k: sim.get(k) for k in keep},
        })  # fmt: skip
    run_.write({"robot": robot, "duration_s": args.duration, "settle_s": args.duration / 2,
                "runs_dir": shown(runs), "rows": rows})  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
