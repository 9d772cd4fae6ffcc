"""Recorder node: serialized messages of chosen topics into a rosbag2 bag, without rosbag2.

For installs that have rclpy but not ``ros2 bag``. Writes a rosbag2 bag (metadata version 9,
MCAP storage by default) with the ``rosbags`` library; every connection carries the full
message definition and the RIHS01 type hash of ROS 2 Jazzy, and the publishers' offered QoS,
so Jazzy's ``ros2 bag info`` / ``ros2 bag play`` can read it.

- Subscriptions are raw (serialized CDR bytes are written as received, never deserialized),
  reliable unless every publisher is best effort, with a deep queue (``queue_depth``). They
  belong to a second node, ``<name>_io``, that is never spun: every ``drain_period`` s one
  timer takes all queued messages, far cheaper than one executor callback per message
  (docs/results.md, section 'Speed'). It ignores the process-wide arguments, so a
  ``__node`` remap renames only the recorder; topic remaps are applied by the recorder's name
  resolution, and the bag names a topic as the ``topics`` parameter does.
- The package's topics (:data:`KNOWN_TYPES`: :data:`vtrack_ros.topics.TYPES` and the
  controller's ``/vtrack/markers``) are subscribed at start, before
  their publishers exist, so their first messages are not lost to the recorder's discovery;
  other topics are found by polling the graph every ``poll_period`` s and subscribed once
  they have a publisher (whose type and QoS decide the subscription's). An early
  subscription that has received nothing is remade to suit its publishers (best effort,
  transient local). A topic's bag connection (type definition, the publishers' offered
  QoS) is made at its first message.
  Polling, flushing and diagnostics run on the steady clock, so they go on while a sim-time
  clock stands still (a lockstep bridge waiting).
- ``/diagnostics`` every ``diagnostics_period`` s: per topic the messages recorded (key
  ``TOPIC``) and the publishers matched (``TOPIC publishers``); only once the recorder has
  matched a publisher are its messages sure to arrive (a reliable volatile reader drops what
  a writer sent before the reader matched it).
- Log time of a message = the node's clock at its reception (the rmw reception time, placed
  linearly between the node times of two drains). With ``use_sim_time`` the bag is in sim
  time; messages taken before the first ``/clock`` are stamped 0 (not wall
  time: mixing the two time bases would put 56 years between the first and later messages and
  break ``ros2 bag play``).
- SIGINT/SIGTERM: ``destroy_node`` first drains what the subscriptions still hold, then closes
  the bag (MCAP summary and footer, ``metadata.yaml``) and logs the per-topic counts.
- Every ``flush_period`` s the open MCAP chunk is closed and written to the OS, so a SIGKILL
  loses at most that much: what is on disk is then a valid MCAP data section (header, schemas,
  channels, chunks with their message indexes) without summary, footer and ``metadata.yaml``;
  ``python -m vtrack_ros.analysis.recover BAG`` (or ``mcap recover``, ``ros2 bag reindex``)
  makes it readable again. With sqlite3 storage a flush commits the transaction.
"""

from __future__ import annotations

import importlib
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.subscription import Subscription
from rosbags.interfaces import (
    Connection,
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.storage_mcap import McapWriter
from rosbags.rosbag2.storage_sqlite3 import Sqlite3Writer
from rosbags.typesys import Stores, get_typestore

from vtrack_ros import topics
from vtrack_ros.nodes import markers
from vtrack_ros.nodes.params import EXECUTOR, Param, ParameterError, declare
from vtrack_ros.nodes.runtime import OK, WARN, diagnostic, polled, run, side_node, take_all

# the package's topics and the controller's RViz markers (not needed by the analysis)
RECORDED = (*topics.RECORDED, markers.TOPIC)
KNOWN_TYPES = {**topics.TYPES, markers.TOPIC: markers.TYPE}

PARAMS = (
    Param("topics", list(RECORDED), "topics to record (each subscribed when it appears)"),
    Param("output", "", "bag directory to create; empty: rosbag2_YYYY_MM_DD-HH_MM_SS"),
    Param("storage", "mcap", "rosbag2 storage plugin", choices=("mcap", "sqlite3")),
    Param("queue_depth", 10000, "subscription queue depth (keep last)", min=1, max=1_000_000),
    Param(
        "drain_period", 0.05, "period of taking queued messages [s]", min=0.0, exclusive_min=True
    ),
    Param("poll_period", 0.25, "period of looking for new topics [s]", min=0.0, exclusive_min=True),
    Param("flush_period", 1.0, "period of writing to disk [s]", min=0.0, exclusive_min=True),
    Param("diagnostics_period", 1.0, "period of /diagnostics with counts [s]; 0: off", min=0.0),
    EXECUTOR,
)


def to_bag_qos(qos: QoSProfile) -> Qos:
    """An rclpy QoS profile as rosbags writes it into ``offered_qos_profiles``."""

    def duration(d: Any) -> QosTime:
        sec, nsec = divmod(d.nanoseconds, 1_000_000_000)
        return QosTime(sec=sec, nsec=nsec)

    return Qos(
        history=QosHistory[qos.history.name],
        depth=qos.depth,
        reliability=QosReliability[qos.reliability.name],
        durability=QosDurability[qos.durability.name],
        deadline=duration(qos.deadline),
        lifespan=duration(qos.lifespan),
        liveliness=QosLiveliness[qos.liveliness.name],
        liveliness_lease_duration=duration(qos.liveliness_lease_duration),
        avoid_ros_namespace_conventions=qos.avoid_ros_namespace_conventions,
    )


def subscription_qos(offered: list[QoSProfile], depth: int) -> QoSProfile:
    """Reliable unless every publisher is best effort; transient local if every one is."""
    best_effort = bool(offered) and all(
        q.reliability == ReliabilityPolicy.BEST_EFFORT for q in offered
    )
    latched = bool(offered) and all(
        q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offered
    )
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.BEST_EFFORT if best_effort else ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


def message_class(msgtype: str) -> type:
    """``pkg/msg/Name`` to its Python class (needed for the type support even when raw)."""
    package, _, name = msgtype.rpartition("/")
    return getattr(importlib.import_module(package.replace("/", ".")), name)


def log_time(received: int, since: tuple[int, int], now: tuple[int, int]) -> int:
    """The node's time [ns] at a reception (wall ns) between two drains, each (wall, node) ns.

    Linear between the node times of the previous and this drain, so a sim-time bag gets the
    sim time of reception to within a control period, a wall-time bag the reception time.
    The node's time now when its clock stood still, went back, or has just started.
    """
    (w0, s0), (w1, s1) = since, now
    if w1 <= w0 or s1 <= s0 or s0 == 0:
        return s1
    return s0 + (s1 - s0) * min(max(received - w0, 0), w1 - w0) // (w1 - w0)


def flush(writer: Writer) -> None:
    """Put what the writer holds on disk (a complete MCAP chunk; a sqlite3 commit)."""
    storage = writer.storage
    if isinstance(storage, McapWriter):
        if storage.chunk.msgs:  # a chunk without messages would carry no time range
            storage.close_chunk()
        storage.bio.flush()
    elif isinstance(storage, Sqlite3Writer):
        storage.conn.commit()


@dataclass
class Recorded:
    """One recorded topic: its subscription and, from its first message on, its connection."""

    msgtype: str
    sub: Subscription
    qos: QoSProfile
    publishers: list = field(default_factory=list)  # last seen (TopicEndpointInfo)
    conn: Connection | None = None
    count: int = 0


class Recorder(Node):
    """Records ``topics`` into the bag ``output``; closes it in :meth:`destroy_node`."""

    def __init__(self) -> None:
        super().__init__("recorder")
        self.p = declare(self, PARAMS)
        self.path = Path(self.p["output"] or time.strftime("rosbag2_%Y_%m_%d-%H_%M_%S"))
        if self.path.exists():
            raise ParameterError(f"parameter 'output': {self.path} exists already")
        self.typestore = get_typestore(Stores.ROS2_JAZZY)
        self.writer = Writer(
            self.path, version=9, storage_plugin=StoragePlugin[self.p["storage"].upper()]
        )
        self.writer.open()
        self.wanted = list(dict.fromkeys(self.p["topics"]))
        self.skipped: set[str] = set()
        self.topics: dict[str, Recorded] = {}
        self.last_drain = (time.time_ns(), self.get_clock().now().nanoseconds)  # (wall, node) ns
        self.io = side_node(self)  # holds the subscriptions: no executor callback per message
        for topic in self.wanted:  # known types: subscribed before their publishers exist
            if topic in KNOWN_TYPES:
                self.subscribe(topic, KNOWN_TYPES[topic], [])
        # wall-clock timers: discovery and disk writes go on while a sim-time clock stands still
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(self.p["drain_period"], self.drain, clock=steady)
        self.create_timer(self.p["poll_period"], self.discover, clock=steady)
        self.create_timer(self.p["flush_period"], lambda: flush(self.writer), clock=steady)
        if self.p["diagnostics_period"] > 0:
            self.diag_pub = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, 10)
            self.create_timer(self.p["diagnostics_period"], self.publish_diagnostics, clock=steady)
        self.discover()
        self.get_logger().info(f"recording {len(self.wanted)} topics into {self.path}")

    def discover(self) -> None:
        """Subscribe to wanted topics that have got a publisher; adapt untouched subscriptions.

        A subscription made before its publishers existed (reliable, volatile) is made again
        to suit them (best effort, transient local, another type) as long as it has received
        nothing, so that nothing is recorded twice. A topic that is recording is settled (its
        bag connection was made at its first message) and not queried, since graph queries
        at every poll would be a large share of the recorder's CPU.
        """
        self.drain()
        for topic in self.wanted:
            rec = self.topics.get(topic)
            if topic in self.skipped or (rec is not None and rec.count > 0):
                continue
            publishers = self.get_publishers_info_by_topic(topic)
            if not publishers:
                continue
            if rec is None:
                self.subscribe(topic, publishers[0].topic_type, publishers)
                continue
            rec.publishers = publishers
            if rec.count == 0:
                same = [p for p in publishers if p.topic_type == rec.msgtype] or publishers
                qos = subscription_qos([p.qos_profile for p in same], self.p["queue_depth"])
                if same[0].topic_type != rec.msgtype or (qos.reliability, qos.durability) != (
                    rec.qos.reliability,
                    rec.qos.durability,
                ):
                    self.io.destroy_subscription(rec.sub)
                    del self.topics[topic]
                    self.subscribe(topic, same[0].topic_type, same)

    def subscribe(self, topic: str, msgtype: str, publishers: list) -> None:
        try:
            cls = message_class(msgtype)
            self.typestore.generate_msgdef(msgtype, ros_version=2)
        except Exception as exc:  # unknown to the Jazzy typestore or not importable
            self.get_logger().error(f"{topic}: cannot record type {msgtype}: {exc}")
            self.skipped.add(topic)
            return
        offered = [p.qos_profile for p in publishers if p.topic_type == msgtype]
        qos = subscription_qos(offered, self.p["queue_depth"])
        sub = polled(self, self.io, cls, topic, qos, raw=True)
        self.topics[topic] = Recorded(msgtype, sub, qos, publishers)

    def connect(self, topic: str, rec: Recorded) -> Connection:
        """The bag connection of a topic, at its first message: type definition, the offered
        QoS of its publishers as last seen (no graph query: the context may be shut down)."""
        msgtype = rec.msgtype
        if self.context.ok():
            rec.publishers = self.get_publishers_info_by_topic(topic)
        publishers = [p for p in rec.publishers if p.topic_type == msgtype]
        if len({p.topic_type for p in rec.publishers}) > 1:
            self.get_logger().warning(f"{topic}: several types published, recording {msgtype}")
        msgdef, _ = self.typestore.generate_msgdef(msgtype, ros_version=2)
        rihs01 = self.typestore.hash_rihs01(msgtype)
        for p in publishers:
            offered_hash = str(getattr(p, "topic_type_hash", "") or "")
            if offered_hash.startswith("RIHS01_") and offered_hash != rihs01:
                self.get_logger().warning(
                    f"{topic}: publisher's type hash {offered_hash} differs from Jazzy's {rihs01}"
                )
        self.get_logger().info(f"recording {topic} [{msgtype}]")
        return self.writer.add_connection(
            topic,
            msgtype,
            msgdef=msgdef,
            rihs01=rihs01,
            offered_qos_profiles=[to_bag_qos(p.qos_profile) for p in publishers],
        )

    def drain(self) -> None:
        """Write every message the subscriptions hold, at the node's time of its reception."""
        since, self.last_drain = (
            self.last_drain,
            (time.time_ns(), self.get_clock().now().nanoseconds),
        )
        for topic, rec in self.topics.items():
            for data, info in take_all(rec.sub, raw=True):
                if rec.conn is None:
                    rec.conn = self.connect(topic, rec)
                received = info.get("received_timestamp") or self.last_drain[0]
                self.writer.write(rec.conn, log_time(received, since, self.last_drain), data)
                rec.count += 1

    def publish_diagnostics(self) -> None:
        """Messages per topic, and ``TOPIC publishers``: how many this recorder has matched."""
        values: dict[str, int] = {}
        for t in self.wanted:
            rec = self.topics.get(t)
            values[t] = rec.count if rec else 0
            values[f"{t} publishers"] = rec.sub.get_publisher_count() if rec else 0
        total = sum(rec.count for rec in self.topics.values())
        silent = sum(1 for t in self.wanted if values[t] == 0)
        message = f"{total} messages on {len(self.wanted) - silent} topics"
        if silent:
            message += f"; {silent} topics without messages yet"
        self.diag_pub.publish(diagnostic(self, WARN if self.skipped else OK, message, values))

    def destroy_node(self) -> None:
        if self.writer.storage is not None:
            self.drain()
            self.writer.close()
            counts = {t: rec.count for t, rec in self.topics.items()}
            lines = [f"  {t}: {counts.get(t, 0)}" for t in self.wanted]
            report = f"bag {self.path} closed; messages per topic:\n" + "\n".join(lines)
            # after a signal the context is shut down and /rosout can no longer be published
            if self.context.ok():
                self.get_logger().info(report)
            else:
                print(report, file=sys.stderr)
        self.io.destroy_node()
        super().destroy_node()


def main(argv: list[str] | None = None) -> int:
    return run(Recorder, argv)


if __name__ == "__main__":
    sys.exit(main())
