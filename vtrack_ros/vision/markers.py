"""ArUco marker centres (OpenCV's aruco module), for real cameras."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class Marker:
    """One detected marker: id, centre (u, v) [px], corners (4, 2) [px], area [px^2]."""

    id: int
    u: float
    v: float
    corners: np.ndarray
    area: float


def dictionary_names() -> tuple[str, ...]:
    """Names of OpenCV's predefined dictionaries (``DICT_4X4_50`` ...)."""
    return tuple(sorted(n for n in dir(cv2.aruco) if n.startswith("DICT_")))


def make_detector(dictionary: str) -> cv2.aruco.ArucoDetector:
    """An ArUco detector for a predefined dictionary, with sub-pixel corner refinement."""
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    return cv2.aruco.ArucoDetector(
        cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, dictionary)), params
    )


def centre(corners: np.ndarray) -> tuple[float, float]:
    """Intersection of the diagonals of a (4, 2) quadrilateral: the projected marker centre."""
    p0, p1, p2, p3 = (corners[i].astype(np.float64) for i in range(4))
    d1, d2 = p2 - p0, p3 - p1
    den = d1[0] * d2[1] - d1[1] * d2[0]
    if abs(den) < 1e-12:
        mean = corners.mean(axis=0)
        return float(mean[0]), float(mean[1])
    s = ((p1[0] - p0[0]) * d2[1] - (p1[1] - p0[1]) * d2[0]) / den
    point = p0 + s * d1
    return float(point[0]), float(point[1])


def detect_markers(
    detector: cv2.aruco.ArucoDetector, grey: np.ndarray, offset: tuple[int, int] = (0, 0)
) -> list[Marker]:
    """All markers in a (H, W) uint8 image; ``offset`` (x, y) is added to the coordinates."""
    corners, ids, _ = detector.detectMarkers(grey)
    if ids is None:
        return []
    shift = np.array(offset, np.float64)
    found = []
    for quad, marker_id in zip(corners, ids.ravel(), strict=True):
        pts = quad.reshape(4, 2).astype(np.float64) + shift
        u, v = centre(pts)
        found.append(
            Marker(int(marker_id), u, v, pts, float(abs(cv2.contourArea(pts.astype(np.float32)))))
        )
    return found
