"""Accuracy and robustness tables of the ROS-free simulator.

    python bench/accuracy.py [--robot NAME|FILE.yaml] [--jobs 2] [--duration 20]
                             [--part all|matrix|robustness]

``matrix``: `vtrack simulate`'s closed loop over a one-factor-at-a-time matrix around the
reference cell (4 cm, 0.3 Hz circle at 0.45 m; exact parameters; x̂(0) at the true depth;
ideal measurement), for every controller (section ``accuracy``).

``robustness`` (section ``robustness``): a plant that is not the controller's model (per-parameter
errors up to 30 %, Coulomb friction 0.02 N m, 16-bit encoder with the velocity differentiated
from it) over 5 seeds, per seed, and each effect alone; and where the observer matters: x̂(0)
off the ray or at the wrong depth, a target approaching and receding, low λ, paper against
no_observer with the 3-D error |x̂ − x| beside the image error.

On one robot description (default arm3dof; another robot's data get ``_NAME``). Each part
writes its runs to docs/data/accuracy[_NAME].json or robustness[_NAME].json (bench/results.py);
bench/templates/accuracy.py and robustness.py make the tables and check the goals, and
``python bench/render.py`` puts them into docs/results.md. Every run also checks
that φ̂ ends physical (per body: m > 0, pseudo-inertia positive semi-definite); the plant
table gives the Coulomb parameters φ̂ adapted to (the last n of φ̂, core/robot.py).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path

import numpy as np
import pinocchio as pin
from results import Run

from vtrack_ros.closed_loop import run
from vtrack_ros.core.description import load_description
from vtrack_ros.core.gains import CONTROLLER_TYPES
from vtrack_ros.core.trajectories import TrajectorySpec
from vtrack_ros.paths import config_path
from vtrack_ros.sim_config import SimSettings, load_config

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


# a plant that is not the controller's model (5 seeds of parameter errors)
PLANT_ERROR = {"param_error": 0.3, "coulomb": 0.02, "encoder_bits": 16,
               "velocity_source": "differentiated"}  # fmt: skip
PLANT_SEEDS = range(5)
# each effect of PLANT_ERROR alone (seed 0), to see which one costs what
# (plant, settings changes, gain changes); the last: the paper's K3 sgn(s_q) term, which the
# shipped gains leave at 0, on top of the adapted Coulomb parameters
PLANT_ALONE: list[tuple[str, dict, dict]] = [
    ("parameter errors 0.3 only", {"param_error": 0.3}, {}),
    ("Coulomb 0.02 N m only", {"coulomb": 0.02}, {}),
    ("16-bit encoder, differentiated q̇ only", {"encoder_bits": 16,
                                               "velocity_source": "differentiated"}, {}),
    ("all of them, K3 = 0.03 N m", PLANT_ERROR, {"K3": 0.03}),
]  # fmt: skip
ALONE_CONTROLLERS = ("paper", "no_adaptation")
# a target approaching and receding: ±10 cm along the camera's optical axis at q0 at 0.2 Hz
# (0.35-0.55 m depth) with the 4 cm, 0.3 Hz circle across the view (the description's target
# plane); written as a relative CSV at start
APPROACH_HZ, APPROACH_M = 0.2, 0.10
# (cell, settings changes, gain changes): where tracking could depend on x̂
OBSERVER_CELLS: list[tuple[str, dict, dict]] = [
    ("circle, x̂(0) 2 cm off the ray", {"x_hat_offset": 0.02}, {}),
    ("circle, x̂(0) 5 cm off the ray", {"x_hat_offset": 0.05}, {}),
    ("circle, x̂(0) at 0.5× depth", {"depth_scale": 0.5}, {}),
    ("approaching/receding, x̂(0) 5 cm off", {"trajectory": "approach", "x_hat_offset": 0.05}, {}),
    ("approaching/receding, x̂(0) at 0.5× depth", {"trajectory": "approach", "depth_scale": 0.5},
     {}),
    ("circle, λ = 5, x̂(0) 5 cm off", {"x_hat_offset": 0.05}, {"lam": 5.0}),
    ("circle, λ = 5, x̂(0) at 0.5× depth", {"depth_scale": 0.5}, {"lam": 5.0}),
    ("circle, λ = 2, x̂(0) 5 cm off", {"x_hat_offset": 0.05}, {"lam": 2.0}),
    ("circle, λ = 2, x̂(0) at 0.5× depth", {"depth_scale": 0.5}, {"lam": 2.0}),
]  # fmt: skip
OBSERVER_CONTROLLERS = ("paper", "no_observer")


def approach_csv(directory: Path, robot: str, duration: float) -> str:
    """Write the approaching/receding motion (relative t,x,y,z offsets) and return its path."""
    desc = load_description(robot)
    axis = desc.camera_pose()[:3, 2]  # optical axis at q0
    e1, e2 = desc.target_plane[:3], desc.target_plane[3:]
    t = np.arange(0.0, duration + 1.0, 0.01)
    w = 2 * np.pi * 0.3
    offsets = (
        np.outer(APPROACH_M * np.sin(2 * np.pi * APPROACH_HZ * t), axis)
        + np.outer(0.04 * np.cos(w * t), e1)
        + np.outer(0.04 * np.sin(w * t), e2)
    )
    rows = np.column_stack([t, offsets])
    path = directory / "approach.csv"
    np.savetxt(path, rows, delimiter=",", header="t,x,y,z", comments="", fmt="%.6f")
    return str(path)


def phi_physical(phi: np.ndarray, n: int) -> bool:
    """Whether every body of φ̂ (10 per body first) has m > 0 and a positive semi-definite
    pseudo-inertia (which implies a positive semi-definite inertia about the COM)."""
    for b in range(n):
        p = phi[10 * b : 10 * b + 10]
        if not p[0] > 0:
            return False
        J = pin.PseudoInertia.FromDynamicParameters(p).toMatrix()
        if np.linalg.eigvalsh(J).min() < -1e-9 * max(np.abs(J).max(), 1e-12):
            return False
    return True


def one(args: tuple[str, str, dict, dict, str, float, str | None, str]) -> dict:
    cell, factor, changes, gain_changes, controller, duration, config, robot = args
    gains, sim = load_config(config)
    gains = gains.with_values(**gain_changes)
    base = SimSettings(**{**sim, "robot": robot})
    fixed = {"duration": duration, "settle": duration / 2, "controller_type": controller}
    settings = replace(base, **{**fixed, "depth_scale": 1.0, **changes})
    t0 = time.perf_counter()
    res = run(settings, gains)
    n = res.q.shape[1] if len(res.q) else 0
    physical = phi_physical(res.phi_hat[-1], n) if len(res.phi_hat) else None
    coulomb = res.phi_hat[-1, -n:].tolist() if len(res.phi_hat) else None  # last n: Coulomb
    return {"cell": cell, "factor": factor, "controller": controller,
            "wall_s": time.perf_counter() - t0, "phi_physical": physical,
            "coulomb_end": coulomb, **res.summary}  # fmt: skip


def _section(name: str, robot: str) -> str:
    return name if robot == "arm3dof" else f"{name}_{robot}"


def _pool_map(jobs: list, workers: int) -> list[dict]:
    with ProcessPoolExecutor(workers) as pool:
        rows = []
        for i, row in enumerate(pool.map(one, jobs), 1):
            rows.append(row)
            print(f"\r{i}/{len(jobs)} runs", end="", file=sys.stderr, flush=True)
    print(file=sys.stderr)
    return rows


def settings(args: argparse.Namespace) -> dict:
    """What every run of a part shares, for the text rendered from the data."""
    return {"robot": args.robot_name, "duration_s": args.duration, "settle_s": args.duration / 2,
            "jobs": args.jobs, "config": args.config or "config/controller.yaml"}  # fmt: skip


def matrix_part(args: argparse.Namespace) -> None:
    jobs = [
        (c, f, ch, {}, ctrl, args.duration, args.config, args.robot)
        for c, f, ch in CELLS
        for ctrl in CONTROLLER_TYPES
    ]
    run_ = Run(_section("accuracy", args.robot_name), template="accuracy")
    rows = _pool_map(jobs, args.jobs)
    run_.write({**settings(args), "moving": sorted(MOVING), "rows": rows})


def robustness_part(args: argparse.Namespace) -> None:
    run_ = Run(_section("robustness", args.robot_name), template="robustness")
    with tempfile.TemporaryDirectory() as tmp:
        csv = approach_csv(Path(tmp), args.robot, args.duration)
        approach = TrajectorySpec(kind=csv, relative=True)
        plant_jobs = [
            ("all of them", "plant", {**PLANT_ERROR, "seed": seed}, {}, ctrl, args.duration,
             args.config, args.robot)
            for seed in PLANT_SEEDS
            for ctrl in CONTROLLER_TYPES
        ] + [
            (name, "plant", ch, g, ctrl, args.duration, args.config, args.robot)
            for name, ch, g in PLANT_ALONE
            for ctrl in ALONE_CONTROLLERS
        ]  # fmt: skip
        obs_jobs = [
            (c, "observer",
             {**ch, **({"trajectory": approach} if ch.get("trajectory") == "approach" else {})},
             g, ctrl, args.duration, args.config, args.robot)
            for c, ch, g in OBSERVER_CELLS
            for ctrl in OBSERVER_CONTROLLERS
        ]  # fmt: skip
        rows = _pool_map(plant_jobs + obs_jobs, args.jobs)
    plant_error = {k: v for k, v in PLANT_ERROR.items()}
    run_.write({**settings(args), "plant_error": plant_error,
                "approach": {"amplitude_m": APPROACH_M, "frequency_hz": APPROACH_HZ},
                "plant": rows[: len(plant_jobs)], "observer": rows[len(plant_jobs) :]})  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--robot", default="arm3dof", help="NAME (config/robots/) or FILE.yaml")
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--duration", type=float, default=20.0)
    p.add_argument("--part", choices=("all", "matrix", "robustness"), default="all")
    p.add_argument("--config", default=None, help="YAML (default: config/controller.yaml)")
    args = p.parse_args(argv)
    args.robot_name = load_description(args.robot).name
    if args.part in ("all", "matrix"):
        matrix_part(args)
    if args.part in ("all", "robustness"):
        robustness_part(args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
