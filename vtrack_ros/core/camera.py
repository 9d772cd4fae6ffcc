"""Pinhole camera on the end-effector: intrinsics K, hand-eye transform, projection M (Sec. II).

Conventions: the camera frame is the ROS optical frame (+z forward, +x right, +y down);
image coordinates y = (u, v) in pixels. ``T_ec`` is the pose of the camera frame in the
end-effector frame, so a point p_e in end-effector coordinates is p_c = T_ec⁻¹ p_e in camera
coordinates and  M = K [R_ce | t_ce]  with  [R_ce | t_ce] = (T_ec⁻¹)[:3].
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

# The paper's calibration (Sec. IV): alpha, gamma, u0, v0 [px]
PAPER_INTRINSICS = (2182.0, 2186.0, 340.0, 199.0)
PAPER_RESOLUTION = (640, 400)


def intrinsic_matrix(fx: float, fy: float, cx: float, cy: float) -> np.ndarray:
    """K (3, 3) from focal lengths and principal point [px]; raises for non-positive focals."""
    if not (fx > 0 and fy > 0) or not np.all(np.isfinite([fx, fy, cx, cy])):
        raise ValueError(f"camera intrinsics need finite fx, fy > 0; got {fx}, {fy}, {cx}, {cy}")
    return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class Camera:
    """Intrinsics ``K`` (3, 3), image size, and hand-eye pose ``T_ec`` (4, 4)."""

    K: np.ndarray
    width: int = PAPER_RESOLUTION[0]
    height: int = PAPER_RESOLUTION[1]
    T_ec: np.ndarray = field(default_factory=lambda: np.eye(4))

    @classmethod
    def from_intrinsics(
        cls,
        fx: float,
        fy: float,
        cx: float,
        cy: float,
        width: int = PAPER_RESOLUTION[0],
        height: int = PAPER_RESOLUTION[1],
        T_ec: np.ndarray | None = None,
    ) -> Camera:
        return cls(intrinsic_matrix(fx, fy, cx, cy), width, height, hand_eye_pose(T_ec))

    @classmethod
    def from_camera_info(
        cls, k: Sequence[float], width: int, height: int, T_ec: np.ndarray | None = None
    ) -> Camera:
        """From a CameraInfo's row-major ``k`` (9 values) and size."""
        k = np.asarray(k, dtype=float).reshape(3, 3)
        return cls.from_intrinsics(k[0, 0], k[1, 1], k[0, 2], k[1, 2], width, height, T_ec)

    @classmethod
    def paper(cls, T_ec: np.ndarray | None = None) -> Camera:
        return cls.from_intrinsics(*PAPER_INTRINSICS, *PAPER_RESOLUTION, T_ec=T_ec)

    @cached_property
    def M(self) -> np.ndarray:
        """Perspective projection matrix (3, 4) = K [R_ce | t_ce] (eq. 1), computed once."""
        M = self.K @ np.linalg.inv(self.T_ec)[:3]
        M.flags.writeable = False
        return M

    @cached_property
    def P(self) -> np.ndarray:
        """First two rows of M (2, 4)."""
        return self.M[:2]

    @cached_property
    def m3(self) -> np.ndarray:
        """Third row of M (4,)."""
        return self.M[2]

    @property
    def principal_point(self) -> np.ndarray:
        """(u0, v0) (2,) [px], the default desired image position y_d."""
        return self.K[:2, 2].copy()

    def project(self, T_e: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, float]:
        """Image position y (2,) and depth z of base-frame point x (3,) or (4,) (eqs. 1-2).

        ``T_e`` (4, 4) is the end-effector pose in the base frame. z ≤ 0 means behind the camera.
        """
        x = np.asarray(x, dtype=float)
        w = 1.0 if len(x) == 3 else x[3]
        xe = np.empty(4)  # T_e⁻¹ [x; w] = [Rᵀ (x − w t); w]: no general 4 × 4 solve
        xe[:3] = (x[:3] - w * T_e[:3, 3]) @ T_e[:3, :3]
        xe[3] = w
        p = self.M @ xe
        return p[:2] / p[2], float(p[2])

    def in_image(self, y: np.ndarray, margin: float = 0.0) -> bool:
        """Whether pixel position y lies inside the image, ``margin`` px from the border."""
        return bool(
            margin <= y[0] <= self.width - 1 - margin and margin <= y[1] <= self.height - 1 - margin
        )


def hand_eye_pose(T: np.ndarray | None) -> np.ndarray:
    """A checked homogeneous transform (4, 4) (identity for None); raises ValueError."""
    if T is None:
        return np.eye(4)
    T = np.asarray(T, dtype=float)
    if T.shape != (4, 4) or not np.allclose(T[3], [0, 0, 0, 1]):
        raise ValueError("hand-eye transform must be a 4x4 homogeneous matrix")
    R = T[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
        raise ValueError("hand-eye transform's rotation is not a rotation matrix")
    return T


# The fixed direction of a hand-eye error, in the optical frame: a diagonal touches pan, tilt
# and roll (and x, y, depth) at once, so no single axis the law is blind or sensitive to is picked
HAND_EYE_ERROR_AXIS = np.ones(3) / np.sqrt(3.0)


def miscalibrated(
    camera: Camera,
    intrinsics_error: float = 0.0,
    principal_point_offset: float = 0.0,
    hand_eye_deg: float = 0.0,
    hand_eye_mm: float = 0.0,
) -> Camera:
    """``camera`` as a wrong calibration gives it: fx, fy × (1 + ``intrinsics_error``); cx, cy
    + ``principal_point_offset`` [px]; ``T_ec`` composed with a turn of ``hand_eye_deg`` [°]
    about HAND_EYE_ERROR_AXIS and a shift of ``hand_eye_mm`` [mm] along it, both in the optical
    frame (T_ec' = T_ec · ΔT). The image size is kept. Raises ValueError when fx, fy would not
    stay positive."""
    fx, fy, cx, cy = camera.K[0, 0], camera.K[1, 1], camera.K[0, 2], camera.K[1, 2]
    s, o = 1.0 + intrinsics_error, principal_point_offset
    if not s > 0:
        raise ValueError(
            f"intrinsics error {intrinsics_error} leaves no positive focal length: give F > -1"
        )
    a = HAND_EYE_ERROR_AXIS
    angle = np.radians(hand_eye_deg)
    A = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    delta = np.eye(4)
    delta[:3, :3] = np.eye(3) + np.sin(angle) * A + (1.0 - np.cos(angle)) * A @ A  # Rodrigues
    delta[:3, 3] = a * hand_eye_mm * 1e-3
    return Camera(
        intrinsic_matrix(fx * s, fy * s, cx + o, cy + o), camera.width, camera.height,
        camera.T_ec @ delta,
    )  # fmt: skip


def initial_x_hat(camera: Camera, T_e: np.ndarray, y: np.ndarray, depth: float) -> np.ndarray:
    """x̂(0) (3,): the point on the ray through pixel y at camera depth ``depth`` [m]."""
    ray = np.linalg.solve(camera.K, np.array([y[0], y[1], 1.0]))  # z = 1 in the camera frame
    p_e = camera.T_ec @ np.append(depth * ray, 1.0)
    return (T_e @ p_e)[:3]
