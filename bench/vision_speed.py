"""Speed of the vision: detector per frame (window / full image) and the node's latency.

    .venv/bin/python bench/vision_speed.py [--frames 300] [--no-node]

Prints median and p99 [ms] per frame for 640x400 (the camera's default) and 1280x800 frames
of the red target on a textured background with noise sigma = 5 (rgb8, bgr8 and its
bayer_rggb8 mosaic), searched in the prediction window and in the full image; then the node
in-process: a publisher sends 640x400 rgb8 images at 100 Hz and the time from the node's
callback entry to its feature publish, and from publish to the feature's arrival at the
publisher's node, are measured.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from vtrack_ros.vision import synthetic
from vtrack_ros.vision.detector import Detector, DetectorConfig, Window
from vtrack_ros.vision.image import bayer
from vtrack_ros.vision.tracking import Predictor

GOALS = {"window": 1.0, "full": 3.0}  # ms median at 640x400
DEFAULT = Predictor()


def percentiles(seconds: list[float]) -> tuple[float, float]:
    ms = np.asarray(seconds) * 1e3
    return float(np.median(ms)), float(np.percentile(ms, 99))


def detector_rows(frames: int) -> list[tuple[str, ...]]:
    """One row per resolution, target diameter, encoding and search mode."""
    rows = []
    for width, height in ((640, 400), (1280, 800)):
        for diameter in (12.0, 40.0):
            for encoding in ("rgb8", "bgr8", "bayer_rggb8"):
                u, v = width * 0.47 + 0.3, height * 0.52 + 0.6
                image = synthetic.red_frame(height, width, u, v, diameter / 2, 5.0, seed=1)
                if encoding == "bgr8":
                    image = np.ascontiguousarray(image[..., ::-1])
                elif encoding == "bayer_rggb8":  # a third of the bytes, demosaiced per crop
                    image = bayer(image, encoding)
                # the node's window: the default Predictor's size, a prediction 2 px off
                half = max(DEFAULT.min_window, DEFAULT.window_scale * diameter / 2) + 2.0
                window = Window(u + 1.6, v - 1.2, half)
                for mode, win in (("window", window), ("full", None)):
                    detector = Detector(DetectorConfig())
                    times = []
                    for _ in range(frames):
                        t0 = time.perf_counter()
                        found = detector.detect(image, encoding, win)
                        times.append(time.perf_counter() - t0)
                    assert found is not None
                    med, p99 = percentiles(times)
                    goal = GOALS[mode] if (width, encoding) == (640, "rgb8") else None
                    verdict = "" if goal is None else ("ok" if med <= goal else "SLOW")
                    size = f"{width}x{height}"
                    row = (size, f"{diameter:.0f}", encoding, mode, f"{med:.3f}", f"{p99:.3f}")
                    rows.append((*row, verdict))
    return rows


def node_latency(seconds: float, rate: float) -> tuple[list[float], list[float], int, int]:
    """Callback-to-publish and publish-to-arrival times [s] of the node in-process."""
    import rclpy
    from geometry_msgs.msg import PointStamped
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Image

    from vtrack_ros import topics
    from vtrack_ros.nodes.vision_node import VisionNode

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    vision = VisionNode(context=ctx, parameter_overrides=[Parameter("queue_depth", value=1)])
    peer = Node("bench_camera", context=ctx)
    qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
    pub = peer.create_publisher(Image, topics.IMAGE, qos)
    sent: dict[int, float] = {}
    round_trip: list[float] = []

    def on_feature(msg: PointStamped) -> None:
        key = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        if key in sent:
            round_trip.append(time.perf_counter() - sent[key])

    peer.create_subscription(PointStamped, topics.FEATURE, on_feature, 10)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(vision)
    executor.add_node(peer)
    background = synthetic.texture(400, 640, np.random.default_rng(0))
    rng = np.random.default_rng(2)
    end = time.monotonic() + 10
    while pub.get_subscription_count() == 0 and time.monotonic() < end:
        executor.spin_once(timeout_sec=0.05)
    inside: list[float] = []
    period, count = 1.0 / rate, int(seconds * rate)
    frames = []
    for k in range(50):  # a circling target, frames rendered beforehand
        u, v = 320 + 60 * np.cos(k / 8), 200 + 40 * np.sin(k / 8)
        img = synthetic.finish(synthetic.draw_disc(background, u, v, 8.0, synthetic.RED), 5, rng)
        frames.append(img.tobytes())
    next_t = time.perf_counter()
    for k in range(count):
        msg = Image(height=400, width=640, encoding="rgb8", step=640 * 3, data=frames[k % 50])
        stamp = 1_000_000_000 + k * 10_000_000
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
        sent[stamp] = time.perf_counter()
        pub.publish(msg)
        next_t += period
        while (now := time.perf_counter()) < next_t:
            executor.spin_once(timeout_sec=max(next_t - now, 0.0))
        inside += vision._latencies
        vision._latencies = []
    executor.shutdown()
    vision.destroy_node()
    peer.destroy_node()
    rclpy.try_shutdown(context=ctx)
    return inside, round_trip, count, len(round_trip)


def table(header: tuple[str, ...], rows: list[tuple[str, ...]]) -> str:
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]
    line = "  ".join("-" * w for w in widths)
    fmt = "  ".join(f"{{:>{w}}}" for w in widths)
    return "\n".join([fmt.format(*header), line, *(fmt.format(*r) for r in rows)])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=300, help="frames per detector row")
    parser.add_argument("--seconds", type=float, default=5.0, help="node run [s]")
    parser.add_argument("--no-node", action="store_true", help="skip the node measurement")
    args = parser.parse_args(argv)
    header = ("image", "diam px", "encoding", "search", "median ms", "p99 ms", "goal")
    print("detector, per frame (goals at 640x400 rgb8: window <= 1 ms, full <= 3 ms median)")
    print(table(header, detector_rows(args.frames)))
    if not args.no_node:
        inside, trip, sent, got = node_latency(args.seconds, 100.0)
        rows = []
        for name, values in (("callback -> publish", inside), ("publish -> feature", trip)):
            med, p99 = percentiles(values)
            peak = max(values) * 1e3
            rows.append((name, f"{len(values)}", f"{med:.3f}", f"{p99:.3f}", f"{peak:.3f}"))
        print(f"\nnode in-process, 640x400 rgb8 at 100 Hz: {got} features of {sent} images")
        print(table(("latency", "n", "median ms", "p99 ms", "max ms"), rows))
        print(
            f"goal: <= 3 ms median image -> feature; measured {statistics.median(trip) * 1e3:.3f}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
