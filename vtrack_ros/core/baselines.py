"""The baselines beside the paper's law, each a small subclass behind the same ``step``, and
:func:`make_controller`, which builds the law a ``controller_type`` names.

- :class:`NoAdaptation`: φ̂ frozen at φ̂(0) (the observer runs);
- :class:`NoObserver`: x̂ frozen at its initial value (the adaptation runs);
- :class:`KinematicIBVS`: classic joint-velocity IBVS q̇_d = −λ Ĵ⁺ Δy with Ĵ = D̂/ẑ of the
  frozen x̂, tracked by a computed-torque velocity loop on the nominal model.
"""

from __future__ import annotations

import numpy as np

from vtrack_ros.core import jacobians as jac
from vtrack_ros.core.camera import Camera
from vtrack_ros.core.controller import StepResult, TrackingController
from vtrack_ros.core.gains import ControllerOptions, Gains
from vtrack_ros.core.robot import RobotModel


class NoAdaptation(TrackingController):
    """The paper's law with (33) off."""

    kind = "no_adaptation"
    adapts = False


class NoObserver(TrackingController):
    """The paper's law with (30) off: x̂ stays where it was initialised."""

    kind = "no_observer"
    observes = False


class KinematicIBVS(TrackingController):
    """q̇_d = −λ Ĵ⁺ Δy (with the posture term and the limits), τ = F(q, q̇, q̇, k_v (q̇_d − q̇)) φ̂."""

    kind = "kinematic_ibvs"
    adapts = False
    observes = False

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
        D = jac.D_matrix(self.camera, T_e, J, y, self.x_hat)
        z = jac.depth(self.camera, T_e, self.x_hat)
        dy = y - self.y_d
        D_pinv = jac.damped_pinv(D / z, self.gains.pinv_damping / z)
        qd_d = self._redundancy(q, -D_pinv @ (self.lam * dy), D / z, D_pinv)[0]
        a = self.gains.ibvs_kv * (qd_d - qd)
        tau, saturated = self._limit(self.robot.regressor(q, qd, qd, a) @ self.phi_hat)
        self.last_tau = tau
        xi = jac.B_matrix(self.camera, T_e, y) @ jac.homogeneous(self.x_hat)
        return StepResult(
            tau, dy, np.zeros(2), qd - qd_d, qd_d, z, self.x_hat.copy(), xi,
            self.phi_hat.copy(), saturated, self.limits.near(q, 2 * self.gains.limit_margin),
        )  # fmt: skip


LAWS: dict[str, type[TrackingController]] = {
    law.kind: law for law in (TrackingController, NoAdaptation, NoObserver, KinematicIBVS)
}


def make_controller(
    robot: RobotModel,
    camera: Camera,
    gains: Gains,
    options: ControllerOptions | None = None,
    phi0: np.ndarray | None = None,
    y_d: np.ndarray | None = None,
    q_posture: np.ndarray | None = None,
) -> TrackingController:
    """The controller of ``options.controller_type`` (default: the paper's law); the other
    arguments as :class:`~vtrack_ros.core.controller.TrackingController`'s."""
    options = options or ControllerOptions()
    law = LAWS[options.controller_type]  # ControllerOptions admits only CONTROLLER_TYPES
    return law(robot, camera, gains, options, phi0=phi0, y_d=y_d, q_posture=q_posture)
