"""The full ROS stack against the ROS-free simulator on the same runs.

    python bench/ros_vs_sim.py [--robot NAME|FILE.yaml] [--duration 20] [--out docs/results.md]
                               [--runs runs/bench-ros]

For the paper's controller and kinematic IBVS on the 0.3 Hz circle and the figure-eight,
runs ``vtrack demo`` (lockstep: PyBullet bridge, rendered camera, vision, controller and
recorder as processes) and ``vtrack simulate`` (the same core in one loop, ideal
projection, midpoint (RK2) plant at 1 kHz) with the same duration, settle time (half the run), gains
(config/controller.yaml) and target motion, and prints the RMS and max image error after
settling of both and their difference; writes the table between the ``ros_vs_sim`` markers
(``ros_vs_sim_NAME`` for a robot other than the default arm3dof).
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
from results import load_average, machine, write_section  # noqa: E402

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


def num(x: float | None, digits: int = 3) -> str:
    return "—" if x is None else f"{x:.{digits}f}"


def diff(a: float | None, b: float | None) -> str:
    return "—" if a is None or b is None else f"{a - b:+.3f}"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--robot", default="arm3dof", help="NAME (config/robots/) or FILE.yaml")
    p.add_argument("--duration", type=float, default=20.0, help="sim s per run")
    p.add_argument("--out", default=str(ROOT / "docs/results.md"))
    p.add_argument("--runs", default=str(ROOT / "runs/bench-ros"), help="run directories")
    args = p.parse_args(argv)
    runs = Path(args.runs).resolve() / time.strftime("%Y%m%d-%H%M%S")
    t0, load0 = time.perf_counter(), load_average()
    rows, worst = [], 0.0
    for controller, trajectory in CASES:
        name = f"{controller}-{trajectory}"
        print(f"[{time.perf_counter() - t0:4.0f} s] {name} ...", file=sys.stderr, flush=True)
        timing = ["--duration", f"{args.duration:g}", "--settle", f"{args.duration / 2:g}"]
        options = ["--robot", args.robot, "--controller", controller, "--trajectory", trajectory]
        options += timing
        ros, _, status = run_demo(runs / f"{name}-ros", options)
        sim = simulate(runs / f"{name}-sim", controller, trajectory, args.duration, args.robot)
        ros = ros or {}
        r_rms, r_max = ros.get("image_error_rms_px"), ros.get("image_error_max_px")
        s_rms, s_max = sim["image_error_rms_px"], sim["image_error_max_px"]
        if r_rms is not None and s_rms:
            worst = max(worst, abs(r_rms - s_rms) / s_rms)
        rows.append(
            f"| {controller} | {trajectory} | {num(r_rms)} | {num(r_max, 2)} | {num(s_rms)} | "
            f"{num(s_max, 2)} | {diff(r_rms, s_rms)} | {diff(r_max, s_max)} | "
            f"{'yes' if ros.get('diverged') else 'no' if ros else f'no result (exit {status})'}"
            f" / {'yes' if sim['diverged'] else 'no'} | {ros.get('recording_complete', '—')} | "
            f"{num(ros.get('real_time_factor'), 2)} |"
        )
    wall = time.perf_counter() - t0
    robot = load_description(args.robot).name
    text = "\n".join([
        f"## ROS stack vs ROS-free simulator ({robot})",
        "",
        f"{machine()}; `python bench/ros_vs_sim.py --robot {robot}` took {wall:.0f} s wall; "
        f"load average (1/5/15 min) {load0} at the start, {load_average()} at the end. Each run "
        f"{args.duration:g} s, errors over t ≥ {args.duration / 2:g} s. ROS: `vtrack demo` in "
        "lockstep (PyBullet arm, rendered 640x400 camera, vision node, controller node); "
        "ROS-free: `vtrack simulate` (ideal projection, midpoint plant at 1 kHz); same gains "
        f"(config/controller.yaml) and target motion. Runs in `{shown(runs)}`.",
        "",
        "| controller | target | ROS RMS px | ROS max px | ROS-free RMS px | ROS-free max px "
        "| Δ RMS px | Δ max px | diverged ROS / ROS-free | ROS bag complete "
        "| ROS real-time factor (lockstep, start-up excluded) |",
        "|" + "---|" * 11,
        *rows,
        "",
        f"Largest relative RMS difference: {100 * worst:.0f} % (Δ = ROS − ROS-free; "
        "goal: within 10 %).",
    ])  # fmt: skip
    print(text)
    write_section(Path(args.out), "ros_vs_sim" + ("" if robot == "arm3dof" else f"_{robot}"), text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
