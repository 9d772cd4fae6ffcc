"""The recorder node as a process: every message published on a recorded topic is in the bag."""

from __future__ import annotations

import signal
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import rclpy
import yaml
from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PointStamped, Vector3Stamped
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.errors import ReaderError
from rosbags.typesys import Stores, get_typestore
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from vtrack_ros import topics as vtopics
from vtrack_ros.analysis.bag import BagError, load
from vtrack_ros.analysis.recover import main as recover_main
from vtrack_ros.analysis.recover import recover
from vtrack_ros.nodes.recorder_node import flush, log_time

pytestmark = pytest.mark.ros

N = 300
TOPICS = {  # topic -> type, one of each kind the controller publishes
    "/t/point": PointStamped,
    "/t/array": Float64MultiArray,
    "/t/joints": JointState,
    "/t/diag": DiagnosticArray,
}
LATE = "/t/late"  # appears only after the recorder runs
BEST_EFFORT = "/t/best_effort"
BURST = "/t/burst"  # published right before the signal: still in the queues when it comes
N_BURST = 3000


@pytest.fixture
def node(ros_env: dict[str, str]) -> Iterator[Node]:
    """An in-process node in the child processes' domain."""
    context = Context()
    rclpy.init(context=context, domain_id=int(ros_env["ROS_DOMAIN_ID"]))
    node = Node("publisher", context=context)
    try:
        yield node
    finally:
        node.destroy_node()
        rclpy.shutdown(context=context)


def _ready(node: Node, pubs: dict, tick=None, timeout: float = 20.0) -> DiagnosticArray:
    """Wait until the publishers and the recorder have matched each other on every topic.

    Writer side: ``get_subscription_count``; reader side: the recorder's /diagnostics value
    ``TOPIC publishers``. Both are needed for no message to be lost: a reliable volatile
    reader that matches a writer after the writer matched it drops (and acknowledges) what was
    sent in between. ``tick()`` runs on every spin (e.g. to publish /clock); returns the
    recorder's last /diagnostics.
    """
    last: list[DiagnosticArray] = []
    sub = node.create_subscription(DiagnosticArray, "/diagnostics", last.append, 10)
    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)

    def ready() -> bool:
        if tick is not None:
            tick()
        executor.spin_once(timeout_sec=0.05)
        if not last or not all(p.get_subscription_count() for p in pubs.values()):
            return False
        values = {kv.key: kv.value for st in last[-1].status for kv in st.values}
        return all(int(values.get(f"{t} publishers", 0)) > 0 for t in pubs)

    try:
        _wait(ready, timeout, f"the recorder and the publishers of {list(pubs)} to match")
    finally:
        executor.remove_node(node)
        node.destroy_subscription(sub)
    return last[-1]


def _wait(condition, timeout: float = 20.0, what: str = "") -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.05)


def _message(cls: type, i: int):
    if cls is PointStamped:
        msg = PointStamped()
        msg.point.x = float(i)
    elif cls is Float64MultiArray:
        msg = Float64MultiArray(data=[float(i), 2.0 * i, -1.0])
    elif cls is JointState:
        msg = JointState(name=["joint1", "joint2", "joint3"], effort=[float(i), 0.0, 1.0])
    elif cls is DiagnosticArray:
        msg = DiagnosticArray(status=[DiagnosticStatus(level=b"\x01", name=f"s{i}")])
    else:
        msg = Vector3Stamped()
        msg.vector.x = float(i)
    return msg


def _publish(pubs: dict, count: int) -> None:
    for i in range(count):
        for topic, pub in pubs.items():
            pub.publish(_message(TOPICS.get(topic, Vector3Stamped), i))
        if i % 50 == 0:
            time.sleep(0.01)  # a burst, but not one that only a socket buffer would hold


def _record(processes, node: Node, bag: Path, sig: int) -> dict[str, int]:
    wanted = [*TOPICS, LATE, BEST_EFFORT, BURST, "/t/never"]
    rec = processes.node(
        "recorder",
        "-p", f"output:={bag}",
        "-p", f"topics:=[{', '.join(wanted)}]",
        "-p", "poll_period:=0.1",
        "-p", "flush_period:=0.2",
        "-p", "diagnostics_period:=0.1",
    )  # fmt: skip
    pubs = {t: node.create_publisher(cls, t, 10) for t, cls in TOPICS.items()}
    best = node.create_publisher(
        Vector3Stamped, BEST_EFFORT, QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
    )
    burst = node.create_publisher(Float64MultiArray, BURST, N_BURST)
    _ready(node, {**pubs, BEST_EFFORT: best, BURST: burst})
    _publish(pubs, N)
    late = node.create_publisher(Vector3Stamped, LATE, 10)
    _ready(node, {LATE: late})
    _publish({LATE: late}, N)
    for i in range(N):
        best.publish(_message(Vector3Stamped, i))
        time.sleep(0.0005)
    for pub in [*pubs.values(), late]:
        assert pub.wait_for_all_acked(Duration(seconds=10))
    mcap = bag / f"{bag.name}.mcap"
    _wait(lambda: mcap.exists() and mcap.stat().st_size > 20_000, what="a flush to disk")
    assert rec.poll() is None, processes.log(rec)
    for i in range(N_BURST):
        burst.publish(Float64MultiArray(data=[float(i)]))
    assert burst.wait_for_all_acked(Duration(seconds=10))
    assert processes.stop(rec, sig) == 0, processes.log(rec)
    log = processes.log(rec)
    assert "Traceback" not in log, log
    assert f"{LATE}: {N}" in log  # the counts at the end
    with AnyReader([bag]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        xs = [
            reader.deserialize(raw, c.msgtype).point.x
            for c, _, raw in reader.messages(
                [c for c in reader.connections if c.topic == "/t/point"]
            )
        ]
    np.testing.assert_array_equal(xs, np.arange(N))  # all, in order, intact
    return counts


@pytest.mark.timeout(90)
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_bag_is_complete_after_signal(processes, node: Node, tmp_path: Path, sig: int) -> None:
    bag = tmp_path / "bag"
    counts = _record(processes, node, bag, sig)
    for topic in [*TOPICS, LATE]:
        assert counts[topic] == N, topic
    assert counts[BURST] == N_BURST
    assert 0 < counts[BEST_EFFORT] <= N  # recorded at all: the subscription matched best effort
    assert "/t/never" not in counts
    _check_metadata(bag, node)


def _check_metadata(bag: Path, node: Node) -> None:
    """metadata.yaml and the MCAP schemas hold what Jazzy's ``ros2 bag info/play`` reads."""
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    assert info["relative_file_paths"] == ["bag.mcap"]
    assert (bag / "bag.mcap").exists()
    store = get_typestore(Stores.ROS2_JAZZY)
    topics = {t["topic_metadata"]["name"]: t for t in info["topics_with_message_count"]}
    assert info["message_count"] == sum(t["message_count"] for t in topics.values())
    types = {**{t: c.__module__.split(".")[0] + "/msg/" + c.__name__ for t, c in TOPICS.items()}}
    types[LATE] = types[BEST_EFFORT] = "geometry_msgs/msg/Vector3Stamped"
    types[BURST] = "std_msgs/msg/Float64MultiArray"
    for name, msgtype in types.items():
        meta = topics[name]["topic_metadata"]
        assert meta["type"] == msgtype
        assert meta["serialization_format"] == "cdr"
        assert meta["type_description_hash"] == store.hash_rihs01(msgtype)
        # the hash rclpy itself gives the type: what Jazzy's ros2 bag checks against
        (endpoint,) = node.get_publishers_info_by_topic(name)
        assert meta["type_description_hash"] == str(endpoint.topic_type_hash)
        (qos,) = meta["offered_qos_profiles"]
        expected = "best_effort" if name == BEST_EFFORT else "reliable"
        assert qos["reliability"] == expected and qos["durability"] == "volatile"
        assert {"history", "depth", "deadline", "lifespan", "liveliness"} <= set(qos)
    with AnyReader([bag]) as reader:  # full message definitions are in the MCAP schemas
        for conn in reader.connections:
            assert conn.msgdef.data.startswith(
                store.generate_msgdef(conn.msgtype, ros_version=2)[0]
            )


@pytest.mark.timeout(60)
def test_existing_output_is_refused(processes, tmp_path: Path) -> None:
    (tmp_path / "bag").mkdir()
    rec = processes.node("recorder", "-p", f"output:={tmp_path / 'bag'}")
    assert rec.wait(30) == 2
    assert "parameter 'output'" in processes.log(rec)
    assert not any((tmp_path / "bag").iterdir())


@pytest.mark.timeout(60)
def test_log_times_are_sim_time(processes, node: Node, tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    rec = processes.node(
        "recorder",
        "-p", f"output:={bag}",
        "-p", "topics:=[/t/point]",
        "-p", "use_sim_time:=true",
        "-p", "poll_period:=0.1",
        "-p", "diagnostics_period:=0.1",
    )  # fmt: skip
    clock = node.create_publisher(Clock, "/clock", 10)
    pub = node.create_publisher(PointStamped, "/t/point", 10)

    def tick() -> None:
        clock.publish(Clock(clock=TimeMsg(sec=1000)))

    _ready(node, {"/t/point": pub}, tick)
    # its /diagnostics are stamped with its clock: wait for one at the sim time
    _wait(lambda: _ready(node, {}, tick).header.stamp.sec == 1000, what="the sim clock")
    for i in range(N):
        pub.publish(_message(PointStamped, i))
    assert pub.wait_for_all_acked(Duration(seconds=10))
    assert processes.stop(rec, signal.SIGINT) == 0, processes.log(rec)
    with AnyReader([bag]) as reader:
        times = [t for _, t, _ in reader.messages()]
    assert times == [1000 * 10**9] * N


@pytest.mark.timeout(60)
def test_sigkill_loses_only_what_was_not_flushed(processes, node: Node, tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    rec = processes.node(
        "recorder",
        "-p", f"output:={bag}",
        "-p", "topics:=[/t/point]",
        "-p", "flush_period:=0.2",
        "-p", "diagnostics_period:=0.1",
    )  # fmt: skip
    pub = node.create_publisher(PointStamped, "/t/point", 10)
    _ready(node, {"/t/point": pub})
    for i in range(N):
        pub.publish(_message(PointStamped, i))
    assert pub.wait_for_all_acked(Duration(seconds=10))

    def flushed() -> bool:  # what a SIGKILL now would leave
        try:
            _, counts = recover(bag, tmp_path / f"probe{time.monotonic_ns()}")
        except ReaderError:  # not even the MCAP header written yet
            return False
        return counts.get("/t/point", 0) == N

    _wait(flushed, what="all messages flushed")
    assert processes.stop(rec, signal.SIGKILL) == -signal.SIGKILL
    assert not (bag / "metadata.yaml").exists()
    with pytest.raises(BagError, match="recover"):
        load(bag)
    assert recover_main([str(bag)]) == 0
    rec_bag = tmp_path / "bag_recovered"
    with AnyReader([rec_bag]) as reader:
        (conn,) = reader.connections
        xs = [reader.deserialize(raw, conn.msgtype).point.x for _, _, raw in reader.messages()]
        assert conn.digest == get_typestore(Stores.ROS2_JAZZY).hash_rihs01(conn.msgtype)
    np.testing.assert_array_equal(xs, np.arange(N))


def test_recover_keeps_every_flushed_chunk(tmp_path: Path) -> None:
    store = get_typestore(Stores.ROS2_JAZZY)
    msgtype = "std_msgs/msg/Float64MultiArray"
    layout = store.types["std_msgs/msg/MultiArrayLayout"](dim=[], data_offset=0)
    bag = tmp_path / "bag"
    writer = Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    conn = writer.add_connection("/x", msgtype, typestore=store)
    mcap = bag / "bag.mcap"
    sizes = []  # file size after each flush
    for i in range(100):
        msg = store.types[msgtype](layout=layout, data=np.array([float(i)]))
        writer.write(conn, i, store.serialize_cdr(msg, msgtype))
        if i % 10 == 9:
            flush(writer)
            sizes.append(mcap.stat().st_size)
    cut = tmp_path / "cut.mcap"  # as if killed while writing the last chunk
    cut.write_bytes(mcap.read_bytes()[: (sizes[-2] + sizes[-1]) // 2])
    _, counts = recover(cut, tmp_path / "cut_bag")
    assert counts == {"/x": 90}
    writer.close()  # a finalised bag recovers whole
    _, counts = recover(bag)
    assert counts == {"/x": 100}
    with AnyReader([tmp_path / "bag_recovered"]) as reader:
        values = [reader.deserialize(raw, msgtype).data[0] for _, _, raw in reader.messages()]
    assert values == list(range(100))


@pytest.mark.timeout(60)
def test_known_topics_are_subscribed_before_they_are_published(
    processes, node: Node, tmp_path: Path
) -> None:
    bag = tmp_path / "bag"
    rec = processes.node("recorder", "-p", f"output:={bag}", "-p", "diagnostics_period:=0.1")
    _wait(
        lambda: node.get_subscriptions_info_by_topic(vtopics.JOINT_STATES),
        what="the recorder's subscription to a topic nobody publishes yet",
    )
    joints = node.create_publisher(JointState, vtopics.JOINT_STATES, 10)
    sensor = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
    feature = node.create_publisher(PointStamped, vtopics.FEATURE, sensor)
    _ready(node, {vtopics.JOINT_STATES: joints, vtopics.FEATURE: feature})
    for i in range(N):
        joints.publish(_message(JointState, i))
        feature.publish(_message(PointStamped, i))
        time.sleep(0.001)
    assert joints.wait_for_all_acked(Duration(seconds=10))
    assert processes.stop(rec, signal.SIGINT) == 0, processes.log(rec)
    with AnyReader([bag]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        qos = {c.topic: c.ext.offered_qos_profiles[0].reliability.name for c in reader.connections}
    assert counts[vtopics.JOINT_STATES] == N
    assert 0 < counts[vtopics.FEATURE] <= N  # remade best effort: a reliable one would get none
    assert qos[vtopics.JOINT_STATES] == "RELIABLE" and qos[vtopics.FEATURE] == "BEST_EFFORT"
    # silent topics are not in the bag; /diagnostics is, with the recorder's own
    assert set(counts) == {vtopics.JOINT_STATES, vtopics.FEATURE, vtopics.DIAGNOSTICS}


def test_log_time_is_the_node_time_of_reception() -> None:
    since, now = (1_000, 5_000), (2_000, 5_500)  # (wall, node) ns at two drains
    assert log_time(1_500, since, now) == 5_250  # halfway
    assert log_time(500, since, now) == 5_000 and log_time(2_500, since, now) == 5_500
    assert log_time(1_500, (1_000, 5_000), (2_000, 5_000)) == 5_000  # sim clock standing still
    assert log_time(1_500, (1_000, 0), (2_000, 9_000)) == 9_000  # the clock has just started
    assert log_time(1_500, (1_000, 5_000), (2_000, 100)) == 100  # clock reset
