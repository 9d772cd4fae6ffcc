"""Raw image buffers (as sensor_msgs/Image carries them) to numpy views, and colour conversion.

ROS-free: the node passes the message fields, nothing here knows rclpy. Conversion to the
detector's inputs (RGB or grey) is done on crops, so a search window costs little.

Bayer mosaics (``bayer_rggb8`` and the other three orders, one byte per pixel: a third of
rgb8's bytes to publish, copy and take) are demosaiced (OpenCV's bilinear) on the crop
only; a crop of a mosaic must start on even coordinates (:func:`mosaic_origin`).
"""

from __future__ import annotations

import cv2
import numpy as np

# encoding -> (channels, dtype)
ENCODINGS: dict[str, tuple[int, type]] = {
    "rgb8": (3, np.uint8),
    "bgr8": (3, np.uint8),
    "rgba8": (4, np.uint8),
    "bgra8": (4, np.uint8),
    "mono8": (1, np.uint8),
    "mono16": (1, np.uint16),
    "bayer_rggb8": (1, np.uint8),
    "bayer_bggr8": (1, np.uint8),
    "bayer_gbrg8": (1, np.uint8),
    "bayer_grbg8": (1, np.uint8),
}
# ROS order of the 2x2 cell -> OpenCV's name for it (OpenCV names the 2nd row's middle pair)
_BAYER = {"bayer_rggb8": "BG", "bayer_bggr8": "RG", "bayer_gbrg8": "GR", "bayer_grbg8": "GB"}
COLOUR = ("rgb8", "bgr8", "rgba8", "bgra8", *_BAYER)

_TO_RGB = {
    "bgr8": cv2.COLOR_BGR2RGB,
    "rgba8": cv2.COLOR_RGBA2RGB,
    "bgra8": cv2.COLOR_BGRA2RGB,
    **{k: getattr(cv2, f"COLOR_Bayer{v}2RGB") for k, v in _BAYER.items()},
}
_TO_GREY = {
    "rgb8": cv2.COLOR_RGB2GRAY,
    "bgr8": cv2.COLOR_BGR2GRAY,
    "rgba8": cv2.COLOR_RGBA2GRAY,
    "bgra8": cv2.COLOR_BGRA2GRAY,
    **{k: getattr(cv2, f"COLOR_Bayer{v}2GRAY") for k, v in _BAYER.items()},
}


class ImageError(ValueError):
    """An image the vision cannot use: unknown encoding, inconsistent size, wrong kind."""


def from_buffer(
    encoding: str, height: int, width: int, step: int, data: bytes, bigendian: bool = False
) -> np.ndarray:
    """A view of a raw image buffer: (height, width) for mono, (height, width, C) for colour.

    Raises :class:`ImageError` for an encoding not in :data:`ENCODINGS`, an empty image, a
    ``step`` shorter than a row, or a buffer whose size is not ``step * height``.
    """
    if encoding not in ENCODINGS:
        raise ImageError(f"unsupported encoding {encoding!r}; supported: {', '.join(ENCODINGS)}")
    channels, dtype = ENCODINGS[encoding]
    itemsize = np.dtype(dtype).itemsize
    if height <= 0 or width <= 0:
        raise ImageError(f"empty image {width}x{height}")
    if step < width * channels * itemsize or step % itemsize:
        raise ImageError(f"step {step} does not fit {width} px of {encoding}")
    if len(data) != step * height:
        raise ImageError(
            f"data has {len(data)} bytes, step x height = {step} x {height} = {step * height}"
        )
    flat = np.frombuffer(data, dtype=np.dtype(dtype).newbyteorder(">" if bigendian else "<"))
    rows = flat.reshape(height, step // itemsize)[:, : width * channels]
    return rows.reshape(height, width) if channels == 1 else rows.reshape(height, width, channels)


def mosaic_origin(encoding: str, x: int, y: int) -> tuple[int, int]:
    """The corner (x, y) of a crop moved down to even coordinates for a Bayer mosaic, so
    the crop keeps the image's colour order; unchanged for other encodings."""
    return (x - x % 2, y - y % 2) if encoding in _BAYER else (x, y)


def bayer(rgb: np.ndarray, encoding: str = "bayer_rggb8") -> np.ndarray:
    """(H, W) uint8 mosaic of an (H, W, 3) uint8 RGB image in the order of ``encoding``
    (what a camera with that colour filter array delivers, before demosaicing)."""
    order = encoding.removeprefix("bayer_").removesuffix("8")
    out = np.empty(rgb.shape[:2], np.uint8)
    for k, (i, j) in enumerate(((0, 0), (0, 1), (1, 0), (1, 1))):
        out[i::2, j::2] = rgb[i::2, j::2, "rgb".index(order[k])]
    return out


def to_rgb(pixels: np.ndarray, encoding: str) -> np.ndarray:
    """(H, W, 3) uint8 RGB of a colour image; raises :class:`ImageError` for mono.

    rgb8: ``pixels`` themselves (a view: a crop's rows strided, read-only when they are the
    received bytes; OpenCV reads it as it is, so no copy is paid per detection)."""
    if encoding not in COLOUR:
        raise ImageError(f"the colour method needs a colour image, got {encoding}")
    if encoding == "rgb8":
        return pixels
    return cv2.cvtColor(np.ascontiguousarray(pixels), _TO_RGB[encoding])


def to_grey(pixels: np.ndarray, encoding: str) -> np.ndarray:
    """(H, W) uint8 grey image; mono16 keeps its top byte."""
    if encoding == "mono8":
        return np.ascontiguousarray(pixels)
    if encoding == "mono16":
        return (pixels >> 8).astype(np.uint8)
    return cv2.cvtColor(np.ascontiguousarray(pixels), _TO_GREY[encoding])


def to_bgr(pixels: np.ndarray, encoding: str) -> np.ndarray:
    """(H, W, 3) uint8 BGR copy of any supported image, for drawing."""
    if encoding in ("mono8", "mono16"):
        return cv2.cvtColor(to_grey(pixels, encoding), cv2.COLOR_GRAY2BGR)
    return cv2.cvtColor(to_rgb(pixels, encoding), cv2.COLOR_RGB2BGR)
