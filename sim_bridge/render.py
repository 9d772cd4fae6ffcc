"""Camera images of the target: PyBullet's TinyRenderer and a fast analytic renderer.

Conventions: the camera frame is the ROS optical frame (+z forward, +x right, +y down), pixel
(row v, column u) has its centre at (u, v) as in OpenCV and :class:`Camera`. ``T_wc`` (4, 4) is
the camera pose in the world (= base) frame. A *view* is ``(T_wc, x)``: a camera pose and the
target's centre x (3,); a frame is rendered from one view, or, with motion blur, from several
views across the exposure, averaged.

OpenGL projection from K (derived in :func:`gl_projection`): OpenGL's eye frame is the optical
frame turned by diag(1, -1, -1) (y up, looking along -z); its window x runs from the left
edge and window y from the bottom edge; pixel (u, v) is sampled at window (u + sx, H − v − sy).
With x_ndc = 2 (u + sx) / W − 1, y_ndc = 1 − 2 (v + sy) / H, u = fx X/Z + cx, v = fy Y/Z + cy,
an off-centre principal point appears as the third-column terms of P. PyBullet takes
column-major (OpenGL) 4x4 matrices, i.e. the transpose flattened row by row.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence

import cv2
import numpy as np

from vtrack_ros.core.camera import Camera

View = tuple[np.ndarray, np.ndarray]  # (T_wc (4, 4), target centre x (3,)) in the world frame

OPTICAL_TO_GL = np.diag([1.0, -1.0, -1.0, 1.0])


def gl_projection(
    camera: Camera, near: float, far: float, sample: tuple[float, float] = (0.0, 1.0)
) -> np.ndarray:
    """OpenGL projection matrix (4, 4), row-major, that reproduces ``camera.K`` exactly.

    Pixel (row v, column u) is sampled at window coordinates (u + sx, H − v − sy),
    ``sample`` = (sx, sy): (0.5, 0.5) for an OpenGL rasteriser; PyBullet's TinyRenderer
    (with its rows flipped to top-down) samples at (u, H − 1 − v), i.e. (0, 1), the default
    (measured by the projection test).
    """
    (fx, _, cx), (_, fy, cy), _ = camera.K
    W, H = camera.width, camera.height
    sx, sy = sample
    return np.array(
        [
            [2.0 * fx / W, 0.0, 1.0 - 2.0 * (cx + sx) / W, 0.0],
            [0.0, 2.0 * fy / H, 2.0 * (cy + sy) / H - 1.0, 0.0],
            [0.0, 0.0, -(far + near) / (far - near), -2.0 * far * near / (far - near)],
            [0.0, 0.0, -1.0, 0.0],
        ]
    )


def gl_view(T_wc: np.ndarray) -> np.ndarray:
    """OpenGL view matrix (4, 4), row-major: world -> OpenGL eye frame of optical pose T_wc."""
    return OPTICAL_TO_GL @ np.linalg.inv(T_wc)


def column_major(M: np.ndarray) -> list[float]:
    """A 4x4 matrix as the 16 column-major floats PyBullet expects."""
    return [float(v) for v in M.T.ravel()]


class TinyRenderer:
    """The whole scene of a Bullet client through PyBullet's software renderer.

    ``target`` is the body id of the target sphere, moved to each view's x before rendering.
    """

    def __init__(
        self, client, camera: Camera, target: int, near: float = 0.05, far: float = 20.0
    ) -> None:
        self.client = client
        self.camera = camera
        self.target = target
        self._projection = column_major(gl_projection(camera, near, far))

    def render(self, views: Sequence[View]) -> np.ndarray:
        """RGB image (H, W, 3) uint8, the mean over ``views``."""
        frames = [self._render_one(T_wc, x) for T_wc, x in views]
        if len(frames) == 1:
            return frames[0]
        return np.rint(np.mean(frames, axis=0)).astype(np.uint8)

    def _render_one(self, T_wc: np.ndarray, x: np.ndarray) -> np.ndarray:
        c = self.client
        c.resetBasePositionAndOrientation(self.target, [float(v) for v in x], [0, 0, 0, 1])
        _, _, rgba, _, _ = c.getCameraImage(
            self.camera.width,
            self.camera.height,
            viewMatrix=column_major(gl_view(T_wc)),
            projectionMatrix=self._projection,
            renderer=c.ER_TINY_RENDERER,
            flags=c.ER_NO_SEGMENTATION_MASK,
            shadow=0,
            lightDirection=[-1.0, 0.5, 2.0],
        )
        rgba = np.asarray(rgba, dtype=np.uint8).reshape(self.camera.height, self.camera.width, 4)
        return np.ascontiguousarray(rgba[:, :, :3])


_CUBE = np.array([[a, b, c] for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)], dtype=float)


def sphere_coverage(
    camera: Camera, T_wc: np.ndarray, x: np.ndarray, radius: float, Kinv: np.ndarray | None = None
) -> tuple[tuple[int, int, int, int], np.ndarray] | None:
    """Anti-aliased coverage of the sphere's image: ``((r0, r1, c0, c1), alpha)`` or None.

    The sphere (centre x (3,) world frame, ``radius``) is seen at pixel p = (u, v, 1) when the
    ray d = K⁻¹ p meets it: f(p) = (d·C)² − |d|² (|C|² − r²) ≥ 0, C the centre in the camera
    frame, i.e. the exact outline conic pᵀ Q p = 0, Q = K⁻ᵀ (C Cᵀ − (|C|² − r²) I) K⁻¹.
    Coverage is 0.5 + f / |∇f| (first-order signed distance to the outline in pixels),
    clipped to [0, 1], over the ROI rows r0:r1, columns c0:c1 (alpha has that shape).
    None when the sphere is not entirely in front of the camera or not in the image.
    ``Kinv``: K⁻¹ (3, 3) if the caller keeps it (computed otherwise).

    Written for numpy's per-call cost, which dominates at this size: C = Rᵀ (x − t) instead
    of a 4 × 4 solve, K⁻¹ kept, |∇f| as a square root of squares instead of np.hypot.
    """
    C = (np.asarray(x, dtype=float) - T_wc[:3, 3]) @ T_wc[:3, :3]  # T_wc⁻¹ x
    if C[2] <= radius * 1.8:  # the bounding cube below must lie in front of the camera
        return None
    corners = C + radius * _CUBE
    uv = (camera.K @ corners.T)[:2] / corners[:, 2]
    c0, r0 = np.floor(uv.min(axis=1)).astype(int) - 1
    c1, r1 = np.ceil(uv.max(axis=1)).astype(int) + 2
    c0, r0 = max(c0, 0), max(r0, 0)
    c1, r1 = min(c1, camera.width), min(r1, camera.height)
    if c0 >= c1 or r0 >= r1:
        return None
    if Kinv is None:
        Kinv = np.linalg.inv(camera.K)
    A = np.outer(C, C) - (C @ C - radius**2) * np.eye(3)
    Q = Kinv.T @ A @ Kinv
    u = np.arange(c0, c1, dtype=float)[None, :]
    v = np.arange(r0, r1, dtype=float)[:, None]
    # f = [u v 1] Q [u v 1]^T and its gradient, expanded
    gu = Q[0, 0] * u + Q[0, 1] * v + Q[0, 2]
    gv = Q[1, 0] * u + Q[1, 1] * v + Q[1, 2]
    f = u * gu + v * gv + (Q[2, 0] * u + Q[2, 1] * v + Q[2, 2])
    grad = 2.0 * np.sqrt(gu * gu + gv * gv)
    alpha = np.minimum(np.maximum(0.5 + f / np.maximum(grad, 1e-12), 0.0), 1.0)
    return (r0, r1, c0, c1), alpha


class DiscRenderer:
    """Fast renderer: a fixed background image with the target's exact, anti-aliased outline.

    The background (H, W, 3) uint8 is computed once (the world renders its scene without the
    target); the target is drawn in a flat colour ``rgb`` in the small ROI of its image.
    """

    def __init__(
        self, camera: Camera, background: np.ndarray, radius: float, rgb: Sequence[int]
    ) -> None:
        if background.shape != (camera.height, camera.width, 3):
            raise ValueError(f"background must be ({camera.height}, {camera.width}, 3)")
        self.camera = camera
        self.background = np.ascontiguousarray(background, dtype=np.uint8)
        self.radius = radius
        self.rgb = np.asarray(rgb, dtype=np.float32)
        self._rgb = (*(float(c) for c in self.rgb), 0.0)  # as an OpenCV scalar
        self._Kinv = np.linalg.inv(camera.K)

    def render(self, views: Sequence[View]) -> np.ndarray:
        """RGB image (H, W, 3) uint8; with several views the mean coverage is drawn."""
        image = self.background.copy()
        cam, r, Kinv = self.camera, self.radius, self._Kinv
        parts = [sphere_coverage(cam, T_wc, x, r, Kinv) for T_wc, x in views]
        parts = [p for p in parts if p is not None]
        if not parts:
            return image
        r0 = min(p[0][0] for p in parts)
        r1 = max(p[0][1] for p in parts)
        c0 = min(p[0][2] for p in parts)
        c1 = max(p[0][3] for p in parts)
        alpha = np.zeros((r1 - r0, c1 - c0), dtype=np.float32)
        for (a0, a1, b0, b1), a in parts:
            alpha[a0 - r0 : a1 - r0, b0 - c0 : b1 - c0] += a
        if len(views) > 1:
            alpha /= len(views)
        # roi + α (rgb − roi) rounded, as roi − α (roi − rgb) in OpenCV: the same float32
        # operations and rounding as numpy's expression, bit for bit, at a fraction of its cost
        roi = image[r0:r1, c0:c1].astype(np.float32)
        weighted = cv2.multiply(cv2.merge([alpha, alpha, alpha]), cv2.subtract(roi, self._rgb))
        image[r0:r1, c0:c1] = cv2.convertScaleAbs(cv2.subtract(roi, weighted))
        return image


class ImageEffects:
    """What a real camera adds: sensor noise, latency of N frames, dropped frames (seeded).

    Noise: Gaussian, ``sigma`` grey levels, the same on the three channels of a pixel: a
    random window of one precomputed field of twice the image's size each frame (far cheaper
    than fresh draws; the same sequence for the same seed). Latency: :meth:`apply` returns the
    frame rendered ``latency`` calls earlier (None until there is one). Dropped frames: a frame
    is lost with probability ``drop`` (None).
    """

    def __init__(
        self, shape: tuple[int, int], sigma: float, drop: float, latency: int, seed: int
    ) -> None:
        noise_seed, drop_seed = np.random.SeedSequence(seed).spawn(2)
        self._rng = np.random.default_rng(noise_seed)
        self._drop_rng = np.random.default_rng(drop_seed)
        self.drop = drop
        h, w = shape
        self._noise = (
            np.rint(self._rng.normal(0.0, sigma, size=(2 * h, 2 * w))).astype(np.int16)
            if sigma > 0
            else None
        )
        self._queue: deque[np.ndarray] = deque(maxlen=latency + 1)

    def apply(self, image: np.ndarray) -> np.ndarray | None:
        """The frame delivered now for the just-rendered ``image`` (H, W, 3), or None."""
        if self._noise is not None:
            image = self._noisy(image)
        self._queue.append(image)
        dropped = self.drop > 0 and self._drop_rng.random() < self.drop
        if dropped or len(self._queue) < self._queue.maxlen:
            return None
        return self._queue[0]

    def _noisy(self, image: np.ndarray) -> np.ndarray:
        h, w = image.shape[:2]
        r, c = self._rng.integers(0, (h, w))
        noise = self._noise[r : r + h, c : c + w]
        return cv2.add(image.astype(np.int16), cv2.merge([noise] * 3), dtype=cv2.CV_8U)


ENCODINGS = ("rgb8", "bayer_rggb8")


def encode(image: np.ndarray, encoding: str) -> tuple[memoryview, int]:
    """The bytes of an (H, W, 3) rgb8 frame in ``encoding`` (a flat view: no copy for rgb8)
    and its row step [bytes].

    ``bayer_rggb8``: the colour filter mosaic of a raw camera, one byte a pixel (a third of
    the bytes to move): R at even rows and columns, B at odd rows and columns, G elsewhere.
    """
    if encoding == "rgb8":
        return memoryview(np.ascontiguousarray(image).reshape(-1)), 3 * image.shape[1]
    mosaic = image[:, :, 1].copy()
    mosaic[0::2, 0::2] = image[0::2, 0::2, 0]
    mosaic[1::2, 1::2] = image[1::2, 1::2, 2]
    return memoryview(mosaic.reshape(-1)), image.shape[1]
