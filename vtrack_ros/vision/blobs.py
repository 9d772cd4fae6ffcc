"""Blob masks, sub-pixel centroids and the disc cut by the image border.

Pixel coordinates: pixel (row i, column j) covers [j - 0.5, j + 0.5] x [i - 0.5, i + 0.5], so
its centre is (u, v) = (j, i), as in OpenCV and ``sensor_msgs/CameraInfo``.

The centroid is edge-weighted: pixels well inside the blob count 1, pixels of the one-pixel
band around its edge count their coverage, estimated by linear interpolation of a score
(linear in the pixel colour, so it mixes linearly with anti-aliasing) between the local
background level and the local inside level; an edge pixel's mass is placed (1 - w) / 2 px
inside its centre along the weights' gradient. Interior noise and shading then do not move
the centroid, the edge pixels give the sub-pixel position, and the visible part of a disc cut
by the image border has the right area and first moment for :func:`truncated_disc`.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

_K3 = np.ones((3, 3), np.uint8)


def hsv_mask(rgb: np.ndarray, low: tuple[int, int, int], high: tuple[int, int, int]) -> np.ndarray:
    """(H, W) uint8 mask (255 = inside the HSV box) of an (H, W, 3) RGB image.

    OpenCV units: hue 0-180, saturation and value 0-255. A hue range with low > high wraps
    around 180 (red: low 170, high 10).
    """
    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)
    if low[0] <= high[0]:
        return cv2.inRange(hsv, low, high)
    upper = cv2.inRange(hsv, (low[0], low[1], low[2]), (180, high[1], high[2]))
    lower = cv2.inRange(hsv, (0, low[1], low[2]), (high[0], high[1], high[2]))
    return cv2.bitwise_or(upper, lower)


def hue_centre(low: float, high: float) -> float:
    """Middle of an OpenCV hue range (0-180, wrapping when low > high), in radians."""
    span = (high - low) % 180
    return math.radians(2.0 * ((low + span / 2) % 180))


def chroma_score(rgb: np.ndarray, hue: float) -> np.ndarray:
    """(H, W) float32 chroma of an RGB image along the hue direction ``hue`` [rad].

    Opponent colour axes a = R - (G + B)/2, b = (G - B) sqrt(3)/2; the score is
    a cos(hue) + b sin(hue): linear in RGB, zero for grey, proportional to brightness.
    """
    c, s = math.cos(hue), math.sin(hue)
    r3 = math.sqrt(3.0) / 2
    m = np.array([[c, -0.5 * c + r3 * s, -0.5 * c - r3 * s]], np.float32)
    return cv2.transform(rgb.astype(np.float32), m)


def circularity(mask: np.ndarray) -> float:
    """Roundness in [0, 1] of a binary (H, W) mask: 1 disc, 0.95 square, 0.5 2:1 ellipse.

    Product of the fill ratio (area over that of the ellipse with the same second moments)
    and the axis ratio sqrt(lambda_min / lambda_max).
    """
    m = cv2.moments(mask, binaryImage=True)
    area = m["m00"]
    if area <= 0:
        return 0.0
    a, b, c = m["mu20"] / area, m["mu11"] / area, m["mu02"] / area
    root = math.sqrt(((a - c) / 2) ** 2 + b * b)
    big, small = (a + c) / 2 + root, (a + c) / 2 - root
    # a single pixel has zero moments but the variance 1/12 of its area along each axis
    big, small = big + 1 / 12, small + 1 / 12
    fill = area / (4 * math.pi * math.sqrt(big * small))
    return float(min(fill, 1.0 / fill) * math.sqrt(small / big))


def refine(score: np.ndarray, blob: np.ndarray) -> tuple[float, float, float]:
    """Edge-weighted centroid (x, y) and area [px] of one blob in ROI coordinates.

    score: (H, W) float32, higher inside the target; blob: (H, W) uint8 mask of the blob, with
    at least two pixels of margin to the ROI's sides where the ROI is not the image border.
    """
    core = cv2.erode(blob, _K3, borderType=cv2.BORDER_REPLICATE)
    grown = cv2.dilate(blob, _K3)
    ring = cv2.dilate(grown, _K3) & ~grown
    # the band's pixels as flat indices, taken from each array (a few hundred of ~10^4:
    # cheaper than a boolean index of the whole ROI each time, the same values in the same
    # order)
    band = np.flatnonzero((grown > 0) & (core == 0))
    weights = (core > 0).astype(np.float32)
    if not len(band):  # the blob fills the whole ROI: no edge to weigh
        return _binary_centroid(blob)
    flat_score, flat_weights = score.reshape(-1), weights.reshape(-1)
    band_score = flat_score.take(band)
    lo = _median(score[ring > 0]) if ring.any() else float(band_score.min())
    if weights.any():
        # local inside level: the mean of the nearest core pixels (within 3x3, else 5x5)
        hi = np.full(len(band), cv2.mean(score, core)[0], np.float32)
        inside = score * weights
        for k in (5, 3):
            num = cv2.boxFilter(inside, -1, (k, k), normalize=False).reshape(-1).take(band)
            den = cv2.boxFilter(weights, -1, (k, k), normalize=False).reshape(-1).take(band)
            hi = np.where(den > 0, num / np.maximum(den, 1e-6), hi)
    else:
        hi = float(score[blob > 0].max())
    w_band = np.clip((band_score - lo) / np.maximum(hi - lo, 1e-6), 0.0, 1.0)
    w_band = w_band.astype(np.float32, copy=False)  # as stored in weights (hi may be float64)
    flat_weights[band] = w_band
    m = cv2.moments(weights)  # Σ w, Σ w x, Σ w y in double precision
    area = m["m00"]
    if area < 0.5:  # no contrast to weigh with (a flat image): the mask's own centroid
        return _binary_centroid(blob)
    # a partly covered pixel's mass lies on the inner side of its centre: (1 - w) / 2 px
    # along the inward normal (the weights' gradient), for a straight edge through the pixel
    gx = cv2.Sobel(weights, cv2.CV_32F, 1, 0).reshape(-1).take(band)
    gy = cv2.Sobel(weights, cv2.CV_32F, 0, 1).reshape(-1).take(band)
    shift = 0.5 * (1.0 - w_band) / np.maximum(np.hypot(gx, gy), 1e-6)
    mx = m["m10"] + float(w_band @ (shift * gx))
    my = m["m01"] + float(w_band @ (shift * gy))
    return mx / area, my / area, area


def _median(a: np.ndarray) -> float:
    """np.median of a 1-D array (bit for bit) by one partition, without np.median's general
    machinery, a noticeable share of refine's cost."""
    n = len(a)
    k = n // 2
    if n % 2:
        return float(np.partition(a, k)[k])
    part = np.partition(a, (k - 1, k))
    return float((part[k - 1] + part[k]) / 2)


def _binary_centroid(blob: np.ndarray) -> tuple[float, float, float]:
    ys, xs = np.nonzero(blob)
    return float(xs.mean()), float(ys.mean()), float(len(xs))


def _segment(t: float) -> tuple[float, float]:
    """Area F(t) / R^2 and centroid offset G(t) / R of the part x > -t R of a unit disc."""
    root = math.sqrt(max(1.0 - t * t, 0.0))
    area = math.pi / 2 + t * root + math.asin(t)
    return area, (2.0 / 3.0) * root**3 / area


def truncated_disc(area: float, depth: float) -> tuple[float, float]:
    """Centre distance from the border and radius of a disc cut by a straight image border.

    ``area``: visible area [px^2]; ``depth``: distance of the visible centroid from the
    border line [px]. Returns (d, R) with d < 0 when the centre lies outside the image.
    Solves A / c^2 = F(t) / (t + G(t))^2 for t = d / R by bisection (it decreases in t).
    """

    def ratio(t: float) -> float:
        f, g = _segment(t)
        return f / (t + g) ** 2

    target = area / depth**2
    if target <= math.pi:  # the whole disc is visible (tangent at most)
        radius = math.sqrt(area / math.pi)
        return depth, radius
    lo, hi = -1.0 + 1e-9, 1.0
    for _ in range(60):
        mid = (lo + hi) / 2
        if ratio(mid) > target:
            lo = mid
        else:
            hi = mid
    t = (lo + hi) / 2
    radius = depth / (t + _segment(t)[1])
    return t * radius, radius
