"""Synthetic camera frames with exact sub-pixel truth, for the tests and the benchmarks.

A disc (optionally a Lambertian-shaded sphere) is drawn anti-aliased by 16 x 16 supersampling
over a textured background; pixel (i, j) covers [j - 0.5, j + 0.5] x [i - 0.5, i + 0.5].
"""

from __future__ import annotations

import math

import cv2
import numpy as np

RED = (220.0, 30.0, 30.0)
_SS = 16


def texture(height: int, width: int, rng: np.random.Generator) -> np.ndarray:
    """(H, W, 3) float32 RGB background: blotches, stripes and tints, nothing red.

    Green-grey-blue blotches at two scales (grey levels about 40-200) and diagonal stripes.
    """
    coarse = cv2.resize(rng.random((height // 40 + 2, width // 40 + 2)), (width, height))
    fine = cv2.GaussianBlur(rng.random((height, width)), (0, 0), 3.0)
    fine = (fine - fine.mean()) / (fine.std() + 1e-9)
    yy, xx = np.mgrid[0:height, 0:width]
    stripes = np.sin((xx + 0.7 * yy) * (2 * math.pi / 23.0))
    grey = 60 + 110 * coarse + 12 * fine + 15 * stripes
    tint = cv2.resize(rng.random((height // 80 + 2, width // 80 + 2)), (width, height))
    rgb = np.stack([0.85 * grey, grey * (0.9 + 0.2 * tint), grey * (1.1 - 0.2 * tint)], axis=-1)
    return np.clip(rgb, 0, 255).astype(np.float32)


def draw_disc(
    image: np.ndarray,
    u: float,
    v: float,
    radius: float,
    colour: tuple[float, ...],
    light: tuple[float, float, float] | None = None,
    ambient: float = 0.35,
) -> np.ndarray:
    """``image`` ((H, W, C) float) with a disc of centre (u, v) and ``radius`` [px] drawn in.

    With ``light`` (a unit direction, camera frame: +x right, +y down, +z forward, pointing
    from the surface to the light) the disc is shaded like a Lambertian sphere:
    colour * (ambient + (1 - ambient) * max(0, n . light)). Parts outside the image are cut.
    """
    out = image.astype(np.float32, copy=True)
    height, width = out.shape[:2]
    x0, x1 = max(math.floor(u - radius) - 1, 0), min(math.ceil(u + radius) + 2, width)
    y0, y1 = max(math.floor(v - radius) - 1, 0), min(math.ceil(v + radius) + 2, height)
    if x0 >= x1 or y0 >= y1:
        return out
    offsets = (np.arange(_SS) + 0.5) / _SS - 0.5
    xs = (np.arange(x0, x1)[:, None] + offsets[None, :]).ravel()
    ys = (np.arange(y0, y1)[:, None] + offsets[None, :]).ravel()
    dx = (xs[None, :] - u) / radius
    dy = (ys[:, None] - v) / radius
    rho2 = dx * dx + dy * dy
    inside = rho2 <= 1.0
    if light is None:
        shade = inside.astype(np.float64)
    else:
        nz = np.sqrt(np.clip(1.0 - rho2, 0.0, None))
        lam = np.clip(dx * light[0] + dy * light[1] - nz * light[2], 0.0, None)
        shade = inside * (ambient + (1.0 - ambient) * lam)
    h, w = y1 - y0, x1 - x0
    cover = inside.reshape(h, _SS, w, _SS).mean(axis=(1, 3))
    lit = shade.reshape(h, _SS, w, _SS).mean(axis=(1, 3))
    patch = out[y0:y1, x0:x1]
    col = np.asarray(colour, np.float32).reshape(1, 1, -1)
    patch *= (1.0 - cover)[..., None]
    patch += lit[..., None] * col
    return out


def finish(image: np.ndarray, sigma: float, rng: np.random.Generator) -> np.ndarray:
    """uint8 image of a float one, with Gaussian pixel noise of ``sigma`` grey levels."""
    noisy = image + rng.normal(0.0, sigma, image.shape) if sigma > 0 else image
    return np.clip(np.rint(noisy), 0, 255).astype(np.uint8)


def red_frame(
    height: int,
    width: int,
    u: float,
    v: float,
    radius: float,
    sigma: float = 0.0,
    seed: int = 0,
    light: tuple[float, float, float] | None = None,
) -> np.ndarray:
    """(H, W, 3) uint8 RGB frame: the simulated red target on a textured background."""
    rng = np.random.default_rng(seed)
    frame = draw_disc(texture(height, width, rng), u, v, radius, RED, light)
    return finish(frame, sigma, rng)


def marker_frame(
    height: int,
    width: int,
    u: float,
    v: float,
    side: float,
    marker_id: int = 7,
    dictionary: str = "DICT_4X4_50",
    angle: float = 0.0,
    sigma: float = 0.0,
    seed: int = 0,
) -> np.ndarray:
    """(H, W) uint8 grey frame: an ArUco marker of ``side`` [px] (black square) centred at
    (u, v), rotated by ``angle`` [rad], with a white quiet zone, on a textured background.

    Drawn on an 8x supersampled patch and averaged down (exact area sampling of the warp).
    """
    rng = np.random.default_rng(seed)
    image = texture(height, width, rng).mean(axis=-1)
    f, m = 8, 120
    code = cv2.aruco.generateImageMarker(
        cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, dictionary)), marker_id, m
    )
    pad = m // 3
    src = cv2.copyMakeBorder(code, pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=255)
    half = math.ceil(side * 0.9) + 2
    x0, y0 = math.floor(u) - half, math.floor(v) - half
    n = 2 * half + 1
    scale = side * f / m
    c, s = math.cos(angle) * scale, math.sin(angle) * scale
    centre_src = pad + (m - 1) / 2
    cx, cy = (u - x0 + 0.5) * f - 0.5, (v - y0 + 0.5) * f - 0.5
    affine = np.array(
        [
            [c, -s, cx - c * centre_src + s * centre_src],
            [s, c, cy - s * centre_src - c * centre_src],
        ]
    )
    ones = np.full(src.shape, 255, np.uint8)
    hi = cv2.warpAffine(src, affine, (n * f, n * f), flags=cv2.INTER_LINEAR).astype(np.float32)
    cover = cv2.warpAffine(ones, affine, (n * f, n * f), flags=cv2.INTER_LINEAR) / 255.0
    hi_lo = cv2.resize(hi, (n, n), interpolation=cv2.INTER_AREA)
    cov_lo = cv2.resize(cover.astype(np.float32), (n, n), interpolation=cv2.INTER_AREA)
    ys, xs = slice(max(y0, 0), min(y0 + n, height)), slice(max(x0, 0), min(x0 + n, width))
    sub = (slice(ys.start - y0, ys.stop - y0), slice(xs.start - x0, xs.stop - x0))
    image[ys, xs] = image[ys, xs] * (1 - cov_lo[sub]) + hi_lo[sub]
    return finish(image, sigma, rng)
