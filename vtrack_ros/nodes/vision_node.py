"""The vision node: the target's image position from ``sensor_msgs/Image``.

Subscribes ``/camera/image_raw`` and ``/camera/camera_info``; publishes ``/vtrack/feature``
(PointStamped: x = u, y = v [px], header = the image's header) when the target is found,
``/diagnostics`` (detection rate, latency, lost/found events) and, when enabled and
subscribed, ``/vtrack/debug_image``. The detection itself is :mod:`vtrack_ros.vision`.

Cheap per frame: both subscriptions take the serialised bytes (``raw=True``); the
image is a numpy view of them (:mod:`vtrack_ros.cdr`, no deserialisation, no copy).
camera_info (depth 1) is never run by the executor: the node takes the latest one itself at
each image (:func:`~vtrack_ros.nodes.runtime.polled`), so it costs no wake-up of its own; it is
deserialised only when its bytes change and undistortion needs it.
"""

from __future__ import annotations

import statistics
import sys
import time
from typing import Any

import cv2
import numpy as np
from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import Header

from vtrack_ros import cdr, topics
from vtrack_ros.cdr import RawImage, camera_info_size, parse_image
from vtrack_ros.nodes.params import (
    EXECUTOR,
    THREAD_PRIORITY,
    Param,
    ParameterError,
    declare,
    watch,
)
from vtrack_ros.nodes.runtime import (
    ERROR,
    OK,
    WARN,
    diagnostic,
    polled,
    run,
    side_node,
    take_newest,
)
from vtrack_ros.vision.detector import METHODS, Detection, Detector, DetectorConfig, Window
from vtrack_ros.vision.image import ImageError, from_buffer, to_bgr
from vtrack_ros.vision.markers import dictionary_names
from vtrack_ros.vision.tracking import Predictor

HSV = dict(lengths=(3,), min=0.0, max=255.0)
PARAMS = (
    Param("method", "colour", "what the target is", choices=METHODS),
    Param("hsv_low", [170.0, 100.0, 40.0], "colour: lower H, S, V (OpenCV: H 0-180)", **HSV),
    Param("hsv_high", [10.0, 255.0, 255.0], "colour: upper H, S, V; H low > high wraps", **HSV),
    Param("threshold", 128, "bright/dark: grey level threshold", min=0, max=255),
    Param("min_area", 10.0, "smallest blob area [px]", min=1.0),
    Param("max_area", 200000.0, "largest blob area [px]", min=1.0),
    Param("min_circularity", 0.5, "least roundness (1: disc, 0.5: 2:1 ellipse)", min=0.0, max=1.0),
    Param("aruco_dictionary", "DICT_4X4_50", "aruco: dictionary", choices=dictionary_names()),
    Param("aruco_id", -1, "aruco: marker id; -1: any", min=-1, max=100000),
    Param("use_window", True, "search around the prediction first, then the full image"),
    Param(
        "window_scale",
        1.5,
        "window half size in target radii (plus the predicted displacement)",
        min=0.0,
        exclusive_min=True,
    ),
    Param("min_window", 24.0, "least window half size [px]", min=4.0),
    Param("max_misses", 5, "frames without target before the prediction is dropped", min=1),
    Param("undistort", False, "map the feature through camera_info's distortion (K, D -> P)"),
    Param(
        "image_reliability",
        "best_effort",
        "image QoS; best_effort matches any publisher",
        choices=("best_effort", "reliable"),
        read_only=True,
    ),
    Param(
        "queue_depth",
        1,
        "image subscription depth; 1: a node that fell behind detects in "
        "the newest image, not in a backlog",
        min=1,
        max=100,
        read_only=True,
    ),
    Param("publish_debug_image", False, "publish the image with the detection drawn"),
    Param(
        "opencv_threads",
        1,
        "OpenCV worker threads (cv2.setNumThreads); 1: none, the node's thread does the work "
        "(cheapest for the detector's window); 0: OpenCV's default, one per core",
        min=0,
        max=64,
        read_only=True,
    ),
    Param(
        "diagnostics_period",
        1.0,
        "period of /diagnostics [s]",
        min=0.0,
        exclusive_min=True,
        read_only=True,
    ),
    EXECUTOR,
    THREAD_PRIORITY,
)


def detector_config(values: dict[str, Any]) -> DetectorConfig:
    """The detector's configuration from checked parameter values."""
    low, high = (tuple(round(x) for x in values[k]) for k in ("hsv_low", "hsv_high"))
    for name, hsv in (("hsv_low", low), ("hsv_high", high)):
        if hsv[0] > 180:
            raise ParameterError(f"parameter '{name}': hue {hsv[0]} > 180 (OpenCV hue 0-180)")
    if values["min_area"] > values["max_area"]:
        raise ParameterError("parameter 'min_area': larger than max_area")
    return DetectorConfig(
        method=values["method"],
        hsv_low=low,
        hsv_high=high,
        threshold=values["threshold"],
        min_area=values["min_area"],
        max_area=values["max_area"],
        min_circularity=values["min_circularity"],
        aruco_dictionary=values["aruco_dictionary"],
        aruco_id=values["aruco_id"],
    )


class VisionNode(Node):
    """Images in, feature points out; all detection is in :class:`Detector`."""

    def __init__(self, **kwargs: Any) -> None:
        """``kwargs`` go to :class:`rclpy.node.Node` (e.g. ``parameter_overrides`` in tests)."""
        super().__init__("vision", **kwargs)
        self._values = declare(self, PARAMS)
        # process-wide; OpenCV's pool (a thread per core) wakes for each small window and
        # costs more CPU than it saves (docs/results.md, section 'Speed')
        cv2.setNumThreads(self._values["opencv_threads"] or -1)  # -1: OpenCV's default
        self._configure(self._values)
        watch(self, PARAMS, self._on_change)
        v = self._values
        reliability = (
            ReliabilityPolicy.RELIABLE
            if v["image_reliability"] == "reliable"
            else ReliabilityPolicy.BEST_EFFORT
        )
        image_qos = QoSProfile(depth=v["queue_depth"], reliability=reliability)
        self._info_raw = b""  # the last camera_info as received (serialised)
        self._info_size: tuple[int, int] | None = None  # its (width, height)
        self._info: CameraInfo | None = None  # deserialised on demand (undistort)
        self._feature_pub = self.create_publisher(PointStamped, topics.FEATURE, topics.PERIOD_DEPTH)
        self._debug_pub = self.create_publisher(Image, topics.DEBUG_IMAGE, 2)
        self._diag_pub = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, 10)
        self.create_subscription(Image, topics.IMAGE, self._on_image, image_qos, raw=True)
        self._side = side_node(self)
        self._info_sub = polled(self, self._side, CameraInfo, topics.CAMERA_INFO, 1, raw=True)
        self.create_timer(v["diagnostics_period"], self._report)
        self._found: bool | None = None  # state of the last frame, for lost/found events
        self._frames = self._hits = self._bad = 0
        self._latencies: list[float] = []
        self._total = {"frames": 0, "found": 0, "bad": 0, "lost_events": 0}

    def _configure(self, values: dict[str, Any]) -> None:
        self._detector = Detector(detector_config(values))
        self._predictor = Predictor(
            values["window_scale"], values["min_window"], values["max_misses"]
        )

    def _on_change(self, changed: dict[str, Any]) -> str | None:
        merged = {**self._values, **changed}
        try:
            self._configure(merged)
        except ParameterError as exc:
            return str(exc)
        self._values = merged
        return None

    def destroy_node(self) -> None:
        self._side.destroy_node()
        super().destroy_node()

    def _take_info(self) -> None:
        """Take the latest camera_info, if one came; only its size is read, when it changes."""
        taken = take_newest(self._info_sub, raw=True)
        if taken is None or taken[0] == self._info_raw:
            return
        try:
            size = camera_info_size(taken[0])
        except ImageError as exc:
            self.get_logger().warning(f"camera_info dropped: {exc}", throttle_duration_sec=2.0)
            return
        self._info_raw, self._info_size, self._info = taken[0], size, None

    def _camera_info(self) -> CameraInfo | None:
        """The last camera_info as a message (deserialised once per change)."""
        if self._info is None and self._info_raw:
            self._info = deserialize_message(self._info_raw, CameraInfo)
        return self._info

    def _on_image(self, raw: bytes) -> None:
        start = time.perf_counter()
        try:
            img = parse_image(raw)
            pixels = from_buffer(
                img.encoding, img.height, img.width, img.step, img.data, img.bigendian
            )
            t = img.sec + 1e-9 * img.nanosec
            window = self._predictor.window(t) if self._values["use_window"] else None
            found = self._detector.detect(pixels, img.encoding, window)
        except (ImageError, cv2.error) as exc:  # bad input is dropped, never a crash
            self._bad += 1
            self._total["bad"] += 1
            self.get_logger().warning(f"image dropped: {exc}", throttle_duration_sec=2.0)
            return
        if found is not None:  # published first: the controller's step waits for it
            u, v = self._rectified(found.u, found.v)
            self._feature_pub.publish(
                cdr.stamped_xyz((img.sec, img.nanosec), img.frame_id, (u, v, 0.0))
            )
            self._hits += 1
            self._total["found"] += 1
        self._predictor.update(t, found)
        self._take_info()
        size = self._info_size
        if size is not None and (img.width, img.height) != size:
            self.get_logger().warning(
                f"image {img.width}x{img.height} but camera_info {size[0]}x{size[1]}",
                throttle_duration_sec=2.0,
            )
        self._frames += 1
        self._total["frames"] += 1
        self._latencies.append(time.perf_counter() - start)
        self._event(found, img)
        if self._values["publish_debug_image"] and self._debug_pub.get_subscription_count():
            self._debug_pub.publish(self._drawn(pixels, img.encoding, _header(img), found, window))

    def _rectified(self, u: float, v: float) -> tuple[float, float]:
        if not self._values["undistort"]:
            return u, v
        self._take_info()
        info = self._camera_info()
        if info is None or not any(info.d):
            return u, v
        k = np.array(info.k, np.float64).reshape(3, 3)
        p = np.array(info.p, np.float64).reshape(3, 4)[:, :3]
        new = p if p[0, 0] > 0 else k
        point = cv2.undistortPoints(np.array([[[u, v]]]), k, np.array(info.d), P=new)
        return float(point[0, 0, 0]), float(point[0, 0, 1])

    def _event(self, found: Detection | None, img: RawImage) -> None:
        """Log and publish a diagnostic when the target is lost or found again."""
        now = found is not None
        if self._found is not None and now != self._found:
            if now:
                text = f"target found at ({found.u:.1f}, {found.v:.1f})"
                self.get_logger().info(text)
            else:
                self._total["lost_events"] += 1
                text = "target lost"
                self.get_logger().warning(text)
            stamp = f"{img.sec}.{img.nanosec:09d}"
            self._diag_pub.publish(
                diagnostic(self, OK if now else WARN, text, {"event": text, "image_stamp": stamp})
            )
        self._found = now

    def _drawn(
        self,
        pixels: np.ndarray,
        encoding: str,
        header: Header,
        found: Detection | None,
        window: Window | None,
    ) -> Image:
        bgr = to_bgr(pixels, encoding)
        if window is not None:
            x0, y0 = int(window.u - window.half), int(window.v - window.half)
            x1, y1 = int(window.u + window.half), int(window.v + window.half)
            cv2.rectangle(bgr, (x0, y0), (x1, y1), (255, 200, 0), 1)
        if found is not None:
            centre = (round(found.u * 16), round(found.v * 16))
            cv2.circle(bgr, centre, round(found.radius * 16), (0, 255, 0), 1, cv2.LINE_AA, 4)
            cv2.drawMarker(bgr, (round(found.u), round(found.v)), (0, 255, 0), cv2.MARKER_CROSS, 8)
        out = Image(header=header, height=bgr.shape[0], width=bgr.shape[1], encoding="bgr8")
        out.step = bgr.shape[1] * 3
        out.data = bgr.tobytes()
        return out

    def _report(self) -> None:
        """Periodic /diagnostics: detection rate and latency over the last period."""
        frames, hits, bad, lat = self._frames, self._hits, self._bad, self._latencies
        self._frames = self._hits = self._bad = 0
        self._latencies = []
        values = {
            "frames": frames,
            "found": hits,
            "detection_rate": f"{hits / frames:.3f}" if frames else "nan",
            "latency_median_ms": f"{1e3 * statistics.median(lat):.3f}" if lat else "nan",
            "latency_max_ms": f"{1e3 * max(lat):.3f}" if lat else "nan",
            "bad_images": bad,
            **{f"total_{k}": n for k, n in self._total.items()},
        }
        if frames == 0:
            level, text = (ERROR, "all images rejected") if bad else (WARN, "no images")
        elif self._found:
            level, text = OK, "tracking"
        else:
            level, text = WARN, "target lost"
        self._diag_pub.publish(diagnostic(self, level, text, values))


def _header(img: RawImage) -> Header:
    return Header(stamp=TimeMsg(sec=img.sec, nanosec=img.nanosec), frame_id=img.frame_id)


def main(argv: list[str] | None = None) -> int:
    return run(VisionNode, argv)


if __name__ == "__main__":
    sys.exit(main())
