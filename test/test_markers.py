"""The tracking markers (vtrack_ros/nodes/markers.py): ray geometry, the MarkerArray, and the
Foxglove layout that shows them (docs/foxglove_layout.json)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
from builtin_interfaces.msg import Time as TimeMsg
from rclpy.serialization import deserialize_message, serialize_message
from visualization_msgs.msg import Marker, MarkerArray

from vtrack_ros import topics
from vtrack_ros.core.robot import RobotModel
from vtrack_ros.nodes.markers import RAY, TARGET, TOPIC, X_HAT, feature_ray, tracking_markers
from vtrack_ros.paths import config_path

ROOT = Path(__file__).resolve().parent.parent

K = (2182.0, 2186.0, 340.0, 199.0)  # fx, fy, cx, cy of the simulated camera


def _pose() -> np.ndarray:
    """A camera 0.3 m up, looking along base x (optical z), image x along -base y."""
    T = np.eye(4)
    T[:3, :3] = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    T[:3, 3] = [0.1, 0.0, 0.3]
    return T


def _project(T: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Pinhole projection of base point x (3,) written out: z y = K R^T (x - t)."""
    p = T[:3, :3].T @ (x - T[:3, 3])
    return np.array([K[0] * p[0] / p[2] + K[2], K[1] * p[1] / p[2] + K[3]])


def test_feature_ray_passes_through_the_point_seen() -> None:
    T = _pose()
    for x in (np.array([0.55, 0.02, 0.33]), np.array([0.9, -0.1, 0.2])):
        origin, d = feature_ray(T, K, _project(T, x))
        np.testing.assert_allclose(origin, T[:3, 3])
        assert abs(np.linalg.norm(d) - 1.0) < 1e-12
        s = d @ (x - origin)
        assert s > 0  # in front of the camera
        np.testing.assert_allclose(origin + s * d, x, atol=1e-12)


def test_markers_in_the_callers_frame_with_the_inputs() -> None:
    stamp = TimeMsg(sec=12, nanosec=340_000_000)
    x_hat, target = np.array([0.5, 0.01, 0.3]), np.array([0.52, 0.0, 0.31])
    ray = feature_ray(_pose(), K, np.array([350.0, 190.0]))
    array = tracking_markers("world", stamp, x_hat, target, ray, ray_length=0.8)
    by_ns = {m.ns: m for m in array.markers}
    assert set(by_ns) == {X_HAT, TARGET, RAY}
    for m in array.markers:
        assert m.header.frame_id == "world" and m.header.stamp == stamp
        assert m.action == Marker.ADD and m.color.a > 0
    for ns, x in ((X_HAT, x_hat), (TARGET, target)):
        m = by_ns[ns]
        assert m.type == Marker.SPHERE and m.scale.x > 0
        np.testing.assert_allclose([m.pose.position.x, m.pose.position.y, m.pose.position.z], x)
    line = by_ns[RAY]
    assert line.type == Marker.LINE_STRIP and len(line.points) == 2 and line.scale.x > 0
    a, b = (np.array([p.x, p.y, p.z]) for p in line.points)
    np.testing.assert_allclose(a, ray[0])
    assert abs(np.linalg.norm(b - a) - 0.8) < 1e-12
    # a valid message: survives serialization
    back = deserialize_message(serialize_message(array), MarkerArray)
    assert [m.ns for m in back.markers] == [m.ns for m in array.markers]


def test_missing_or_nan_inputs_delete_their_marker() -> None:
    stamp = TimeMsg(sec=1)
    array = tracking_markers("base_link", stamp, np.array([np.nan, 0.0, 0.3]), None, None)
    assert [(m.ns, m.action) for m in array.markers] == [
        (X_HAT, Marker.DELETE),
        (TARGET, Marker.DELETE),
        (RAY, Marker.DELETE),
    ]
    bad_ray = (np.zeros(3), np.array([np.inf, 0.0, 0.0]))
    array = tracking_markers("base_link", stamp, np.zeros(3), np.ones(3), bad_ray)
    assert [m.action for m in array.markers] == [Marker.ADD, Marker.ADD, Marker.DELETE]
    for m in array.markers:
        values = [m.pose.position.x, m.pose.position.y, m.pose.position.z]
        values += [c for p in m.points for c in (p.x, p.y, p.z)]
        assert np.all(np.isfinite(values))


def _leaves(node: object) -> list[str]:
    """Panel ids of a Foxglove mosaic layout tree."""
    if isinstance(node, str):
        return [node]
    assert isinstance(node, dict) and node["direction"] in ("row", "column")
    return _leaves(node["first"]) + _leaves(node["second"])


def test_foxglove_layout_shows_the_error_plot_the_camera_and_the_markers() -> None:
    layout = json.loads((ROOT / "docs" / "foxglove_layout.json").read_text())
    assert {"configById", "globalVariables", "userNodes", "playbackConfig", "layout"} <= set(layout)
    panels = layout["configById"]
    assert sorted(_leaves(layout["layout"])) == sorted(panels)  # every panel placed, once
    assert all(re.fullmatch(r"(Plot|Image|3D)![\w]+", p) for p in panels)
    plotted = {
        path["value"].split(".")[0]
        for p, cfg in panels.items()
        if p.startswith("Plot!")
        for path in cfg["paths"]
    }
    assert topics.IMAGE_ERROR in plotted and topics.OBJECT_ESTIMATE in plotted
    (image,) = [c for p, c in panels.items() if p.startswith("Image!")]
    assert image["imageMode"]["imageTopic"] == topics.IMAGE
    (scene,) = [c for p, c in panels.items() if p.startswith("3D!")]
    assert scene["topics"][TOPIC]["visible"] is True
    # the frame the markers come in by default: the URDF's root link
    assert (
        scene["followTf"]
        == RobotModel.from_urdf(str(config_path("arm3dof.urdf")), "camera_optical_frame")
        .model.frames[1]
        .name
    )
