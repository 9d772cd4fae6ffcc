"""The vision node over rclpy: images in, stamped features out, bad images dropped."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from ros_probe import spin_until
from sensor_msgs.msg import CameraInfo, Image

from vtrack_ros import topics
from vtrack_ros.nodes.vision_node import VisionNode
from vtrack_ros.paths import config_path
from vtrack_ros.vision import synthetic
from vtrack_ros.vision.image import bayer

pytestmark = pytest.mark.ros
H, W = 400, 640
RELIABLE = QoSProfile(depth=20, reliability=ReliabilityPolicy.RELIABLE)


def image_msg(pixels: np.ndarray, encoding: str, stamp_ns: int, data: bytes | None = None):
    msg = Image(height=pixels.shape[0], width=pixels.shape[1], encoding=encoding)
    msg.step = pixels.shape[1] * (pixels.shape[2] if pixels.ndim == 3 else 1)
    msg.data = pixels.tobytes() if data is None else data
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    msg.header.frame_id = "camera_optical_frame"
    return msg


def stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


class Peer:
    """A camera stand-in: publishes images, collects features, diagnostics, debug images."""

    def __init__(self, context) -> None:
        self.node = Node("camera_peer", context=context)
        self.pub = self.node.create_publisher(Image, topics.IMAGE, RELIABLE)
        self.features: list[PointStamped] = []
        self.diagnostics: list[DiagnosticArray] = []
        self.debug: list[Image] = []
        sub = self.node.create_subscription
        sub(PointStamped, topics.FEATURE, self.features.append, 50)
        sub(DiagnosticArray, topics.DIAGNOSTICS, self.diagnostics.append, 50)
        sub(Image, topics.DEBUG_IMAGE, self.debug.append, 5)

    def statuses(self):
        return [s for d in self.diagnostics for s in d.status if s.name == "vtrack/vision"]


@pytest.mark.timeout(60)
def test_features_carry_the_image_stamps_and_bad_images_are_dropped(context) -> None:
    overrides = [
        Parameter("image_reliability", value="reliable"),
        Parameter("queue_depth", value=10),
        Parameter("diagnostics_period", value=0.2),
        Parameter("publish_debug_image", value=True),
    ]
    vision = VisionNode(context=context, parameter_overrides=overrides)
    peer = Peer(context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(vision)
    executor.add_node(peer.node)
    try:
        assert spin_until(
            executor,
            lambda: (
                peer.pub.get_subscription_count() > 0
                and vision.count_subscribers(topics.FEATURE) > 0
                and vision.count_subscribers(topics.DEBUG_IMAGE) > 0
            ),
            10.0,
        )
        rng = np.random.default_rng(0)
        background = synthetic.texture(H, W, rng)
        empty = synthetic.finish(background, 5.0, rng)
        good = synthetic.red_frame(H, W, 300.0, 200.0, 8.0, seed=1)
        frames = []  # (message, truth or None)
        for k in range(14):
            t = 5_000_000_000 + k * 10_000_000
            if k in (4, 5):
                frames.append((image_msg(empty, "rgb8", t), None))
            elif k == 7:
                frames.append((image_msg(good, "yuv422", t), None))
            elif k == 8:
                frames.append((image_msg(good, "rgb8", t, data=good.tobytes()[:-3]), None))
            elif k == 9:
                frames.append((image_msg(good[..., 0].copy(), "mono8", t), None))
            else:
                u, v = 200.0 + 7.3 * k, 150.0 + 3.1 * k
                img = synthetic.finish(
                    synthetic.draw_disc(background, u, v, 9.0, synthetic.RED), 5.0, rng
                )
                if k == 13:  # a Bayer mosaic (a third of the bytes) finds it as well
                    frames.append((image_msg(bayer(img), "bayer_rggb8", t), (u, v)))
                    continue
                frames.append((image_msg(img, "rgb8" if k % 2 else "bgr8", t), (u, v)))
                if k % 2 == 0:
                    frames[-1][0].data = img[..., ::-1].tobytes()
        for msg, truth in frames:
            before = len(peer.features)
            peer.pub.publish(msg)
            if truth is not None:
                assert spin_until(executor, lambda n=before: len(peer.features) > n, 5.0)
            else:
                spin_until(executor, lambda: False, 0.15)
        expected = [(stamp_ns(m), truth) for m, truth in frames if truth is not None]
        assert [stamp_ns(f) for f in peer.features] == [s for s, _ in expected]
        for feature, (_, (u, v)) in zip(peer.features, expected, strict=True):
            assert feature.header.frame_id == "camera_optical_frame"
            tol = 0.3 if feature is peer.features[-1] else 0.1  # mosaic: measured <= 0.12 px RMS
            assert abs(feature.point.x - u) < tol and abs(feature.point.y - v) < tol

        # diagnostics: the counts, and the lost and found events
        assert spin_until(
            executor,
            lambda: any(
                {(kv.key, kv.value) for kv in s.values}
                >= {("total_bad", "3"), ("total_found", str(len(expected)))}
                for s in peer.statuses()
            ),
            5.0,
        )
        messages = [s.message for s in peer.statuses()]
        assert "target lost" in messages
        assert any(m.startswith("target found") for m in messages)
        rates = [kv.value for s in peer.statuses() for kv in s.values if kv.key == "detection_rate"]
        assert rates and all(r == "nan" or 0.0 <= float(r) <= 1.0 for r in rates)
        # the debug image: bgr8 with the image's header
        assert peer.debug and peer.debug[-1].encoding == "bgr8"
        assert stamp_ns(peer.debug[-1]) in {stamp_ns(m) for m, _ in frames}
    finally:
        executor.shutdown()
        vision.destroy_node()
        peer.node.destroy_node()


@pytest.mark.timeout(60)
@pytest.mark.parametrize("kind", ["single_threaded", "events"])
def test_camera_info_is_taken_at_each_image_and_used_to_undistort(context, kind: str) -> None:
    """camera_info is not run by the executor: the node takes the latest at each image; a new
    one (here: distortion added) is used from the next image on. With either executor: the
    EventsExecutor runs even a callback group that refuses to run anything, so a callback there
    would consume each camera_info and nothing would be undistorted."""
    overrides = [
        Parameter("undistort", value=True),
        Parameter("image_reliability", value="reliable"),
    ]
    vision = VisionNode(context=context, parameter_overrides=overrides)
    peer = Peer(context)
    info_pub = peer.node.create_publisher(CameraInfo, topics.CAMERA_INFO, RELIABLE)
    executor = (
        EventsExecutor(context=context)
        if kind == "events"
        else SingleThreadedExecutor(context=context)
    )
    executor.add_node(vision)
    executor.add_node(peer.node)
    k = [2182.0, 0.0, 340.0, 0.0, 2186.0, 199.0, 0.0, 0.0, 1.0]
    d = [-0.4, 0.2, 0.0, 0.0, 0.0]
    try:
        assert spin_until(
            executor,
            lambda: peer.pub.get_subscription_count() > 0 and info_pub.get_subscription_count() > 0
            and vision.count_subscribers(topics.FEATURE) > 0,
            10.0,
        )  # fmt: skip
        frame = synthetic.red_frame(H, W, 520.3, 330.7, 8.0, 0.0, seed=5)
        for n, distortion in enumerate(([0.0] * 5, d)):
            info = CameraInfo(width=W, height=H, k=k, d=distortion, distortion_model="plumb_bob")
            info.p = [k[0], 0.0, k[2], 0.0, 0.0, k[4], k[5], 0.0, 0.0, 0.0, 1.0, 0.0]
            info_pub.publish(info)
            spin_until(executor, lambda: False, 0.2)  # the info is queued, no callback runs
            peer.pub.publish(image_msg(frame, "rgb8", 1_000_000_000 + n))
            assert spin_until(executor, lambda n=n: len(peer.features) > n, 5.0)
        plain, undistorted = (np.array([f.point.x, f.point.y]) for f in peer.features)
        assert np.abs(plain - (520.3, 330.7)).max() < 0.1  # no distortion: as detected
        K = np.array(k).reshape(3, 3)
        expected = cv2.undistortPoints(plain.reshape(1, 1, 2), K, np.array(d), P=K).ravel()
        assert np.linalg.norm(expected - plain) > 0.5  # the distortion moves it measurably
        assert np.abs(undistorted - expected).max() < 1e-6
    finally:
        executor.shutdown()
        vision.destroy_node()
        peer.node.destroy_node()


@pytest.mark.timeout(30)
def test_runtime_parameter_changes_are_checked(context) -> None:
    vision = VisionNode(context=context)
    try:
        bad = vision.set_parameters([Parameter("hsv_low", value=[200.0, 100.0, 40.0])])[0]
        assert not bad.successful and "hsv_low" in bad.reason
        out_of_range = vision.set_parameters([Parameter("min_circularity", value=1.5)])[0]
        assert not out_of_range.successful and "min_circularity" in out_of_range.reason
        fixed = vision.set_parameters([Parameter("queue_depth", value=5)])[0]
        assert not fixed.successful and "read-only" in fixed.reason
        ok = vision.set_parameters([Parameter("method", value="bright")])[0]
        assert ok.successful
        img = synthetic.finish(
            synthetic.draw_disc(np.full((H, W, 1), 60.0), 100.5, 80.25, 6.0, (250.0,)),
            0.0,
            np.random.default_rng(0),
        )[..., 0]
        found = vision._detector.detect(img, "mono8")
        assert found is not None and abs(found.u - 100.5) < 0.1
    finally:
        vision.destroy_node()


@pytest.mark.timeout(60)
def test_node_process_with_the_params_file(processes, ros_env) -> None:
    proc = processes.node(
        "vision", "--params-file", str(config_path("vision.yaml")), "-p", "queue_depth:=5"
    )
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=int(ros_env["ROS_DOMAIN_ID"]))
    peer = Peer(ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(peer.node)
    try:
        assert spin_until(executor, lambda: peer.pub.get_subscription_count() > 0, 30.0), (
            processes.log(proc)
        )
        frame = synthetic.red_frame(H, W, 321.25, 198.5, 12.0, 5.0, seed=3)
        sent = []
        for k in range(40):  # best-effort image subscription: send until features come back
            sent.append(7_000_000_000 + k * 10_000_000)
            peer.pub.publish(image_msg(frame, "rgb8", sent[-1]))
            if spin_until(executor, lambda: len(peer.features) >= 3, 0.1):
                break
        assert len(peer.features) >= 3, processes.log(proc)
        for feature in peer.features:
            assert stamp_ns(feature) in sent
            assert abs(feature.point.x - 321.25) < 0.1 and abs(feature.point.y - 198.5) < 0.1
        assert proc.poll() is None
    finally:
        executor.shutdown()
        peer.node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    assert processes.stop(proc) == 0


@pytest.mark.timeout(60)
def test_bad_parameters_stop_the_node_naming_them(processes) -> None:
    cases = {
        "hsv_low": processes.node("vision", "-p", "hsv_low:=[200.0, 100.0, 40.0]"),
        "min_circularity": processes.node("vision", "-p", "min_circularity:=1.5"),
        "method": processes.node("vision", "-p", "method:=sparkle"),
    }
    for name, proc in cases.items():
        assert proc.wait(30) == 2
        assert "error:" in processes.log(proc) and name in processes.log(proc)


@pytest.mark.parametrize("threads", [1, 0])
def test_opencv_threads_sets_the_pool_of_the_process(context, threads: int) -> None:
    """OpenCV's pool (a thread per core by default) costs the vision node more CPU than it
    saves for small windows (docs/results.md, "Speed"); by default the node's own thread does
    the work. 0 gives OpenCV's default back."""
    default = cv2.getNumThreads()
    cv2.setNumThreads(-1)
    everyone = cv2.getNumThreads()
    try:
        over = [Parameter("opencv_threads", value=threads)]
        vision = VisionNode(context=context, parameter_overrides=over)
        assert cv2.getNumThreads() == (threads or everyone)
        vision.destroy_node()
    finally:
        cv2.setNumThreads(default)
