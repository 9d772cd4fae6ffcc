"""The nodes of bench/chain_floor.py: the lockstep chain's messaging with no work.

``child(args)`` runs one role (bridge, vision, controller, recorder) or all of them in one
process (``composed``) as ``python bench/chain_floor.py --role ROLE`` does; the topology says
who publishes and who takes each topic, as the real nodes do (see chain_floor's docstring).
"""

from __future__ import annotations

import argparse
import json
import struct
import sys
import time
from collections.abc import Callable
from itertools import pairwise
from typing import Any

import numpy as np

PERIOD_NS = 10_000_000  # the bridge's control period [ns] of sim time
WIDTH, HEIGHT = 640, 400  # the camera image, rgb8: 768 000 bytes
JOINTS = ["joint1", "joint2", "joint3"]
PHI_SIZE = 39  # doubles in /vtrack/phi_hat
MARKERS_EVERY = 4  # the controller's markers_decimation
RECORDER_DEPTH = 10_000  # the recorder's queue_depth
DRAIN_PERIOD = 0.05  # s, the recorder's drain_period
WAKE = 0.2  # s, the spin_once timeout (vtrack_ros.nodes.runtime.WAKE)
DISCOVERY_TIMEOUT = 60.0  # s for every publisher and subscription to be matched
STALL = 10.0  # wall s without the awaited effort command: the chain is broken
ROLES = ("bridge", "vision", "controller", "recorder")


# --- the chain's topology: who publishes what, who takes it ---------------------------------


def topology() -> dict[str, tuple[str, tuple[str, ...]]]:
    """topic -> (publishing role, subscribing roles); /clock's subscribers are the time sources
    of the nodes with ``use_sim_time`` (every node, the bridge's own too)."""
    from vtrack_ros import topics
    from vtrack_ros.nodes import markers

    state = (topics.TIMING, topics.PHI_HAT, topics.IMAGE_ERROR, topics.S_Y, topics.XI,
             topics.Z_HAT, topics.OBJECT_ESTIMATE, markers.TOPIC)  # fmt: skip
    return {
        topics.IMAGE: ("bridge", ("vision",)),
        topics.CAMERA_INFO: ("bridge", ("vision", "recorder")),
        topics.CLOCK: ("bridge", ("bridge", "vision", "controller", "recorder")),
        topics.JOINT_STATES: ("bridge", ("controller", "recorder")),
        topics.GROUND_TRUTH: ("bridge", ("controller", "recorder")),
        topics.FEATURE: ("vision", ("controller", "recorder")),
        topics.EFFORT_COMMAND: ("controller", ("bridge", "recorder")),
        **{t: ("controller", ("recorder",)) for t in state},
    }


def recorded() -> list[str]:
    """The recorder's topics (recorder_node.RECORDED) that something here publishes: all but
    /diagnostics."""
    from vtrack_ros import topics
    from vtrack_ros.nodes import markers

    return [t for t in (*topics.RECORDED, markers.TOPIC) if t != topics.DIAGNOSTICS]


def index_of(sec: int, nanosec: int) -> int:
    """Period index of a stamp (period i is stamped (i + 1) * 10 ms)."""
    return (sec * 1_000_000_000 + nanosec) // PERIOD_NS - 1


def cdr_stamp(raw: bytes) -> tuple[int, int]:
    """(sec, nanosec) of a serialised stamped message: the header comes first, after the
    4-byte CDR encapsulation."""
    sec, nanosec = struct.unpack_from("<iI", raw, 4)
    return sec, nanosec


# --- the nodes (child processes) ------------------------------------------------------------


def child(args: argparse.Namespace) -> int:
    """``--role ROLE``: one node (``composed``: all of them) until SIGTERM/SIGINT; JSON events
    on stdout (ready, then for the bridge measure, end, result)."""
    from vtrack_ros.nodes.runtime import use_default_dds_profile

    use_default_dds_profile()
    import rclpy
    from rclpy.executors import ExternalShutdownException

    rclpy.init()
    roles = [r for r in ROLES if r != "recorder" or args.recorder]
    mine = roles if args.role == "composed" else [args.role]
    try:
        nodes = make_nodes(mine, roles, args)
        from vtrack_ros.nodes.runtime import freeze_startup_objects

        freeze_startup_objects()
        executor = make_executor(args.executor)
        for node in nodes.values():
            executor.add_node(node)
        deadline = time.monotonic() + DISCOVERY_TIMEOUT
        while unmatched := [u for n in nodes.values() for u in n.unmatched()]:
            if time.monotonic() > deadline:
                emit(event="error", error=f"not matched after {DISCOVERY_TIMEOUT:g} s: "
                     + "; ".join(unmatched))  # fmt: skip
                return 3
            time.sleep(0.05)
        emit(event="ready", roles=mine)
        bridge = nodes.get("bridge")
        if bridge is None:
            while executor.context.ok():
                executor.spin_once(timeout_sec=WAKE)
            return 0
        if sys.stdin.readline().strip() != "go":
            return 0
        bridge.begin(0)
        while not bridge.done:
            executor.spin_once(timeout_sec=WAKE)
            if time.monotonic() - bridge.progress > STALL:
                emit(event="error", error=f"no effort command for period {bridge.awaiting} "
                     f"within {STALL:g} s")  # fmt: skip
                return 4
        emit(event="end")
        emit(event="result", periods_ms=bridge.periods_ms(), stale=bridge.stale)
        while executor.context.ok():  # the recorder (composed) drains the last periods
            executor.spin_once(timeout_sec=WAKE)
        return 0
    except (ExternalShutdownException, KeyboardInterrupt):
        return 0
    finally:
        rclpy.try_shutdown()


def emit(**event: Any) -> None:
    print(json.dumps(event), flush=True)


def make_executor(kind: str) -> Any:
    """The executor of ``--executor`` (as vtrack_ros.nodes.runtime.make_executor)."""
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.experimental import EventsExecutor

    return EventsExecutor() if kind == "events" else SingleThreadedExecutor()


def make_nodes(mine: list[str], roles: list[str], args: argparse.Namespace) -> dict[str, Any]:
    """The nodes of ``mine`` (roles of this process) in a chain of ``roles``."""
    from geometry_msgs.msg import Point, PointStamped, Vector3, Vector3Stamped
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import CameraInfo, Image, JointState
    from std_msgs.msg import Float64MultiArray, Header, MultiArrayDimension
    from visualization_msgs.msg import MarkerArray

    from vtrack_ros import topics
    from vtrack_ros.nodes import markers
    from vtrack_ros.nodes.runtime import polled, side_node, take_all, take_newest

    graph = topology()
    types: dict[str, type] = {
        topics.IMAGE: Image, topics.CAMERA_INFO: CameraInfo, topics.CLOCK: Clock,
        topics.JOINT_STATES: JointState, topics.GROUND_TRUTH: PointStamped,
        topics.FEATURE: PointStamped, topics.EFFORT_COMMAND: JointState,
        topics.TIMING: Vector3Stamped, topics.IMAGE_ERROR: Vector3Stamped,
        topics.S_Y: Vector3Stamped, topics.XI: Vector3Stamped, topics.Z_HAT: Vector3Stamped,
        topics.PHI_HAT: Float64MultiArray, topics.OBJECT_ESTIMATE: PointStamped,
        markers.TOPIC: MarkerArray,
    }  # fmt: skip
    measured = range(args.warmup, args.warmup + args.periods)

    class Role(Node):
        """A node of the chain that knows what it must be matched with."""

        def __init__(self, name: str) -> None:
            super().__init__(name, parameter_overrides=[Parameter("use_sim_time", value=True)])
            self.side: Node | None = None
            self.checks: list[tuple[str, Callable[[], int], int, str]] = []

        def pub(self, topic: str) -> Any:
            pub = self.create_publisher(types[topic], topic, 10)
            wanted = sum(r in roles for r in graph[topic][1])
            self.checks.append((topic, pub.get_subscription_count, wanted, "subscriptions"))
            return pub

        def sub(self, topic: str, callback: Callable[[Any], None], raw: bool = False) -> Any:
            sub = self.create_subscription(types[topic], topic, callback, 10, raw=raw)
            self.checks.append((topic, sub.get_publisher_count, 1, "publishers"))
            return sub

        def polled(self, topic: str, qos: QoSProfile | int, raw: bool = False) -> Any:
            if self.side is None:
                self.side = side_node(self)
            sub = polled(self, self.side, types[topic], topic, qos, raw=raw)
            self.checks.append((topic, sub.get_publisher_count, 1, "publishers"))
            return sub

        def unmatched(self) -> list[str]:
            return [
                f"{self.get_name()} {topic}: {count()}/{wanted} {what}"
                for topic, count, wanted, what in self.checks
                if count() < wanted
            ]

    def stamp_msg(i: int) -> Any:
        from builtin_interfaces.msg import Time

        sec, nanosec = divmod((i + 1) * PERIOD_NS, 1_000_000_000)
        return Time(sec=sec, nanosec=nanosec)

    class Bridge(Role):
        """Publishes period i, waits for the effort command stamped i, goes on."""

        def __init__(self) -> None:
            super().__init__("sim_bridge")
            self.pub_clock = self.pub(topics.CLOCK)
            self.pub_joints = self.pub(topics.JOINT_STATES)
            self.pub_image = self.pub(topics.IMAGE)
            self.pub_info = self.pub(topics.CAMERA_INFO)
            self.pub_truth = self.pub(topics.GROUND_TRUTH)
            self.sub(topics.EFFORT_COMMAND, self.on_effort)
            self.image = Image(height=HEIGHT, width=WIDTH, encoding="rgb8", step=3 * WIDTH)
            self.image.data = bytes(3 * WIDTH * HEIGHT)
            self.image.header.frame_id = "camera_link"
            K = [500.0, 0.0, WIDTH / 2, 0.0, 500.0, HEIGHT / 2, 0.0, 0.0, 1.0]
            self.info = CameraInfo(width=WIDTH, height=HEIGHT, distortion_model="plumb_bob")
            self.info.header.frame_id = "camera_link"
            self.info.k, self.info.d = K, [0.0] * 5
            self.info.r = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
            self.info.p = [*K[:3], 0.0, *K[3:6], 0.0, *K[6:], 0.0]
            self.awaiting = -1
            self.starts: list[float] = []  # perf_counter at the start of each measured period
            self.end = 0.0
            self.done = False
            self.stale = 0  # effort commands of another period than the awaited one
            self.progress = time.monotonic()

        def begin(self, i: int) -> None:
            """Period i's messages, in sim_bridge's order (image and camera_info first)."""
            if i == measured.start:
                emit(event="measure")
            if i in measured:
                self.starts.append(time.perf_counter())
            stamp = stamp_msg(i)
            self.image.header.stamp = stamp
            self.pub_image.publish(self.image)
            self.info.header.stamp = stamp
            self.pub_info.publish(self.info)
            self.pub_clock.publish(Clock(clock=stamp))
            joints = JointState(name=JOINTS, position=[0.1, 0.2, 0.3], velocity=[0.0, 0.0, 0.0],
                                effort=[0.0, 0.0, 0.0])  # fmt: skip
            joints.header.stamp = stamp
            self.pub_joints.publish(joints)
            truth = PointStamped(point=Point(x=0.5, y=0.1, z=0.2))
            truth.header.stamp, truth.header.frame_id = stamp, "base_link"
            self.pub_truth.publish(truth)
            self.awaiting = i

        def on_effort(self, msg: JointState) -> None:
            i = index_of(msg.header.stamp.sec, msg.header.stamp.nanosec)
            if i != self.awaiting:
                self.stale += 1
                return
            self.progress = time.monotonic()
            if i + 1 == measured.stop:
                self.end = time.perf_counter()
                self.done = True
            else:
                self.begin(i + 1)

        def periods_ms(self) -> list[float]:
            t = [*self.starts, self.end]
            return [1e3 * (b - a) for a, b in pairwise(t)]

    class Vision(Role):
        """Answers each image (raw, as vision_node) with a feature of its stamp."""

        def __init__(self) -> None:
            super().__init__("vision")
            self.pub_feature = self.pub(topics.FEATURE)
            self.sub(topics.IMAGE, self.on_image, raw=True)
            self.info_sub = self.polled(topics.CAMERA_INFO, 1, raw=True)

        def on_image(self, raw: bytes) -> None:
            sec, nanosec = cdr_stamp(raw)
            take_newest(self.info_sub, raw=True)
            header = Header(frame_id="camera_link")
            header.stamp.sec, header.stamp.nanosec = sec, nanosec
            self.pub_feature.publish(PointStamped(header=header, point=Point(x=320.0, y=200.0)))

    class Controller(Role):
        """On the feature and the joint state of one stamp: effort command, then the state."""

        def __init__(self) -> None:
            super().__init__("controller")
            self.pub_effort = self.pub(topics.EFFORT_COMMAND)
            vectors = (topics.IMAGE_ERROR, topics.S_Y, topics.XI, topics.Z_HAT, topics.TIMING)
            self.vec = {t: self.pub(t) for t in vectors}
            self.pub_object = self.pub(topics.OBJECT_ESTIMATE)
            self.pub_phi = self.pub(topics.PHI_HAT)
            self.pub_markers = self.pub(markers.TOPIC)
            self.sub(topics.JOINT_STATES, self.on_joint_state)
            self.sub(topics.FEATURE, self.on_feature)
            self.truth_sub = self.polled(topics.GROUND_TRUTH, 1)
            self.joint: tuple[int, int] | None = None
            self.feature: tuple[int, int] | None = None
            self.answered: tuple[int, int] | None = None
            self.published = 0
            self.x_hat = np.array([0.5, 0.1, 0.2])
            self.ray = (np.zeros(3), np.array([0.0, 0.0, 1.0]))

        def on_joint_state(self, msg: JointState) -> None:
            self.joint = (msg.header.stamp.sec, msg.header.stamp.nanosec)
            self.answer(msg.header.stamp)

        def on_feature(self, msg: PointStamped) -> None:
            self.feature = (msg.header.stamp.sec, msg.header.stamp.nanosec)
            self.answer(msg.header.stamp)

        def answer(self, stamp: Any) -> None:
            if self.joint != self.feature or self.joint == self.answered:
                return
            self.answered = self.joint
            command = JointState(name=JOINTS, effort=[0.1, 0.2, 0.3])
            command.header.stamp = stamp
            self.pub_effort.publish(command)
            vec = self.vec
            vec[topics.TIMING].publish(vector(stamp, 1e-3, 0.01, 0.0))
            phi = Float64MultiArray(data=[1.0] * PHI_SIZE)
            phi.layout.dim = [MultiArrayDimension(label="phi_hat", size=PHI_SIZE, stride=1)]
            self.pub_phi.publish(phi)
            vec[topics.IMAGE_ERROR].publish(vector(stamp, 1.0, -1.0))
            vec[topics.S_Y].publish(vector(stamp, 2.0, -2.0))
            vec[topics.XI].publish(vector(stamp, 0.1, -0.1))
            vec[topics.Z_HAT].publish(vector(stamp, 0.8))
            x = PointStamped(point=Point(x=0.5, y=0.1, z=0.2))
            x.header.stamp, x.header.frame_id = stamp, "base_link"
            self.pub_object.publish(x)
            if self.published % MARKERS_EVERY == 0:
                taken = take_newest(self.truth_sub)
                p = taken[0].point if taken is not None else Point()
                truth = np.array([p.x, p.y, p.z])
                self.pub_markers.publish(
                    markers.tracking_markers("base_link", stamp, self.x_hat, truth, self.ray, 1.6)
                )
            self.published += 1

    def vector(stamp: Any, x: float, y: float = 0.0, z: float = 0.0) -> Vector3Stamped:
        msg = Vector3Stamped(vector=Vector3(x=x, y=y, z=z))
        msg.header.stamp = stamp
        return msg

    class Recorder(Role):
        """Polled raw subscriptions to every recorded topic, drained every 50 ms and counted."""

        def __init__(self) -> None:
            super().__init__("recorder")
            from rclpy.clock import Clock as RclClock
            from rclpy.clock import ClockType

            qos = QoSProfile(depth=RECORDER_DEPTH, reliability=ReliabilityPolicy.RELIABLE)
            self.subs = {t: self.polled(t, qos, raw=True) for t in recorded()}
            self.counts = dict.fromkeys(self.subs, 0)
            self.reported = False
            steady = RclClock(clock_type=ClockType.STEADY_TIME)
            self.create_timer(DRAIN_PERIOD, self.drain, clock=steady)

        def drain(self) -> None:
            last = None
            for topic, sub in self.subs.items():
                for data, _info in take_all(sub, raw=True):
                    self.counts[topic] += 1
                    if topic == topics.EFFORT_COMMAND:
                        last = data
            done = last is not None and index_of(*cdr_stamp(last)) + 1 >= measured.stop
            if done and not self.reported:
                self.reported = True
                emit(event="recorded", counts=self.counts)

    make = {"bridge": Bridge, "vision": Vision, "controller": Controller, "recorder": Recorder}
    return {role: make[role]() for role in mine}
