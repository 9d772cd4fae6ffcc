"""Serialised images read without rclpy's deserialisation (vtrack_ros/vision/cdr.py)."""

from __future__ import annotations

import gc
import struct

import numpy as np
import pytest
from rclpy.serialization import serialize_message
from sensor_msgs.msg import CameraInfo, Image

from vtrack_ros.vision.cdr import camera_info_size, parse_image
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
