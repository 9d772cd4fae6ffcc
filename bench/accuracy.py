"""Accuracy and robustness tables of the ROS-free simulator.

    python bench/accuracy.py [--robot NAME|FILE.yaml] [--jobs 2] [--duration 20]
                             [--part all|matrix|robustness] [--out docs/results.md]

``matrix``: `vtrack simulate`'s closed loop over a one-factor-at-a-time matrix around the
reference cell (4 cm, 0.3 Hz circle at 0.45 m; exact parameters; x̂(0) at the true depth;
ideal measurement), for every controller (section ``accuracy``).

``robustness`` (section ``robustness``): a plant that is not the controller's model (per-parameter
errors up to 30 %, Coulomb friction 0.02 N m, 16-bit encoder with the velocity differentiated
from it) over 5 seeds, per seed, and each effect alone; and where the observer matters: x̂(0)
off the ray or at the wrong depth, a target approaching and receding, low λ, paper against
no_observer with the 3-D error |x̂ − x| beside the image error.

On one robot description (default arm3dof; another robot's sections get ``_NAME``). Each part
prints its table and writes it into the results file between markers, with the date, the
machine's CPU and the commit it ran on, and checks the goals. Every run also checks
that φ̂ ends physical (per body: m > 0, pseudo-inertia positive semi-definite); the plant
table gives the Coulomb parameters φ̂ adapted to (the last n of φ̂, core/robot.py).
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path

import numpy as np
import pinocchio as pin
from provenance import code_version
from results import load_average, machine, write_section

from vtrack_ros.core.description import load_description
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
OBSERVER_MATTERS = 1.2  # no_observer's RMS this × paper's (and 0.05 px more) counts as worse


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
        value = by[(cell, ctrl)]["image_error_rms_px"]
        return math.inf if value is None else value  # None: diverged before the settle time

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
    half = rms("params 0.5x", "paper")
    out.append(
        f"- circle ≤ 1 px RMS with exact parameters: {'met' if ref <= 1 else 'NOT met'} "
        f"({ref:.3f} px); ≤ 2 px with 0.5× parameters: {'met' if half <= 2 else 'NOT met'} "
        f"({half:.3f} px)"
    )
    gain = rms("params 0.5x", "no_adaptation") / max(half, 1e-9)
    out.append(
        f"- 0.5× parameters: paper ≥ 10× below no_adaptation: "
        f"{'met' if gain >= 10 else 'NOT met'} ({gain:.0f}×)"
    )
    beyond = [f"{r['cell']} ({r['controller']})" for r in rows if r["joint_limit_excess_rad"]]
    out.append(
        "- no joint beyond its URDF limits in any run: "
        + ("met" if not beyond else "NOT met: " + ", ".join(beyond))
    )
    return out


def _mm(x: float | None) -> str:
    return "—" if x is None else f"{x * 1000:.1f}"


def plant_table(rows: list[dict]) -> str:
    head = (
        "| plant | seed | controller | RMS px | max px | torque peak N m | diverged | φ̂ physical "
        "| φ̂ Coulomb at the end N m |"
    )
    lines = [head, "|" + "---|" * 9]
    for r in rows:
        c = r["coulomb_end"]
        lines.append(
            f"| {r['cell']} | {r['seed']} | {r['controller']} | "
            f"{fmt(r['image_error_rms_px'], 3)} | {fmt(r['image_error_max_px'])} | "
            f"{fmt(r['torque_peak_nm'])} | "
            f"{'**yes**' if r['diverged'] else 'no'} | {_yes(r['phi_physical'])} | "
            f"{'—' if c is None else ', '.join(f'{v:.4f}' for v in c)} |"
        )
    return "\n".join(lines)


def observer_table(rows: list[dict]) -> str:
    head = ("| cell | controller | RMS px | max px | |x̂ − x| start mm | |x̂ − x| RMS mm | "
            "|x̂ − x| end mm | < 5 mm from s | diverged |")  # fmt: skip
    lines = [head, "|" + "---|" * 9]
    for r in rows:
        conv = r["x_hat_converged_s"]
        lines.append(
            f"| {r['cell']} | {r['controller']} | {fmt(r['image_error_rms_px'], 3)} | "
            f"{fmt(r['image_error_max_px'])} | {_mm(r['x_hat_error_initial_m'])} | "
            f"{_mm(r['x_hat_error_rms_m'])} | {_mm(r['x_hat_error_final_m'])} | "
            f"{'never' if conv is None else f'{conv:.2f}'} | "
            f"{'**yes**' if r['diverged'] else 'no'} |"
        )
    return "\n".join(lines)


def _yes(flag: bool | None) -> str:
    return "—" if flag is None else ("yes" if flag else "**no**")


def _rms(r: dict) -> float:
    v = r["image_error_rms_px"]
    return np.inf if r["diverged"] or v is None else v


def robustness_goals(plant: list[dict], observer: list[dict]) -> list[str]:
    out = []
    by = {(r["seed"], r["controller"]): r for r in plant if r["cell"] == "all of them"}
    paper = [_rms(by[(s, "paper")]) for s in PLANT_SEEDS]
    ratio = [
        _rms(by[(s, "no_adaptation")]) / max(_rms(by[(s, "paper")]), 1e-9) for s in PLANT_SEEDS
    ]
    ok = max(paper) <= 2.0 and min(ratio) >= 5.0
    out.append(
        f"- parameter errors 0.3 + Coulomb 0.02 N m + 16-bit differentiated velocity, 0.3 Hz "
        f"circle, every seed: paper ≤ 2 px RMS and ≥ 5× better than no_adaptation: "
        f"{'met' if ok else 'NOT met'} (paper {max(paper):.3g} px worst, ratio "
        f"{min(ratio):.1f}× smallest)"
    )
    five = [r for r in observer if r["cell"] == "circle, x̂(0) 5 cm off the ray"]
    p5 = next(r for r in five if r["controller"] == "paper")
    conv = p5["x_hat_converged_s"]
    out.append(
        "- x̂(0) 5 cm off the ray: paper converges and |x̂ − x| falls below 5 mm: "
        + ("met" if conv is not None and not p5["diverged"] else "NOT met")
        + (f" (at t = {conv:.2f} s, {_mm(p5['x_hat_error_final_m'])} mm at the end)"
           if conv is not None else "")
    )  # fmt: skip
    cells = {r["cell"]: {} for r in observer}
    for r in observer:
        cells[r["cell"]][r["controller"]] = r
    worse = [
        f"{c} ({fmt(_rms(v['no_observer']), 3)} vs {fmt(_rms(v['paper']), 3)} px)"
        for c, v in cells.items()
        if _rms(v["no_observer"]) > OBSERVER_MATTERS * _rms(v["paper"])
        and _rms(v["no_observer"]) > _rms(v["paper"]) + 0.05
    ]
    out.append(
        f"- cells where no_observer tracks worse than paper (RMS > {OBSERVER_MATTERS:g}× and "
        f"+0.05 px): " + ("; ".join(worse) if worse else "none of these; the image error does "
                          "not depend on x̂ here, only the 3-D estimate does")
    )  # fmt: skip
    bad = [f"{r['cell']} ({r['controller']}, seed {r['seed']})"
           for r in plant + observer if r["phi_physical"] is False]  # fmt: skip
    out.append(
        f"- φ̂ physical at the end of every run ({len(plant) + len(observer)} runs): "
        + ("yes" if not bad else f"NOT in {len(bad)}, e.g. " + "; ".join(bad[:3]))
    )
    return out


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


def header(title: str, args: argparse.Namespace, wall: float, load0: str, version: str) -> str:
    return (
        f"{machine()}, {version}; {args.jobs} processes, {wall:.0f} s wall, load average "
        f"(1/5/15 min) {load0} at the start, {load_average()} at the end. "
        f"`python bench/accuracy.py --robot {args.robot_name} --part {title}`: each run "
        f"{args.duration:g} s at 100 Hz control, 1 kHz plant; errors over t ≥ "
        f"{args.duration / 2:g} s."
    )


def matrix_part(args: argparse.Namespace, version: str) -> str:
    jobs = [
        (c, f, ch, {}, ctrl, args.duration, args.config, args.robot)
        for c, f, ch in CELLS
        for ctrl in CONTROLLER_TYPES
    ]
    t0, load0 = time.perf_counter(), load_average()
    rows = _pool_map(jobs, args.jobs)
    text = "\n".join([
        f"## Accuracy and robustness (ROS-free simulator, {args.robot_name})",
        "",
        header("matrix", args, time.perf_counter() - t0, load0, version)
        + " One factor changed at a time from the reference cell (4 cm, 0.3 Hz circle at "
        "0.45 m, exact parameters, x̂(0) on the first ray at the true depth, ideal "
        "measurement). Gains: config/controller.yaml for every controller (kinematic IBVS "
        "uses λ and ibvs_kv).",
        "",
        table(rows),
        "",
        "Goals:",
        *goals(rows),
        "- φ̂ physical at the end of every run: "
        + ("yes" if all(r["phi_physical"] is not False for r in rows) else "NOT in every run"),
    ])  # fmt: skip
    write_section(Path(args.out), _section("accuracy", args.robot_name), text)
    return text


def robustness_part(args: argparse.Namespace, version: str) -> str:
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
        t0, load0 = time.perf_counter(), load_average()
        rows = _pool_map(plant_jobs + obs_jobs, args.jobs)
    plant, observer = rows[: len(plant_jobs)], rows[len(plant_jobs) :]
    text = "\n".join([
        "## A plant that is not the controller's model, and where the observer matters "
        f"({args.robot_name})",
        "",
        header("robustness", args, time.perf_counter() - t0, load0, version),
        "",
        "### Plant ≠ model",
        "",
        "The 0.3 Hz circle with a plant whose every dynamic parameter (mass, COM, principal "
        "second moments and axes per body, armature, viscous friction) is off by an "
        "independent random factor in [0.7, 1.3] (seeded, physically consistent), Coulomb "
        "friction 0.02 N m on every joint, a 16-bit-per-revolution encoder and the joint "
        "velocity differentiated from it over the 10 ms period (`vtrack simulate --param-error "
        "0.3 --coulomb 0.02 --encoder-bits 16 --velocity-source differentiated --seed N`). The "
        "controller's model is the URDF's, whose Coulomb friction is 0: φ̂ holds a Coulomb "
        "parameter per joint (regressor column sat(q̇_r/ε), ε = 0.02 rad/s, an addition to the "
        "paper's φ, adapting from 0 with the scale floor `coulomb_scale` 0.05 N m; last "
        "column: what it adapted to, against the plant's 0.02 N m; the plant's "
        "dry friction is a stick–slip model, not the smooth sign). Below them each effect "
        "alone (seed 0), and all of them with the paper's K3 sgn(s_q) term switched on "
        "(K3 = 0.03 N m, boundary layer as shipped).",
        "",
        plant_table(plant),
        "",
        "### Where the observer matters",
        "",
        "paper against no_observer (x̂ frozen at x̂(0)). `x̂(0) M cm off`: on the first "
        "measured ray at the true depth, then moved M cm perpendicular to it "
        "(`--x-hat-offset`); `0.5× depth`: on the ray at half the true depth. "
        f"Approaching/receding: ±{APPROACH_M * 100:g} cm along the optical axis at "
        f"{APPROACH_HZ:g} Hz (depth 0.35–0.55 m) with the 4 cm, 0.3 Hz circle across the "
        "view. |x̂ − x| compares x̂ after each step with the target at the time it estimates "
        "(RMS over the same t as the image error); '< 5 mm from' is the time after which it "
        "stays below 5 mm. The observer (30)-(32) drives ξ = B[x̂; 1] to 0, i.e. x̂ onto the "
        "measured ray: it corrects an error across the ray, not one along it (the depth), "
        "unless the camera's motion makes the depth observable.",
        "",
        observer_table(observer),
        "",
        "Goals:",
        *robustness_goals(plant, observer),
    ])  # fmt: skip
    write_section(Path(args.out), _section("robustness", args.robot_name), text)
    return text


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--robot", default="arm3dof", help="NAME (config/robots/) or FILE.yaml")
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--duration", type=float, default=20.0)
    p.add_argument("--part", choices=("all", "matrix", "robustness"), default="all")
    p.add_argument("--config", default=None, help="YAML (default: config/controller.yaml)")
    p.add_argument("--out", default="docs/results.md")
    args = p.parse_args(argv)
    args.robot_name = load_description(args.robot).name
    version = code_version()
    if args.part in ("all", "matrix"):
        print(matrix_part(args, version))
    if args.part in ("all", "robustness"):
        print(robustness_part(args, version))
    return 0


if __name__ == "__main__":
    sys.exit(main())
