"""Serialised messages read and written without rclpy's (de)serialisation (vtrack_ros/cdr.py)."""

from __future__ import annotations

import gc
import struct

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, PointStamped, Vector3, Vector3Stamped
from hypothesis import given, settings
from hypothesis import strategies as st
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, Image, JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from vtrack_ros import cdr
from vtrack_ros.cdr import camera_info_size, parse_image
from vtrack_ros.vision.image import ImageError, from_buffer


def image_msg(pixels: np.ndarray, encoding: str, frame_id: str, stamp=(12, 345_678_901)) -> Image:
    msg = Image(height=pixels.shape[0], width=pixels.shape[1], encoding=encoding)
    msg.step = pixels.shape[1] * pixels.itemsize * (pixels.shape[2] if pixels.ndim == 3 else 1)
    msg.data = pixels.tobytes()
    msg.header.stamp.sec, msg.header.stamp.nanosec = stamp
    msg.header.frame_id = frame_id
    return msg


@pytest.mark.parametrize("frame_id", ["", "c", "camera_optical_frame", "ab"])
@pytest.mark.parametrize("encoding", ["rgb8", "mono8", "mono16", "bayer_rggb8"])
def test_fields_and_pixels_as_rclpy_serialises_them(frame_id: str, encoding: str) -> None:
    rng = np.random.default_rng(1)
    shape = {"rgb8": (7, 5, 3)}.get(encoding, (7, 5))
    dtype = np.uint16 if encoding == "mono16" else np.uint8
    pixels = rng.integers(0, np.iinfo(dtype).max, shape).astype(dtype)
    raw = serialize_message(image_msg(pixels, encoding, frame_id))
    img = parse_image(raw)
    assert (img.sec, img.nanosec, img.frame_id) == (12, 345_678_901, frame_id)
    assert (img.height, img.width, img.encoding, img.step) == (
        7,
        5,
        encoding,
        5 * pixels.itemsize * (3 if pixels.ndim == 3 else 1),
    )
    assert not img.bigendian
    view = from_buffer(img.encoding, img.height, img.width, img.step, img.data)
    np.testing.assert_array_equal(view, pixels)


def test_the_pixels_are_a_view_of_the_received_bytes_and_keep_them_alive() -> None:
    pixels = np.arange(4 * 6 * 3, dtype=np.uint8).reshape(4, 6, 3)
    raw = bytes(serialize_message(image_msg(pixels, "rgb8", "f")))
    img = parse_image(raw)
    view = from_buffer(img.encoding, img.height, img.width, img.step, img.data)
    assert np.shares_memory(view, np.frombuffer(raw, np.uint8))  # no copy
    assert not view.flags.writeable  # bytes are immutable: no one can change the frame
    del raw, img
    gc.collect()
    other = bytes(serialize_message(image_msg(255 - pixels, "rgb8", "f")))  # a later frame
    np.testing.assert_array_equal(view, pixels)  # the view still holds its own frame
    assert not np.shares_memory(view, np.frombuffer(other, np.uint8))


def test_big_endian_cdr() -> None:
    # offsets after the 4-byte header: sec 0, nanosec 4, frame_id 8-15, height 16, width 20,
    # encoding 24-33, is_bigendian 34, 1 byte of padding, step 36, data count 40, data 44
    body = struct.pack(">iII", 3, 4, 4) + b"cam\0" + struct.pack(">III", 2, 1, 6) + b"mono8\0"
    body += b"\x01\x00" + struct.pack(">II", 1, 2) + b"\x07\x09"
    img = parse_image(b"\x00\x00\x00\x00" + body)
    assert (img.sec, img.nanosec, img.frame_id, img.height, img.width) == (3, 4, "cam", 2, 1)
    assert (img.encoding, img.bigendian, img.step, bytes(img.data)) == ("mono8", True, 1, b"\7\t")


def test_truncated_or_foreign_buffers_are_image_errors() -> None:
    raw = serialize_message(image_msg(np.zeros((3, 4), np.uint8), "mono8", "frame"))
    for cut in (0, 3, 10, len(raw) - 1):
        with pytest.raises(ImageError):
            parse_image(raw[:cut])
    with pytest.raises(ImageError, match="encapsulation"):
        parse_image(b"\x00\x42\x00\x00" + raw[4:])


def test_camera_info_size() -> None:
    info = CameraInfo(width=640, height=400)
    info.header.frame_id = "camera_optical_frame"
    info.k = [2182.0, 0.0, 340.0, 0.0, 2186.0, 199.0, 0.0, 0.0, 1.0]
    assert camera_info_size(serialize_message(info)) == (640, 400)


# --- writing: every builder's bytes, deserialised by rclpy, are the message meant ----------
# (not compared with serialize_message's bytes: its padding is not zeroed and its length
# includes a few bytes of slack)

stamps = st.tuples(st.integers(-(2**31), 2**31 - 1), st.integers(0, 2**32 - 1))
# ROS strings: UTF-8 without NUL (a lone surrogate has no UTF-8 form)
names = st.text(st.characters(exclude_characters="\x00", exclude_categories=("Cs",)), max_size=12)
floats = st.floats(allow_nan=False)
vectors = st.lists(floats, max_size=7)


def header_of(msg, stamp, frame_id):
    msg.header.stamp = Time(sec=stamp[0], nanosec=stamp[1])
    msg.header.frame_id = frame_id
    return msg


@settings(max_examples=60, deadline=None)
@given(stamp=stamps, frame_id=names, xyz=st.tuples(floats, floats, floats))
def test_stamped_xyz_is_a_point_stamped_and_a_vector3_stamped(stamp, frame_id, xyz) -> None:
    raw = cdr.stamped_xyz(stamp, frame_id, xyz)
    x, y, z = xyz
    point = header_of(PointStamped(point=Point(x=x, y=y, z=z)), stamp, frame_id)
    vector = header_of(Vector3Stamped(vector=Vector3(x=x, y=y, z=z)), stamp, frame_id)
    assert deserialize_message(raw, PointStamped) == point
    assert deserialize_message(raw, Vector3Stamped) == vector


@settings(max_examples=60, deadline=None)
@given(stamp=stamps, frame_id=names, joints=st.lists(names, max_size=4), data=st.data())
def test_joint_state(stamp, frame_id, joints, data) -> None:
    fields = [data.draw(st.sampled_from([[], data.draw(vectors)])) for _ in range(3)]
    raw = cdr.joint_state(stamp, joints, *fields, frame_id=frame_id)
    msg = header_of(
        JointState(name=joints, position=fields[0], velocity=fields[1], effort=fields[2]),
        stamp,
        frame_id,
    )
    assert deserialize_message(raw, JointState) == msg


@settings(max_examples=40, deadline=None)
@given(values=vectors, label=st.one_of(st.none(), names))
def test_float64_array(values, label) -> None:
    msg = Float64MultiArray(data=values)
    if label is not None:
        msg.layout.dim = [MultiArrayDimension(label=label, size=len(values), stride=1)]
    raw = cdr.float64_array(values, label)
    assert deserialize_message(raw, Float64MultiArray) == msg


def test_clock() -> None:
    raw = cdr.clock((17, 990_000_000))
    assert deserialize_message(raw, Clock) == Clock(clock=Time(sec=17, nanosec=990_000_000))


@pytest.mark.parametrize("frame_id", ["", "c", "camera_optical_frame"])
@pytest.mark.parametrize("encoding", ["rgb8", "bayer_rggb8"])
def test_an_image_is_its_prefix_with_the_stamp_and_the_pixels(frame_id, encoding) -> None:
    rng = np.random.default_rng(2)
    pixels = rng.integers(0, 255, (6, 5, 3) if encoding == "rgb8" else (6, 5), np.uint8)
    step = pixels.shape[1] * (3 if pixels.ndim == 3 else 1)
    prefix = cdr.image_prefix((12, 345_678_901), frame_id, 6, 5, encoding, step, pixels.size)
    raw = b"".join((prefix, memoryview(pixels.reshape(-1))))
    assert deserialize_message(raw, Image) == image_msg(pixels, encoding, frame_id)
    img = parse_image(raw)  # and the reader reads what the writer wrote
    assert (img.sec, img.nanosec, img.frame_id, img.encoding) == (
        12,
        345_678_901,
        frame_id,
        encoding,
    )


def test_with_stamp_changes_only_the_stamp_of_a_camera_info() -> None:
    info = header_of(CameraInfo(width=640, height=400, distortion_model="plumb_bob"), (0, 0), "f")
    info.k = [2182.0, 0.0, 340.0, 0.0, 2186.0, 199.0, 0.0, 0.0, 1.0]
    template = serialize_message(info)
    raw = cdr.with_stamp(template, (5, 6))
    assert deserialize_message(raw, CameraInfo) == header_of(info, (5, 6), "f")
    assert deserialize_message(template, CameraInfo).header.stamp == Time()  # not changed
