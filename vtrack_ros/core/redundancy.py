"""Redundancy and joint limits in the nominal velocity q̇_r (an addition to the paper's (16)).

With n > 2 joints the image task D̂ q̇ = ẑ ẏ_r leaves an (n − 2)-dimensional null space in
which the paper's q̇_r = −D̂⁺(…) is silent, so a 6- or 7-DOF arm drifts or folds there. The
posture term −k_null (I − D̂⁺D̂)(q − q_posture) is added to q̇_r: it lies in the null space of
D̂ (exactly with the undamped D̂⁺), so D̂ s_q = ẑ s_y (36) still holds and the paper's
analysis of the image error is untouched; the torque law's K1 s_q then drives the posture.

Joint limits act on q̇_r too, as a velocity damper: near a limit the speed toward it is
bounded by ``gain`` · (distance to the limit − margin), so a joint approaches its limit
exponentially and never crosses it (a joint already beyond limit − margin is driven back);
and every |q̇_r,i| is clipped to the URDF's velocity limit. The torque law tracks the
bounded q̇_r through K1 s_q; the image task gives way where a joint is held at its limit.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from vtrack_ros.core.robot import RobotModel


@dataclass(frozen=True)
class JointLimits:
    """Position bounds [rad] and speed bounds [rad/s] per joint (n,), ±inf where none."""

    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    kept: dict = field(default_factory=dict, compare=False, repr=False)  # bounds made once

    @classmethod
    def of(cls, robot: RobotModel) -> JointLimits:
        """From the URDF as pinocchio reads it: a joint without limits (continuous, or
        lower = upper) gets ±inf; a velocity limit ≤ 0 means none."""
        m = robot.model
        lo = np.array(m.lowerPositionLimit, dtype=float)
        hi = np.array(m.upperPositionLimit, dtype=float)
        free = ~(hi > lo) | (np.abs(lo) > 1e10) | (np.abs(hi) > 1e10)
        vel = np.array(m.velocityLimit, dtype=float)
        return cls(
            np.where(free, -np.inf, lo),
            np.where(free, np.inf, hi),
            np.where(vel > 0, vel, np.inf),
        )

    def near(self, q: np.ndarray, margin: float) -> np.ndarray:
        """(n,) bool: joints within ``margin`` of a limit, or beyond it (the bounds made once
        per margin)."""
        if margin not in self.kept:
            self.kept[margin] = (self.lower + margin, self.upper - margin)
        low, high = self.kept[margin]
        return (q <= low) | (q >= high)

    def free_zone(self, gain: float, margin: float) -> tuple[np.ndarray, ...]:
        """(low, high, −velocity) (n,) each: q ∈ [low, high] is where the velocity damper of
        :func:`limit_velocity` allows more than the velocity limit both ways (beyond
        margin + v/gain of both limits, 0.1 % + 1 nrad to spare for rounding), so that its
        bounds are ±v exactly; empty (low > high or NaN) where there is none. Made once per
        (gain, margin)."""
        key = (gain, margin)
        if key not in self.kept:
            reach = 1.001 * self.velocity / gain + 1e-9 if gain > 0 else np.inf
            with np.errstate(invalid="ignore"):  # inf − inf where nothing bounds a joint
                low, high = self.lower + margin + reach, self.upper - margin - reach
            self.kept[key] = (low, high, -self.velocity)
        return self.kept[key]


def null_space_projector(D: np.ndarray, D_pinv: np.ndarray) -> np.ndarray:
    """I − D⁺D (n, n); D (2, n), D⁺ (n, 2). D (I − D⁺D) = 0 when D⁺ is the exact pseudo-inverse."""
    return np.eye(D.shape[1]) - D_pinv @ D


def posture_velocity(
    D: np.ndarray, D_pinv: np.ndarray, q: np.ndarray, q_posture: np.ndarray, gain: float
) -> np.ndarray:
    """−k (I − D⁺D)(q − q_posture) (n,) [rad/s]: the posture error seen from the null space
    (as e − D⁺(D e), e = q − q_posture: no n × n projector)."""
    e = q - q_posture
    return -gain * (e - D_pinv @ (D @ e))


def limit_velocity(
    qd_r: np.ndarray, q: np.ndarray, limits: JointLimits, gain: float, margin: float
) -> np.ndarray:
    """q̇_r (n,) bounded by the joint limits (velocity damper) and the velocity limits.

    q̇_r,i ∈ [−gain (q_i − lower_i − margin), gain (upper_i − margin − q_i)] ∩ [−v_i, v_i];
    the position bound wins where the two conflict (a joint beyond limit − margin is sent
    back at a speed no larger than v_i).

    Two ways to the same result: with every joint in :meth:`JointLimits.free_zone` the
    bounds are ±v exactly, and the check and the clip take five numpy calls, the bounds in
    general (:func:`_damped_bounds`) thirteen; this runs twice a control step
    (test_core_arms pins the two bit for bit).
    """
    low, high, v_neg = limits.free_zone(gain, margin)
    if np.count_nonzero((q >= low) & (q <= high)) == len(q):
        return np.maximum(np.minimum(qd_r, limits.velocity), v_neg)
    return _damped_bounds(qd_r, q, limits, gain, margin)


def _damped_bounds(
    qd_r: np.ndarray, q: np.ndarray, limits: JointLimits, gain: float, margin: float
) -> np.ndarray:
    """:func:`limit_velocity`'s bounds wherever q is."""
    v, v_neg = limits.velocity, limits.free_zone(gain, margin)[2]
    top = np.maximum(np.minimum(gain * (limits.upper - margin - q), v), v_neg)
    bottom = np.minimum(np.maximum(-gain * (q - limits.lower - margin), v_neg), v)
    # = min(max(q̇_r, bottom), max(top, bottom)), bottom where the two cross: one call less
    return np.maximum(np.minimum(qd_r, top), bottom)
