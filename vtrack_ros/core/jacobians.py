"""Depth-independent image Jacobian D (4), motion Jacobian B (5), Ḃ, depth z (2).

All functions take the end-effector pose ``T_e`` (4, 4) and its frame Jacobian ``J`` (6, n)
expressed in the LOCAL end-effector frame ([v; ω], pinocchio's ``pin.LOCAL``), so one
kinematics evaluation serves every matrix of a control step.
"""

from __future__ import annotations

import numpy as np

from vtrack_ros.core.camera import Camera


def skew(w: np.ndarray) -> np.ndarray:
    """[w]× (3, 3) of w (3,)."""
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def inverse_pose(T: np.ndarray) -> np.ndarray:
    """T⁻¹ (4, 4) of a homogeneous transform."""
    R, p = T[:3, :3], T[:3, 3]
    Ti = np.eye(4)
    Ti[:3, :3] = R.T
    Ti[:3, 3] = -R.T @ p
    return Ti


def homogeneous(x: np.ndarray) -> np.ndarray:
    """[x; 1] (4,) of a point x (3,) (a 4-vector is returned as it is)."""
    return np.append(x, 1.0) if len(x) == 3 else np.asarray(x, dtype=float)


def image_row_matrix(camera: Camera, y: np.ndarray) -> np.ndarray:
    """P − y m3ᵀ (2, 4), the factor shared by B and D."""
    return camera.P - np.outer(y, camera.m3)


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
    p = (inverse_pose(T_e) @ homogeneous(x))[:3]
    dp_dq = -J[:3] + skew(p) @ J[3:]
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
    d(T_e⁻¹)/dt = [−[ω]× Rᵀ, [ω]× Rᵀ p_e − v; 0 0] and (v, ω) = J q̇ (local frame).
    """
    Ti = inverse_pose(T_e)
    twist = J @ qd
    v, w = twist[:3], twist[3:]
    dTi = np.zeros((4, 4))
    W = skew(w)
    dTi[:3, :3] = -W @ Ti[:3, :3]
    dTi[:3, 3] = -W @ Ti[:3, 3] - v
    return -np.outer(yd, camera.m3) @ Ti + image_row_matrix(camera, y) @ dTi


def damped_pinv(A: np.ndarray, damping: float) -> np.ndarray:
    """Aᵀ (A Aᵀ + μ² I)⁻¹ (A is k × m with k ≤ m): the right pseudo-inverse, damped by μ."""
    AAt = A @ A.T
    return A.T @ np.linalg.inv(AAt + damping**2 * np.eye(AAt.shape[0]))
