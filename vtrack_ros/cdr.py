"""The serialised (CDR) form of the messages the loop sends every period, read and written
without rclpy's message conversion, most of the cost of a publish or a take from Python.

Reading: ``sensor_msgs/Image`` and ``CameraInfo``, without copies. ROS-free: the vision node
subscribes with ``raw=True`` and hands the bytes here. Taking an image as a Python message
costs a deserialisation into C, a conversion into an ``array.array`` and the allocations of
both; :func:`parse_image` reads the few header fields with ``struct`` and returns the pixels
as a ``memoryview`` of the received bytes (the node's numpy view of it keeps the bytes alive;
rclpy hands each take a new bytes object, so nothing is reused).

Layout (OMG CDR / XCDR2 plain, as rmw_fastrtps and rmw_cyclonedds write it): a 4-byte
encapsulation header (its second byte: 0 or 6 big-endian, 1 or 7 little-endian), then the
fields, each aligned to its size counted from the end of the header; a string is a uint32
length (the terminating NUL included) and its bytes, a sequence a uint32 count and items.

Writing (:class:`Writer` and the message builders below): the bytes rmw_fastrtps would send
(plain CDR, little-endian, encapsulation ``00 01 00 00``, zero padding), for
``Publisher.publish(bytes)``, which hands them to rmw as they are: building a message object
and converting it for rmw is most of a publish's cost (docs/results.md, "Speed"). Subscribers
receive ordinary messages: test_cdr deserialises every builder's output with rclpy.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from dataclasses import dataclass

from vtrack_ros.vision.image import ImageError

_LITTLE = {1: True, 7: True, 0: False, 6: False}  # encapsulation kind -> little-endian
_HEADER = 4


@dataclass(frozen=True)
class RawImage:
    """The fields of one serialised ``sensor_msgs/Image``; ``data`` a view of its buffer."""

    sec: int
    nanosec: int
    frame_id: str
    height: int
    width: int
    encoding: str
    bigendian: bool
    step: int
    data: memoryview


class _Reader:
    """Sequential aligned reads from a CDR buffer."""

    def __init__(self, buffer: bytes | memoryview) -> None:
        self.buf = memoryview(buffer)
        if len(self.buf) < _HEADER or self.buf[1] not in _LITTLE or self.buf[0] != 0:
            raise ImageError("not a CDR buffer (unknown encapsulation header)")
        self.order = "<" if _LITTLE[self.buf[1]] else ">"
        self.pos = _HEADER

    def _take(self, fmt: str, size: int):
        self.pos += -(self.pos - _HEADER) % size
        if self.pos + size > len(self.buf):
            raise ImageError("CDR buffer ends inside a field")
        (value,) = struct.unpack_from(self.order + fmt, self.buf, self.pos)
        self.pos += size
        return value

    def u32(self) -> int:
        return self._take("I", 4)

    def i32(self) -> int:
        return self._take("i", 4)

    def u8(self) -> int:
        return self._take("B", 1)

    def bytes_(self, n: int) -> memoryview:
        if self.pos + n > len(self.buf):
            raise ImageError(f"CDR buffer ends inside a field of {n} bytes")
        view = self.buf[self.pos : self.pos + n]
        self.pos += n
        return view

    def string(self) -> str:
        n = self.u32()
        text = self.bytes_(n)
        return bytes(text[: n - 1] if n else text).decode("utf-8", errors="replace")


def _stamp_and_frame(r: _Reader) -> tuple[int, int, str]:
    return r.i32(), r.u32(), r.string()


def parse_image(buffer: bytes | memoryview) -> RawImage:
    """The fields of a serialised ``sensor_msgs/Image``; raises ImageError if truncated."""
    r = _Reader(buffer)
    sec, nanosec, frame_id = _stamp_and_frame(r)
    height, width = r.u32(), r.u32()
    encoding = r.string()
    bigendian = bool(r.u8())
    step = r.u32()
    data = r.bytes_(r.u32())
    return RawImage(sec, nanosec, frame_id, height, width, encoding, bigendian, step, data)


def camera_info_size(buffer: bytes | memoryview) -> tuple[int, int]:
    """(width, height) of a serialised ``sensor_msgs/CameraInfo``."""
    r = _Reader(buffer)
    _stamp_and_frame(r)
    height, width = r.u32(), r.u32()
    return width, height


# --- writing ---------------------------------------------------------------------------------

_ENCAPSULATION = b"\x00\x01\x00\x00"  # plain CDR, little-endian (what rmw_fastrtps writes)
_STAMP = struct.Struct("<iI")
_U32 = struct.Struct("<I")
_ZEROS = bytes(8)


class Writer:
    """Sequential aligned little-endian writes into one CDR buffer (XCDR1: each primitive
    aligned to its size, counted from the end of the encapsulation header)."""

    __slots__ = ("buf",)

    def __init__(self) -> None:
        self.buf = bytearray(_ENCAPSULATION)

    def _align(self, size: int) -> None:
        self.buf += _ZEROS[: -(len(self.buf) - _HEADER) % size]

    def u32(self, value: int) -> None:
        self._align(4)
        self.buf += _U32.pack(value)

    def u8(self, value: int) -> None:
        self.buf.append(value)

    def f64s(self, values: Sequence[float]) -> None:
        """Fixed-size float64 fields (a Vector3, a Point, ...)."""
        self._align(8)
        self.buf += struct.pack(f"<{len(values)}d", *values)

    def f64_sequence(self, values: Sequence[float]) -> None:
        """``float64[]``: its count, then the values (no alignment when there are none, as
        Fast CDR reads it)."""
        self.u32(len(values))
        if values:
            self.f64s(values)

    def string(self, text: str) -> None:
        data = text.encode()
        self.u32(len(data) + 1)
        self.buf += data
        self.buf.append(0)

    def strings(self, texts: Sequence[str]) -> None:
        """``string[]``."""
        self.u32(len(texts))
        for text in texts:
            self.string(text)

    def header(self, stamp: tuple[int, int], frame_id: str) -> None:
        """``std_msgs/Header``: stamp (sec, nanosec), frame_id."""
        self._align(4)
        self.buf += _STAMP.pack(*stamp)
        self.string(frame_id)

    def to_bytes(self) -> bytes:
        return bytes(self.buf)


def stamped_xyz(stamp: tuple[int, int], frame_id: str, xyz: Sequence[float]) -> bytes:
    """``geometry_msgs/PointStamped`` or ``Vector3Stamped`` (the same layout)."""
    w = Writer()
    w.header(stamp, frame_id)
    w.f64s(xyz)
    return w.to_bytes()


def joint_state(
    stamp: tuple[int, int],
    names: Sequence[str],
    position: Sequence[float] = (),
    velocity: Sequence[float] = (),
    effort: Sequence[float] = (),
    frame_id: str = "",
) -> bytes:
    """``sensor_msgs/JointState``."""
    w = Writer()
    w.header(stamp, frame_id)
    w.strings(names)
    for values in (position, velocity, effort):
        w.f64_sequence(values)
    return w.to_bytes()


def float64_array(data: Sequence[float], label: str | None = None) -> bytes:
    """``std_msgs/Float64MultiArray``: one dimension ``label`` (size len(data), stride 1),
    or no layout when ``label`` is None; data_offset 0."""
    w = Writer()
    w.u32(0 if label is None else 1)
    if label is not None:
        w.string(label)
        w.u32(len(data))
        w.u32(1)
    w.u32(0)  # data_offset
    w.f64_sequence(data)
    return w.to_bytes()


def clock(stamp: tuple[int, int]) -> bytes:
    """``rosgraph_msgs/Clock``."""
    return _ENCAPSULATION + _STAMP.pack(*stamp)


def image_prefix(
    stamp: tuple[int, int],
    frame_id: str,
    height: int,
    width: int,
    encoding: str,
    step: int,
    size: int,
) -> bytes:
    """The bytes of a ``sensor_msgs/Image`` before its ``size`` pixel bytes, which follow
    them as they are (``b"".join((prefix, pixels))``: one copy of the pixels)."""
    w = Writer()
    w.header(stamp, frame_id)
    w.u32(height)
    w.u32(width)
    w.string(encoding)
    w.u8(0)  # is_bigendian
    w.u32(step)
    w.u32(size)
    return w.to_bytes()


def with_stamp(serialised: bytes, stamp: tuple[int, int]) -> bytes:
    """A copy of a serialised message that begins with a ``Header`` (``CameraInfo``, ...),
    its stamp replaced."""
    out = bytearray(serialised)
    _STAMP.pack_into(out, _HEADER, *stamp)
    return bytes(out)
