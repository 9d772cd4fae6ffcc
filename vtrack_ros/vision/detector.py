"""The target detector: candidates, a robust choice among them, the sub-pixel position.

``Detector(config).detect(pixels, encoding, window)`` returns a :class:`Detection` or ``None``
when the target is not in the image ("not found" is an answer, not an exception). With a
:class:`Window` (a prediction and a half size) it searches around the prediction first and
falls back to the full image when nothing acceptable is there or the blob is cut by the
window. Bad input (a mono image for the colour method) raises
:class:`~vtrack_ros.vision.image.ImageError`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from vtrack_ros.vision import blobs, markers
from vtrack_ros.vision.image import mosaic_origin, to_grey, to_rgb

METHODS = ("colour", "bright", "dark", "aruco")
_MARGIN = 3  # px of ROI around a blob for its edge band and background ring


@dataclass(frozen=True)
class DetectorConfig:
    """What the target looks like.

    colour: HSV box in OpenCV units (hue 0-180 wrapping when low > high, S and V 0-255); the
    default takes a saturated red (rgb about (220, 30, 30)) under shading.
    bright / dark: grey level above / below ``threshold``.
    aruco: marker of ``aruco_id`` (-1: any) from ``aruco_dictionary``.
    Blobs must have ``min_area`` <= area <= ``max_area`` [px] and circularity
    >= ``min_circularity`` (not checked for blobs cut by the image border).
    """

    method: str = "colour"
    hsv_low: tuple[int, int, int] = (170, 100, 40)
    hsv_high: tuple[int, int, int] = (10, 255, 255)
    threshold: int = 128
    min_area: float = 10.0
    max_area: float = 200_000.0
    min_circularity: float = 0.5
    aruco_dictionary: str = "DICT_4X4_50"
    aruco_id: int = -1


@dataclass(frozen=True)
class Window:
    """A predicted position (u, v) [px] and the half size [px] of the window searched first."""

    u: float
    v: float
    half: float


@dataclass(frozen=True)
class Detection:
    """The target found in one image.

    u, v: sub-pixel position [px] (for a blob cut by one image border, the fitted disc centre,
    possibly outside the image); area: visible area [px^2]; radius: of the disc of that area
    (of the fitted disc when cut) [px]; quality in [0, 1]: circularity, the visible fraction
    when cut, 1 for a marker; candidates: how many passed the checks; truncated: touches
    the image border; windowed: found inside the search window.
    """

    u: float
    v: float
    area: float
    radius: float
    quality: float
    candidates: int
    truncated: bool
    windowed: bool


@dataclass(frozen=True)
class _Blob:
    label: int
    x: float  # centroid of the binary mask, image coordinates
    y: float
    circularity: float


class Detector:
    """Finds the target configured by a :class:`DetectorConfig` in numpy images."""

    def __init__(self, config: DetectorConfig) -> None:
        if config.method not in METHODS:
            raise ValueError(f"method {config.method!r} is not one of {', '.join(METHODS)}")
        self.config = config
        self._aruco = (
            markers.make_detector(config.aruco_dictionary) if config.method == "aruco" else None
        )
        self._hue = blobs.hue_centre(config.hsv_low[0], config.hsv_high[0])

    def detect(
        self, pixels: np.ndarray, encoding: str, window: Window | None = None
    ) -> Detection | None:
        """The target in ``pixels`` ((H, W) or (H, W, C) of ``encoding``), or None."""
        height, width = pixels.shape[:2]
        if window is not None:
            x0, y0 = mosaic_origin(
                encoding,
                max(math.floor(window.u - window.half), 0),
                max(math.floor(window.v - window.half), 0),
            )
            x1 = min(math.ceil(window.u + window.half) + 1, width)
            y1 = min(math.ceil(window.v + window.half) + 1, height)
            if x1 - x0 > 2 * _MARGIN and y1 - y0 > 2 * _MARGIN:
                found = self._search(pixels, encoding, (x0, y0, x1, y1), window)
                if found is not None:
                    return found
        return self._search(pixels, encoding, (0, 0, width, height), window)

    def _search(
        self,
        pixels: np.ndarray,
        encoding: str,
        box: tuple[int, int, int, int],
        window: Window | None,
    ) -> Detection | None:
        """The best candidate inside ``box`` = (x0, y0, x1, y1) of the image."""
        x0, y0, x1, y1 = box
        size = (pixels.shape[1], pixels.shape[0])
        windowed = box != (0, 0, *size)
        crop = pixels[y0:y1, x0:x1]
        if self._aruco is not None:
            return self._marker(crop, encoding, (x0, y0), window, windowed)
        mask, score_of = self._mask(crop, encoding)
        labels, stats, centroids = _components(mask)
        cands = self._candidates(labels, stats, centroids, box, size)
        if not cands:
            return None
        if window is not None:
            best = min(cands, key=lambda b: (b.x - window.u) ** 2 + (b.y - window.v) ** 2)
        else:
            best = max(cands, key=lambda b: stats[b.label, cv2.CC_STAT_AREA] * b.circularity)
        left, top, w, h = (int(n) for n in stats[best.label, :4])
        sides = _sides((left + x0, top + y0, w, h), size)
        if windowed and any(_sides((left, top, w, h), crop.shape[1::-1]) > sides):
            return None  # cut by the window: the caller searches the full image
        sl = (
            slice(max(top - _MARGIN, 0), min(top + h + _MARGIN, crop.shape[0])),
            slice(max(left - _MARGIN, 0), min(left + w + _MARGIN, crop.shape[1])),
        )
        blob = (labels[sl] == best.label).astype(np.uint8) * 255
        bx, by, area = blobs.refine(score_of(sl), blob)
        u, v = bx + sl[1].start + x0, by + sl[0].start + y0
        return _finish(u, v, area, best.circularity, sides, size, len(cands), windowed)

    def _mask(self, crop: np.ndarray, encoding: str):
        """Binary mask of target-like pixels, and a function giving the score of a sub-ROI."""
        cfg = self.config
        if cfg.method == "colour":
            rgb = to_rgb(crop, encoding)
            mask = blobs.hsv_mask(rgb, cfg.hsv_low, cfg.hsv_high)
            return mask, lambda sl: blobs.chroma_score(rgb[sl], self._hue)
        grey = to_grey(crop, encoding)
        kind = cv2.THRESH_BINARY if cfg.method == "bright" else cv2.THRESH_BINARY_INV
        _, mask = cv2.threshold(grey, cfg.threshold, 255, kind)
        sign = 1.0 if cfg.method == "bright" else -1.0
        return mask, lambda sl: sign * grey[sl].astype(np.float32)

    def _candidates(self, labels, stats, centroids, box, size) -> list[_Blob]:
        """Blobs within the area limits and round enough (or touching the image border)."""
        cfg = self.config
        x0, y0 = box[:2]
        areas = stats[1:, cv2.CC_STAT_AREA]
        keep = np.nonzero((areas >= cfg.min_area) & (areas <= cfg.max_area))[0] + 1
        found = []
        for label in keep:
            left, top, w, h = (int(n) for n in stats[label, :4])
            at_border = _sides((left + x0, top + y0, w, h), size).any()
            roundness = blobs.circularity(
                (labels[top : top + h, left : left + w] == label).astype(np.uint8)
            )
            if at_border or roundness >= cfg.min_circularity:
                cx, cy = centroids[label]
                found.append(_Blob(int(label), cx + x0, cy + y0, roundness))
        return found

    def _marker(self, crop, encoding, offset, window, windowed) -> Detection | None:
        found = markers.detect_markers(self._aruco, to_grey(crop, encoding), offset)
        if self.config.aruco_id >= 0:
            found = [m for m in found if m.id == self.config.aruco_id]
        if not found:
            return None
        if window is not None:
            best = min(found, key=lambda m: (m.u - window.u) ** 2 + (m.v - window.v) ** 2)
        else:
            best = max(found, key=lambda m: m.area)
        radius = math.sqrt(best.area / math.pi)
        return Detection(best.u, best.v, best.area, radius, 1.0, len(found), False, windowed)


def _components(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Connected components (labels (H, W), stats (N, 5), centroids (N, 2)) of a mask.

    Labelling runs on the bounding box of the mask's pixels only (a few pixels, usually).
    """
    rx, ry, rw, rh = cv2.boundingRect(mask)
    labels = np.zeros(mask.shape, np.int32)
    if rw == 0:
        return labels, np.zeros((1, 5), np.int32), np.zeros((1, 2))
    _, sub, stats, centroids = cv2.connectedComponentsWithStats(
        mask[ry : ry + rh, rx : rx + rw], connectivity=8
    )
    labels[ry : ry + rh, rx : rx + rw] = sub
    stats[:, 0] += rx
    stats[:, 1] += ry
    return labels, stats, centroids + np.array([rx, ry])


def _sides(rect: tuple[int, int, int, int], size: tuple[int, int]) -> np.ndarray:
    """(4,) bool: does the rect (x, y, w, h) touch the left, right, top, bottom of ``size``."""
    x, y, w, h = rect
    return np.array([x == 0, x + w == size[0], y == 0, y + h == size[1]])


def _finish(
    u: float,
    v: float,
    area: float,
    roundness: float,
    sides: np.ndarray,
    size: tuple[int, int],
    count: int,
    windowed: bool,
) -> Detection:
    """The detection of a measured blob; a blob cut by one border becomes its fitted disc."""
    radius = math.sqrt(area / math.pi)
    quality = min(roundness, 1.0)
    if sides.sum() == 1:
        left, right, top, _ = sides
        vertical = left or right  # the border is a vertical line x = edge
        near = left or top  # the border at coordinate -0.5, not at size - 0.5
        edge = -0.5 if near else size[0 if vertical else 1] - 0.5
        coord = u if vertical else v
        d, radius = blobs.truncated_disc(area, abs(coord - edge))
        centre = edge + d if near else edge - d
        u, v = (centre, v) if vertical else (u, centre)
        quality = min(area / (math.pi * radius**2), 1.0)
    elif any(sides):
        quality = 0.0  # cut by two borders: the centroid of the visible part, biased
    return Detection(u, v, area, radius, quality, count, bool(sides.any()), windowed)
