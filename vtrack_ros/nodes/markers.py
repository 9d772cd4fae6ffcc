"""RViz / Foxglove markers of the tracking state: a ``visualization_msgs/MarkerArray``.

Three markers in the caller's base frame (``frame_id``), one namespace each, so a display can
toggle them:

- ``vtrack/x_hat``: the observer's estimate x̂ of the object (orange sphere);
- ``vtrack/target``: the true target position, when known (a simulator's ground truth;
  translucent green sphere);
- ``vtrack/ray``: the camera's line of sight through the detected feature, from the camera's
  optical centre over ``ray_length`` m (cyan line). x̂ converges onto it (the observer drives
  ξ = B[x̂; 1] to 0, eq. (30)–(32)).

A marker whose input is missing or not finite is sent as DELETE, so a display never keeps a
stale one nor gets a NaN pose. Builds messages only: no rclpy, no node.
"""

from __future__ import annotations

import numpy as np
from builtin_interfaces.msg import Duration as DurationMsg
from builtin_interfaces.msg import Time as TimeMsg
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

TOPIC = "/vtrack/markers"
TYPE = "visualization_msgs/msg/MarkerArray"
X_HAT, TARGET, RAY = "vtrack/x_hat", "vtrack/target", "vtrack/ray"
SPHERE_M = 0.02  # diameter of the spheres [m] (the simulated target's)
LINE_M = 0.003  # width of the ray [m]
LIFETIME_S = 1.0  # a marker not refreshed for this long vanishes (the controller stopped)


def feature_ray(
    T_base_camera: np.ndarray, intrinsics: tuple[float, float, float, float], y: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The line of sight through image point ``y`` (2,) [px]: (origin (3,), unit direction (3,))
    in the base frame, for the camera pose ``T_base_camera`` (4, 4) (optical frame: z forward)
    and pinhole intrinsics (fx, fy, cx, cy) [px]. The inverse of the projection z y = P T⁻¹ x."""
    fx, fy, cx, cy = intrinsics
    d_cam = np.array([(y[0] - cx) / fx, (y[1] - cy) / fy, 1.0])
    d = T_base_camera[:3, :3] @ d_cam
    return T_base_camera[:3, 3].copy(), d / np.linalg.norm(d)


def _finite(*arrays: np.ndarray | None) -> bool:
    return all(a is not None and np.all(np.isfinite(a)) for a in arrays)


def _marker(ns: str, kind: int, frame_id: str, stamp: TimeMsg, rgba: tuple) -> Marker:
    m = Marker(ns=ns, id=0, type=kind, action=Marker.ADD)
    m.header.frame_id = frame_id
    m.header.stamp = stamp
    m.pose.orientation.w = 1.0
    m.color = ColorRGBA(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3])
    sec, frac = divmod(LIFETIME_S, 1.0)
    m.lifetime = DurationMsg(sec=int(sec), nanosec=int(frac * 1e9))
    return m


def _deleted(ns: str, frame_id: str, stamp: TimeMsg) -> Marker:
    m = Marker(ns=ns, id=0, action=Marker.DELETE)
    m.header.frame_id = frame_id
    m.header.stamp = stamp
    return m


def _sphere(ns: str, frame_id: str, stamp: TimeMsg, x: np.ndarray, rgba: tuple) -> Marker:
    m = _marker(ns, Marker.SPHERE, frame_id, stamp, rgba)
    m.pose.position = Point(x=float(x[0]), y=float(x[1]), z=float(x[2]))
    m.scale.x = m.scale.y = m.scale.z = SPHERE_M
    return m


def tracking_markers(
    frame_id: str,
    stamp: TimeMsg,
    x_hat: np.ndarray | None,
    target: np.ndarray | None = None,
    ray: tuple[np.ndarray, np.ndarray] | None = None,
    ray_length: float = 1.0,
) -> MarkerArray:
    """The three markers in ``frame_id`` at ``stamp``: x̂ (3,) [m], the true target (3,) [m]
    or None, the feature's ray (origin (3,), unit direction (3,)) from :func:`feature_ray` or
    None, drawn ``ray_length`` m long. A None or non-finite input gives that marker's DELETE."""
    markers = []
    if _finite(x_hat):
        markers.append(_sphere(X_HAT, frame_id, stamp, x_hat, (1.0, 0.55, 0.1, 1.0)))
    else:
        markers.append(_deleted(X_HAT, frame_id, stamp))
    if _finite(target):
        markers.append(_sphere(TARGET, frame_id, stamp, target, (0.2, 0.9, 0.3, 0.5)))
    else:
        markers.append(_deleted(TARGET, frame_id, stamp))
    if ray is not None and _finite(*ray) and ray_length > 0:
        origin, direction = ray
        m = _marker(RAY, Marker.LINE_STRIP, frame_id, stamp, (0.1, 0.85, 1.0, 0.9))
        end = origin + ray_length * direction
        m.points = [Point(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in (origin, end)]
        m.scale.x = LINE_M
        markers.append(m)
    else:
        markers.append(_deleted(RAY, frame_id, stamp))
    return MarkerArray(markers=markers)
