"""A ROS-free closed loop of a square marker held by an N-point law (no rclpy).

The plant (:class:`~vtrack_ros.core.plant.Plant`, the model's own dynamics at 1 kHz) is driven
by the law at the control period with zero-order hold. The measurement is ideal: each corner's
pixel y_i by :meth:`Camera.project`, ẏ_i and the part of ÿ_i without q̈ (q̈ = 0 passed, as the
rate estimators of `vtrack simulate` hand it) by central differences of the projection along
(q + s q̇, x_i(t + s)). The marker is placed facing the camera at q0 at the description's
target centre and moves as the trajectory says (position and rotation, base frame).

Laws: ``paper`` (:class:`~vtrack_ros.core.multipoint.MultiPointController`, given the
marker's corners as model points for its depth term unless ``depth_gain`` is 0),
``ibvs_true`` and ``ibvs_constant`` (:class:`~vtrack_ros.core.multipoint_ibvs.MultiPointIBVS`
with the true depths, or the desired distance as the constant depth). ``points`` 4: the
corners; 1: the marker's centre only (the one-point task, for comparison).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from vtrack_ros.core import marker
from vtrack_ros.core.description import load_description
from vtrack_ros.core.gains import ControllerOptions, Gains
from vtrack_ros.core.multipoint import DEPTH_GAIN, MultiPointController
from vtrack_ros.core.multipoint_ibvs import MultiPointIBVS
from vtrack_ros.core.plant import Plant
from vtrack_ros.core.trajectories import TrajectorySpec, make_trajectory

LAWS = ("paper", "ibvs_true", "ibvs_constant")
_H = 1e-4  # s: step of the differences for ẏ, ÿ


@dataclass(frozen=True)
class MarkerSettings:
    """One run: the robot, the law, the marker and its motion (shapes in brackets)."""

    robot: str = "ur5"
    law: str = "paper"
    points: int = 4  # 4 corners, or 1 (the centre)
    side: float = 0.04  # m: the marker's side
    distance: float | None = None  # m: desired distance; None: the gains' nominal depth
    trajectory: TrajectorySpec = field(default_factory=lambda: TrajectorySpec(kind="approach"))
    param_scale: float = 1.0  # the controller's dynamic parameters × this
    depth_gain: float = DEPTH_GAIN  # 1/s: the observer's depth term (the marker's pose); 0: none
    duration: float = 10.0  # s
    settle: float = 5.0  # s: the errors are summarised over t ≥ settle
    control_period: float = 0.01  # s
    physics_period: float = 0.001  # s


@dataclass
class MarkerResult:
    """Time series (K samples) and the summary of a run."""

    t: np.ndarray  # (K,) [s]
    dy: np.ndarray  # (K, N, 2) [px] the points' image errors
    distance_error: np.ndarray  # (K,) [m] marker depth − desired distance
    roll_error: np.ndarray  # (K,) [rad] turn about the line of sight
    tau: np.ndarray  # (K, n) [N m]
    summary: dict


def _rms(a: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(a)))) if a.size else math.nan


def run_marker(s: MarkerSettings, gains: Gains | None = None) -> MarkerResult:
    """Simulate one run; raises ValueError for an unknown law or point count."""
    if s.law not in LAWS:
        raise ValueError(f"marker law {s.law!r}: use one of {', '.join(LAWS)}")
    if s.points not in (1, 4):
        raise ValueError(f"marker points: 4 (the corners) or 1 (the centre), got {s.points}")
    gains = gains or Gains()
    robot = load_description(s.robot, gains.nominal_depth)
    model = robot.robot_model()
    camera = robot.camera()
    d = gains.nominal_depth if s.distance is None else s.distance
    model_points = marker.square_corners(s.side) if s.points == 4 else np.zeros((1, 3))
    y_d = marker.desired_pixels(camera, model_points, d)
    kind = "paper" if s.law == "paper" else "kinematic_ibvs"
    options = ControllerOptions(kind, torque_limit=model.effort_limit)
    args = (model, camera, gains, options, model.phi * s.param_scale, y_d)
    if s.law == "paper":
        known = model_points if s.points >= 4 else None
        ctrl = MultiPointController(*args, model_points=known, depth_gain=s.depth_gain)
    else:
        ctrl = MultiPointIBVS(*args, depth=None if s.law == "ibvs_true" else d)
    target = make_trajectory(robot.place(s.trajectory))
    R_rest = marker.placed_rotation(robot.camera_pose(model=model))
    plant = Plant(model, robot.q0, s.physics_period)

    def points(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        R = target.rotation(t) @ R_rest
        p = target.position(t)
        return marker.world_points(model_points, R, p), R, p

    def image(q: np.ndarray, t: float) -> np.ndarray:
        T_e, _ = model.kinematics(q)
        return np.array([camera.project(T_e, x)[0] for x in points(t)[0]])

    log: dict[str, list] = {k: [] for k in ("t", "dy", "dist", "roll", "tau")}
    diverged = False
    dt = s.control_period
    for k in range(round(s.duration / dt) + 1):
        t = k * dt
        q, qd = plant.q.copy(), plant.qd.copy()
        ahead, here, behind = (image(q + h * qd, t + h) for h in (_H, 0.0, -_H))
        y, yd, ydd = here, (ahead - behind) / (2 * _H), (ahead - 2 * here + behind) / _H**2
        x, R, p = points(t)
        if isinstance(ctrl, MultiPointIBVS):
            ctrl.set_points(x)
        r = ctrl.step(q, qd, y, yd, dt, qdd=np.zeros(model.n), ydd=ydd)
        T_c = model.kinematics(q)[0] @ camera.T_ec
        dist, roll, _ = marker.relative_errors(T_c, R, p, d)
        for key, value in zip(log, (t, y - y_d, dist, roll, r.tau), strict=True):
            log[key].append(value)
        if not np.all(np.isfinite(y)) or np.abs(y - y_d).max() > 2000.0:
            diverged = True
            break
        plant.advance(r.tau, dt)
    t, dy = np.array(log["t"]), np.array(log["dy"])
    dist, roll = np.array(log["dist"]), np.array(log["roll"])
    late = t >= s.settle
    summary = {
        "robot": robot.name, "law": s.law, "points": s.points, "param_scale": s.param_scale,
        "depth_gain": s.depth_gain, "trajectory": s.trajectory.kind, "duration_s": s.duration,
        "settle_s": s.settle,
        "point_rms_px": _rms(np.linalg.norm(dy[late], axis=-1)),
        "distance_rms_m": _rms(dist[late]), "roll_rms_rad": _rms(roll[late]),
        "diverged": diverged,
    }  # fmt: skip
    return MarkerResult(t, dy, dist, roll, np.array(log["tau"]), summary)
