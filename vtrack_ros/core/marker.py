"""A square marker as a target of N = 4 feature points: its model points, the pixels they have
at a desired relative pose, and the relative pose a camera holds (distance, roll).

Frames: the marker frame has its origin at the square's centre, x to the right, y up and z out
of the marker toward a camera that sees it (OpenCV's ArUco convention); the camera frame is
the ROS optical frame (:mod:`vtrack_ros.core.camera`). A marker *facing* the camera at
distance d has its centre on the optical axis at depth d and its axes (x, −y, −z) along the
camera's: R_cm = diag(1, −1, −1) (:data:`FACING`).
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from vtrack_ros.core.camera import Camera

FACING = np.diag([1.0, -1.0, -1.0])  # R_cm (3, 3) of a marker facing the camera
FACING.flags.writeable = False


def square_corners(side: float) -> np.ndarray:
    """The 4 corners (4, 3) [m] of a square of ``side`` [m] in the marker frame, in the order
    OpenCV's ArUco detector reports them: top-left, top-right, bottom-right, bottom-left."""
    if not (side > 0 and math.isfinite(side)):
        raise ValueError(f"marker side must be a finite length > 0 m, got {side}")
    h = 0.5 * side
    return np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])


def facing_pose(distance: float) -> np.ndarray:
    """T_cm (4, 4): the marker facing the camera at ``distance`` [m] on its optical axis."""
    if not (distance > 0 and math.isfinite(distance)):
        raise ValueError(f"marker distance must be a finite length > 0 m, got {distance}")
    T = np.eye(4)
    T[:3, :3] = FACING
    T[2, 3] = distance
    return T


def pixels(camera: Camera, T_cm: np.ndarray, points: np.ndarray) -> np.ndarray:
    """y_i (N, 2) [px] of model points (N, 3) of a marker at pose T_cm (4, 4) in the camera
    frame, by the intrinsics: z_i [u_i, v_i, 1] = K (R_cm m_i + t_cm). Raises ValueError for a
    point not in front of the camera."""
    p = np.asarray(points, dtype=float) @ T_cm[:3, :3].T + T_cm[:3, 3]
    if np.any(p[:, 2] <= 0):
        raise ValueError("a marker point is not in front of the camera (depth ≤ 0)")
    uvw = p @ camera.K.T
    return uvw[:, :2] / uvw[:, 2:]


def pose_from_pixels(camera: Camera, points: np.ndarray, y: np.ndarray) -> np.ndarray | None:
    """T_cm (4, 4): the pose of the object of model points (N, 3) (N ≥ 4) seen at the
    pixels y (N, 2) or (2N,), by OpenCV's solvePnP (IPPE for coplanar points, SQPnP
    otherwise; no lens distortion); None when it finds none or one behind the camera."""
    m = np.asarray(points, dtype=float)
    planar = np.linalg.matrix_rank(m - m.mean(axis=0), tol=1e-9) <= 2
    flag = cv2.SOLVEPNP_IPPE if planar else cv2.SOLVEPNP_SQPNP
    image = np.asarray(y, dtype=float).reshape(-1, 2)
    try:
        ok, rvec, tvec = cv2.solvePnP(m, image, camera.K, None, flags=flag)
    except cv2.error:
        return None
    if not ok or not np.all(np.isfinite(tvec)) or tvec[2, 0] <= 0:
        return None
    T = np.eye(4)
    T[:3, :3] = cv2.Rodrigues(rvec)[0]
    T[:3, 3] = tvec.ravel()
    return T


def desired_pixels(camera: Camera, points: np.ndarray, distance: float) -> np.ndarray:
    """y_d (N, 2) [px]: the model points' pixels with the marker facing the camera at
    ``distance`` [m] (:func:`facing_pose`)."""
    return pixels(camera, facing_pose(distance), points)


def placed_rotation(T_c: np.ndarray) -> np.ndarray:
    """R_bm (3, 3): the orientation in the base frame of a marker facing a camera whose
    optical frame is at T_c (4, 4) (base frame)."""
    return T_c[:3, :3] @ FACING


def world_points(points: np.ndarray, R_bm: np.ndarray, p_bm: np.ndarray) -> np.ndarray:
    """x_i (N, 3) [m] in the base frame of model points (N, 3) of a marker at (R_bm, p_bm)."""
    return np.asarray(points, dtype=float) @ R_bm.T + p_bm


def relative_errors(T_c: np.ndarray, R_bm: np.ndarray, p_bm: np.ndarray, distance: float):
    """(distance error [m], roll error [rad], tilt [rad]) of the marker at (R_bm (3, 3),
    p_bm (3,)) seen from the optical frame T_c (4, 4) against the facing pose at ``distance``:
    the marker centre's depth minus ``distance``; the turn of R_err = FACINGᵀ R_cm about the
    line of sight, atan2(R_err[1, 0], R_err[0, 0]); the angle between the marker's normal and
    the line of sight."""
    R_c, t_c = T_c[:3, :3], T_c[:3, 3]
    depth = float(R_c[:, 2] @ (p_bm - t_c))
    R_err = FACING.T @ (R_c.T @ R_bm)
    roll = math.atan2(R_err[1, 0], R_err[0, 0])
    tilt = math.acos(min(1.0, max(-1.0, float(R_err[2, 2]))))
    return depth - distance, roll, tilt
