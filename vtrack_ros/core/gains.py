"""Controller gains and options, validated: a bad value raises ``GainError`` naming it."""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace

import numpy as np

CONTROLLER_TYPES = ("paper", "no_adaptation", "no_observer", "kinematic_ibvs")


class GainError(ValueError):
    """A gain of the wrong length or sign; the message names it."""


@dataclass(frozen=True)
class Gains:
    """Gains of the torque law (23), the observer (30) and the adaptation (33).

    Scalars or per-axis sequences: ``lam``, ``K2``, ``K4`` per image axis (2), ``K1``, ``K3``
    per joint (n). Units: λ [1/s]; K1 [N m s/rad]; K2 [N m / (px² m)·s] on D̂ᵀ ẑ s_y;
    K3 [N m]; K4 [1/s]; ``adapt_gain`` γ [rad/s per (rad/s)·s], the adaptation gain matrix
    K5⁻¹ = γ diag(scale_i²) / h̄, scale_i = max(|φ̂(0)_i|, floor of its kind) (so masses and
    inertias, three orders of magnitude apart, adapt at comparable relative rates) and h̄ the
    mean diagonal of H̃(q_posture) [kg m²] (so the adaptation's speed relative to the arm's
    dynamics does not grow with the arm's size: on the 3-DOF arm h̄ = 0.0167 kg m²; without
    h̄ the gain that suits it makes a UR5 diverge). The default γ = 4 keeps a margin for
    actuation delay: at twice it the Panda diverges with 10 ms of delay.
    K5⁻¹'s values per parameter: :func:`adaptation_gain` (a joint's own inertia for its
    armature and friction; links the loop at rest barely sees raised to a floor).
    Each step is bounded for the sampled loop (ADAPT_LOOP_GAIN, ADAPT_STEP, the Coulomb
    parameters by :func:`coulomb_limit`; :meth:`TrackingController._adapt`).
    ``coulomb_scale`` [N m] is the floor of the Coulomb parameters (an addition to the paper's
    φ, :mod:`vtrack_ros.core.robot`), whose φ̂(0) is 0: 0.05 adapts them to a plant's 0.02 N m
    within 10 s (core/adaptation.py's _SCALE_FLOOR says why); 0 leaves
    them at φ̂(0), the paper's φ (config/paper_as_printed.yaml: its pure sgn K3 term and dry
    friction adapting at 0.05 diverge together).

    ``K1`` and ``K2`` empty (the default) mean *from the model* (:func:`model_gains`):
    K1 = ``bandwidth`` · H̃(q0) and K2 = ``image_bandwidth`` · (D̂ H̃⁻¹ D̂ᵀ)⁻¹, so the same
    numbers give the same closed-loop rates [rad/s] on any arm; given explicitly they are
    used as given. ``null_gain`` [1/s] pulls the null space of the image task toward the
    posture; ``limit_gain`` [1/s] and ``limit_margin`` [rad] bound q̇_r near a joint limit
    (:mod:`vtrack_ros.core.redundancy`). ``prediction`` [s]: the command is computed for the
    state predicted that far ahead, the time it takes to act (:meth:`TrackingController.step`);
    0 here and in config/controller.yaml (lockstep has no actuation delay to compensate, and
    a prediction without one made large target steps chatter at the torque limit); set it to
    the actuation delay (`vtrack simulate --actuation-delay` does; the node's
    ``prediction_measured`` adds the measured age of each joint state; bench/timing.py
    measures what it buys).
    ``anti_windup``: a step whose torque saturates does not adapt. ``physical_projection``:
    after each adaptation step φ̂ is projected onto the physically consistent parameters (per
    body a positive semi-definite pseudo-inertia and at least 10 % of the initial mass;
    armature and friction ≥ 0), exactly in the metric of K5 (:mod:`vtrack_ros.core.physical`),
    so the Lyapunov argument of (33) keeps holding. On by default: without it φ̂ ends
    non-physical in many of the robustness runs at nearly the same tracking
    (docs/results.md, sections 'Robustness' and 'Departures from the paper'). It must be
    the projection in K5's metric: one that keeps each body's centre of mass instead
    destabilises the delayed cases. The hold always uses the projected φ̂.
    """

    lam: float | tuple[float, ...] = 20.0
    K1: float | tuple[float, ...] = ()
    K2: float | tuple[float, ...] = ()
    bandwidth: float = 30.0  # rad/s: K1 = bandwidth · H̃(q0) when K1 is empty
    image_bandwidth: float = 5.0  # rad/s: K2 = image_bandwidth · Λ(q0) when K2 is empty
    inertia_floor: float = 1e-3  # kg m²: light modes of H raised toward this (effective_inertia)
    null_gain: float = 2.0  # 1/s: posture term in the null space of D̂; 0 = none
    limit_gain: float = 5.0  # 1/s: speed toward a joint limit ≤ limit_gain · distance
    limit_margin: float = 0.02  # rad: the limits are approached no closer than this
    prediction: float = 0.0  # s: the state is predicted this far ahead (actuation delay)
    anti_windup: bool = True  # no adaptation in a step whose torque saturates
    physical_projection: bool = True  # φ̂ projected onto physical parameters after (33)
    K3: float | tuple[float, ...] = 0.0
    boundary: float = 0.05  # rad/s: boundary layer of sgn(s_q); 0 = the paper's sgn
    K4: float | tuple[float, ...] = 5.0
    adapt_gain: float = 4.0
    coulomb_scale: float = 0.05  # N m: adaptation scale floor of φ̂'s Coulomb parameters; 0 = none
    accel_weight: float = 1.0  # weight of the q̈_r part that needs estimated q̈, ÿ (19)-(20)
    pinv_damping: float = 1.0  # μ of the damped pseudo-inverse of D̂ [px m/rad]
    phi_bound: float = 10.0  # projection: |φ̂_i − φ̂(0)_i| ≤ phi_bound · scale_i; 0 = off
    ibvs_kv: float = 30.0  # kinematic IBVS baseline: joint velocity loop gain [1/s]
    nominal_depth: float = 0.45  # m: initial x̂ on the first measured ray at this depth

    def validated(self, n: int) -> Gains:
        """Check signs and lengths for an n-joint arm; return self or raise GainError."""
        per = {"lam": 2, "K2": 2, "K4": 2, "K1": n, "K3": n}
        for f in fields(self):
            value = getattr(self, f.name)
            arr = np.atleast_1d(np.asarray(value, dtype=float))
            derived = f.name in ("K1", "K2") and arr.size == 0
            if f.name in per and arr.size not in (1, per[f.name]) and not derived:
                raise GainError(
                    f"gain {f.name}: expected 1 or {per[f.name]} values, got {arr.size}"
                )
            if not np.all(np.isfinite(arr)):
                raise GainError(f"gain {f.name}: must be finite, got {value}")
            positive = f.name in (
                "lam", "K1", "K4", "pinv_damping", "ibvs_kv", "nominal_depth", "bandwidth",
                "image_bandwidth", "inertia_floor",
            )  # fmt: skip
            if positive and np.any(arr <= 0):
                raise GainError(f"gain {f.name}: must be > 0, got {value}")
            if np.any(arr < 0):
                raise GainError(f"gain {f.name}: must be ≥ 0, got {value}")
        if self.accel_weight > 1:
            raise GainError(f"gain accel_weight: must be in [0, 1], got {self.accel_weight}")
        return self

    def from_model(self, name: str) -> bool:
        """Whether gain ``name`` (K1 or K2) is to be derived from the model (given empty)."""
        return np.asarray(getattr(self, name)).size == 0

    def vec(self, name: str, size: int) -> np.ndarray:
        """Gain ``name`` as a (size,) vector."""
        return np.broadcast_to(np.asarray(getattr(self, name), dtype=float), (size,)).copy()

    def with_values(self, **changes: object) -> Gains:
        """A copy with some gains changed (lists become tuples)."""
        fixed = {k: tuple(v) if isinstance(v, list) else v for k, v in changes.items()}
        return replace(self, **fixed)


# Per-period budgets of the sampled loops (module docstring of vtrack_ros.core.stability):
# a loop gain g = h·k/m_eff is stable below 2 and does not reverse every period below 1; the
# part the inertia floor may add to K1 is kept at half of that, the adaptation's at half of its
# limit h·λmax(K⁻¹ F K5⁻¹ Fᵀ) < 1, and no parameter moves by more than ADAPT_STEP of its scale.
FLOOR_LOOP_GAIN = 0.5  # h · λmax(H⁻¹ K1) the inertia floor may raise K1 to
ADAPT_LOOP_GAIN = 0.5  # h · tr(K⁻¹ F K5⁻¹ Fᵀ) per adaptation step, at most
ADAPT_STEP = 0.1  # |Δφ̂_i| ≤ ADAPT_STEP · scale_i per period
LEAST_MODE = 1e-12  # kg m²: least mode of H̃ (keeps K1 positive definite)
# Each link's body parameters adapt, at rest, with at least REST_LOOP_GAIN / (links whose
# gravity it sees) of the loop gain h·tr(K⁻¹ F K5⁻¹ Fᵀ) (2/5 of ADAPT_LOOP_GAIN in all),
# their γ raised at most REST_RAISE times
REST_LOOP_GAIN = 0.2
REST_RAISE = 300.0


def effective_inertia(
    H: np.ndarray, inertia_floor: float, bandwidth: float, period: float
) -> np.ndarray:
    """H̃ (n, n): H with its light modes raised toward ``inertia_floor``, as far as the
    sampled loop allows.

    H = V diag(m) Vᵀ (n, n; URDF inertias plus armature). A mode lighter than the floor gets
    m̃ = min(floor, c·m), c = max(1, FLOOR_LOOP_GAIN / (h·bandwidth)), so the per-period gain
    h·bandwidth·m̃/m of K1 = bandwidth·H̃ in that mode stays ≤ max(h·bandwidth,
    FLOOR_LOOP_GAIN): a 4e-5 kg m² wrist is controlled as what it is, not as 1e-3 kg m²
    (h·30·25 = 7.5 per period, a sign reversal every period). H̃ = H exactly when no mode is
    below the floor; a mode without inertia gets LEAST_MODE, so that K1 stays positive
    definite (such a joint cannot be controlled: :mod:`~vtrack_ros.core.stability` refuses it).
    """
    H = 0.5 * (H + H.T)
    m, V = np.linalg.eigh(H)
    if np.all(m >= inertia_floor):
        return H
    c = max(1.0, FLOOR_LOOP_GAIN / (period * bandwidth))
    m_floor = np.maximum(np.maximum(m, np.minimum(inertia_floor, c * m)), LEAST_MODE)
    return H + (V * (m_floor - m)) @ V.T


def coulomb_limit(
    free_inertia: np.ndarray, loop_gain: np.ndarray, period: float, rate: float, eps: float
) -> np.ndarray:
    """(n,) [N m]: the largest Coulomb parameter φ̂_c,i the sampled loop of joint i holds.

    The Coulomb column sat(q̇_r/ε) feeds φ̂_c/ε · q̇_r forward, and q̇_r = −rate·e follows the
    position error e (rate: λ, or the posture or limit gain): a position gain rate·(K + φ̂_c/ε)
    beside the velocity gain m·rate + K (K = K_s,ii, m the free inertia, a = h·K/m). The held
    double integrator m v̇ = −k_v v − k_p e is stable iff h k_p < 2 k_v (and h k_v/m < 2), so
    φ̂_c < ε m (2 − a + 2a/(h·rate)) / h; half of that is returned (none without a rate).
    """
    if rate <= 0:
        return np.full_like(free_inertia, np.inf)
    a = loop_gain
    return 0.5 * eps * free_inertia * (2.0 - a + 2.0 * a / (period * rate)) / period


def model_gains(
    H: np.ndarray,
    D: np.ndarray,
    bandwidth: float,
    image_bandwidth: float,
    inertia_floor: float,
    period: float,
) -> tuple[np.ndarray, np.ndarray]:
    """(K1 (n, n), K2 (2, 2)) for the closed-loop rates ``bandwidth``, ``image_bandwidth`` at
    the control period ``period`` [s].

    H (n, n) is the joint-space inertia at the start pose (URDF inertias plus armature) and
    D (2, n) the image Jacobian D̂ there, for a point on the optical axis at the nominal
    depth; H̃ = :func:`effective_inertia`. Then
    - K1 = bandwidth · H̃: the s_q loop H ṡ_q = −K1 s_q decays at ``bandwidth`` in every
      joint direction, a per-period gain h·bandwidth in every mode of H;
    - K2 = image_bandwidth · Λ, Λ = (D H̃⁻¹ Dᵀ)⁻¹ the inertia seen in the image directions:
      the image term −Dᵀ K2 ẑ s_y = −Dᵀ K2 D s_q (Property 2) makes D s_q = ẑ s_y decay at
      ``image_bandwidth`` more (H̃⁻¹DᵀΛD is a projection: h·image_bandwidth more per period
      in the image directions). Λ ∝ 1/|D|², so K2 scales as 1/(focal length² · lever²),
      which is what makes one number fit any camera in pixel units and any arm.
    Both are symmetric positive (semi-)definite, as the paper's Lyapunov argument needs.
    """
    H_eff = effective_inertia(H, inertia_floor, bandwidth, period)
    K1 = bandwidth * H_eff
    Lam = np.linalg.inv(D @ np.linalg.solve(H_eff, D.T))
    K2 = image_bandwidth * 0.5 * (Lam + Lam.T)
    return K1, K2


@dataclass(frozen=True)
class ControllerOptions:
    """Which parts of the paper's controller run (the baselines switch them off)."""

    controller_type: str = "paper"
    torque_limit: np.ndarray | None = field(default=None)  # (n,) [N m]; None = no clipping

    def __post_init__(self) -> None:
        if self.controller_type not in CONTROLLER_TYPES:
            allowed = ", ".join(CONTROLLER_TYPES)
            raise GainError(f"controller_type {self.controller_type!r}: use one of {allowed}")


def adaptation_gain(
    scales: np.ndarray,
    H_eff: np.ndarray,
    W: np.ndarray,
    adapt_gain: float,
    period: float,
) -> np.ndarray:
    """K5⁻¹ (n_phi,), constant and positive: γ scale_i² / h_i, φ ordered as
    :class:`~vtrack_ros.core.robot.RobotModel`'s (10 body parameters per link, then armature,
    viscous and Coulomb friction per joint); ``scales`` (n_phi,), ``H_eff`` H̃(q_posture)
    (n, n), ``W`` = K_s^(-1/2) F_g(q_posture) (n, n_phi), the gravity regressor at rest
    weighted by the sampled damping, ``period`` h [s].

    h_i is the inertia the parameter acts through, so that its loop runs at the same rate on
    any arm: a joint's armature and viscous friction, its own H̃_kk; the bodies and the
    Coulomb parameters h̄ = mean diag H̃, and a link whose gravity the loop at rest sees less
    than REST_LOOP_GAIN / (links seen) (a light wrist on a heavy arm, or a link near the
    axes) has its γ raised to that, at most REST_RAISE times: otherwise its weight is learnt
    on the arm's slowest time scale and stands as an image error. A departure from (33)'s
    scalar gain only in K5's values (constant, diagonal, positive: (41) holds as it is)."""
    n = len(H_eff)
    inertia = np.diag(H_eff)
    mean = float(np.mean(inertia))
    gamma = adapt_gain * scales**2 / mean
    gamma[10 * n : 12 * n] *= np.tile(mean / inertia, 2)  # armature, viscous friction
    link = period * (gamma[: 10 * n] * np.einsum("ij,ij->j", W[:, : 10 * n], W[:, : 10 * n]))
    link = link.reshape(n, 10).sum(axis=1)  # each link's part of the loop at rest
    seen = link > 1e-9 * max(float(link.max()), np.finfo(float).tiny)
    raise_ = np.ones(n)
    if np.any(seen):
        each = REST_LOOP_GAIN / np.count_nonzero(seen)
        raise_[seen] = np.clip(each / link[seen], 1.0, REST_RAISE)
    gamma[: 10 * n] *= np.repeat(raise_, 10)
    return gamma
