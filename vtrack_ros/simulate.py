"""`vtrack simulate`: the closed loop without ROS (pinocchio plant, controller at 100 Hz).

The plant integrates the URDF's true dynamics at 1 kHz; the controller runs every control
period with zero-order hold, seeing an ideal pinhole measurement of the target with optional
noise, quantisation and latency; ẏ, ÿ come from the same rate estimator the ROS node uses.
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

import argparse
import json
import math
import sys
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from vtrack_ros.analysis.metrics import summarize
from vtrack_ros.check_robot import start_warnings
from vtrack_ros.core.baselines import make_controller
from vtrack_ros.core.camera import Camera
from vtrack_ros.core.controller import initial_x_hat
from vtrack_ros.core.description import load_description
from vtrack_ros.core.estimators import FeatureRates
from vtrack_ros.core.gains import CONTROLLER_TYPES, ControllerOptions, Gains
from vtrack_ros.core.perturb import perturb_parameters
from vtrack_ros.core.plant import Actuator, JointSensor, Plant, PlantError, add_payload
from vtrack_ros.core.robot import RobotModel
from vtrack_ros.core.trajectories import TrajectorySpec, make_trajectory
from vtrack_ros.nodes.controller_params import GAIN_NAMES, PARAMS
from vtrack_ros.paths import config_path

DIVERGED_PX = 2000.0  # |Δy| beyond this (or a target behind the camera) ends a run as diverged
X_HAT_CONVERGED_M = 0.005  # |x̂ − x| below this counts as converged (summary)


@dataclass(frozen=True)
class SimSettings:
    """Everything about a run except the gains."""

    duration: float = 20.0
    control_period: float = 0.01
    physics_period: float = 0.001
    robot: str = "arm3dof"  # a robot description: name under config/robots/ or a YAML file
    q0: tuple[float, ...] | None = None  # start pose; None: the description's
    trajectory: TrajectorySpec = field(default_factory=TrajectorySpec)  # centre and plane:
    # the description's target_center and target_plane replace the spec's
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
    # a plant that is not the controller's model
    plant_urdf: str = ""  # the plant's own URDF (same joints); default: the controller's
    param_error: float = 0.0  # each plant parameter × (1 ± up to this), seeded (core/perturb)
    coulomb: float = 0.0  # [N m] dry friction of every plant joint while it slides
    stiction: float = 0.0  # [N m] break-away torque of a stuck joint (at least coulomb)
    encoder_bits: int = 0  # counts per revolution 2^bits of the measured q; 0 = exact
    velocity_source: str = "exact"  # or "differentiated" from the (quantised) positions
    velocity_filter_hz: float = 0.0  # first-order low-pass of a differentiated q̇; 0 = none
    torque_noise: float = 0.0  # [N m] σ of the torque error per joint, drawn each period
    x_hat_offset: float = 0.0  # [m] x̂(0) moved this far perpendicular to the first ray
    # timing: actuation delay, timer jitter, prediction
    actuation_delay: float = 0.0  # [s] from the sample to its command acting on the plant
    timer_jitter: float = 0.0  # [s] each tick's extra delay, uniform in [0, this]
    # [s] the controller's prediction; None: the gains', or, when they give none, the delay
    # this run models (see known_delay_prediction)
    prediction: float | None = None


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
    """Simulate one closed-loop run; deterministic for given settings (the noise is seeded)."""
    s = settings
    gains = known_delay_prediction(gains, s)
    robot = load_description(s.robot, gains.nominal_depth)
    model = robot.robot_model()  # the controller's
    plant_model = _plant_model(s, model, robot.camera_link)
    camera = camera or robot.camera()
    controller = make_controller(
        model,
        camera,
        gains,
        ControllerOptions(s.controller_type, torque_limit=model.effort_limit),
        phi0=model.phi * s.param_scale,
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
                    x0 = initial_x_hat(camera, T_e, rates.latest[1], z0)
                    controller.reset(off_ray(camera, T_e, x0, s.x_hat_offset))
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
    )
    return SimResult(summary=summary, **arrays)


def _applied(changes: list[tuple[int, np.ndarray]], steps: int, n: int) -> np.ndarray:
    """(steps, n) torque at each physics step from the actuator's (step, τ) changes."""
    out = np.zeros((steps, n))
    ends = [k for k, _ in changes[1:]] + [steps] if changes else []  # none: failed at t = 0
    for (k, tau), k_next in zip(changes, ends, strict=True):
        out[k:k_next] = tau
    return out


def load_config(path: str | Path | None) -> tuple[Gains, dict[str, Any]]:
    """Gains and sim settings from a YAML file: a ROS parameter file (``controller:`` /
    ``ros__parameters:``, plus an optional ``simulate:`` section) or a flat mapping.

    A key is a controller-node parameter, checked by the node's own spec
    (:data:`vtrack_ros.nodes.controller_params.PARAMS`), or a :class:`SimSettings` field. The
    node's parameters this simulation does not use are accepted; for a file given (not the
    default) they are named in one line on stderr. Raises ValueError naming the file and the
    key for an unknown key or a value its spec refuses."""
    source = Path(path or config_path("controller.yaml"))
    data = yaml.safe_load(source.read_text()) or {}
    if not isinstance(data, dict):
        raise ValueError(f"{source}: expected a mapping of settings")
    flat: dict[str, Any] = {}
    for section in ("controller", "simulate"):
        block = data.pop(section, None)
        if isinstance(block, dict):
            flat.update(block.get("ros__parameters", block))
    flat.update(data)
    specs = {spec.name: spec for spec in PARAMS}
    sim_names = {f.name for f in fields(SimSettings)} - set(GAIN_NAMES)  # prediction: a gain
    unknown = sorted(set(flat) - set(specs) - sim_names)
    if unknown:
        raise ValueError(f"unknown setting {unknown[0]!r} in {source}")
    try:
        checked = {k: specs[k].check(v) if k in specs else v for k, v in flat.items()}
        gains = Gains().with_values(**{k: v for k, v in checked.items() if k in GAIN_NAMES})
    except ValueError as exc:  # ParameterError and GainError name the parameter
        raise ValueError(f"{source}: {exc}") from None
    unused = [k for k in checked if k not in GAIN_NAMES and k not in sim_names]
    if path is not None and unused:
        print(
            f"vtrack simulate: {source}: ignoring {', '.join(unused)} (the controller node's; "
            "the simulation takes the robot, camera and timing from its robot description "
            "and options)",
            file=sys.stderr,
        )
    return gains, {k: v for k, v in checked.items() if k in sim_names}


def one_line(s: dict[str, Any], settle: float) -> str:
    """The summary as printed: errors (— where the run ended before ``settle`` or before any
    sample), flags, and why a run ended early."""

    def num(key: str) -> str:
        return "—" if s[key] is None else f"{s[key]:.3f}"

    excess = s["joint_limit_excess_rad"]
    return (
        f"{s['controller']} on {s['trajectory']} ({s['robot']}): RMS {num('image_error_rms_px')} "
        f"px, max {num('image_error_max_px')} px (t ≥ {settle:g} s), settle {s['settle_time_s']}, "
        f"torque peak {num('torque_peak_nm')} N m"
        + (", DIVERGED" if s["diverged"] else "")
        + (f" ({s['failure']})" if s.get("failure") else "")
        + (f", target lost {len(s['lost'])} times" if s["lost"] else "")
        + (f", joints beyond their limits [rad]: {excess}" if excess else "")
    )


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="vtrack simulate", description=__doc__)
    p.add_argument("--robot", default="arm3dof", help="NAME (config/robots/) or FILE.yaml")
    p.add_argument(
        "--controller",
        choices=CONTROLLER_TYPES,
        default=None,
        help="the law (default: the config's controller_type, else paper)",
    )
    p.add_argument(
        "--trajectory", default="circle",
        help="static|circle|figure8|random|steps|approach|FILE.csv",
    )  # fmt: skip
    p.add_argument(
        "--target", choices=("point", "marker"), default="point",
        help="point: one feature point; marker: the 4 corners of a square marker held by the "
        "N-point law (core/marker_loop.py; --controller paper or kinematic_ibvs)",
    )  # fmt: skip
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
    plant = p.add_argument_group("a plant that is not the controller's model")
    plant.add_argument("--plant-urdf", default="", help="the plant's URDF (same joints)")
    plant.add_argument(
        "--param-error", type=float, default=0.0, help="F: each plant parameter × (1 ± ≤ F)"
    )
    plant.add_argument("--coulomb", type=float, default=0.0, help="N m, dry friction")
    plant.add_argument("--stiction", type=float, default=0.0, help="N m, break-away torque")
    plant.add_argument("--encoder-bits", type=int, default=0, help="per revolution; 0 = exact")
    plant.add_argument(
        "--velocity-source", choices=JointSensor.SOURCES, default="exact",
        help="q̇ the controller sees: exact, or differentiated from the measured positions",
    )  # fmt: skip
    plant.add_argument(
        "--velocity-filter", type=float, default=0.0, help="Hz, low-pass of a differentiated q̇"
    )
    plant.add_argument("--torque-noise", type=float, default=0.0, help="N m, σ per joint")
    plant.add_argument(
        "--x-hat-offset", type=float, default=0.0, help="m, x̂(0) off the first measured ray"
    )
    timing = p.add_argument_group("timing: when each command reaches the plant")
    timing.add_argument(
        "--actuation-delay", type=float, default=0.0, help="s from a sample to its command acting"
    )
    timing.add_argument(
        "--timer-jitter", type=float, default=0.0, help="s, random extra delay of each tick"
    )
    timing.add_argument(
        "--prediction", type=float, default=None,
        help="s, the controller's prediction (default: the config's, or when it gives none the "
        "actuation delay + half the jitter)",
    )  # fmt: skip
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
        if args.target == "marker":
            return marker_main(args, gains, spec, sim.get("controller_type", "paper"))
        settings = replace(
            SimSettings(**sim),
            robot=args.robot,
            duration=args.duration,
            trajectory=spec,
            controller_type=args.controller or sim.get("controller_type", "paper"),
            param_scale=args.param_scale,
            depth_scale=args.depth_scale,
            payload_kg=args.payload,
            noise_px=args.noise_px,
            quantization_px=args.quantization_px,
            latency_steps=args.latency_steps,
            plant_urdf=args.plant_urdf,
            param_error=args.param_error,
            coulomb=args.coulomb,
            stiction=args.stiction,
            encoder_bits=args.encoder_bits,
            velocity_source=args.velocity_source,
            velocity_filter_hz=args.velocity_filter,
            torque_noise=args.torque_noise,
            x_hat_offset=args.x_hat_offset,
            actuation_delay=args.actuation_delay,
            timer_jitter=args.timer_jitter,
            prediction=args.prediction,
            seed=args.seed,
            settle=args.duration / 2 if args.settle is None else args.settle,
        )
        for line in start_warnings(settings.robot, args.config):
            print(f"vtrack simulate: {line}", file=sys.stderr)
        result = run(settings, gains)
    except (ValueError, OSError) as exc:
        print(f"vtrack simulate: error: {exc}")
        return 2
    s = result.summary
    print(one_line(s, settings.settle))
    if s["x_hat_error_final_m"] is not None:
        conv = s["x_hat_converged_s"]
        limit = f"{X_HAT_CONVERGED_M * 1000:g} mm"
        print(
            f"|x̂ − x|: {s['x_hat_error_final_m'] * 1000:.2f} mm at the end, "
            + (f"below {limit} from t = {conv:.2f} s" if conv is not None else f"not below {limit}")
        )
    if args.out:
        result.save(Path(args.out))
        print(f"wrote {args.out}/summary.json and timeseries.npz")
    return 1 if s["diverged"] else 0


def marker_main(
    args: argparse.Namespace, gains: Gains, spec: TrajectorySpec, configured: str
) -> int:
    """`vtrack simulate --target marker`: one run of :func:`run_marker` (the ideal
    measurement of the marker loop: the options of the plant, the timing and the image do
    not apply to it), its summary printed and with ``--out`` written to summary.json.
    ``configured``: the config's controller_type, the law when --controller names none."""
    from vtrack_ros.core.marker_loop import MarkerSettings, run_marker

    laws = {"paper": "paper", "kinematic_ibvs": "ibvs_constant"}
    law = args.controller or configured
    if law not in laws:
        raise ValueError(f"--target marker runs --controller {' or '.join(laws)}, not {law}")
    settle = args.duration / 2 if args.settle is None else args.settle
    settings = MarkerSettings(
        robot=args.robot, law=laws[law], trajectory=spec,
        param_scale=args.param_scale, duration=args.duration, settle=settle,
    )  # fmt: skip
    s = run_marker(settings, gains).summary
    print(
        f"{s['law']} on {s['trajectory']} ({s['robot']}, marker of {s['points']} points): "
        f"RMS {s['point_rms_px']:.3f} px over the points, distance {s['distance_rms_m'] * 1e3:.3f}"
        f" mm RMS, roll {math.degrees(s['roll_rms_rad']):.4f}° RMS (t ≥ {settle:g} s)"
        + (", DIVERGED" if s["diverged"] else "")
    )
    if args.out:
        Path(args.out).mkdir(parents=True, exist_ok=True)
        (Path(args.out) / "summary.json").write_text(json.dumps(s, indent=2) + "\n")
        print(f"wrote {args.out}/summary.json")
    return 1 if s["diverged"] else 0
