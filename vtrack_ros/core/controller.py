"""The paper's tracking controller (23), observer (30)-(32) and adaptation (33), and baselines.

``TrackingController.step(q, q̇, y, ẏ, dt)`` computes the torque for the current sample and
then integrates x̂ and φ̂ over the period (explicit Euler, once per control period).
``controller_type`` selects the paper's controller or a baseline behind the same interface:
``no_adaptation`` (φ̂ frozen), ``no_observer`` (x̂ frozen at its initial value) and
``kinematic_ibvs`` (joint velocity −λ Ĵ⁺ Δy with the depth of the frozen x̂, tracked by a
computed-torque velocity loop on the nominal model).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vtrack_ros.core import jacobians as jac
from vtrack_ros.core.camera import Camera
from vtrack_ros.core.gains import ControllerOptions, Gains
from vtrack_ros.core.robot import RobotModel

# smallest scale per kind of parameter, so zero entries of φ̂(0) still adapt (kg, kg m, kg m²)
_SCALE_FLOOR = {"m": 1e-2, "mc": 1e-3, "I": 1e-5, "armature": 1e-4, "friction": 1e-3}
_DIRECTIONAL_STEP = 1e-6  # s: step of the directional derivative for q̈̄_r


@dataclass(frozen=True)
class StepResult:
    """One control step: the torque and the controller's state (shapes in brackets)."""

    tau: np.ndarray  # (n,) [N m], finite and within the torque limit
    dy: np.ndarray  # (2,) image error Δy = y − y_d [px]
    s_y: np.ndarray  # (2,) ẏ + λ Δy [px/s]
    s_q: np.ndarray  # (n,) q̇ − q̇_r [rad/s]
    qd_r: np.ndarray  # (n,) nominal joint velocity (16)
    z_hat: float  # estimated depth ẑ [m]
    x_hat: np.ndarray  # (3,) estimated object position, base frame [m]
    xi: np.ndarray  # (2,) observer error ξ = B [x̂; 1]
    phi_hat: np.ndarray  # (n_phi,) estimated dynamic parameters
    saturated: bool  # whether the torque limit clipped τ


def parameter_scales(names: list[str], phi0: np.ndarray) -> np.ndarray:
    """scale_i = max(|φ0_i|, floor of its kind) (n_phi,), for the per-parameter gain K5⁻¹."""
    floors = []
    for name in names:
        kind = name.split(".")[-1]
        key = kind if kind in ("m", "armature", "friction") else kind[:2] if kind[0] == "m" else "I"
        floors.append(_SCALE_FLOOR[key])
    return np.maximum(np.abs(phi0), np.array(floors))


def initial_x_hat(camera: Camera, T_e: np.ndarray, y: np.ndarray, depth: float) -> np.ndarray:
    """x̂(0) (3,): the point on the ray through pixel y at camera depth ``depth`` [m]."""
    ray = np.linalg.solve(camera.K, np.array([y[0], y[1], 1.0]))  # z = 1 in the camera frame
    p_e = camera.T_ec @ np.append(depth * ray, 1.0)
    return (T_e @ p_e)[:3]


class TrackingController:
    """Wang–Liu–Chen controller for an eye-in-hand arm (the paper's eqs. 16–33).

    ``robot`` is the controller's model (its kinematics are trusted; its dynamic parameters
    give φ̂(0) unless ``phi0`` is given); ``y_d`` defaults to the principal point.
    """

    def __init__(
        self,
        robot: RobotModel,
        camera: Camera,
        gains: Gains,
        options: ControllerOptions | None = None,
        phi0: np.ndarray | None = None,
        y_d: np.ndarray | None = None,
    ) -> None:
        self.robot = robot
        self.camera = camera
        self.options = options or ControllerOptions()
        self.n = robot.n
        self.y_d = camera.principal_point if y_d is None else np.asarray(y_d, dtype=float)
        phi0 = robot.phi if phi0 is None else np.asarray(phi0, dtype=float)
        if phi0.shape != (robot.n_phi,):
            raise ValueError(f"phi0: expected {robot.n_phi} values, got {phi0.size}")
        self.phi0 = phi0.copy()
        self.scales = parameter_scales(robot.phi_names, phi0)
        self.set_gains(gains)
        self.reset()

    def set_gains(self, gains: Gains) -> None:
        """Replace the gains (validated; raises GainError)."""
        self.gains = gains.validated(self.n)
        g = self.gains
        self.lam = g.vec("lam", 2)
        self.K1, self.K3 = g.vec("K1", self.n), g.vec("K3", self.n)
        self.K2, self.K4 = g.vec("K2", 2), g.vec("K4", 2)
        adapt = self.options.controller_type == "paper" or (
            self.options.controller_type == "no_observer"
        )
        self.Gamma = g.adapt_gain * self.scales**2 if adapt else np.zeros_like(self.scales)

    def reset(self, x_hat: np.ndarray | None = None) -> None:
        """Forget x̂ (re-initialised on the next measured ray, or set to ``x_hat``), keep φ̂."""
        self.x_hat = None if x_hat is None else np.asarray(x_hat, dtype=float).copy()
        if not hasattr(self, "phi_hat"):
            self.phi_hat = self.phi0.copy()

    @property
    def observing(self) -> bool:
        return self.options.controller_type in ("paper", "no_adaptation")

    # --- the paper's quantities -------------------------------------------------------------
    def nominal_velocity(
        self,
        T_e: np.ndarray,
        J: np.ndarray,
        y: np.ndarray,
        qd: np.ndarray,
        yd: np.ndarray,
        x_hat: np.ndarray,
        Bd: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray, float]:
        """q̇_r = −D̂⁺ (ẑ λ Δy − Ḃ x̂) (16), with D̂ (2, n) and ẑ; D̂⁺ damped by μ.

        ``Bd``: Ḃ (2, 4) at these (q, y, q̇, ẏ) if already computed."""
        D = jac.D_matrix(self.camera, T_e, J, y, x_hat)
        z = jac.depth(self.camera, T_e, x_hat)
        if Bd is None:
            Bd = jac.B_dot(self.camera, T_e, J, y, qd, yd)
        rhs = z * self.lam * (y - self.y_d) - Bd @ jac.homogeneous(x_hat)
        return -jac.damped_pinv(D, self.gains.pinv_damping) @ rhs, D, z

    def observer_rate(
        self,
        T_e: np.ndarray,
        J: np.ndarray,
        y: np.ndarray,
        qd: np.ndarray,
        yd: np.ndarray,
        Bd: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """(x̂̇ (3,), ξ (2,)): x̂̇ = B₃⁺ (−Ḃ [x̂; 1] − K4 ξ), ξ = B [x̂; 1] (30)-(32)."""
        B = jac.B_matrix(self.camera, T_e, y)
        xh = jac.homogeneous(self.x_hat)
        xi = B @ xh
        if Bd is None:
            Bd = jac.B_dot(self.camera, T_e, J, y, qd, yd)
        B3 = B[:, :3]
        return B3.T @ np.linalg.solve(B3 @ B3.T, -Bd @ xh - self.K4 * xi), xi

    def nominal_acceleration(
        self,
        q: np.ndarray,
        y: np.ndarray,
        qd: np.ndarray,
        yd: np.ndarray,
        x_hat_dot: np.ndarray,
    ) -> np.ndarray:
        """q̈̄_r (n,): the derivative of q̇_r along (q̇, ẏ, x̂̇) with the rates held fixed (19).

        The part with accelerations, D̂⁺ (D̂ q̈ − ẑ ÿ), is added by ``step`` when estimates
        are given (weight ``accel_weight``); K3 sgn(s_q) covers what is left out.
        """
        h = _DIRECTIONAL_STEP
        out = []
        for sign in (1.0, -1.0):
            T, J = self.robot.kinematics(q + sign * h * qd)
            out.append(
                self.nominal_velocity(
                    T, J, y + sign * h * yd, qd, yd, self.x_hat + sign * h * x_hat_dot
                )[0]
            )
        return (out[0] - out[1]) / (2 * h)

    # --- one control period -------------------------------------------------------------------
    def step(
        self,
        q: np.ndarray,
        qd: np.ndarray,
        y: np.ndarray,
        yd: np.ndarray,
        dt: float,
        qdd: np.ndarray | None = None,
        ydd: np.ndarray | None = None,
        adapt: bool = True,
    ) -> StepResult:
        """Torque (23) for the sample (q, q̇, y, ẏ), then integrate x̂ and φ̂ over ``dt`` [s].

        ``adapt=False`` freezes the observer and the adaptation for this step (hold).
        """
        q, qd, y, yd = (np.asarray(a, dtype=float) for a in (q, qd, y, yd))
        T_e, J = self.robot.kinematics(q)
        if self.x_hat is None:
            self.x_hat = initial_x_hat(self.camera, T_e, y, self.gains.nominal_depth)
        if self.options.controller_type == "kinematic_ibvs":
            return self._ibvs_step(q, qd, y, T_e, J)
        Bd = jac.B_dot(self.camera, T_e, J, y, qd, yd)  # shared by (16) and (30)
        qd_r, D, z = self.nominal_velocity(T_e, J, y, qd, yd, self.x_hat, Bd)
        if self.observing:
            x_hat_dot, xi = self.observer_rate(T_e, J, y, qd, yd, Bd)
        else:
            x_hat_dot, xi = (
                np.zeros(3),
                jac.B_matrix(self.camera, T_e, y) @ jac.homogeneous(self.x_hat),
            )
        qdd_r = self.nominal_acceleration(q, y, qd, yd, x_hat_dot)
        w = self.gains.accel_weight
        if w > 0 and qdd is not None and ydd is not None:
            qdd_r = qdd_r + w * jac.damped_pinv(D, self.gains.pinv_damping) @ (D @ qdd - z * ydd)
        dy = y - self.y_d
        s_y = yd + self.lam * dy
        s_q = qd - qd_r
        F = self.robot.regressor(q, qd, qd_r, qdd_r)
        eps = self.gains.boundary
        sgn = np.clip(s_q / eps, -1.0, 1.0) if eps > 0 else np.sign(s_q)
        tau = F @ self.phi_hat - self.K1 * s_q - D.T @ (self.K2 * z * s_y) - self.K3 * sgn
        tau, saturated = self._limit(tau)
        if adapt:
            self._adapt(F, s_q, dt)
            self.x_hat = self.x_hat + dt * x_hat_dot
        return StepResult(
            tau, dy, s_y, s_q, qd_r, z, self.x_hat.copy(), xi, self.phi_hat.copy(), saturated
        )

    def image_jacobian(self, q: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Ĵ = D̂ / ẑ (2, n): image velocity per joint rate for the estimated point.

        Initialises x̂ on the ray through y if it is not set yet.
        """
        T_e, J = self.robot.kinematics(np.asarray(q, dtype=float))
        if self.x_hat is None:
            self.x_hat = initial_x_hat(self.camera, T_e, y, self.gains.nominal_depth)
        D = jac.D_matrix(self.camera, T_e, J, y, self.x_hat)
        return D / jac.depth(self.camera, T_e, self.x_hat)

    def hold(self, q: np.ndarray, qd: np.ndarray, damping: float) -> np.ndarray:
        """Safe-hold torque (n,): gravity compensation with the current φ̂ minus damping·q̇."""
        tau = self.robot.gravity_regressor(np.asarray(q, dtype=float)) @ self.phi_hat
        return self._limit(tau - damping * np.asarray(qd, dtype=float))[0]

    def _adapt(self, F: np.ndarray, s_q: np.ndarray, dt: float) -> None:
        """φ̂̇ = −K5⁻¹ Fᵀ s_q (33), projected onto |φ̂ − φ̂(0)| ≤ bound · scale."""
        phi = self.phi_hat - dt * self.Gamma * (F.T @ s_q)
        if self.gains.phi_bound > 0:
            r = self.gains.phi_bound * self.scales
            phi = np.clip(phi, self.phi0 - r, self.phi0 + r)
        self.phi_hat = phi

    def _limit(self, tau: np.ndarray) -> tuple[np.ndarray, bool]:
        if not np.all(np.isfinite(tau)):
            raise FloatingPointError("controller produced a non-finite torque")
        lim = self.options.torque_limit
        if lim is None:
            return tau, False
        clipped = np.clip(tau, -lim, lim)
        return clipped, bool(np.any(clipped != tau))

    def _ibvs_step(
        self, q: np.ndarray, qd: np.ndarray, y: np.ndarray, T_e: np.ndarray, J: np.ndarray
    ) -> StepResult:
        """Kinematic IBVS: q̇_d = −λ Ĵ⁺ Δy, Ĵ = D̂ / ẑ, tracked by computed torque."""
        D = jac.D_matrix(self.camera, T_e, J, y, self.x_hat)
        z = jac.depth(self.camera, T_e, self.x_hat)
        dy = y - self.y_d
        qd_d = -jac.damped_pinv(D / z, self.gains.pinv_damping / z) @ (self.lam * dy)
        a = self.gains.ibvs_kv * (qd_d - qd)
        tau, saturated = self._limit(self.robot.regressor(q, qd, qd, a) @ self.phi_hat)
        xi = jac.B_matrix(self.camera, T_e, y) @ jac.homogeneous(self.x_hat)
        zero2 = np.zeros(2)
        return StepResult(
            tau,
            dy,
            zero2,
            qd - qd_d,
            qd_d,
            z,
            self.x_hat.copy(),
            xi,
            self.phi_hat.copy(),
            saturated,
        )
