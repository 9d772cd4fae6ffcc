"""Kinematic IBVS over N points, the baseline of the N-point law (ViSP's classic law).

Per point i, normalised coordinates (x_i, y_i) = ((u_i − u0)/f_x, (v_i − v0)/f_y) at depth Z_i
move with the camera's twist (v_c, ω_c) (camera frame) as ṡ_i = L_i [v_c; ω_c] with the
interaction matrix of a point (Chaumette & Hutchinson 2006, eq. 11)

    L_i = [[−1/Z_i, 0, x_i/Z_i, x_i y_i, −(1 + x_i²), y_i],
           [0, −1/Z_i, y_i/Z_i, 1 + y_i², −x_i y_i, −x_i]]   (2, 6).

In pixels and joint rates: ẏ_i = diag(f_x, f_y) L_i W J q̇ with W (6, 6) the twist of the
end-effector frame (J's, local) seen in the camera frame. The law, as vpServo's
EYEINHAND_L_cVe_eJe: q̇_d = −λ L̂⁺ (y − y_d), L̂ (2N, n) stacked, L̂⁺ damped like the
paper's D̂⁺ (μ / Z in these units), with the one-point class's posture term and limits, and the
computed-torque velocity loop of :class:`~vtrack_ros.core.baselines.KinematicIBVS`:
τ = F(q, q̇, q̇, k_v (q̇_d − q̇)) φ̂(0). Z_i are the true depths (``depth`` None: the caller
sets x̂ to the true points with :meth:`MultiPointIBVS.set_points` before each step) or one
constant depth for every point and every step (``depth`` [m], ViSP's L(s, Z*)).
"""

from __future__ import annotations

import numpy as np

from vtrack_ros.core import jacobians as jac
from vtrack_ros.core.camera import Camera
from vtrack_ros.core.controller import StepResult
from vtrack_ros.core.gains import ControllerOptions, Gains
from vtrack_ros.core.multipoint import MultiPointController
from vtrack_ros.core.robot import RobotModel


def interaction_matrix(x: float, y: float, Z: float) -> np.ndarray:
    """L (2, 6) of a point at normalised image coordinates (x, y) and depth Z [m], on the
    camera twist [v_c; ω_c] in the camera frame (module docstring)."""
    return np.array(
        [
            [-1.0 / Z, 0.0, x / Z, x * y, -(1.0 + x * x), y],
            [0.0, -1.0 / Z, y / Z, 1.0 + y * y, -x * y, -x],
        ]
    )


def camera_twist(T_ec: np.ndarray) -> np.ndarray:
    """W (6, 6): [v_c; ω_c] = W [v_e; ω_e] for a camera at T_ec (4, 4) in the end-effector
    frame, both twists in their own frames: ω_c = Rᵀ ω_e, v_c = Rᵀ (v_e + ω_e × p)."""
    Rt, p = T_ec[:3, :3].T, T_ec[:3, 3]
    W = np.zeros((6, 6))
    W[:3, :3] = W[3:, 3:] = Rt
    W[:3, 3:] = -Rt @ jac.skew(p)
    return W


def pixel_jacobian(camera: Camera, J: np.ndarray, y: np.ndarray, Z: np.ndarray) -> np.ndarray:
    """L̂ (2N, n): ẏ per joint rate of points at pixels y (2N,) and depths Z (N,) [m],
    diag(f_x, f_y) L_i W J stacked; J (6, n) the end-effector frame Jacobian (local)."""
    K = camera.K
    f = np.array([K[0, 0], K[1, 1]])
    WJ = camera_twist(camera.T_ec) @ J
    rows = []
    for (u, v), z in zip(np.reshape(y, (-1, 2)), Z, strict=True):
        L = interaction_matrix((u - K[0, 2]) / f[0], (v - K[1, 2]) / f[1], z)
        rows.append(f[:, None] * (L @ WJ))
    return np.vstack(rows)


class MultiPointIBVS(MultiPointController):
    """q̇_d = −λ L̂⁺ Δy tracked by a velocity loop (module docstring); no observer, no
    adaptation. ``depth`` [m]: the constant Z of every point; None: the depths of x̂."""

    kind = "kinematic_ibvs"
    adapts = False
    observes = False

    def __init__(
        self,
        robot: RobotModel,
        camera: Camera,
        gains: Gains,
        options: ControllerOptions | None = None,
        phi0: np.ndarray | None = None,
        y_d: np.ndarray | None = None,
        q_posture: np.ndarray | None = None,
        depth: float | None = None,
    ) -> None:
        if depth is not None and not depth > 0:
            raise ValueError(f"IBVS depth must be > 0 m, got {depth}")
        self.depth = depth
        super().__init__(robot, camera, gains, options, phi0, y_d, q_posture)

    def set_points(self, x: np.ndarray) -> None:
        """Give the law the points x (N, 3) [m] (base frame) whose depths it uses."""
        self.x_hat = np.asarray(x, dtype=float).reshape(self.n_points, 3).copy()

    def law(
        self,
        q: np.ndarray,
        qd: np.ndarray,
        y: np.ndarray,
        yd: np.ndarray,
        dt: float,
        qdd: np.ndarray | None,
        ydd: np.ndarray | None,
        adapt: bool,
    ) -> StepResult:
        T_e, J = self.robot.kinematics(q)
        if self.depth is None:
            Z = np.array([jac.depth(self.camera, T_e, x) for x in self.x_hat])
        else:
            Z = np.full(self.n_points, self.depth)
        L = pixel_jacobian(self.camera, J, y, Z)
        dy = y - self.y_d
        L_pinv = jac.damped_pinv(L, self.gains.pinv_damping / float(np.mean(Z)))
        qd_d = self._redundancy(q, -L_pinv @ (self.lam * dy), L, L_pinv)[0]
        a = self.gains.ibvs_kv * (qd_d - qd)
        tau, saturated = self._limit(self.robot.regressor(q, qd, qd, a) @ self.phi_hat)
        self.last_tau = tau
        return StepResult(
            tau, dy, np.zeros_like(dy), qd - qd_d, qd_d, np.repeat(Z, 2), self.x_hat.copy(),
            np.zeros_like(dy), self.phi_hat.copy(), saturated,
            self.limits.near(q, 2 * self.gains.limit_margin),
        )  # fmt: skip
