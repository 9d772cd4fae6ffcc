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
    K3 [N m]; K4 [1/s]; ``adapt_gain`` γ [1/(N m s)·(unit of φ)²], the adaptation gain matrix
    K5⁻¹ = γ diag(scale_i²), scale_i = max(|φ̂(0)_i|, floor of its kind) (so masses and
    inertias, three orders of magnitude apart, adapt at comparable relative rates).
    """

    lam: float | tuple[float, ...] = 20.0
    K1: float | tuple[float, ...] = 0.5
    K2: float | tuple[float, ...] = 5.0e-8
    K3: float | tuple[float, ...] = 0.0
    boundary: float = 0.05  # rad/s: boundary layer of sgn(s_q); 0 = the paper's sgn
    K4: float | tuple[float, ...] = 5.0
    adapt_gain: float = 500.0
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
            if f.name in per and arr.size not in (1, per[f.name]):
                raise GainError(
                    f"gain {f.name}: expected 1 or {per[f.name]} values, got {arr.size}"
                )
            if not np.all(np.isfinite(arr)):
                raise GainError(f"gain {f.name}: must be finite, got {value}")
            positive = f.name in ("lam", "K1", "K4", "pinv_damping", "ibvs_kv", "nominal_depth")
            if positive and np.any(arr <= 0):
                raise GainError(f"gain {f.name}: must be > 0, got {value}")
            if np.any(arr < 0):
                raise GainError(f"gain {f.name}: must be ≥ 0, got {value}")
        if self.accel_weight > 1:
            raise GainError(f"gain accel_weight: must be in [0, 1], got {self.accel_weight}")
        return self

    def vec(self, name: str, size: int) -> np.ndarray:
        """Gain ``name`` as a (size,) vector."""
        return np.broadcast_to(np.asarray(getattr(self, name), dtype=float), (size,)).copy()

    def with_values(self, **changes: object) -> Gains:
        """A copy with some gains changed (lists become tuples)."""
        fixed = {k: tuple(v) if isinstance(v, list) else v for k, v in changes.items()}
        return replace(self, **fixed)


@dataclass(frozen=True)
class ControllerOptions:
    """Which parts of the paper's controller run (the baselines switch them off)."""

    controller_type: str = "paper"
    torque_limit: np.ndarray | None = field(default=None)  # (n,) [N m]; None = no clipping

    def __post_init__(self) -> None:
        if self.controller_type not in CONTROLLER_TYPES:
            allowed = ", ".join(CONTROLLER_TYPES)
            raise GainError(f"controller_type {self.controller_type!r}: use one of {allowed}")
