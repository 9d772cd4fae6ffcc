"""The closed loop of `vtrack simulate` without ROS: :func:`run` a robot description, a
target motion and the controller for ``duration`` and return its time series and summary.

The plant integrates the URDF's true dynamics at 1 kHz; the controller runs every control
period with zero-order hold, seeing an ideal pinhole measurement of the target with optional
noise, quantisation and latency; ẏ, ÿ come from the same rate estimator the ROS node uses.
The controller may be told a wrong calibration (intrinsics, principal point, hand-eye:
:func:`~vtrack_ros.core.camera.miscalibrated`) while the world's camera keeps the true one.
The robot (URDF, controlled joints, camera mount, start pose, where the target moves) is a
robot description (``--robot NAME|FILE.yaml``, :mod:`vtrack_ros.core.description`).

The plant need not be the controller's model (:mod:`vtrack_ros.core.perturb`,
:mod:`vtrack_ros.core.plant`): its own URDF, seeded per-parameter errors, Coulomb friction and
stiction, an encoder of finite resolution with the velocity differentiated from it, torque
noise. Timing: each command reaches the plant ``actuation_delay`` + a random
``timer_jitter`` after the sample it was computed from, at physics-step resolution, the
previous command acting until then.

A run ends early, as a diverged run whose summary's ``failure`` says why and when, once the
image error passes DIVERGED_PX, the target is behind the camera, the plant fails
(:class:`~vtrack_ros.core.plant.PlantError`: a state that is not finite, a singular inertia
matrix) or a control step fails numerically (a singular matrix); ``failure`` is None otherwise.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vtrack_ros.analysis.metrics import summarize
from vtrack_ros.core.baselines import make_controller
from vtrack_ros.core.camera import Camera, initial_x_hat, miscalibrated
from vtrack_ros.core.description import load_description
from vtrack_ros.core.estimators import FeatureRates
from vtrack_ros.core.gains import ControllerOptions, Gains
from vtrack_ros.core.perturb import perturb_parameters
from vtrack_ros.core.plant import Actuator, JointSensor, Plant, PlantError, add_payload
from vtrack_ros.core.robot import RobotModel
from vtrack_ros.core.trajectories import make_trajectory
from vtrack_ros.sim_config import SimSettings

DIVERGED_PX = 2000.0  # |Δy| beyond this (or a target behind the camera) ends a run as diverged
X_HAT_CONVERGED_M = 0.005  # |x̂ − x| below this counts as converged (summary)


@dataclass
class SimResult:
    """Time series of a run (N samples, one per control period) and its summary."""

    t: np.ndarray  # (N,) [s]
    dy: np.ndarray  # (N, 2) [px]
    x_hat: np.ndarray  # (N, 3) [m]
    x_true: np.ndarray  # (N, 3) [m]
    phi_hat: np.ndarray  # (N, n_phi)
    tau: np.ndarray  # (N, n) [N m] commands
    q: np.ndarray  # (N, n) [rad] the plant's
    q_meas: np.ndarray  # (N, n) [rad] as the controller saw it (encoder)
    qd_meas: np.ndarray  # (N, n) [rad/s] as the controller saw it
    tau_plant: np.ndarray  # (K, n) [N m] torque acting at each physics step from t = 0
    summary: dict[str, Any]

    def save(self, out: Path) -> None:
        out.mkdir(parents=True, exist_ok=True)
        (out / "summary.json").write_text(json.dumps(self.summary, indent=2) + "\n")
        arrays = {k: v for k, v in asdict(self).items() if k != "summary"}
        np.savez_compressed(out / "timeseries.npz", **arrays)


def _measure(camera: Camera, robot: RobotModel, q: np.ndarray, x: np.ndarray):
    T_e, _ = robot.kinematics(q)
    return camera.project(T_e, x)


def _plant_model(s: SimSettings, model: RobotModel, frame: str) -> RobotModel:
    """The plant's RobotModel: its URDF (or the controller's), payload, parameter errors."""
    plant = model
    if s.plant_urdf:
        plant = RobotModel.from_urdf(s.plant_urdf, frame, joints=model.joint_names)
        if plant.joint_names != model.joint_names:
            raise ValueError(
                f"plant URDF joints {plant.joint_names} are not the controller's "
                f"{model.joint_names}"
            )
    if s.payload_kg > 0:
        plant = add_payload(plant, s.payload_kg)
    if s.param_error > 0:
        plant = perturb_parameters(plant, s.param_error, s.seed)
    return plant


def off_ray(camera: Camera, T_e: np.ndarray, x0: np.ndarray, offset: float) -> np.ndarray:
    """x̂(0) (3,) moved ``offset`` [m] from ``x0`` (on a ray of the camera at pose T_e (4, 4))
    perpendicular to that ray, along the camera's x axis made orthogonal to it."""
    R = T_e[:3, :3] @ camera.T_ec[:3, :3]
    ray = x0 - (T_e @ camera.T_ec)[:3, 3]
    ray = ray / np.linalg.norm(ray)
    side = R[:, 0] - ray * (R[:, 0] @ ray)
    return x0 + offset * side / np.linalg.norm(side)


def x_hat_summary(
    t: np.ndarray, err: np.ndarray, initial: float | None, settle: float
) -> dict[str, Any]:
    """|x̂ − x| figures (err (N,) [m] at times t (N,)): at the start (before any update), at the
    end, RMS over t ≥ ``settle``, and the time after which it stays below X_HAT_CONVERGED_M
    (None if it does not end below)."""
    late = err[t >= settle] if len(err) else err
    rms = float(np.sqrt(np.mean(late**2))) if len(late) else None
    if len(err) == 0:
        return {"x_hat_error_initial_m": initial, "x_hat_error_final_m": None,
                "x_hat_error_rms_m": rms, "x_hat_converged_s": None}  # fmt: skip
    above = np.nonzero(err >= X_HAT_CONVERGED_M)[0]
    if len(above) == 0:
        converged = float(t[0])
    elif above[-1] == len(err) - 1:
        converged = None
    else:
        converged = float(t[above[-1] + 1])
    return {"x_hat_error_initial_m": initial, "x_hat_error_final_m": float(err[-1]),
            "x_hat_error_rms_m": rms, "x_hat_converged_s": converged}  # fmt: skip


def known_delay_prediction(gains: Gains, s: SimSettings) -> Gains:
    """The gains with the prediction this run's controller is given.

    ``s.prediction`` when set; else the gains' own when > 0; else, for a run that models an
    actuation delay, that delay plus half the timer jitter (its mean): the delay is known to
    whoever configures the system, as a driver's is (``vtrack demo --realtime`` does the same).
    A prediction with no delay to compensate costs accuracy (steps chatter at the torque limit).
    """
    if s.prediction is not None:
        return gains.with_values(prediction=s.prediction)
    if gains.prediction > 0 or (s.actuation_delay == 0 and s.timer_jitter == 0):
        return gains
    return gains.with_values(prediction=s.actuation_delay + 0.5 * s.timer_jitter)


def run(settings: SimSettings, gains: Gains, camera: Camera | None = None) -> SimResult:
    """Simulate one closed-loop run; deterministic for given settings (the noise is seeded).

    ``camera`` is the world's (default: the description's); the controller gets it as
    :func:`~vtrack_ros.core.camera.miscalibrated` by the settings' calibration error, and keeps
    the world's principal point as y_d (the goal is a pixel the user picks, not a calibration).
    """
    s = settings
    gains = known_delay_prediction(gains, s)
    robot = load_description(s.robot, gains.nominal_depth)
    model = robot.robot_model()  # the controller's
    plant_model = _plant_model(s, model, robot.camera_link)
    camera = camera or robot.camera()  # the world's: it makes the measurement
    told = miscalibrated(camera, s.intrinsics_error, s.principal_point_offset,
                         s.hand_eye_error_deg, s.hand_eye_error_mm)  # fmt: skip
    controller = make_controller(
        model,
        told,
        gains,
        ControllerOptions(s.controller_type, torque_limit=model.effort_limit),
        phi0=model.phi * s.param_scale,
        y_d=camera.principal_point,
    )
    q0 = robot.q0 if s.q0 is None else np.array(s.q0, dtype=float)
    if q0.shape != (model.n,):
        raise ValueError(f"q0 needs {model.n} joint angles {list(robot.joints)}, got {len(q0)}")
    plant = Plant(plant_model, q0, s.physics_period, s.coulomb, s.stiction)
    sensor = JointSensor(s.control_period, s.encoder_bits, s.velocity_source, s.velocity_filter_hz)
    if s.actuation_delay < 0 or s.timer_jitter < 0 or s.torque_noise < 0:
        raise ValueError("actuation delay, timer jitter and torque noise must be ≥ 0")
    actuator = Actuator(model.n)
    target = make_trajectory(robot.place(s.trajectory))
    rng = np.random.default_rng(s.seed)  # image noise
    rng_timer = np.random.default_rng([s.seed, 12])  # jitter (its own stream: the image
    rng_torque = np.random.default_rng([s.seed, 13])  # noise stays as without it)
    rates = FeatureRates(s.rate_estimator, s.rate_window, s.rate_degree, s.max_image_accel)
    dt = s.control_period
    r = round(dt / s.physics_period)  # physics steps per control period
    steps = round(s.duration / dt)
    keys = ("t", "dy", "x_hat", "x_true", "phi_hat", "tau", "q", "q_meas", "qd_meas")
    log: dict[str, list] = {k: [] for k in keys}
    pending: list[tuple[float, np.ndarray]] = []  # measurements in flight (latency)
    x_hat_err: list[float] = []  # |x̂ − x| with x̂ after the step, x at t + dt (what it is for)
    x_hat0_err = None
    diverged = False
    failure = None  # why the run ended early, if it did
    simulated = 0  # physics steps done
    for k in range(steps + 1):
        t = k * dt
        x = target.position(t)
        y_true, z_true = _measure(camera, plant_model, plant.q, x)
        if z_true <= 0 or np.count_nonzero(np.isfinite(y_true)) < 2:
            diverged, failure = True, f"the target is behind the camera at t = {t:.3f} s"
            break
        y_meas = y_true + rng.normal(0.0, s.noise_px, 2) if s.noise_px > 0 else y_true
        if s.quantization_px > 0:
            y_meas = np.round(y_meas / s.quantization_px) * s.quantization_px
        pending.append((t, y_meas))
        if len(pending) > s.latency_steps:
            rates.add_feature(*pending.pop(0))
        q, qd = sensor.read(plant.q, plant.qd)
        try:  # a numerical failure (a singular matrix) ends the run as a diverged one
            if rates.latest is None:
                tau = controller.hold(q, qd, 0.0)
            else:
                if controller.x_hat is None and (s.depth_scale is not None or s.x_hat_offset):
                    T_e, _ = model.kinematics(q)
                    z0 = gains.nominal_depth if s.depth_scale is None else s.depth_scale * z_true
                    x0 = initial_x_hat(told, T_e, rates.latest[1], z0)
                    controller.reset(off_ray(told, T_e, x0, s.x_hat_offset))
                y, yd, ydd, qdd = rates.at(t, qd, lambda y, q=q: controller.image_jacobian(q, y))
                if x_hat0_err is None:
                    controller.image_jacobian(q, y)  # x̂(0) on the ray if not set, as step would
                    x_hat0_err = float(np.linalg.norm(controller.x_hat - x))
                result = controller.step(q, qd, y, yd, dt, qdd=qdd, ydd=ydd)
                tau = result.tau
        except (np.linalg.LinAlgError, FloatingPointError) as exc:
            diverged, failure = True, f"controller: {exc} at t = {t:.3f} s"
            break
        if rates.latest is not None:
            dy = y_true - controller.y_d
            for key, value in (
                ("t", t), ("dy", dy), ("x_hat", result.x_hat),
                ("x_true", x), ("phi_hat", result.phi_hat), ("tau", tau),
                ("q", plant.q.copy()), ("q_meas", q), ("qd_meas", qd),
            ):  # fmt: skip
                log[key].append(value)
            e = result.x_hat - target.position(t + dt)
            x_hat_err.append(math.sqrt(e @ e))  # |e|, as np.linalg.norm computes it
            if dy @ dy > DIVERGED_PX**2:
                diverged, failure = True, f"|Δy| beyond {DIVERGED_PX:g} px at t = {t:.3f} s"
                break
        if s.torque_noise > 0:
            tau = tau + rng_torque.normal(0.0, s.torque_noise, model.n)
        jitter = rng_timer.uniform(0.0, s.timer_jitter) if s.timer_jitter > 0 else 0.0
        delay = s.actuation_delay + jitter
        actuator.send(k * r + round(delay / s.physics_period), tau)
        try:
            actuator.drive(plant, k * r, (k + 1) * r)
        except PlantError as exc:
            diverged, failure, simulated = True, str(exc), plant.steps
            break
        simulated = (k + 1) * r
    widths = {"t": (), "dy": (2,), "x_hat": (3,), "x_true": (3,), "phi_hat": (model.n_phi,)}
    arrays = {k: np.array(v).reshape(-1, *widths.get(k, (model.n,))) for k, v in log.items()}
    arrays["tau_plant"] = _applied(actuator.applied, simulated, model.n)
    summary = summarize(arrays["t"], arrays["dy"], arrays["tau"], settle=s.settle)
    summary["diverged"] = bool(diverged or summary["diverged"])
    summary["failure"] = failure
    summary.update(x_hat_summary(arrays["t"], np.array(x_hat_err), x_hat0_err, s.settle))
    summary.update(
        robot=robot.name,
        prediction_s=gains.prediction,
        joint_limit_excess_rad=robot.limit_excess(arrays["q"]) if len(arrays["q"]) else {},
        controller=s.controller_type,
        trajectory=s.trajectory.kind,
        param_scale=s.param_scale,
        depth_scale=s.depth_scale,
        noise_px=s.noise_px,
        latency_steps=s.latency_steps,
        payload_kg=s.payload_kg,
        duration_s=s.duration,
        seed=s.seed,
        plant_urdf=s.plant_urdf or None,
        param_error=s.param_error,
        coulomb_nm=s.coulomb,
        stiction_nm=s.stiction,
        encoder_bits=s.encoder_bits,
        velocity_source=s.velocity_source,
        velocity_filter_hz=s.velocity_filter_hz,
        torque_noise_nm=s.torque_noise,
        x_hat_offset_m=s.x_hat_offset,
        actuation_delay_s=s.actuation_delay,
        timer_jitter_s=s.timer_jitter,
        intrinsics_error=s.intrinsics_error,
        principal_point_offset_px=s.principal_point_offset,
        hand_eye_error_deg=s.hand_eye_error_deg,
        hand_eye_error_mm=s.hand_eye_error_mm,
        camera_world={"K": camera.K.tolist(), "T_ec": camera.T_ec.tolist()},
        camera_controller={
            "K": controller.camera.K.tolist(),
            "T_ec": controller.camera.T_ec.tolist(),
        },
    )
    return SimResult(summary=summary, **arrays)


def _applied(changes: list[tuple[int, np.ndarray]], steps: int, n: int) -> np.ndarray:
    """(steps, n) torque at each physics step from the actuator's (step, τ) changes."""
    out = np.zeros((steps, n))
    ends = [k for k, _ in changes[1:]] + [steps] if changes else []  # none: failed at t = 0
    for (k, tau), k_next in zip(changes, ends, strict=True):
        out[k:k_next] = tau
    return out
