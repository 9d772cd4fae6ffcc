"""The paper's tracking controller (23), observer (30)-(32) and adaptation (33).

``TrackingController.step(q, q̇, y, ẏ, dt)`` computes the torque for the current sample, then
integrates x̂ and φ̂ over the period (explicit Euler; with ``deferred=True`` in
:meth:`TrackingController.finish`, so that a node sends τ first): the common part (posture,
x̂(0), prediction, kinematics) in :meth:`~TrackingController.step`, the law in
:meth:`~TrackingController.law`. The baselines (``no_adaptation``,
``no_observer``, ``kinematic_ibvs``) are small subclasses behind the same ``step`` in
:mod:`vtrack_ros.core.baselines`, whose :func:`~vtrack_ros.core.baselines.make_controller`
builds the law that ``ControllerOptions.controller_type`` names.

The gains, made at the posture for the control period, and the adaptation law (33) with
its bounds for the sampled loop: :mod:`vtrack_ros.core.adaptation`. q̇_r carries a posture
term in the null space of D̂ and is bounded near the joint limits and by the velocity limits
(:mod:`vtrack_ros.core.redundancy`), both additions to the paper's (16).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, replace

import numpy as np

from vtrack_ros.core import jacobians as jac
from vtrack_ros.core.adaptation import Adaptation
from vtrack_ros.core.camera import Camera, initial_x_hat
from vtrack_ros.core.gains import (
    ControllerOptions,
    Gains,
)
from vtrack_ros.core.redundancy import JointLimits, limit_velocity, posture_velocity
from vtrack_ros.core.robot import RobotModel

_DIRECTIONAL_STEP = 1e-6  # s: step of the directional derivative for q̈̄_r
# x̂ and φ̂ integrate over a step's true dt in Euler sub-steps of (30), over at most two
# periods: a stall's whole gap, at rates never measured, makes the torque jump (test_core_arms)
MAX_SUBSTEP, MAX_ELAPSED = 0.01, 0.02  # s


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
    at_limit: np.ndarray  # (n,) bool: joints held at a position limit (within 2 limit_margin)


class TrackingController(Adaptation):
    """Wang–Liu–Chen controller for an eye-in-hand arm (the paper's eqs. 16–33).

    ``adapts`` / ``observes``: whether (33) and (30) run; ``kind``: the ``controller_type``
    this class implements (:func:`vtrack_ros.core.baselines.make_controller`). ``robot`` is
    the controller's model (kinematics trusted; its parameters give φ̂(0) unless ``phi0``
    is); ``y_d`` defaults to the principal point; ``q_posture`` (n,), where the null space
    pulls and the gains are made, defaults to the first q given to :meth:`step`.
    """

    kind = "paper"
    adapts = True
    observes = True

    def __init__(
        self,
        robot: RobotModel,
        camera: Camera,
        gains: Gains,
        options: ControllerOptions | None = None,
        phi0: np.ndarray | None = None,
        y_d: np.ndarray | None = None,
        q_posture: np.ndarray | None = None,
    ) -> None:
        self.robot = robot
        self.camera = camera
        self.options = options or ControllerOptions(self.kind)
        if self.options.controller_type != self.kind:
            raise ValueError(
                f"controller_type {self.options.controller_type!r} given to the {self.kind!r} "
                "law: build it with vtrack_ros.core.baselines.make_controller"
            )
        self.n = robot.n
        self.y_d = camera.principal_point if y_d is None else np.asarray(y_d, dtype=float)
        phi0 = robot.phi if phi0 is None else np.asarray(phi0, dtype=float)
        if phi0.shape != (robot.n_phi,):
            raise ValueError(f"phi0: expected {robot.n_phi} values, got {phi0.size}")
        self.phi0 = phi0.copy()
        self.limits = JointLimits.of(robot)
        self.q_posture: np.ndarray | None = None
        self._image_kept: tuple | None = None  # (T_e, y and x̂ bytes, D̂, ẑ): _image_terms
        self.set_gains(gains)
        if q_posture is not None:
            self.set_posture(q_posture)
        self.reset()

    def reset(self, x_hat: np.ndarray | None = None) -> None:
        """Forget x̂ (re-initialised on the next measured ray, or set to ``x_hat``), keep φ̂."""
        self.x_hat = None if x_hat is None else np.asarray(x_hat, dtype=float).copy()
        if not hasattr(self, "phi_hat"):
            self.phi_hat = self.phi0.copy()
        self.last_tau: np.ndarray | None = None  # the command acting until the next one
        self.sent: deque[np.ndarray] = deque(maxlen=32)  # recent commands, newest last
        self._update: tuple | None = None  # a deferred step's integration of φ̂ and x̂

    # --- the paper's quantities -------------------------------------------------------------
    def _image_terms(
        self, T_e: np.ndarray, J: np.ndarray, y: np.ndarray
    ) -> tuple[np.ndarray, float]:
        """(D̂ (2, n) read-only, ẑ) at the pose T_e, J, the feature y and the current x̂ (4), (2).

        Kept for a read-only T_e (:meth:`RobotModel.kinematics` hands out the same pose for an
        equal q) and equal y and x̂: a simulated control period asks for them at one sample
        twice, for the rates' image Jacobian and for the law."""
        key = y.tobytes() + self.x_hat.tobytes()
        kept = self._image_kept
        if kept is not None and kept[0] is T_e and kept[1] == key:
            return kept[2], kept[3]
        D = jac.D_matrix(self.camera, T_e, J, y, self.x_hat)
        z = jac.depth(self.camera, T_e, self.x_hat)
        D.flags.writeable = False
        if not T_e.flags.writeable:
            self._image_kept = (T_e, key, D, z)
        return D, z

    def nominal_velocity(
        self,
        q: np.ndarray,
        T_e: np.ndarray,
        J: np.ndarray,
        y: np.ndarray,
        qd: np.ndarray,
        yd: np.ndarray,
        x_hat: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        """(q̇_r, δ, D̂ (2, n), ẑ): q̇_r = −D̂⁺ (ẑ λ Δy − Ḃ x̂) (16), D̂⁺ damped by μ, Ḃ x̂
        by Property 2 (:func:`~vtrack_ros.core.jacobians.B_dot_x`).

        Added to the paper: the posture term −k_null (I − D̂⁺D̂)(q − q_posture) and the
        bounds of the joint and velocity limits (:mod:`vtrack_ros.core.redundancy`);
        δ (n,) is what the bounds changed in q̇_r (0 away from the limits)."""
        D = jac.D_matrix(self.camera, T_e, J, y, x_hat)
        z = jac.depth(self.camera, T_e, x_hat)
        Bd_x = jac.B_dot_x(D, z, qd, yd)
        qd_r, delta, _ = self._nominal_velocity(q, y - self.y_d, D, z, Bd_x)
        return qd_r, delta, D, z

    def _nominal_velocity(
        self, q: np.ndarray, dy: np.ndarray, D: np.ndarray, z: float, Bd_x: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q̇_r, δ, D̂⁺ (n, 2)) of :meth:`nominal_velocity` from Δy, D̂, ẑ and Ḃ [x̂; 1] (2,)
        at the sample (the law shares them with (30), (23) and D̂⁺ with q̈_r)."""
        rhs = z * self.lam * dy - Bd_x
        D_pinv = jac.damped_pinv(D, self.gains.pinv_damping)
        return *self._redundancy(q, -D_pinv @ rhs, D, D_pinv), D_pinv

    def _redundancy(
        self, q: np.ndarray, qd_r: np.ndarray, D: np.ndarray, D_pinv: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """(q̇_r plus the null-space posture term, bounded by the limits; what the bounds
        changed) (n,) each."""
        g = self.gains
        if g.null_gain > 0 and self.q_posture is not None:
            qd_r = qd_r + posture_velocity(D, D_pinv, q, self.q_posture, g.null_gain)
        bounded = limit_velocity(qd_r, q, self.limits, g.limit_gain, g.limit_margin)
        return bounded, bounded - qd_r

    def observer_rate(
        self,
        T_e: np.ndarray,
        J: np.ndarray,
        y: np.ndarray,
        qd: np.ndarray,
        yd: np.ndarray,
        Bd_x: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """(x̂̇ (3,), ξ (2,)): x̂̇ = B₃⁺ (−Ḃ [x̂; 1] − K4 ξ), ξ = B [x̂; 1] (30)-(32).

        ``Bd_x``: Ḃ [x̂; 1] (2,) at these (q, y, q̇, ẏ, x̂) if already computed."""
        B = jac.B_matrix(self.camera, T_e, y)
        xh = jac.homogeneous(self.x_hat)
        xi = B @ xh
        if Bd_x is None:
            Bd_x = jac.B_dot_x(*self._image_terms(T_e, J, y), qd, yd)
        B3 = B[:, :3]
        return B3.T @ (jac.inverse_2x2(B3 @ B3.T) @ (-Bd_x - self.K4 * xi)), xi

    def nominal_acceleration(
        self,
        q: np.ndarray,
        y: np.ndarray,
        qd: np.ndarray,
        yd: np.ndarray,
        x_hat_dot: np.ndarray,
        qd_r: np.ndarray,
    ) -> np.ndarray:
        """q̈̄_r (n,): the derivative of q̇_r along (q̇, ẏ, x̂̇) with the rates held fixed (19),
        a one-sided difference over h = ``_DIRECTIONAL_STEP`` from the step's own q̇_r (n,)
        (truncation h·q⃛_r/2: 5.9e-9 N m in the torque against the central difference).

        The part with accelerations, D̂⁺ (D̂ q̈ − ẑ ÿ), is added by ``step`` when estimates
        are given (weight ``accel_weight``); K3 sgn(s_q) covers what is left out.
        """
        h = _DIRECTIONAL_STEP
        q_h = q + h * qd
        T, J = self.robot.kinematics(q_h)
        ahead = self.nominal_velocity(q_h, T, J, y + h * yd, qd, yd, self.x_hat + h * x_hat_dot)[0]
        return (ahead - qd_r) / h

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
        """Torque (23) for the sample (q, q̇, y, ẏ), then integrate x̂ and φ̂ over ``dt`` [s].

        With a horizon h > 0 (``horizon`` [s], a measured one; None: the gain ``prediction``)
        the torque is computed for the state at t + h, when it will act (:meth:`predict`).
        ``adapt=False`` freezes the observer and the adaptation for this step (hold).
        ``deferred``: leave the integration to :meth:`finish` (the result's x̂ and φ̂ are then
        the ones τ used); a step left unfinished is finished before anything reads x̂ or φ̂
        again (the next step, a hold, :meth:`image_jacobian`).
        """
        self._integrate()
        q, qd, y, yd = (np.asarray(a, dtype=float) for a in (q, qd, y, yd))
        if self.q_posture is None:
            self.set_posture(q, min(dt, MAX_ELAPSED))
        if self.x_hat is None:
            T_e, _ = self.robot.kinematics(q)
            self.x_hat = initial_x_hat(self.camera, T_e, y, self.gains.nominal_depth)
        h = self.gains.prediction if horizon is None else horizon
        if h > 0 and self.sent:
            q, qd, y, yd = self.predict(q, qd, y, yd, qdd, ydd, h, dt)
        result = self.law(q, qd, y, yd, dt, qdd, ydd, adapt)
        self.sent.append(result.tau)
        return result if deferred else self.finish(result)

    def finish(self, result: StepResult) -> StepResult:
        """The step's integration of φ̂ (33) and x̂ (30) over its dt, which τ does not depend
        on; ``result`` (a deferred :meth:`step`'s) with the integrated x̂ and φ̂."""
        if self._update is None:
            return result
        self._integrate()
        return replace(result, x_hat=self.x_hat.copy(), phi_hat=self.phi_hat.copy())

    def _integrate(self) -> None:
        """A pending step's integration (see :meth:`law`), if there is one."""
        if self._update is None:
            return
        (F, s_q, saturated, elapsed, x_hat_dot, sample), self._update = self._update, None
        if not (saturated and self.gains.anti_windup):
            self._adapt(F, s_q, elapsed)
        self._integrate_observer(elapsed, x_hat_dot, sample)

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
        """The paper's law for one sample: q̇_r (16), q̈_r (19)-(20), τ (23); the integration of
        (30), (33) left pending (``adapt``) for :meth:`finish`; the result holds the x̂ and φ̂ τ was
        computed with."""
        T_e, J = self.robot.kinematics(q)
        D, z = self._image_terms(T_e, J, y)
        Bd_x = jac.B_dot_x(D, z, qd, yd)  # Ḃ [x̂; 1], shared by (16) and (30)
        dy = y - self.y_d
        qd_r, delta, D_pinv = self._nominal_velocity(q, dy, D, z, Bd_x)
        if self.observes:
            x_hat_dot, xi = self.observer_rate(T_e, J, y, qd, yd, Bd_x)
        else:
            x_hat_dot, xi = (
                np.zeros(3),
                jac.B_matrix(self.camera, T_e, y) @ jac.homogeneous(self.x_hat),
            )
        qdd_r = self.nominal_acceleration(q, y, qd, yd, x_hat_dot, qd_r)
        w = self.gains.accel_weight
        if w > 0 and qdd is not None and ydd is not None:
            qdd_r = qdd_r + w * D_pinv @ (D @ qdd - z * ydd)
        s_y = yd + self.lam * dy
        s_q = qd - qd_r
        F = self.robot.regressor(q, qd, qd_r, qdd_r)
        # the image term sees the bounded reference too: ẑ s_y − D̂ δ = D̂ s_q by (36), so a
        # joint held at its limit is not pushed through it by the image error
        s_image = z * s_y - D @ delta
        tau = F @ self.phi_hat - self.K1 @ s_q - D.T @ (self.K2 @ s_image)
        if np.count_nonzero(self.K3):  # the robust term (none with K3 = 0, the default)
            eps = self.gains.boundary
            sgn = np.minimum(np.maximum(s_q / eps, -1.0), 1.0) if eps > 0 else np.sign(s_q)
            tau = tau - self.K3 * sgn
        tau, saturated = self._limit(tau)
        self.last_tau = tau
        if adapt:
            sample = (T_e, J, y, qd, yd)
            self._update = (F, s_q, saturated, min(dt, MAX_ELAPSED), x_hat_dot, sample)
        return StepResult(
            tau, dy, s_y, s_q, qd_r, z, self.x_hat.copy(), xi, self.phi_hat.copy(), saturated,
            self.limits.near(q, 2 * self.gains.limit_margin),
        )  # fmt: skip

    def _integrate_observer(self, elapsed: float, x_hat_dot: np.ndarray, sample: tuple) -> None:
        """x̂ over ``elapsed`` s in Euler sub-steps ≤ MAX_SUBSTEP, (30) re-evaluated at each
        (at the sample: ``sample`` = (T_e, J, y, q̇, ẏ)); once per control period
        as the paper integrates when ``elapsed`` is one period."""
        n_sub = max(1, math.ceil(elapsed / MAX_SUBSTEP - 1e-9))
        h = elapsed / n_sub
        for i in range(n_sub):
            if i > 0 and self.observes:
                x_hat_dot = self.observer_rate(*sample)[0]
            self.x_hat = self.x_hat + h * x_hat_dot

    def predict(
        self,
        q: np.ndarray,
        qd: np.ndarray,
        y: np.ndarray,
        yd: np.ndarray,
        qdd: np.ndarray | None,
        ydd: np.ndarray | None,
        h: float,
        period: float,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(q, q̇, y, ẏ) predicted h [s] ahead (an addition to the paper, for actuation delay).

        Over [t, t + h] the commands already sent act: the one computed j periods ago over
        [t − j T + h, t − (j − 1) T + h] (T = ``period``), so piece by piece
        q̈ = H⁻¹(τ_j − C q̇ − g − b q̇) by the nominal model (the URDF's; its error enters
        only as ½ q̈ h²), in second-order Taylor steps; the image moves with
        ÿ = Ĵ q̈ + (the object's part), Ĵ = D̂/ẑ: ``ydd`` is ÿ − Ĵ ``qdd`` as the rate
        estimators give it (ego_motion: the object's part with ``qdd`` = 0).
        """
        J_img = self.image_jacobian(q, y)
        known = np.zeros(2) if ydd is None else np.asarray(ydd, dtype=float)
        if ydd is not None and qdd is not None:
            known = known - J_img @ np.asarray(qdd, dtype=float)
        pieces = max(1, int(np.ceil(h / period - 1e-9)))
        for j in range(pieces, 0, -1):
            length = h - (j - 1) * period - max(0.0, h - j * period)
            tau = self.sent[-min(j, len(self.sent))]
            acc = self.robot.forward_dynamics(q, qd, tau)
            y_acc = J_img @ acc + known
            q, qd = q + length * qd + 0.5 * length**2 * acc, qd + length * acc
            y, yd = y + length * yd + 0.5 * length**2 * y_acc, yd + length * y_acc
        return q, qd, y, yd

    def image_jacobian(self, q: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Ĵ = D̂ / ẑ (2, n): image velocity per joint rate for the estimated point.

        Initialises x̂ on the ray through y if it is not set yet.
        """
        self._integrate()
        T_e, J = self.robot.kinematics(np.asarray(q, dtype=float))
        if self.x_hat is None:
            self.x_hat = initial_x_hat(self.camera, T_e, y, self.gains.nominal_depth)
        D, z = self._image_terms(T_e, J, np.asarray(y, dtype=float))
        return D / z

    def hold(self, q: np.ndarray, qd: np.ndarray, damping: float) -> np.ndarray:
        """Safe-hold torque (n,): gravity compensation minus damping·q̇, the gravity of the
        current φ̂ projected onto the physical set (masses ≥ 10 % of their initial value,
        pseudo-inertias ⪰ 0: :mod:`~vtrack_ros.core.physical`)."""
        self._integrate()
        phi = self.physical.project(self.phi_hat)
        tau = self.robot.gravity_regressor(np.asarray(q, dtype=float)) @ phi
        self.last_tau = self._limit(tau - damping * np.asarray(qd, dtype=float))[0]
        self.sent.append(self.last_tau)  # in flight too, for a prediction after the hold
        return self.last_tau

    def _limit(self, tau: np.ndarray) -> tuple[np.ndarray, bool]:
        """(τ clipped to the torque limit, whether it was clipped); raises FloatingPointError
        for a non-finite τ. (np.count_nonzero on the masks: a fraction of np.all's cost.)"""
        if np.count_nonzero(np.isfinite(tau)) < len(tau):
            raise FloatingPointError("controller produced a non-finite torque")
        lim = self.options.torque_limit
        if lim is None:
            return tau, False
        clipped = np.minimum(np.maximum(tau, -lim), lim)
        return clipped, np.count_nonzero(clipped != tau) > 0
