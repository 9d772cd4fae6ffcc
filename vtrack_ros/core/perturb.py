"""A plant whose dynamic parameters are not the controller's: seeded, physically consistent errors.

``--param-scale`` scales every parameter by one factor, an error the regressor (11)
represents along a single direction of φ. Here each physical quantity of each body gets its own
random relative error up to F, drawn in a parametrisation in which every draw is a physical
body, then the 10 parameters of (9) are rebuilt from it:

- mass m' = m (1 + F u), u ∈ [−1, 1], so m' > 0 for F < 1;
- centre of mass c'ᵢ = cᵢ (1 + F uᵢ) per component (a component that is 0 stays 0: a
  symmetric link stays symmetric);
- the inertia about the COM through its second moments Σ = ½ tr(I) 𝟙 − I = R diag(σ) Rᵀ
  (σᵢ = ∫ rᵢ² dm ≥ 0 along the principal axes): σ'ᵢ = σᵢ (1 + F uᵢ) and the principal axes R
  turned about a random axis by up to F/10 rad (F = 0.3: 1.7°; larger turns would pour a thin
  rod's transverse inertia into its tiny axial one); I' = tr(Σ') 𝟙 − Σ'. Every σ'ᵢ ≥ 0
  makes I' positive semi-definite and satisfy the triangle inequality I'ᵢ + I'ⱼ ≥ I'ₖ (the
  pseudo-inertia [[Σ' + m' c' c'ᵀ, m' c'], [m' c'ᵀ, m']] is then positive semi-definite,
  definite when the original is);
- motor armature, viscous and Coulomb friction per joint × (1 + F u) ≥ 0 (the Coulomb
  parameters last, so the other draws are those of a model without them).

The draws come from ``numpy.random.default_rng(seed)`` in the model's joint order.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from vtrack_ros.core.robot import RobotModel

AXIS_TURN = 0.1  # [rad] largest turn of the principal axes per unit of F


def _factors(rng: np.random.Generator, F: float, size: int) -> np.ndarray:
    """(size,) independent factors 1 + F u, u uniform in [−1, 1]."""
    return 1.0 + F * rng.uniform(-1.0, 1.0, size)


def _rotation(rng: np.random.Generator, angle: float) -> np.ndarray:
    """A rotation (3, 3) by a uniform angle in [0, ``angle``] rad about a uniform random axis."""
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    return pin.exp3(axis * angle * rng.uniform(0.0, 1.0))


def perturb_inertia(inertia: pin.Inertia, F: float, rng: np.random.Generator) -> pin.Inertia:
    """One body's inertia with independent relative errors up to F (module docstring)."""
    I_c = np.asarray(inertia.inertia)  # about the COM, body axes
    Sigma = 0.5 * np.trace(I_c) * np.eye(3) - I_c
    sigma, R = np.linalg.eigh(0.5 * (Sigma + Sigma.T))
    sigma = np.maximum(sigma, 0.0)  # rounding of a flat body's zero second moment
    m = inertia.mass * _factors(rng, F, 1)[0]
    c = np.asarray(inertia.lever) * _factors(rng, F, 3)
    sigma = sigma * _factors(rng, F, 3)
    R = _rotation(rng, AXIS_TURN * F) @ R
    Sigma_new = R @ np.diag(sigma) @ R.T
    I_new = np.trace(Sigma_new) * np.eye(3) - Sigma_new
    return pin.Inertia(m, c, 0.5 * (I_new + I_new.T))


def perturb_parameters(robot: RobotModel, F: float, seed: int) -> RobotModel:
    """A copy of ``robot`` for the plant: every body's m, c, principal second moments and axes,
    every armature, viscous and Coulomb friction perturbed independently by a relative error
    up to F (0 ≤ F < 1).

    F = 0 gives the original parameters (to rounding). Raises ValueError for F outside [0, 1).
    """
    if not 0.0 <= F < 1.0:
        raise ValueError(f"parameter error F must be in [0, 1) to keep masses positive; got {F}")
    rng = np.random.default_rng(seed)
    model = robot.model.copy()
    for j in range(1, model.njoints):
        model.inertias[j] = perturb_inertia(model.inertias[j], F, rng)
    model.armature = np.asarray(model.armature) * _factors(rng, F, robot.n)
    friction = robot.friction * _factors(rng, F, robot.n)
    coulomb = robot.coulomb * _factors(rng, F, robot.n)
    return RobotModel(model, robot.frame, friction, coulomb)
