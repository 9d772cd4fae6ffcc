"""`vtrack simulate`: the closed loop without ROS (pinocchio plant, controller at 100 Hz).

The plant integrates the URDF's true dynamics at 1 kHz; the controller runs every control
period with zero-order hold, seeing an ideal pinhole measurement of the target with optional
noise, quantisation and latency; ẏ, ÿ come from the same rate estimator the ROS node uses.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from vtrack_ros.analysis.metrics import summarize
from vtrack_ros.core.camera import Camera
from vtrack_ros.core.controller import TrackingController, initial_x_hat
from vtrack_ros.core.estimators import FeatureRates
from vtrack_ros.core.gains import CONTROLLER_TYPES, ControllerOptions, Gains
from vtrack_ros.core.plant import Plant, add_payload
from vtrack_ros.core.robot import RobotModel
from vtrack_ros.core.trajectories import TrajectorySpec, make_trajectory
from vtrack_ros.paths import config_path

DIVERGED_PX = 2000.0  # |Δy| beyond this (or a target behind the camera) ends a run as diverged


@dataclass(frozen=True)
class SimSettings:
    """Everything about a run except the gains."""

    duration: float = 20.0
    control_period: float = 0.01
    physics_period: float = 0.001
    q0: tuple[float, ...] = (0.05, 0.0, 0.0)
    trajectory: TrajectorySpec = field(default_factory=TrajectorySpec)
    controller_type: str = "paper"
    param_scale: float = 1.0  # every dynamic parameter of the controller's model × this
    depth_scale: float | None = None  # initial x̂ on the first ray at this × the true depth
    payload_kg: float = 0.0  # unknown mass at the camera (plant only)
    noise_px: float = 0.0
    quantization_px: float = 0.0
    latency_steps: int = 0
    rate_estimator: str = "ego_motion"  # or "polyfit"
    rate_window: float = 0.1
    rate_degree: int = 2
    max_image_accel: float = 5000.0
    seed: int = 0
    settle: float = 10.0
    urdf: str = ""  # default: config/arm3dof.urdf
    frame: str = "camera_optical_frame"


@dataclass
class SimResult:
    """Time series of a run (N samples, one per control period) and its summary."""

    t: np.ndarray  # (N,) [s]
    dy: np.ndarray  # (N, 2) [px]
    x_hat: np.ndarray  # (N, 3) [m]
    x_true: np.ndarray  # (N, 3) [m]
    phi_hat: np.ndarray  # (N, n_phi)
    tau: np.ndarray  # (N, n) [N m]
    q: np.ndarray  # (N, n) [rad]
    summary: dict[str, Any]

    def save(self, out: Path) -> None:
        out.mkdir(parents=True, exist_ok=True)
        (out / "summary.json").write_text(json.dumps(self.summary, indent=2) + "\n")
        arrays = {k: v for k, v in asdict(self).items() if k != "summary"}
        np.savez_compressed(out / "timeseries.npz", **arrays)


def _measure(camera: Camera, robot: RobotModel, q: np.ndarray, x: np.ndarray):
    T_e, _ = robot.kinematics(q)
    return camera.project(T_e, x)


def run(settings: SimSettings, gains: Gains, camera: Camera | None = None) -> SimResult:
    """Simulate one closed-loop run; deterministic for given settings (the noise is seeded)."""
    s = settings
    urdf = s.urdf or str(config_path("arm3dof.urdf"))
    truth = RobotModel.from_urdf(urdf, s.frame)
    plant_model = add_payload(truth, s.payload_kg) if s.payload_kg > 0 else truth
    camera = camera or Camera.paper()
    controller = TrackingController(
        truth,
        camera,
        gains,
        ControllerOptions(s.controller_type, torque_limit=truth.effort_limit),
        phi0=truth.phi * s.param_scale,
    )
    plant = Plant(plant_model, np.array(s.q0, dtype=float), s.physics_period)
    target = make_trajectory(s.trajectory)
    rng = np.random.default_rng(s.seed)
    rates = FeatureRates(s.rate_estimator, s.rate_window, s.rate_degree, s.max_image_accel)
    dt = s.control_period
    steps = round(s.duration / dt)
    log: dict[str, list] = {k: [] for k in ("t", "dy", "x_hat", "x_true", "phi_hat", "tau", "q")}
    pending: list[tuple[float, np.ndarray]] = []  # measurements in flight (latency)
    diverged = False
    for k in range(steps + 1):
        t = k * dt
        x = target.position(t)
        y_true, z_true = _measure(camera, truth, plant.q, x)
        if z_true <= 0 or not np.all(np.isfinite(y_true)):
            diverged = True
            break
        y_meas = y_true + (rng.normal(0.0, s.noise_px, 2) if s.noise_px > 0 else 0.0)
        if s.quantization_px > 0:
            y_meas = np.round(y_meas / s.quantization_px) * s.quantization_px
        pending.append((t, y_meas))
        if len(pending) > s.latency_steps:
            rates.add_feature(*pending.pop(0))
        if rates.latest is None:
            plant.advance(controller.hold(plant.q, plant.qd, 0.0), dt)
            continue
        if controller.x_hat is None and s.depth_scale is not None:
            T_e, _ = truth.kinematics(plant.q)
            controller.reset(initial_x_hat(camera, T_e, rates.latest[1], s.depth_scale * z_true))
        y, yd, ydd, qdd = rates.at(
            t, plant.qd, lambda y, q=plant.q: controller.image_jacobian(q, y)
        )
        result = controller.step(plant.q, plant.qd, y, yd, dt, qdd=qdd, ydd=ydd)
        for key, value in (
            ("t", t), ("dy", y_true - controller.y_d), ("x_hat", result.x_hat), ("x_true", x),
            ("phi_hat", result.phi_hat), ("tau", result.tau), ("q", plant.q.copy()),
        ):  # fmt: skip
            log[key].append(value)
        if np.linalg.norm(log["dy"][-1]) > DIVERGED_PX:
            diverged = True
            break
        plant.advance(result.tau, dt)
    arrays = {k: np.array(v) for k, v in log.items()}
    summary = summarize(arrays["t"], arrays["dy"], arrays["tau"], settle=s.settle)
    summary["diverged"] = bool(diverged or summary["diverged"])
    summary.update(
        controller=s.controller_type,
        trajectory=s.trajectory.kind,
        param_scale=s.param_scale,
        depth_scale=s.depth_scale,
        noise_px=s.noise_px,
        latency_steps=s.latency_steps,
        payload_kg=s.payload_kg,
        duration_s=s.duration,
        seed=s.seed,
    )
    return SimResult(summary=summary, **arrays)


def load_config(path: str | Path | None) -> tuple[Gains, dict[str, Any]]:
    """Gains and sim settings from a YAML file: a ROS parameter file (``controller:`` /
    ``ros__parameters:``, plus an optional ``simulate:`` section) or a flat mapping.
    Unknown keys raise ValueError naming them."""
    data = yaml.safe_load(Path(path or config_path("controller.yaml")).read_text()) or {}
    flat: dict[str, Any] = {}
    for section in ("controller", "simulate"):
        block = data.pop(section, None)
        if isinstance(block, dict):
            flat.update(block.get("ros__parameters", block))
    flat.update(data)
    gain_names = {f.name for f in fields(Gains)}
    sim_names = {f.name for f in fields(SimSettings)}
    gains = Gains().with_values(**{k: v for k, v in flat.items() if k in gain_names})
    sim = {k: v for k, v in flat.items() if k in sim_names}
    ignored = set(flat) - gain_names - sim_names - NODE_ONLY_PARAMETERS
    if ignored:
        raise ValueError(f"unknown setting {sorted(ignored)[0]!r} in {path}")
    return gains, sim


# controller-node parameters that have no meaning in the ROS-free simulation
NODE_ONLY_PARAMETERS = {
    "joints", "urdf_path", "robot_description", "camera_frame", "hand_eye", "rate_hz",
    "controller_type", "y_d", "phi0", "phi0_scale", "x_hat0", "torque_limit", "feature_timeout",
    "joint_state_timeout", "hold_damping", "publish_ros2_control", "sync_inputs", "sync_wait",
    "use_camera_info", "intrinsics", "image_size", "stamp_tolerance", "fault_retry",
    "diagnostics_period", "base_frame", "hold_stiffness", "stall_timeout",
}  # fmt: skip


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="vtrack simulate", description=__doc__)
    p.add_argument("--controller", choices=CONTROLLER_TYPES, default="paper")
    p.add_argument(
        "--trajectory", default="circle", help="static|circle|figure8|random|steps|FILE.csv"
    )
    p.add_argument("--trajectory-relative", action="store_true", help="CSV gives offsets")
    p.add_argument("--amplitude", type=float, default=0.04, help="m")
    p.add_argument("--frequency", type=float, default=0.3, help="Hz")
    p.add_argument("--duration", type=float, default=20.0, help="s")
    p.add_argument("--param-scale", type=float, default=1.0)
    p.add_argument("--depth-scale", type=float, default=None)
    p.add_argument("--payload", type=float, default=0.0, help="kg at the camera, unknown")
    p.add_argument("--noise-px", type=float, default=0.0)
    p.add_argument("--quantization-px", type=float, default=0.0)
    p.add_argument("--latency-steps", type=int, default=0)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--settle", type=float, default=None, help="s (default: half the run)")
    p.add_argument("--config", default=None, help="YAML (default: config/controller.yaml)")
    p.add_argument("--out", default=None, help="directory for summary.json, timeseries.npz")
    return p


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        gains, sim = load_config(args.config)
        spec = TrajectorySpec(
            kind=args.trajectory,
            amplitude=args.amplitude,
            frequency=args.frequency,
            seed=args.seed,
            relative=args.trajectory_relative,
        )
        make_trajectory(spec)
        settings = replace(
            SimSettings(**sim),
            duration=args.duration,
            trajectory=spec,
            controller_type=args.controller,
            param_scale=args.param_scale,
            depth_scale=args.depth_scale,
            payload_kg=args.payload,
            noise_px=args.noise_px,
            quantization_px=args.quantization_px,
            latency_steps=args.latency_steps,
            seed=args.seed,
            settle=args.duration / 2 if args.settle is None else args.settle,
        )
        result = run(settings, gains)
    except (ValueError, OSError) as exc:
        print(f"vtrack simulate: error: {exc}")
        return 2
    s = result.summary
    print(
        f"{s['controller']} on {s['trajectory']}: RMS {s['image_error_rms_px']:.3f} px, "
        f"max {s['image_error_max_px']:.3f} px (t ≥ {settings.settle:g} s), "
        f"settle {s['settle_time_s']}, torque peak {s['torque_peak_nm']:.3f} N m"
        + (", DIVERGED" if s["diverged"] else "")
    )
    if args.out:
        result.save(Path(args.out))
        print(f"wrote {args.out}/summary.json and timeseries.npz")
    return 1 if s["diverged"] else 0
