"""Depth-independent image Jacobian D (4), motion Jacobian B (5), Ḃ, depth z (2).

All functions take the end-effector pose ``T_e`` (4, 4) and its frame Jacobian ``J`` (6, n)
expressed in the LOCAL end-effector frame ([v; ω], pinocchio's ``pin.LOCAL``), so one
kinematics evaluation serves every matrix of a control step.

They run several times per control step on 2–4-vectors, where numpy's per-call overhead is
the cost, so each uses as few array operations as it can (no ``np.eye``, ``np.append`` or
``np.outer`` temporaries). T_e⁻¹, D, z and B are bit for bit the plain formulas'; Ḃ and
D⁺ (its 2 × 2 inverse written out) differ by rounding (≤ 1e-16 and 3e-16 relative), which the
controller's difference of q̇_r over 1e-6 s amplifies to ~1e-12 N m in τ (test_node_torques).
"""

from __future__ import annotations

import numpy as np

from vtrack_ros.core.camera import Camera

_LAST_ROW = np.array([0.0, 0.0, 0.0, 1.0])
_LAST_ROW.flags.writeable = False


def skew(w: np.ndarray) -> np.ndarray:
    """[w]× (3, 3) of w (3,)."""
    a, b, c = np.asarray(w, dtype=float).tolist()
    return np.array([[0.0, -c, b], [c, 0.0, -a], [-b, a, 0.0]])


_last_inverse: tuple[np.ndarray, np.ndarray] | None = None  # (T, T⁻¹) of a read-only T


def inverse_pose(T: np.ndarray) -> np.ndarray:
    """T⁻¹ (4, 4) of a homogeneous transform: [Rᵀ, −Rᵀ p; 0 0 0 1].

    A read-only T that owns its data cannot change (:meth:`RobotModel.kinematics` returns
    such poses), so the inverse of the last one is kept and handed out again, read-only, when
    the same T comes back: a control step inverts each pose it evaluates 2–4 times.
    """
    global _last_inverse
    last = _last_inverse
    if last is not None and last[0] is T:
        return last[1]
    Rt = T[:3, :3].T
    Ti = np.empty((4, 4))
    Ti[:3, :3] = Rt
    Ti[:3, 3] = -(Rt @ T[:3, 3])
    Ti[3] = _LAST_ROW
    if not T.flags.writeable and T.flags.owndata:
        Ti.flags.writeable = False
        _last_inverse = (T, Ti)
    return Ti


def homogeneous(x: np.ndarray) -> np.ndarray:
    """[x; 1] (4,) of a point x (3,) (a 4-vector is returned as it is)."""
    if len(x) != 3:
        return np.asarray(x, dtype=float)
    xh = np.empty(4)
    xh[:3] = x
    xh[3] = 1.0
    return xh


def image_row_matrix(camera: Camera, y: np.ndarray) -> np.ndarray:
    """P − y m3ᵀ (2, 4), the factor shared by B and D."""
    return camera.P - np.asarray(y, dtype=float)[:, None] * camera.m3


def depth(camera: Camera, T_e: np.ndarray, x: np.ndarray) -> float:
    """z = m3ᵀ T_e⁻¹ x (2): depth of point x in the camera frame (for any ρ, Property 2)."""
    return float(camera.m3 @ inverse_pose(T_e) @ homogeneous(x))


def B_matrix(camera: Camera, T_e: np.ndarray, y: np.ndarray) -> np.ndarray:
    """B(q, y) = (P − y m3ᵀ) T_e⁻¹ (2, 4), eq. (5); B x = 0 for the true point."""
    return image_row_matrix(camera, y) @ inverse_pose(T_e)


def D_matrix(
    camera: Camera, T_e: np.ndarray, J: np.ndarray, y: np.ndarray, x: np.ndarray
) -> np.ndarray:
    """D(q, y, x) = (P − y m3ᵀ) ∂(T_e⁻¹ x)/∂q (2, n), eq. (4).

    For a fixed point, p = T_e⁻¹ x moves as ∂p/∂q = −J_v + [p]× J_ω; the 4th row is zero.
    """
    Ti = inverse_pose(T_e)
    p = Ti[:3, :3] @ x[:3] + Ti[:3, 3] if len(x) == 3 else Ti[:3] @ x
    dp_dq = skew(p) @ J[3:] - J[:3]
    return image_row_matrix(camera, y)[:, :3] @ dp_dq


def B_dot(
    camera: Camera,
    T_e: np.ndarray,
    J: np.ndarray,
    y: np.ndarray,
    qd: np.ndarray,
    yd: np.ndarray,
) -> np.ndarray:
    """Ḃ (2, 4), the total time derivative of B(q(t), y(t)).

    Ḃ = −ẏ m3ᵀ T_e⁻¹ + (P − y m3ᵀ) d(T_e⁻¹)/dt, with
    d(T_e⁻¹)/dt = [−[ω]× Rᵀ, [ω]× Rᵀ p_e − v; 0 0] = −[ω]× T_e⁻¹[:3] − [0, v] and
    (v, ω) = J q̇ (local frame). The matrix itself: the controller applies Ḃ to x̂ only
    (:func:`B_dot_x`); the tests check Property 2 and the derivative against this.
    """
    Ti = inverse_pose(T_e)
    twist = J @ qd
    dTi = np.zeros((4, 4))
    dTi[:3] = skew(-twist[3:]) @ Ti[:3]
    dTi[:3, 3] -= twist[:3]
    return image_row_matrix(camera, y) @ dTi - np.asarray(yd, dtype=float)[:, None] * (
        camera.m3 @ Ti
    )


def B_dot_x(D: np.ndarray, z: float, qd: np.ndarray, yd: np.ndarray) -> np.ndarray:
    """Ḃ [x; 1] (2,) for the point x of D = D(q, y, x) (2, n) and z = z(q, x): D q̇ − z ẏ by
    Property 2 (z ẏ − D q̇ = −Ḃ ρ for any ρ; test_property_2_holds_for_any_rho). The
    controller needs Ḃ only applied to x̂, and D̂, ẑ at hand make it two operations instead
    of :func:`B_dot`'s matrix."""
    return D @ qd - z * yd


def inverse_2x2(A: np.ndarray, shift: float = 0.0) -> np.ndarray:
    """(A + shift I)⁻¹ (2, 2) by the adjugate over the determinant: numpy's general routines
    cost several times as much at this size. Raises LinAlgError, as numpy does, for a singular
    matrix (test_core_identities compares with numpy)."""
    (a, b), (c, d) = A.tolist()
    if shift:
        a, d = a + shift, d + shift
    det = a * d - b * c
    if det == 0.0 or det != det:
        raise np.linalg.LinAlgError("Singular matrix")
    return np.array([[d / det, -b / det], [-c / det, a / det]])


def damped_pinv(A: np.ndarray, damping: float) -> np.ndarray:
    """Aᵀ (A Aᵀ + μ² I)⁻¹ (A is k × m): the right pseudo-inverse, damped by μ.

    For k = 2 (the image task, twice a control step) the inverse is :func:`inverse_2x2`
    with the shift μ², a fraction of numpy's general inverse's cost at this size. For k > m
    (more image rows than joints: several points) A Aᵀ is singular and its shifted inverse
    ill-conditioned for a small μ, so the equal (AᵀA + μ² I)⁻¹ Aᵀ is solved instead (the
    damped least-squares solution).
    """
    k, m = A.shape
    if k > m:
        AtA = A.T @ A
        AtA.flat[:: m + 1] += damping**2
        return np.linalg.solve(AtA, A.T)
    AAt = A @ A.T
    if k == 2:
        return A.T @ inverse_2x2(AAt, damping**2)
    AAt.flat[:: k + 1] += damping**2  # + μ² I
    return A.T @ np.linalg.inv(AAt)
