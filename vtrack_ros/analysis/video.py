"""``vtrack video BAG [-o out.mp4|out.gif]``: the camera's view of a run, as a video.

Each frame shows, at the time t printed in its corner: the detected feature y (red ring), the
desired point y_d (green cross), the trail of the feature over the last ``trail`` seconds
(yellow: the image error Δy = y − y_d as it shrank) and |Δy|.

- With camera images in the bag (``vtrack demo --record-images``, or any bag with
  ``/camera/image_raw``): the recorded images, one frame per 1/fps s of stamp time (the latest
  image at that time), overlays drawn on them.
- Without: a synthetic view of the camera's image plane (size from ``/camera/camera_info``)
  in which the object is a disc at the detected feature, of a radius ∝ 1/ẑ (the estimated
  depth, when recorded), and the ground truth's base-frame position is printed. Frames at
  1/fps s of the image-error time axis.

y_d at a time is y − Δy with y the feature of the image that Δy was computed from (the same
stamp; the controller's y_d can change while it runs). Writing: imageio (``.mp4``: H.264 by the
ffmpeg that imageio-ffmpeg brings; ``.gif``: Pillow, looped). A rich progress bar on stderr.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import imageio.v2 as imageio
import numpy as np
from PIL import Image, ImageDraw, ImageFont
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from vtrack_ros import topics
from vtrack_ros.analysis.bag import BagError, Recording, Series, load

FEATURE, DESIRED, TRAIL, TEXT = (0, 230, 255), (40, 220, 60), (250, 210, 40), (255, 255, 255)
BACKGROUND, OBJECT = (48, 52, 60), (210, 50, 50)
DISC_M = 0.01  # radius [m] of the synthetic view's object (the simulated target's, sim.yaml)
FONT = ImageFont.load_default(size=15)


@dataclass(frozen=True)
class Overlay:
    """What is drawn over a frame: feature y (N, 2) and y_d (N, 2) [px] at times t (N,) [s]."""

    t: np.ndarray
    y: np.ndarray
    y_d: np.ndarray

    @classmethod
    def of(cls, rec: Recording) -> Overlay:
        """From the image errors and the features of the same stamps."""
        err, feat = rec.get("image_error"), rec.get("feature")
        if err is None or feat is None or not len(err.t) or not len(feat.t):
            raise BagError(f"{rec.path}: needs /vtrack/image_error and /vtrack/feature")
        y = np.column_stack([np.interp(err.t, feat.t, feat.v[:, i]) for i in range(2)])
        return cls(err.t, y, y - err.v[:, :2])

    def index(self, t: float) -> int:
        """The latest sample at or before ``t`` (the first one before it starts)."""
        return max(int(np.searchsorted(self.t, t, side="right")) - 1, 0)


@dataclass(frozen=True)
class Camera:
    """Image size [px] and the intrinsics fx, fy, cx, cy from the bag's first camera_info."""

    width: int
    height: int
    K: tuple[float, float, float, float]


def frame_times(start: float, end: float, fps: float) -> np.ndarray:
    """Frame times [s]: every 1/fps from ``start`` to ``end`` (the video plays at sim speed)."""
    return start + np.arange(int(np.floor((end - start) * fps + 1e-9)) + 1) / fps


def to_rgb(msg: Any) -> np.ndarray:
    """A sensor_msgs/Image (rgb8, bgr8, rgba8, bgra8 or mono8) as an (H, W, 3) uint8 array."""
    channels = {"rgb8": 3, "bgr8": 3, "rgba8": 4, "bgra8": 4, "mono8": 1}.get(msg.encoding)
    if channels is None:
        raise BagError(f"image encoding {msg.encoding!r} not supported")
    rows = np.frombuffer(bytes(msg.data), np.uint8).reshape(msg.height, msg.step)
    img = rows[:, : msg.width * channels].reshape(msg.height, msg.width, channels)
    if channels == 1:
        return np.repeat(img, 3, axis=2)
    img = img[:, :, :3]
    return img[:, :, ::-1] if msg.encoding.startswith("bgr") else img


def _stamp(msg: Any) -> float:
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def _read_topic(bag: Path, topic: str) -> Iterator[Any]:
    """The messages of one topic, deserialised one at a time (images are large)."""
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        if not conns:  # messages(connections=[]) would be every message
            return
        for conn, _, raw in reader.messages(connections=conns):
            yield reader.deserialize(raw, conn.msgtype)


def image_count(bag: Path, topic: str = topics.IMAGE) -> int:
    with AnyReader([bag]) as reader:
        return sum(c.msgcount for c in reader.connections if c.topic == topic)


def camera(bag: Path) -> Camera:
    for msg in _read_topic(bag, topics.CAMERA_INFO):
        k = msg.k
        return Camera(int(msg.width), int(msg.height), (k[0], k[4], k[2], k[5]))
    raise BagError(f"{bag}: no {topics.CAMERA_INFO} for the synthetic view's image size")


def recorded_frames(bag: Path, t0: float, times: np.ndarray) -> Iterator[tuple[float, np.ndarray]]:
    """(t, image) for each frame time: the latest image stamped at or before it."""
    latest: tuple[float, Any] | None = None
    k = 0
    for msg in _read_topic(bag, topics.IMAGE):
        t = _stamp(msg) - t0
        while k < len(times) and t > times[k] + 1e-9:
            if latest is not None:
                yield times[k], to_rgb(latest[1])
            k += 1
        latest = (t, msg)
    while latest is not None and k < len(times):
        yield times[k], to_rgb(latest[1])
        k += 1


def synthetic_frame(cam: Camera, y: np.ndarray, z_hat: float | None) -> np.ndarray:
    """The image plane (H, W, 3) with the object as a disc at feature ``y`` (2,) [px], of the
    radius a DISC_M ball has at depth ``z_hat`` [m] (a fixed 12 px without one)."""
    img = Image.new("RGB", (cam.width, cam.height), BACKGROUND)
    r = 12.0 if z_hat is None or not z_hat > 0 else cam.K[0] * DISC_M / z_hat
    ImageDraw.Draw(img).ellipse([y[0] - r, y[1] - r, y[0] + r, y[1] + r], fill=OBJECT)
    return np.asarray(img)


def draw(
    frame: np.ndarray, overlay: Overlay, t: float, trail: float, note: str = "", scale: float = 1.0
) -> np.ndarray:
    """``frame`` (H, W, 3) with the feature, y_d, the error trail and the time drawn on it;
    ``scale``: frame pixels per image pixel (a scaled frame keeps lines and text legible)."""
    img = Image.fromarray(frame)
    d = ImageDraw.Draw(img)
    i = overlay.index(t)
    j = overlay.index(t - trail)
    if i > j:
        d.line([tuple(p) for p in scale * overlay.y[j : i + 1]], fill=TRAIL, width=2)
    (u, v), (ud, vd) = scale * overlay.y[i], scale * overlay.y_d[i]
    d.line([ud - 10, vd, ud + 10, vd], fill=DESIRED, width=2)
    d.line([ud, vd - 10, ud, vd + 10], fill=DESIRED, width=2)
    d.ellipse([u - 7, v - 7, u + 7, v + 7], outline=FEATURE, width=2)
    err = float(np.hypot(*(overlay.y[i] - overlay.y_d[i])))
    text = f"t = {t:5.2f} s   |dy| = {err:6.2f} px{note}"  # the font has no Δ
    d.text((6, 4), text, fill=TEXT, font=FONT, stroke_width=2, stroke_fill=(0, 0, 0))
    return np.asarray(img)


def _scaled(frame: np.ndarray, width: int | None) -> np.ndarray:
    if width is None or width == frame.shape[1]:
        return frame
    height = round(frame.shape[0] * width / frame.shape[1] / 2) * 2  # even, for H.264
    return np.asarray(Image.fromarray(frame).resize((width, height), Image.Resampling.LANCZOS))


@dataclass(frozen=True)
class VideoInfo:
    """What was written: frames, (width, height) [px], and whether from recorded images."""

    path: Path
    frames: int
    size: tuple[int, int]
    recorded: bool


def render_video(
    bag: Path,
    out: Path,
    fps: float = 25.0,
    width: int | None = None,
    trail: float = 1.0,
    start: float = 0.0,
    end: float | None = None,
    progress: bool = True,
) -> VideoInfo:
    """Render the run in ``bag`` to ``out`` (.mp4 or .gif) at ``fps`` frames per sim second.

    ``width``: scale frames to this width [px] (default: the camera's); ``trail``: seconds of
    feature trail; ``start``/``end``: the time span [s] (t = 0 is the first image error).
    Raises :class:`BagError` for a bag without image errors and features, or without both
    images and camera_info.
    """
    bag, out = Path(bag), Path(out)
    if out.suffix.lower() not in (".mp4", ".gif"):
        raise BagError(f"{out}: the video must be .mp4 or .gif")
    if not fps > 0:
        raise BagError("fps must be > 0")
    rec = load(bag)
    overlay = Overlay.of(rec)
    stop = float(overlay.t[-1]) if end is None else min(end, float(overlay.t[-1]))
    times = frame_times(max(start, float(overlay.t[0])), stop, fps)
    recorded = image_count(rec.path) > 0
    truth = None if recorded else rec.get("ground_truth")
    if recorded:
        frames: Iterator[tuple[float, np.ndarray]] = recorded_frames(rec.path, rec.t0, times)
        note = ""
    else:
        cam = camera(rec.path)
        frames = _synthetic(cam, overlay, rec.get("z_hat"), times)
        note = "   (synthetic view)"
    if out.suffix.lower() == ".gif":
        writer = imageio.get_writer(out, mode="I", duration=1000.0 / fps, loop=0)
    else:
        writer = imageio.get_writer(out, fps=fps, codec="libx264", quality=7, macro_block_size=2)
    count, size = 0, (0, 0)
    with (
        writer,
        Progress(
            TextColumn("video"),
            BarColumn(),
            MofNCompleteColumn(),
            TimeElapsedColumn(),
            disable=not progress,
            transient=True,
        ) as bar,
    ):
        task = bar.add_task("frames", total=len(times))
        for t, frame in frames:
            text = note
            if truth is not None and len(truth.t):
                x = truth.v[max(int(np.searchsorted(truth.t, t, side="right")) - 1, 0)]
                text += f"   truth [{x[0]:+.3f} {x[1]:+.3f} {x[2]:+.3f}] m"
            scaled = _scaled(frame, width)
            image = draw(scaled, overlay, t, trail, text, scaled.shape[1] / frame.shape[1])
            writer.append_data(image)
            count, size = count + 1, (image.shape[1], image.shape[0])
            bar.advance(task)
    return VideoInfo(out, count, size, recorded)


def _synthetic(
    cam: Camera, overlay: Overlay, z_hat: Series | None, times: np.ndarray
) -> Iterator[tuple[float, np.ndarray]]:
    for t in times:
        i = overlay.index(t)
        z = None
        if z_hat is not None and len(z_hat.t):
            z = float(z_hat.v[max(int(np.searchsorted(z_hat.t, t, side="right")) - 1, 0), 0])
        yield t, synthetic_frame(cam, overlay.y[i], z)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="vtrack video", description=__doc__.splitlines()[0])
    parser.add_argument("bag", type=Path, help="rosbag2 bag directory")
    parser.add_argument(
        "-o",
        "--output",
        type=Path,
        help="video file, .mp4 or .gif (default: camera.mp4 by the bag)",
    )
    parser.add_argument("--fps", type=float, default=25.0, help="frames per sim second (25)")
    parser.add_argument("--width", type=int, help="scale frames to this width [px]")
    parser.add_argument("--trail", type=float, default=1.0, help="feature trail [s] (1)")
    parser.add_argument("--start", type=float, default=0.0, help="from this time [s]")
    parser.add_argument("--end", type=float, help="to this time [s] (default: the end)")
    args = parser.parse_args(argv)
    out = args.output or args.bag.resolve().parent / "camera.mp4"
    try:
        info = render_video(args.bag, out, args.fps, args.width, args.trail, args.start, args.end)
    except (BagError, OSError) as exc:  # OSError: e.g. the output's directory is missing
        print(f"vtrack video: {exc}", file=sys.stderr)
        return 2
    what = "recorded images" if info.recorded else "synthetic view (no images in the bag)"
    print(f"{info.path}: {info.frames} frames {info.size[0]}x{info.size[1]}, {what}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
