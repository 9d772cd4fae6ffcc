"""The sampled loops of the controller: their stable ranges at the control period, per joint
and per mode, and what to do when an arm is outside them (pure functions, no ROS).

The paper analyses (23), (30) and (33) in continuous time ((41)-(46)); the controller runs
once a period h, the torque computed from the state sampled at the period's start and held
(zero-order hold). Each loop below is a gain acting on a sampled state, and each has a bound.

**Velocity loop of one mode.** Inertia m, viscous friction b (the plant's, acting
continuously), a feedback k on the sampled velocity: m v̇ = −b v − k v_k over a period gives
v_{k+1} = μ v_k, μ = e^{−bh/m} − (1 − e^{−bh/m}) k/b (μ = 1 − hk/m at b = 0). It is stable for
k < k_max = b coth(bh/2m) (2m/h at b = 0: the per-period gain hk/m < 2; viscous friction
only widens the range, k_max ≥ max(2m/h, b)), and it does not reverse every period (μ ≥ 0)
for k ≤ b / (e^{bh/m} − 1) (m/h at b = 0). With φ̂ = φ the torque law (23) leaves
H ṡ_q = −K_s s_q, K_s = K1 + D̂ᵀK2D̂, so the loop gains are h·eig(H⁻¹K_s): with K1 = ω₁H̃ and
K2 = ω₂(D̂H̃⁻¹D̂ᵀ)⁻¹ (:func:`~vtrack_ros.core.gains.model_gains`) they are h·ω₁·m̃/m in every
mode of H and h·ω₂ more in the two image directions, the same on any arm as long as H̃ = H;
the inertia floor raises a light mode (m̃ > m) only as far as h·ω₁·m̃/m ≤ FLOOR_LOOP_GAIN. The
reference adds λ through H q̈_r (q̈_r ∋ −λ D̂⁺D̂ q̇) and the posture and limit gains likewise:
at the defaults h(ω₁ + ω₂ + λ) = 0.3 + 0.05 + 0.2 per period.

**Adaptation.** φ̂ steps by −h K5⁻¹ Fᵀ s_q once a period (33), so the torque error e = F φ̃
follows e⁺ = e − h F K5⁻¹ Fᵀ s while s⁺ = s − h H⁻¹(K_s s − e). For one mode (a = hk/m,
β = h²g/m, g = F K5⁻¹ Fᵀ) the poles solve z² − (2 − a) z + 1 − a + β = 0, inside the unit
circle (Jury) iff β < a < 2 + β/2: h g < k, the torque one step adds must stay below the
damping torque it answers. For the arm: h λmax(K_s⁻¹ F K5⁻¹ Fᵀ) < 1, which the controller
keeps at ADAPT_LOOP_GAIN through the trace, cutting the parameters with the largest parts
of it first (:meth:`TrackingController._adapt`); this departs from (33), as does the step's
clip at ADAPT_STEP of each parameter's scale. A Coulomb parameter feeds φ̂_c/ε·q̇_r forward,
a position gain; :func:`~vtrack_ros.core.gains.coulomb_limit` bounds it for the same reason.

**Others.** The observer (30) makes ξ decay at K4: h·K4 < 1; the kinematic baseline's
velocity loop τ = F(q, q̇, q̇, k_v(q̇_d − q̇)) φ̂ has the per-period gain h·k_v (the model's
inertia cancels). A plant that integrates the viscous friction explicitly needs a step below
2m/b (:func:`stable_physics_step`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vtrack_ros.core.controller import TrackingController
from vtrack_ros.core.gains import ADAPT_LOOP_GAIN, LEAST_MODE

NO_REVERSAL = 1.0  # per-period gain above which a loop reverses its sign every period
UNSTABLE = 2.0  # per-period gain at which it diverges (no friction)
LEAST_INERTIA = 1e-9  # kg m²: a joint's free inertia below this has none the model can use
RESOLUTION_SPEED = 0.05  # rad/s: one torque quantum may change a joint's speed by this a period


def stable_velocity_gain(inertia: float, damping: float, period: float) -> float:
    """k_max [N m s/rad]: the largest sampled velocity gain the mode (m, b) holds at period h,
    b coth(bh / 2m), 2m/h without friction."""
    x = damping * period / (2.0 * inertia)
    return 2.0 * inertia / period if x < 1e-8 else damping / math.tanh(x)


def period_multiplier(inertia: float, damping: float, gain: float, period: float) -> float:
    """μ: the velocity of the mode (m, b) under the held feedback k is μ times the last one
    after a period (stable for |μ| < 1; μ < 0 reverses it every period)."""
    decay = math.exp(-damping * period / inertia)
    if damping * period / inertia < 1e-8:
        return 1.0 - period * gain / inertia
    return decay - (1.0 - decay) * gain / damping


def stable_physics_step(inertia: float, damping: float) -> float:
    """The largest explicit step [s] of m v̇ = −b v (2m/b; inf without friction)."""
    return math.inf if damping <= 0 else 2.0 * inertia / damping


@dataclass(frozen=True)
class JointStability:
    """One joint at q_posture (units in brackets)."""

    name: str
    inertia: float  # H_ii with armature [kg m²]
    free_inertia: float  # 1 / (H⁻¹)_ii: seen with the other joints free [kg m²]
    damping: float  # the URDF's viscous friction b [N m s/rad]
    armature: float  # [kg m²]
    K1: float  # diagonal of K1 [N m s/rad]
    image: float  # diagonal of D̂ᵀK2D̂ [N m s/rad]
    gain_limit: float  # k_max at the period of the joint alone, the others free [N m s/rad]
    loop_gain: float  # h (H⁻¹(K1 + D̂ᵀK2D̂))_ii: its share of the modes' per-period gains
    physics_step: float  # stable explicit step of its viscous friction [s]


@dataclass(frozen=True)
class Problem:
    """Something that keeps a joint or loop from working at the period, and the fix."""

    level: str  # "warning" or "refused"
    joint: str  # the joint (or loop) it is about
    what: str
    fix: str

    def line(self) -> str:
        return f"{self.level}: {self.joint}: {self.what}; {self.fix}"


@dataclass(frozen=True)
class StabilityReport:
    """The sampled loops of a controller at its posture, for the control period."""

    period: float  # [s]
    joints: tuple[JointStability, ...]
    mode_loop_gains: np.ndarray  # (n,) h·eig(H⁻¹ K_s), ascending
    adaptation_loop: float  # h·tr(K_s⁻¹ F K5⁻¹ Fᵀ) with F the gravity regressor at rest
    loops: dict[str, float]  # per-period gains of the other loops, by gain name
    problems: tuple[Problem, ...]

    @property
    def verdict(self) -> str:
        """ "ready", "warnings" or "refused"."""
        levels = {p.level for p in self.problems}
        return "refused" if "refused" in levels else "warnings" if levels else "ready"


def analyse(
    controller: TrackingController,
    period: float,
    physics_period: float | None = None,
    torque_resolution: np.ndarray | float | None = None,
) -> StabilityReport:
    """The report of ``controller`` (its posture set; its gains re-derived for ``period`` if
    they were for another) at the control period [s].

    ``physics_period`` [s]: a plant step to check against each joint's viscous friction;
    ``torque_resolution`` [N m] (scalar or (n,)): the smallest torque step of the drives,
    default the effort limit / 2¹² (a 12-bit command); 0 skips the check."""
    c = controller
    if c.q_posture is None:
        raise ValueError("stability: the controller has no posture yet (set_posture)")
    if not 0 < period < math.inf:
        raise ValueError(f"stability: control period must be > 0 s, got {period}")
    if c.period != period:
        c.set_posture(c.q_posture, period)
    robot, g, q = c.robot, c.gains, c.q_posture
    names = robot.joint_names
    H = robot.mass_matrix(q)
    D = c.posture_image_jacobian()
    image = D.T @ c.K2 @ D
    K_s = c.K1 + image
    problems: list[Problem] = []
    H_inv = np.linalg.inv(H + LEAST_MODE * np.eye(len(H)))  # a massless joint: ~1/LEAST_MODE
    free = 1.0 / np.diag(H_inv)
    damping = np.asarray(robot.friction, dtype=float)
    armature = np.asarray(robot.model.armature, dtype=float)
    resolution = _resolution(robot, torque_resolution)
    loop = H_inv @ K_s  # (n, n): ṡ_q = −H⁻¹K_s s_q
    joints = []
    for i, name in enumerate(names):
        m, b = free[i], damping[i]
        if m < LEAST_INERTIA:
            problems.append(Problem(
                "refused", name, f"free inertia {m:.2g} kg m² (none the model can control)",
                "add its motor's armature to the URDF (<transmission> rotorInertia or "
                "armature=) or lock it (leave it out of joints)",
            ))  # fmt: skip
            m = LEAST_INERTIA
        joints.append(JointStability(
            name, float(H[i, i]), float(m), float(b), float(armature[i]), float(c.K1[i, i]),
            float(image[i, i]), stable_velocity_gain(m, b, period), period * loop[i, i],
            stable_physics_step(m, b),
        ))  # fmt: skip
        if H[i, i] < g.inertia_floor:
            problems.append(Problem(
                "warning", name, f"inertia {H[i, i]:.2g} kg m² below inertia_floor "
                f"{g.inertia_floor:g}: its gains come from this inertia",
                "if the real joint has a geared motor, give its armature in the URDF",
            ))  # fmt: skip
        if resolution[i] > 0 and resolution[i] * period / m > RESOLUTION_SPEED:
            problems.append(Problem(
                "warning", name, f"one torque step ({resolution[i]:.2g} N m) changes its speed "
                f"by {resolution[i] * period / m:.2g} rad/s a period",
                "lock it, raise rate_hz, or add its motor's armature to the URDF",
            ))  # fmt: skip
        if physics_period is not None and physics_period >= joints[-1].physics_step:
            problems.append(Problem(
                "warning", name, f"its viscous friction {b:g} N m s/rad on {m:.2g} kg m² needs "
                f"an explicit physics step below {joints[-1].physics_step:.2g} s",
                f"integrate the friction implicitly or step below that (now {physics_period:g} s)",
            ))  # fmt: skip
    modes, vectors = np.linalg.eig(loop)
    order = np.argsort(modes.real)
    modes, vectors = period * modes.real[order], vectors.real[:, order]
    for gain, v in zip(modes, vectors.T, strict=True):
        if gain >= NO_REVERSAL:
            joint = names[int(np.argmax(np.abs(v)))]
            what = "diverges" if gain >= UNSTABLE else "reverses every period"
            problems.append(Problem(
                "refused" if gain >= UNSTABLE else "warning", joint,
                f"velocity loop gain {gain:.2g} per period ({what}; stable below 2)",
                "lower bandwidth, image_bandwidth or K1/K2, raise rate_hz, or add armature",
            ))  # fmt: skip
    F = robot.gravity_regressor(q)
    W = np.linalg.solve(np.linalg.cholesky(0.5 * (K_s + K_s.T)), F)
    adaptation = period * float(np.sum(W * W @ c.Gamma))
    if adaptation > ADAPT_LOOP_GAIN:
        problems.append(Problem(
            "warning", "adapt_gain", f"adaptation loop {adaptation:.2g} per period at rest "
            f"(bounded at {ADAPT_LOOP_GAIN:g}: φ̂ adapts {adaptation / ADAPT_LOOP_GAIN:.2g}× "
            "slower than adapt_gain says)",
            "expected on light arms; raise rate_hz to adapt faster",
        ))  # fmt: skip
    loops = {
        "lam": period * float(np.max(c.lam)), "K4": period * float(np.max(c.K4)),
        "null_gain": period * g.null_gain, "limit_gain": period * g.limit_gain,
        "ibvs_kv": period * g.ibvs_kv,
    }  # fmt: skip
    for name, gain in loops.items():
        if gain >= NO_REVERSAL:
            problems.append(Problem(
                "warning", name, f"per-period gain {gain:.2g} (reverses above 1, diverges "
                "above 2)", f"lower {name} below {NO_REVERSAL / period:g} or raise rate_hz",
            ))  # fmt: skip
    return StabilityReport(period, tuple(joints), modes, adaptation, loops, tuple(problems))


def _resolution(robot, torque_resolution: np.ndarray | float | None) -> np.ndarray:
    """(n,) torque step of each drive [N m]."""
    if torque_resolution is None:
        limit = np.asarray(robot.effort_limit, dtype=float)
        return np.where(np.isfinite(limit) & (limit > 0), limit / 2.0**12, 0.0)
    return np.broadcast_to(np.asarray(torque_resolution, dtype=float), (robot.n,)).copy()
