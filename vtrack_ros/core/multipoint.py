"""The paper's law over N feature points of one object (docs/multipoint.md).

Per point i: z_i y_i = P T_e⁻¹ x_i (1)-(2), D_i = D(q, y_i, x̂_i) (4), B_i = B(q, y_i) (5).
Stacked (2N rows, point after point): D̂ = [D̂_1; …; D̂_N] (2N, n), Z = diag(ẑ_1, ẑ_1, …, ẑ_N,
ẑ_N) and Δy, ẏ, s_y = ẏ + λΔy (2N,). Then, with the one-point functions of
:mod:`vtrack_ros.core.jacobians` and the one-point law of
:class:`~vtrack_ros.core.controller.TrackingController` unchanged:

- q̇_r = −D̂⁺ (Z λ Δy − [Ḃ_i x̂_i]) (16), D̂⁺ = D̂ᵀ(D̂D̂ᵀ + μ²I)⁻¹ = (D̂ᵀD̂ + μ²I)⁻¹D̂ᵀ: the
  damped least-squares joint rate (for 2N > n the image task has more rows than joints);
- τ = F φ̂ − K1 s_q − Σ_i D̂_iᵀ K2 ẑ_i s_y,i − K3 sgn(s_q) (23), = D̂ᵀ K2 Z s_y stacked;
- the observer (30)-(32) per point: x̂̇_i = B₃,i⁺(−Ḃ_i x̂_i − K4 ξ_i), ξ_i = B_i x̂_i, the
  paper's observer N times (each ξ̇_i = −K4 ξ_i);
- the adaptation (33), the posture term, the limits, the prediction: the one-point class's.

Added to the paper when the object's model points m_i (N, 3) are given (a rigid object of
known shape, N ≥ 4): the per-point observers leave each x̂_i free along its line of sight
(ξ_i → 0 says nothing of depth), so the estimates take neither the object's depth nor its
shape, and D̂ goes wrong in the directions the image barely sees (the tilt of a small
marker). A depth term moves each x̂_i along its ray only, toward the point x̃_i of the object's
pose estimated from the N pixels (:func:`~vtrack_ros.core.marker.pose_from_pixels`):
x̂̇_i += −k_d r_i r_iᵀ (x̂_i − x̃_i), r_i the unit null vector of B₃,i. Since B₃,i r_i = 0,
ξ̇_i = −K4 ξ_i is unchanged, and so is the Lyapunov argument, in which x̂ enters only through
ξ and Property 2 (which holds for any x̂) (docs/multipoint.md).

Arrays flow through the one-point law flattened: y, ẏ, y_d (2N,), ẑ repeated per image row
(2N,), λ, K4 tiled to (2N,), K2 (2N, 2N); x̂ is (N, 3). For N = 1 every array has the one-point
shape and every operation is the one-point law's, so τ is the same bit for bit (a test).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from vtrack_ros.core import jacobians as jac
from vtrack_ros.core import marker
from vtrack_ros.core.camera import Camera, initial_x_hat
from vtrack_ros.core.controller import StepResult, TrackingController
from vtrack_ros.core.gains import ControllerOptions, Gains, effective_inertia, model_gains
from vtrack_ros.core.robot import RobotModel


def stacked_D(
    camera: Camera, T_e: np.ndarray, J: np.ndarray, y: np.ndarray, x: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(D (2N, n), z per image row (2N,)): D_i = D(q, y_i, x_i) (4) and z_i = m3ᵀ T_e⁻¹ x_i (2)
    of the points x (N, 3) seen at y (2N,), stacked point after point."""
    x = np.asarray(x, dtype=float).reshape(-1, 3)
    D = np.vstack([jac.D_matrix(camera, T_e, J, y[2 * i : 2 * i + 2], p) for i, p in enumerate(x)])
    z = np.repeat([jac.depth(camera, T_e, p) for p in x], 2)
    return D, z


DEPTH_GAIN = 5.0  # 1/s: rate of the observer's depth term along the rays (the default K4's)


def image_gain(D: np.ndarray, H_eff: np.ndarray, image_bandwidth: float) -> np.ndarray:
    """K2 = k I (2N, 2N) for a stacked D̂ (2N, n) with 2N > n, H̃ (n, n) the effective inertia at
    the posture: D̂ H̃⁻¹ D̂ᵀ is singular there, so the one-point image_bandwidth · (D̂ H̃⁻¹ D̂ᵀ)⁻¹
    of :func:`~vtrack_ros.core.gains.model_gains` does not exist. k = image_bandwidth /
    λ_max(H̃⁻¹ D̂ᵀ D̂): the joint gain D̂ᵀ K2 D̂ gives no joint direction a rate above
    image_bandwidth, and an isotropic K2 commutes with the projector D̂ D̂⁺, which keeps V̇ ≤ 0
    in the least-squares case (docs/multipoint.md)."""
    rate = np.linalg.eigvals(np.linalg.solve(H_eff, D.T @ D)).real.max()
    return (image_bandwidth / rate) * np.eye(D.shape[0])


class MultiPointController(TrackingController):
    """Wang–Liu–Chen's law over N points (module docstring); ``y_d`` (N, 2) [px] fixes N
    (default: the principal point, N = 1). ``step`` takes y, ẏ (and ÿ) as (N, 2) (or
    flattened (2N,)); its result has dy, s_y (N, 2), z_hat (N,), x_hat (N, 3), xi (2N,).
    ``model_points`` (N, 3) [m], the object's points in its own frame, switch on the
    observer's depth term at ``depth_gain`` [1/s] (0: none)."""

    def __init__(
        self,
        robot: RobotModel,
        camera: Camera,
        gains: Gains,
        options: ControllerOptions | None = None,
        phi0: np.ndarray | None = None,
        y_d: np.ndarray | None = None,
        q_posture: np.ndarray | None = None,
        model_points: np.ndarray | None = None,
        depth_gain: float = DEPTH_GAIN,
    ) -> None:
        y_d = np.asarray(y_d if y_d is not None else camera.principal_point, dtype=float)
        if y_d.size % 2 or y_d.size == 0 or not np.all(np.isfinite(y_d)):
            raise ValueError(f"y_d: expected N finite pixel positions (N, 2), got {y_d.tolist()}")
        self.n_points = y_d.size // 2
        if model_points is not None:
            model_points = np.asarray(model_points, dtype=float)
            if model_points.shape != (self.n_points, 3) or self.n_points < 4:
                raise ValueError(
                    f"model_points: expected ({self.n_points}, 3) points of the object, at "
                    f"least 4, got shape {model_points.shape}"
                )
        if not (depth_gain >= 0 and np.isfinite(depth_gain)):
            raise ValueError(f"depth_gain must be finite and ≥ 0 1/s, got {depth_gain}")
        self.model_points = model_points
        self.depth_gain = depth_gain
        super().__init__(robot, camera, gains, options, phi0, y_d.reshape(-1), q_posture)

    def set_gains(self, gains: Gains) -> None:
        """The one-point gains, with λ and K4 tiled over the N points' image rows."""
        super().set_gains(gains)
        self.lam = np.tile(self.lam, self.n_points)
        self.K4 = np.tile(self.K4, self.n_points)

    def _resolve_gains(self) -> None:
        """K1 (n, n), the adaptation's scale and its step bound: the one-point class's, given
        the first point so that its one-point D̂ is defined (K1 does not depend on D̂; the
        bound from K1 + D̂ᵀK2D̂ sees that point's image term only); K2 (2N, 2N) by
        :func:`image_gain` at q_posture (the points on the rays through y_d at the nominal
        depth), or an explicit K2 per point. For N = 1 all of it is the one-point class's."""
        y_d, self.y_d = self.y_d, self.y_d[:2]
        try:
            super()._resolve_gains()
        finally:
            self.y_d = y_d
        if self.n_points == 1:
            return
        g = self.gains
        if not g.from_model("K2"):
            self.K2 = np.kron(np.eye(self.n_points), self.K2)  # the explicit 2 × 2 per point
            return
        D = self._posture_D()
        H = self.robot.mass_matrix(self.q_posture)
        if D.shape[0] <= self.n:  # K2 of the stacked D̂, as for one point
            args = (g.bandwidth, g.image_bandwidth, g.inertia_floor, self.period)
            self.K2 = model_gains(H, D, *args)[1]
        else:
            H_eff = effective_inertia(H, g.inertia_floor, g.bandwidth, self.period)
            self.K2 = image_gain(D, H_eff, g.image_bandwidth)

    def _posture_D(self) -> np.ndarray:
        """D̂ (2N, n) at q_posture for the points on the rays through y_d at the nominal depth."""
        T_e, J = self.robot.kinematics(self.q_posture)
        x = self.rays(T_e, self.y_d, self.gains.nominal_depth)
        return stacked_D(self.camera, T_e, J, self.y_d, x)[0]

    def gain_summary(self) -> str:
        """diag K1 and diag(D̂ᵀ K2 D̂) at q_posture [N m s/rad], D̂ stacked, and diag K2."""
        if self.q_posture is None:
            return "gains not resolved yet (no posture)"
        D = self._posture_D()
        return (
            f"K1 diag {np.round(np.diag(self.K1), 4).tolist()}; image term D̂ᵀK2D̂ diag "
            f"{np.round(np.diag(D.T @ self.K2 @ D), 4).tolist()} ({self.n_points} points); "
            f"K2 diag {np.diag(self.K2).tolist()}"
        )

    def rays(self, T_e: np.ndarray, y: np.ndarray, depth: float) -> np.ndarray:
        """x (N, 3): the points on the rays through the pixels y (2N,) at camera depth
        ``depth`` [m] (:func:`~vtrack_ros.core.camera.initial_x_hat` per point)."""
        y = np.asarray(y, dtype=float).reshape(-1, 2)
        return np.array([initial_x_hat(self.camera, T_e, yi, depth) for yi in y])

    # --- the paper's quantities, stacked ------------------------------------------------------
    def _image_terms(
        self, T_e: np.ndarray, J: np.ndarray, y: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """(D̂ (2N, n), ẑ per image row (2N,)) at the current x̂."""
        return stacked_D(self.camera, T_e, J, y, self.x_hat)

    def nominal_velocity(
        self,
        q: np.ndarray,
        T_e: np.ndarray,
        J: np.ndarray,
        y: np.ndarray,
        qd: np.ndarray,
        yd: np.ndarray,
        x_hat: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(q̇_r, δ, D̂ (2N, n), ẑ (2N,)): (16) stacked, Ḃ_i x̂_i by Property 2 per point."""
        D, z = stacked_D(self.camera, T_e, J, y, x_hat)
        Bd_x = jac.B_dot_x(D, z, qd, yd)
        qd_r, delta, _ = self._nominal_velocity(q, y - self.y_d, D, z, Bd_x)
        return qd_r, delta, D, z

    def observer_rate(
        self,
        T_e: np.ndarray,
        J: np.ndarray,
        y: np.ndarray,
        qd: np.ndarray,
        yd: np.ndarray,
        Bd_x: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """(x̂̇ (N, 3), ξ (2N,)): the observer (30)-(32) of each point on its own rows."""
        if Bd_x is None:
            Bd_x = jac.B_dot_x(*self._image_terms(T_e, J, y), qd, yd)
        rates, xis = [], []
        for i, x in enumerate(self.x_hat):
            rows = slice(2 * i, 2 * i + 2)
            B = jac.B_matrix(self.camera, T_e, y[rows])
            xi = B @ jac.homogeneous(x)
            B3 = B[:, :3]
            rates.append(B3.T @ (jac.inverse_2x2(B3 @ B3.T) @ (-Bd_x[rows] - self.K4[rows] * xi)))
            xis.append(xi)
        rates = np.array(rates)
        if self.model_points is not None and self.depth_gain > 0:
            rates = rates + self.depth_rate(T_e, y)
        return rates, np.concatenate(xis)

    def depth_rate(self, T_e: np.ndarray, y: np.ndarray) -> np.ndarray:
        """(N, 3): −k_d r_i r_iᵀ (x̂_i − x̃_i), x̃_i the model point i at the pose estimated
        from the pixels y (2N,), r_i the unit direction of the ray through y_i (B₃,i r_i = 0);
        zeros when no pose is found (an addition to the paper; module docstring)."""
        T_cm = marker.pose_from_pixels(self.camera, self.model_points, y)
        out = np.zeros_like(self.x_hat)
        if T_cm is None:
            return out
        T = np.asarray(T_e) @ self.camera.T_ec @ T_cm  # the object in the base frame
        seen = self.model_points @ T[:3, :3].T + T[:3, 3]
        for i, (x, x_seen) in enumerate(zip(self.x_hat, seen, strict=True)):
            B3 = jac.B_matrix(self.camera, T_e, y[2 * i : 2 * i + 2])[:, :3]
            r = np.cross(B3[0], B3[1])
            r = r / np.linalg.norm(r)
            out[i] = -self.depth_gain * r * (r @ (x - x_seen))
        return out

    def image_jacobian(self, q: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Ĵ (2N, n): row 2i + a is D̂_i's row a over ẑ_i (x̂ set on the rays if not yet)."""
        y = np.asarray(y, dtype=float).reshape(-1)
        self._integrate()
        T_e, J = self.robot.kinematics(np.asarray(q, dtype=float))
        if self.x_hat is None:
            self.x_hat = self.rays(T_e, y, self.gains.nominal_depth)
        D, z = self._image_terms(T_e, J, y)
        return D / z[:, None]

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
        horizon: float | None = None,
        deferred: bool = False,
    ) -> StepResult:
        """The one-point :meth:`TrackingController.step` on the stacked arrays; x̂(0) on the
        N measured rays at the nominal depth. Raises ValueError for y of the wrong size."""
        y, yd = (np.asarray(a, dtype=float).reshape(-1) for a in (y, yd))
        if y.size != 2 * self.n_points or yd.size != y.size:
            raise ValueError(f"expected {self.n_points} image points (y, ẏ), got {y.size // 2}")
        if ydd is not None:
            ydd = np.asarray(ydd, dtype=float).reshape(-1)
        elif qdd is None:  # neither: ÿ = 0 is then what the law and the prediction use of it
            ydd = np.zeros(y.size)
        if self.x_hat is None:
            self._integrate()
            T_e, _ = self.robot.kinematics(np.asarray(q, dtype=float))
            self.x_hat = self.rays(T_e, y, self.gains.nominal_depth)
        result = super().step(q, qd, y, yd, dt, qdd, ydd, adapt, horizon, deferred)
        return self._shaped(result)

    def finish(self, result: StepResult) -> StepResult:
        return self._shaped(super().finish(result))

    def _shaped(self, r: StepResult) -> StepResult:
        """The result with per-point shapes: dy, s_y (N, 2), z_hat (N,)."""
        if np.ndim(r.z_hat) == 1 and len(r.z_hat) == 2 * self.n_points:
            return replace(r, dy=r.dy.reshape(-1, 2), s_y=r.s_y.reshape(-1, 2), z_hat=r.z_hat[::2])
        return r
