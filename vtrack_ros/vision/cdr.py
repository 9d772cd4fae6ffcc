"""The serialised (CDR) form of ``sensor_msgs/Image`` and ``CameraInfo``, read without copies.

ROS-free: the node subscribes with ``raw=True`` and hands the bytes here. Taking an image
as a Python message costs a deserialisation into C, a conversion into an ``array.array``
and the allocations of both (0.17 ms per 640x400 rgb8 frame measured in-process, more
across processes); :func:`parse_image` reads the few header fields with ``struct`` and
returns the pixels as a ``memoryview`` of the received bytes (the node's numpy view of it
keeps the bytes alive; rclpy hands each take a new bytes object, so nothing is reused).

Layout (OMG CDR / XCDR2 plain, as rmw_fastrtps and rmw_cyclonedds write it): a 4-byte
encapsulation header (its second byte: 0 or 6 big-endian, 1 or 7 little-endian), then the
fields, each aligned to its size counted from the end of the header; a string is a uint32
length (the terminating NUL included) and its bytes, a sequence a uint32 count and items.
"""

from __future__ import annotations

import struct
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
