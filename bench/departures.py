"""What each departure of the package from the paper as printed does.

    python bench/departures.py [--robot arm3dof [ur5 ...]] [--jobs 2] [--duration 20]

ROS-free (:func:`vtrack_ros.closed_loop.run`), the 4 cm, 0.3 Hz circle. Rows: the package's
default (config/controller.yaml); the paper as printed (config/paper_as_printed.yaml); each
departure switched back to its printed form *alone* on top of the default; and all of them
at once. Columns: exact parameters; φ̂(0) = 0.5 × the true parameters (``--param-scale 0.5``);
0.5 px image noise + one frame of latency. Each cell: RMS and max of |Δy| over the second
half of the run, or the time it diverged.

Writes docs/data/departures.json (every robot given); bench/templates/departures.py makes the
full tables of docs/results.md and departures_readme.py the README's compact one (the first
robot, default → printed per column).

One departure has no setting in `vtrack simulate`: the armature and the viscous friction in
the controller's model. Its row builds the controller with those entries of φ̂(0) set to 0
(see :func:`inertial_only`), by handing :func:`~vtrack_ros.closed_loop.run` a controller
factory for the length of that run.
"""

from __future__ import annotations

import argparse
import hashlib
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field, replace
from pathlib import Path
from unittest import mock

import numpy as np
from results import Run

from vtrack_ros import closed_loop
from vtrack_ros.analysis.metrics import DIVERGE_END_PX
from vtrack_ros.closed_loop import DIVERGED_PX, run
from vtrack_ros.core.baselines import make_controller
from vtrack_ros.core.controller import TrackingController
from vtrack_ros.core.description import load_description
from vtrack_ros.paths import config_path
from vtrack_ros.sim_config import SimSettings, load_config

PRINTED = str(config_path("paper_as_printed.yaml"))
ROOT = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class Departure:
    """One row: what the paper prints, what the package does, and how to switch it back."""

    name: str
    printed: str  # what the paper prints (README column)
    package: str  # what the package does instead (README column)
    settings: dict = field(default_factory=dict)  # SimSettings changes
    gains: dict = field(default_factory=dict)  # Gains changes
    config: str | None = None  # a YAML instead of config/controller.yaml
    inertial_only: bool = False  # φ̂(0) without armature and friction


X_HAT_OFF = {"x_hat_offset": 0.02, "depth_scale": 1.5}
OTHERS_OFF = {
    "null_gain": 0.0, "anti_windup": False, "physical_projection": False, "phi_bound": 0.0,
    "prediction": 0.0, "coulomb_scale": 0.0,
}  # fmt: skip
DEFAULT = Departure("package default", "", "config/controller.yaml")
PRINTED_ROW = Departure(
    "paper as printed (ẏ, K3 sgn, D̂⁺)",
    "the first three rows at once",
    "config/paper_as_printed.yaml",
    config=PRINTED,
)
DEPARTURES: list[Departure] = [
    Departure(
        "ẏ from the features",
        "ẏ measured (differentiated from the image); then q̇_r (16) depends on q̇ through Ḃ",
        "ẏ = Ĵ q̇ + w (`ego_motion`): q̇_r = −ẑ D̂⁺(λΔy + w), independent of q̇",
        {"rate_estimator": "polyfit", "rate_window": 0.05},
    ),
    Departure(
        "K3 sgn(s_q)",
        "K3 sgn(s_q), K3 above the residual of q̈_r (0.02 N m)",
        "K3 = 0 (boundary layer 0.05 rad/s if used)",
        gains={"K3": 0.02, "boundary": 0.0},
    ),
    Departure(
        "undamped D̂⁺",
        "D̂⁺ = D̂ᵀ(D̂D̂ᵀ)⁻¹",
        "damped, μ = 1 px m/rad (`pinv_damping`)",
        gains={"pinv_damping": 1e-6},
    ),
    Departure(
        "x̂(0) off the ray",
        "x̂(0) any point (here 2 cm off the first ray, at `nominal_depth`)",
        "x̂(0) on the first measured ray at `nominal_depth` (ξ(0) = 0)",
        {"x_hat_offset": 0.02},
    ),
    Departure(
        "x̂(0) at 1.5× depth",
        "x̂(0) any point (here on the first ray at 1.5× the true depth)",
        "x̂(0) at `nominal_depth` 0.45 m (the true depth here)",
        {"depth_scale": 1.5},
    ),
    Departure(
        "no armature, no friction",
        "φ: 10 inertial parameters per link",
        "φ also holds the motors' armature, viscous and Coulomb friction (from the URDF)",
        gains={"coulomb_scale": 0.0},  # with φ̂(0) = 0 there, no Coulomb parameter adapts
        inertial_only=True,
    ),
    Departure(
        "no posture term",
        "q̇_r (16) only",
        "posture in the null space of D̂ (`null_gain` 2)",
        gains={"null_gain": 0.0},
    ),
    Departure(
        "no anti-windup",
        "(33) always",
        "no adaptation while τ saturates (`anti_windup`)",
        gains={"anti_windup": False},
    ),
    Departure(
        "no physical projection",
        "(33) free: a mass may go negative, an inertia indefinite",
        "φ̂ projected onto physically consistent bodies in the K5 metric (`physical_projection`)",
        gains={"physical_projection": False},
    ),
    Departure(
        "no φ̂ bound",
        "(33) unbounded",
        "|φ̂ − φ̂(0)| ≤ 10 scaleᵢ (`phi_bound`)",
        gains={"phi_bound": 0.0},
    ),
    Departure(
        "no ÿ bound",
        "ÿ as estimated",
        "|ÿ| ≤ 5000 px/s² (`max_image_accel`)",
        {"max_image_accel": 0.0},
    ),
]  # prediction: 0 in the shipped config; its effect under delay is bench/timing.py's
ALL_ROW = Departure(
    "everything as printed", "all rows above", "config/controller.yaml",
    {**X_HAT_OFF, "max_image_accel": 0.0}, OTHERS_OFF, PRINTED, inertial_only=True,
)  # fmt: skip
ROWS = [DEFAULT, PRINTED_ROW, *DEPARTURES, ALL_ROW]
COLUMNS: list[tuple[str, dict]] = [
    ("exact parameters", {}),
    ("0.5× parameters", {"param_scale": 0.5}),
    ("0.5 px noise + 1 frame latency", {"noise_px": 0.5, "latency_steps": 1}),
]


def inertial_only(names: list[str]):
    """A controller factory (as :func:`~vtrack_ros.core.baselines.make_controller`) for
    :func:`closed_loop.run` whose φ̂(0) keeps only the 10 inertial parameters per link of the
    φ̂(0) run gives it (armature, friction and whatever else the model adds after them set to
    0). Those entries still adapt by (33), from the
    floor of their kind (:func:`~vtrack_ros.core.adaptation.parameter_scales`)."""
    keep = np.array([not n.endswith((".armature", ".friction", ".coulomb")) for n in names])

    def make(robot, camera, gains, options=None, phi0=None, **kw) -> TrackingController:
        phi0 = robot.phi if phi0 is None else np.asarray(phi0, dtype=float)
        return make_controller(robot, camera, gains, options, phi0=phi0 * keep, **kw)

    return make


def code_fingerprint() -> str:
    """A hash of the code and configs the runs use as they are on disk (vtrack_ros/ without
    the ROS nodes, config/), to tell whether someone changed them while the bench ran (a
    commit alone changes nothing)."""
    digest = hashlib.sha256()
    code = [p for p in ROOT.glob("vtrack_ros/**/*.py") if "nodes" not in p.parts]
    for path in sorted([*code, *ROOT.glob("config/**/*.yaml")]):
        digest.update(str(path.relative_to(ROOT)).encode() + path.read_bytes())
    return digest.hexdigest()


def prediction(config: str | None) -> float:
    """The ``prediction`` [s] a config gives."""
    return load_config(config)[0].prediction


def one(job: tuple[str, Departure, str, dict, float]) -> dict:
    """One run: robot, row, column name, column settings, duration → its summary."""
    robot, row, column, col_settings, duration = job
    gains, sim = load_config(row.config)
    gains = gains.with_values(**row.gains)
    base = SimSettings(**{**sim, "robot": robot})
    settings = replace(
        base, duration=duration, settle=duration / 2, **{**col_settings, **row.settings}
    )
    t0 = time.perf_counter()
    if row.inertial_only:
        names = load_description(robot).robot_model().phi_names
        with mock.patch.object(closed_loop, "make_controller", inertial_only(names)):
            res = run(settings, gains)
    else:
        res = run(settings, gains)
    return {"robot": robot, "row": row.name, "column": column,
            "wall_s": time.perf_counter() - t0, "prediction_s": gains.prediction,
            "peak_px": float(np.linalg.norm(res.dy, axis=1).max()) if len(res.dy) else None,
            "end_s": float(res.t[-1]) if len(res.t) else 0.0,
            **res.summary}  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--robot", nargs="+", default=["arm3dof"], help="robot descriptions")
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--duration", type=float, default=20.0)
    args = p.parse_args(argv)
    run_, code = Run("departures"), code_fingerprint()
    jobs = [
        (rb, row, c, ch, args.duration) for rb in args.robot for row in ROWS for c, ch in COLUMNS
    ]
    runs = []
    with ProcessPoolExecutor(args.jobs) as pool:
        for i, r in enumerate(pool.map(one, jobs), 1):
            runs.append(r)
            print(f"\r{i}/{len(jobs)} runs", end="", file=sys.stderr, flush=True)
    print(file=sys.stderr)
    kinds = {DEFAULT.name: "default", PRINTED_ROW.name: "printed", ALL_ROW.name: "all"}
    run_.write({
        "robots": [load_description(rb).name for rb in args.robot],
        "duration_s": args.duration, "settle_s": args.duration / 2, "jobs": args.jobs,
        "code_changed_during_run": code_fingerprint() != code,
        "diverge_end_px": DIVERGE_END_PX,
        "stop_px": DIVERGED_PX,
        "prediction_s": {"config/controller.yaml": prediction(None),
                         "config/paper_as_printed.yaml": prediction(PRINTED)},
        "rows": [{"name": r.name, "printed": r.printed, "package": r.package,
                  "kind": kinds.get(r.name, "departure")} for r in ROWS],
        "columns": [c for c, _ in COLUMNS],
        "runs": runs,
    })  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
