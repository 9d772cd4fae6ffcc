"""The gains of :class:`~vtrack_ros.core.controller.TrackingController` made at the posture for
the control period, and the adaptation law (33) with its bounds for the sampled loop.

K1 and K2 given empty are derived from the model at q_posture (by default the first measured
q) for the control period (the first step's dt): :func:`~vtrack_ros.core.gains.model_gains`;
K5⁻¹ per parameter by :func:`~vtrack_ros.core.gains.adaptation_gain`; each adaptation step is
bounded for the sampled loop (:meth:`Adaptation._adapt`, :mod:`vtrack_ros.core.stability`).
"""

from __future__ import annotations

import math

import numpy as np

from vtrack_ros.core import jacobians as jac
from vtrack_ros.core.camera import initial_x_hat
from vtrack_ros.core.gains import (
    ADAPT_LOOP_GAIN,
    ADAPT_STEP,
    LEAST_MODE,
    Gains,
    adaptation_gain,
    coulomb_limit,
    effective_inertia,
    model_gains,
)
from vtrack_ros.core.physical import PhysicalSet
from vtrack_ros.core.robot import COULOMB_EPS

# smallest scale per kind of parameter, so zero entries of φ̂(0) still adapt (kg, kg m, kg m²,
# kg m², N m s/rad); the Coulomb parameters' is the gain coulomb_scale (N m): too small a floor
# learns a plant's dry friction slowly, too large one takes the lag of an actuation delay for
# dry friction (docs/results.md, section 'Robustness')
_SCALE_FLOOR = {"m": 1e-2, "mc": 1e-3, "I": 1e-5, "armature": 1e-4, "friction": 1e-3}
DEFAULT_PERIOD = 0.01  # s: the control period gains are derived for before a step gives one


def parameter_scales(
    names: list[str], phi0: np.ndarray, coulomb: float = Gains.coulomb_scale
) -> np.ndarray:
    """scale_i = max(|φ0_i|, floor of its kind) (n_phi,), for the per-parameter gain K5⁻¹;
    ``coulomb`` [N m]: the floor of the Coulomb parameters (the gain ``coulomb_scale``)."""
    floors = []
    for name in names:
        kind = name.split(".")[-1]
        named = kind in ("m", "armature", "friction", "coulomb")
        key = kind if named else kind[:2] if kind[0] == "m" else "I"
        floors.append(coulomb if key == "coulomb" else _SCALE_FLOOR[key])
    return np.maximum(np.abs(phi0), np.array(floors))


def water_fill(share: np.ndarray, total: float) -> np.ndarray:
    """σ (m,) in (0, 1]: σ_j = min(1, c / share_j) with c such that Σ σ_j share_j = total
    (< Σ share_j): the largest shares are cut to a common level c, the others kept."""
    s = np.sort(share)
    below = np.concatenate(([0.0], np.cumsum(s)[:-1]))  # Σ of the shares under the k-th
    level = (total - below) / (len(s) - np.arange(len(s)))  # c if the k-th on are cut
    c = level[np.argmax(level <= s)]
    with np.errstate(divide="ignore"):
        return np.minimum(1.0, c / share)


class Adaptation:
    """The gains and the adaptation of a :class:`~vtrack_ros.core.controller.TrackingController`
    (its ``robot``, ``camera``, ``n``, ``phi0``, ``y_d``, ``q_posture``, ``adapts`` and
    ``phi_hat``): set_gains, set_posture and the law (33) in :meth:`_adapt`."""

    def set_gains(self, gains: Gains) -> None:
        """Replace the gains (validated; raises GainError)."""
        if not hasattr(self, "period"):
            self.period = DEFAULT_PERIOD  # [s] the gains are derived for (set_posture)
        self.gains = gains.validated(self.n)
        g = self.gains
        self.scales = parameter_scales(self.robot.phi_names, self.phi0, g.coulomb_scale)
        self.physical = PhysicalSet.of(self.phi0, self.n, self.scales)
        # (33)'s bounds, made once: the box |φ̂ − φ̂(0)| ≤ phi_bound · scale (±inf with 0),
        # then armature, viscous and Coulomb friction ≥ 0 (the bodies' floor −inf)
        r = g.phi_bound * self.scales if g.phi_bound > 0 else np.full_like(self.scales, np.inf)
        floor = np.zeros_like(self.scales)
        floor[: 10 * self.n] = -np.inf
        self._phi_box = (self.phi0 - r, self.phi0 + r, floor)
        self.phi_bounds = self._phi_box  # and φ̂_c ≤ coulomb_limit once the posture is known
        self.lam = g.vec("lam", 2)
        self.K3, self.K4 = g.vec("K3", self.n), g.vec("K4", 2)
        self.K1: np.ndarray | None = None  # (n, n) once the posture is known
        self.K2: np.ndarray | None = None  # (2, 2)
        self.Gamma = np.zeros_like(self.scales)  # K5⁻¹ (n_phi,), once the posture is known
        if self.q_posture is not None:
            self._resolve_gains()

    def set_posture(self, q_posture: np.ndarray, period: float | None = None) -> None:
        """Set q_posture (n,) and derive the model gains there, for the control period
        ``period`` [s] (None: the one set before, at first DEFAULT_PERIOD; :meth:`step` sets
        its first dt)."""
        q_posture = np.asarray(q_posture, dtype=float)
        if q_posture.shape != (self.n,) or not np.all(np.isfinite(q_posture)):
            raise ValueError(f"q_posture: expected {self.n} finite values, got {q_posture}")
        if period is not None:
            if not 0 < period < math.inf:
                raise ValueError(f"control period: expected a time > 0 s, got {period}")
            self.period = float(period)
        self.q_posture = q_posture.copy()
        self._resolve_gains()

    def _resolve_gains(self) -> None:
        """K1 (n, n) and K2 (2, 2): explicit ones as diagonals, empty ones from the model at
        q_posture (a point on the ray through y_d at the nominal depth) for the control period
        ``self.period``; K5⁻¹ (n_phi,) and the sampled damping K_s = K1 + D̂ᵀK2D̂ there, whose
        Cholesky factor bounds each adaptation step (:meth:`_adapt`)."""
        g = self.gains
        D = self.posture_image_jacobian()
        H = self.robot.mass_matrix(self.q_posture)
        H_eff = effective_inertia(H, g.inertia_floor, g.bandwidth, self.period)
        K1, K2 = model_gains(H, D, g.bandwidth, g.image_bandwidth, g.inertia_floor, self.period)
        self.K1 = K1 if g.from_model("K1") else np.diag(g.vec("K1", self.n))
        self.K2 = K2 if g.from_model("K2") else np.diag(g.vec("K2", 2))
        self.inertia_scale = float(np.mean(np.diag(H_eff)))
        K_s = self.K1 + D.T @ self.K2 @ D
        self._K_s_root_inv = np.linalg.inv(np.linalg.cholesky(0.5 * (K_s + K_s.T)))
        W = self._K_s_root_inv @ self.robot.gravity_regressor(self.q_posture)
        Gamma = adaptation_gain(self.scales, H_eff, W, g.adapt_gain, self.period)
        self.Gamma = Gamma * self.adapts
        H_inv = np.linalg.inv(H + LEAST_MODE * np.eye(self.n))  # a massless joint: ~1/LEAST_MODE
        rate = max(float(np.max(self.lam)), g.null_gain, g.limit_gain)
        self.coulomb_limit = coulomb_limit(
            1.0 / np.diag(H_inv), self.period * np.diag(H_inv @ K_s), self.period, rate,
            COULOMB_EPS,
        )  # fmt: skip
        lower, upper, floor = self._phi_box
        upper = upper.copy()
        upper[-self.n :] = np.minimum(upper[-self.n :], self.coulomb_limit)
        self.phi_bounds = (lower, upper, floor)

    def posture_image_jacobian(self) -> np.ndarray:
        """D̂ (2, n) at q_posture for the point on the ray through y_d at the nominal depth:
        the image Jacobian the model gains are derived with."""
        T_e, J = self.robot.kinematics(self.q_posture)
        x = initial_x_hat(self.camera, T_e, self.y_d, self.gains.nominal_depth)
        return jac.D_matrix(self.camera, T_e, J, self.y_d, x)

    def gain_summary(self) -> str:
        """One line with the per-joint gains in use: diag K1 and the image term's joint gain
        diag(D̂ᵀ K2 D̂) at q_posture [N m s/rad] (for the node's start-up log)."""
        if self.q_posture is None:
            return "gains not resolved yet (no posture)"
        D = self.posture_image_jacobian()
        names = self.robot.joint_names
        k1 = ", ".join(f"{j} {v:.4g}" for j, v in zip(names, np.diag(self.K1), strict=True))
        k2 = ", ".join(
            f"{j} {v:.4g}" for j, v in zip(names, np.diag(D.T @ self.K2 @ D), strict=True)
        )
        source = {True: "from the model", False: "explicit"}
        H = self.robot.mass_matrix(self.q_posture)
        loop = self.period * np.linalg.eigvals(np.linalg.solve(H, self.K1 + D.T @ self.K2 @ D))
        return (
            f"K1 ({source[self.gains.from_model('K1')]}): {k1}; image term D̂ᵀK2D̂ "
            f"({source[self.gains.from_model('K2')]}): {k2}; K2 diag "
            f"{np.diag(self.K2).tolist()}; per-period loop gain at most "
            f"{loop.real.max():.3g} (h = {self.period:g} s; stable below 2)"
        )

    def _adapt(self, F: np.ndarray, s_q: np.ndarray, dt: float) -> None:
        """φ̂̇ = −K5⁻¹ Fᵀ s_q (33) over dt, bounded for the sampled loop, projected onto
        |φ̂ − φ̂(0)| ≤ bound · scale and onto armature, viscous and Coulomb friction ≥ 0, then
        (with ``physical_projection``) onto the physical set C.

        The bounds depart from (33): a step changes the torque of the next period by
        −dt F K5⁻¹ Fᵀ s_q, which the sampled loop s⁺ = s − h H⁻¹(K_s s − F φ̃) holds only
        while dt·λmax(K_s⁻¹ F K5⁻¹ Fᵀ) < 1 (:mod:`~vtrack_ros.core.stability`); the step is
        scaled down to ADAPT_LOOP_GAIN of that by its upper bound, the trace, taking from the
        parameters with the largest parts of it first (:func:`water_fill`: those a light
        joint feels; the others keep their gain), and then each parameter's step clipped to
        ADAPT_STEP of its scale. Both only shorten the step
        along −K5⁻¹ Fᵀ s_q (parameter by parameter, sign kept). Each projection is exact in
        the metric of the diagonal K5 onto a convex set that holds the true φ
        (C: :mod:`~vtrack_ros.core.physical`), so none moves φ̂ farther from it in that
        metric, and V (41) does not grow by them (test_equations)."""
        step = dt * self.Gamma * (F.T @ s_q)
        W = self._K_s_root_inv @ F  # (n, n_phi): tr(K_s⁻¹ F Γ Fᵀ) = Σ_j Γ_j |W_:j|²
        share = dt * self.Gamma * np.einsum("ij,ij->j", W, W)  # each parameter's part
        if share.sum() > ADAPT_LOOP_GAIN:
            step = step * water_fill(share, ADAPT_LOOP_GAIN)
        reach = ADAPT_STEP * self.scales
        phi = self.phi_hat - np.maximum(np.minimum(step, reach), -reach)
        lower, upper, floor = self.phi_bounds  # np.clip's result, cheaper; then the floor
        phi = np.maximum(np.minimum(np.maximum(phi, lower), upper), floor)
        if self.gains.physical_projection:
            phi = self.physical.project(phi)
        self.phi_hat = phi
