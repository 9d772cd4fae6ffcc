"""The recorder's bags read by an independent reader, and their metadata.yaml as rosbag2 reads it.

``rosbags`` writes the bags, so it cannot be the judge: here every message is read back with
the ``mcap`` and ``mcap-ros2-support`` packages, decoded with the message definitions stored
in the file (nothing from rosbags or the installed ROS types), and compared with what was
published and with what ``rosbags`` reads. ``metadata.yaml`` is checked field by field against
what Jazzy's rosbag2 parses for metadata version 9 (``rosbag2_storage/yaml.hpp`` and
``qos.cpp`` of rosbag2 0.26: ``ros2 bag info`` reads it, ``ros2 bag play`` takes the file list
from it and the topics from the MCAP channels).
"""

from __future__ import annotations

import math
import re
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

import imageio.v2 as imageio
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rclpy.duration import Duration
from rclpy.node import Node
from rosbags.highlevel import AnyReader
from test_recorder import TOPICS, _message, _ready, node  # noqa: F401  (node: a fixture)

from vtrack_ros import topics
from vtrack_ros.analysis.video import render_video

pytestmark = pytest.mark.ros

N = 200
# rmw_qos_*_policy_to_str, and "unknown" (what rosbag2 itself writes for a graph endpoint)
POLICIES = {
    "history": {"system_default", "keep_last", "keep_all", "unknown"},
    "reliability": {"system_default", "reliable", "best_effort", "best_available", "unknown"},
    "durability": {"system_default", "transient_local", "volatile", "best_available", "unknown"},
    "liveliness": {"system_default", "automatic", "manual_by_topic", "best_available", "unknown"},
}
DURATIONS = ("deadline", "lifespan", "liveliness_lease_duration")


def mcap_read(bag: Path) -> tuple[Any, dict[str, Any], dict[str, list]]:
    """Summary, channels by topic, and every message decoded from the file's own schemas."""
    messages: dict[str, list] = {}
    with open(bag / f"{bag.name}.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            assert schema is not None and schema.encoding == "ros2msg"
            assert channel.message_encoding == "cdr"
            messages.setdefault(channel.topic, []).append((message.log_time, decoded))
        header = reader.get_header()
    assert header.profile == "ros2"
    channels = {c.topic: c for c in summary.channels.values()}
    return summary, channels, messages


def rosbags_read(bag: Path) -> dict[str, list]:
    messages: dict[str, list] = {}
    with AnyReader([bag]) as reader:
        for conn, t, raw in reader.messages():
            messages.setdefault(conn.topic, []).append((t, reader.deserialize(raw, conn.msgtype)))
    return messages


def values(msg: Any) -> tuple:
    """The numbers of a message both readers must agree on (whatever fields it has)."""
    out: list[float] = []
    if hasattr(msg, "header"):
        out += [msg.header.stamp.sec, msg.header.stamp.nanosec]
    for name in ("vector", "point"):
        if hasattr(msg, name):
            v = getattr(msg, name)
            out += [v.x, v.y, v.z]
    for name in ("position", "velocity", "effort", "data"):
        out += [float(x) for x in getattr(msg, name, [])]
    if hasattr(msg, "status"):
        out += [len(msg.status)] + [s.name for s in msg.status]
    if hasattr(msg, "clock"):
        out += [msg.clock.sec, msg.clock.nanosec]
    return tuple("nan" if isinstance(x, float) and math.isnan(x) else x for x in out)


def compare_readers(bag: Path) -> dict[str, list]:
    """Counts, log times and values of every message agree between mcap and rosbags; returns
    the mcap messages per topic."""
    summary, channels, mine = mcap_read(bag)
    theirs = rosbags_read(bag)
    counts = {t: len(m) for t, m in mine.items()}
    assert counts == {t: len(m) for t, m in theirs.items()}
    stats = summary.statistics
    assert sum(counts.values()) == stats.message_count
    assert {summary.channels[i].topic: n for i, n in stats.channel_message_counts.items()} == {
        t: counts.get(t, 0) for t in channels
    }
    for topic in mine:
        assert [t for t, _ in mine[topic]] == [t for t, _ in theirs[topic]], topic
        assert [values(m) for _, m in mine[topic]] == [values(m) for _, m in theirs[topic]], topic
    check_metadata(bag, summary, channels, counts)
    return mine


def _qos(profile: dict) -> None:
    """One offered QoS profile as rosbag2's ``convert<Rosbag2QoS>::decode`` (version 9) needs."""
    assert set(profile) == {
        "history",
        "depth",
        "reliability",
        "durability",
        "deadline",
        "lifespan",
        "liveliness",
        "liveliness_lease_duration",
        "avoid_ros_namespace_conventions",
    }
    for key, allowed in POLICIES.items():
        assert profile[key] in allowed, (key, profile[key])
    assert isinstance(profile["depth"], int) and profile["depth"] >= 0
    for key in DURATIONS:
        assert set(profile[key]) == {"sec", "nsec"}
        assert all(isinstance(v, int) and v >= 0 for v in profile[key].values())
    assert isinstance(profile["avoid_ros_namespace_conventions"], bool)


def _time(entry: dict, key: str) -> int:
    assert set(entry) == {key} and isinstance(entry[key], int) and entry[key] >= 0
    return entry[key]


def check_metadata(bag: Path, summary: Any, channels: dict[str, Any], counts: dict) -> None:
    """metadata.yaml, field by field, against rosbag2's version 9 parser and the MCAP file."""
    doc = yaml.safe_load((bag / "metadata.yaml").read_text())
    assert set(doc) == {"rosbag2_bagfile_information"}
    info = doc["rosbag2_bagfile_information"]
    assert set(info) == {
        "version",
        "storage_identifier",
        "duration",
        "starting_time",
        "message_count",
        "topics_with_message_count",
        "compression_format",
        "compression_mode",
        "relative_file_paths",
        "files",
        "custom_data",
        "ros_distro",
    }
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    stats = summary.statistics
    start = _time(info["starting_time"], "nanoseconds_since_epoch")
    duration = _time(info["duration"], "nanoseconds")
    assert start == stats.message_start_time
    assert duration == stats.message_end_time - stats.message_start_time
    assert info["message_count"] == stats.message_count
    assert info["compression_format"] == "" and info["compression_mode"] == ""
    assert info["relative_file_paths"] == [f"{bag.name}.mcap"]
    assert info["files"] == [
        {
            "path": f"{bag.name}.mcap",
            "starting_time": {"nanoseconds_since_epoch": start},
            "duration": {"nanoseconds": duration},
            "message_count": stats.message_count,
        }
    ]
    custom = info["custom_data"]  # yaml-cpp writes an empty map as null
    assert custom is None or all(isinstance(v, str) for v in custom.values())
    assert isinstance(info["ros_distro"], str)
    listed = info["topics_with_message_count"]
    assert sorted(t["topic_metadata"]["name"] for t in listed) == sorted(channels)
    for entry in listed:
        assert set(entry) == {"topic_metadata", "message_count"}
        meta = entry["topic_metadata"]
        assert set(meta) == {
            "name",
            "type",
            "serialization_format",
            "offered_qos_profiles",
            "type_description_hash",
        }
        channel = channels[meta["name"]]
        assert entry["message_count"] == counts.get(meta["name"], 0)
        assert meta["type"] == summary.schemas[channel.schema_id].name
        assert meta["serialization_format"] == "cdr"
        assert re.fullmatch(r"RIHS01_[0-9a-f]{64}", meta["type_description_hash"])
        profiles = meta["offered_qos_profiles"]
        assert isinstance(profiles, list) and profiles, meta["name"]  # a sequence since v9
        for profile in profiles:
            _qos(profile)
        # the MCAP channel carries the same profiles (where ros2 bag play takes them from)
        assert yaml.safe_load(channel.metadata["offered_qos_profiles"]) == profiles


@pytest.mark.timeout(60)
def test_recorder_bag_reads_independently(processes, node: Node, tmp_path: Path) -> None:  # noqa: F811
    bag = tmp_path / "bag"
    rec = processes.node(
        "recorder",
        "-p", f"output:={bag}",
        "-p", f"topics:=[{', '.join(TOPICS)}]",
        "-p", "poll_period:=0.1",
        "-p", "diagnostics_period:=0.1",
    )  # fmt: skip
    # history for the whole burst: with depth 10 a loaded machine dropped unsent samples
    pubs = {t: node.create_publisher(cls, t, N) for t, cls in TOPICS.items()}
    _ready(node, pubs)
    for i in range(N):
        for topic, pub in pubs.items():
            pub.publish(_message(TOPICS[topic], i))
    for pub in pubs.values():
        assert pub.wait_for_all_acked(Duration(seconds=10))
    assert processes.stop(rec, signal.SIGINT) == 0, processes.log(rec)
    got = compare_readers(bag)
    assert set(got) == set(TOPICS)
    # what was published, decoded from the file's schemas alone
    assert [m.point.x for _, m in got["/t/point"]] == [float(i) for i in range(N)]
    assert [list(m.data) for _, m in got["/t/array"]] == [[i, 2.0 * i, -1.0] for i in range(N)]
    assert [m.effort[0] for _, m in got["/t/joints"]] == [float(i) for i in range(N)]
    assert [m.name for _, m in got["/t/joints"]][-1] == ["joint1", "joint2", "joint3"]
    assert [m.status[0].name for _, m in got["/t/diag"]] == [f"s{i}" for i in range(N)]
    # the type hashes are rclpy's own (what Jazzy's ros2 bag play compares)
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    for entry in info["topics_with_message_count"]:
        name = entry["topic_metadata"]["name"]
        if name in TOPICS:
            (endpoint,) = node.get_publishers_info_by_topic(name)
            assert entry["topic_metadata"]["type_description_hash"] == str(endpoint.topic_type_hash)


@pytest.mark.slow
@pytest.mark.timeout(120)
def test_demo_bag_reads_independently(processes, tmp_path: Path) -> None:
    """A 3 s default demo (measured: 13 channels, 3996 messages)."""
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "vtrack_ros.cli", "demo", "--out", str(out), "--duration", "3"]
    proc = processes.start([*cmd, "--renderer", "fast"], log="demo")
    try:
        assert proc.wait(100) == 0, processes.log(proc)
    except subprocess.TimeoutExpired:
        pytest.fail(f"vtrack demo still running:\n{processes.log(proc)}")
    got = compare_readers(out / "bag")
    assert set(topics.RECORDED) <= set(got), set(topics.RECORDED) - set(got)
    answered = (topics.JOINT_STATES, topics.GROUND_TRUTH, topics.EFFORT_COMMAND)
    assert {t: len(got[t]) for t in answered} == dict.fromkeys(answered, 301)  # periods 0..300
    # the image terms begin once the inputs are fresh (measured: 298-301 while the bridge's
    # camera changed), one a step from then on
    image = (topics.IMAGE_ERROR, topics.S_Y, topics.XI, topics.Z_HAT, topics.OBJECT_ESTIMATE)
    steps = {len(got[t]) for t in image}
    assert len(steps) == 1 and 290 <= steps.pop() <= 301, {t: len(got[t]) for t in image}
    stamps = [
        m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for _, m in got[topics.JOINT_STATES]
    ]
    assert stamps[0] == 0.0 and abs(stamps[-1] - 3.0) < 1e-9
    errors = [abs(m.vector.x) + abs(m.vector.y) for _, m in got[topics.IMAGE_ERROR]]
    assert max(errors[-100:]) < 5.0  # tracking, not noise: the last second is within 5 px
    # the same bag as a video: no images in it, so the synthetic view, one frame per 40 ms
    # of image-error time (measured: 75 frames for 298 steps)
    info = render_video(out / "bag", out / "camera.mp4", fps=25, progress=False)
    t = [m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for _, m in got[topics.IMAGE_ERROR]]
    expected = int((t[-1] - t[0]) * 25 + 1e-6) + 1
    with imageio.get_reader(out / "camera.mp4") as reader:
        frames = reader.count_frames()
        size = reader.get_meta_data()["size"]
    assert not info.recorded and frames == info.frames == expected and size == (640, 400)
