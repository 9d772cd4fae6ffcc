"""``vtrack video``: MP4 and GIF of a bag, read back (frame count, size, what is drawn where).

The bags are written here with rosbags, in the recorder's topics and types: 50 periods of
40 ms (one frame each at 25 fps), the feature moving along u from 30 px right of y_d to y_d.
"""

from __future__ import annotations

from pathlib import Path

import imageio.v2 as imageio
import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from vtrack_ros import topics
from vtrack_ros.analysis.video import DESIRED, OBJECT, main, render_video

STORE = get_typestore(Stores.ROS2_JAZZY)
W, H = 160, 96  # multiples of 16: H.264 keeps them as they are
Y_D = (80.0, 48.0)
N, DT = 50, 0.04
BLUE = (20, 40, 200)


def _u(k: int) -> float:
    return Y_D[0] + 30.0 * (1 - k / (N - 1))


def _header(k: int):
    t = round(k * DT * 1e9)
    stamp = STORE.types["builtin_interfaces/msg/Time"](sec=t // 10**9, nanosec=t % 10**9)
    return STORE.types["std_msgs/msg/Header"](stamp=stamp, frame_id="camera")


def write_bag(path: Path, images: bool, camera_info: bool = True) -> Path:
    T = STORE.types
    writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    wanted = {
        topics.FEATURE: "geometry_msgs/msg/PointStamped",
        topics.IMAGE_ERROR: "geometry_msgs/msg/Vector3Stamped",
        topics.Z_HAT: "geometry_msgs/msg/Vector3Stamped",
        topics.GROUND_TRUTH: "geometry_msgs/msg/PointStamped",
    }
    if camera_info:
        wanted[topics.CAMERA_INFO] = "sensor_msgs/msg/CameraInfo"
    if images:
        wanted[topics.IMAGE] = "sensor_msgs/msg/Image"
    conns = {t: writer.add_connection(t, m, typestore=STORE) for t, m in wanted.items()}
    pixels = np.empty((H, W, 3), np.uint8)
    pixels[:] = BLUE
    for k in range(N):
        u, h, log = _u(k), _header(k), round(k * DT * 1e9)
        msgs = {
            topics.FEATURE: T["geometry_msgs/msg/PointStamped"](
                header=h, point=T["geometry_msgs/msg/Point"](x=u, y=Y_D[1], z=0.0)
            ),
            topics.IMAGE_ERROR: T["geometry_msgs/msg/Vector3Stamped"](
                header=h, vector=T["geometry_msgs/msg/Vector3"](x=u - Y_D[0], y=0.0, z=0.0)
            ),
            topics.Z_HAT: T["geometry_msgs/msg/Vector3Stamped"](
                header=h, vector=T["geometry_msgs/msg/Vector3"](x=0.5, y=0.0, z=0.0)
            ),
            topics.GROUND_TRUTH: T["geometry_msgs/msg/PointStamped"](
                header=h, point=T["geometry_msgs/msg/Point"](x=0.7, y=0.0, z=0.2)
            ),
        }
        if camera_info:
            msgs[topics.CAMERA_INFO] = T["sensor_msgs/msg/CameraInfo"](
                header=h,
                height=H,
                width=W,
                distortion_model="plumb_bob",
                d=np.zeros(5),
                k=np.array([400.0, 0, W / 2, 0, 400.0, H / 2, 0, 0, 1]),
                r=np.eye(3).ravel(),
                p=np.zeros(12),
                binning_x=0,
                binning_y=0,
                roi=T["sensor_msgs/msg/RegionOfInterest"](
                    x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
                ),
            )
        if images:
            msgs[topics.IMAGE] = T["sensor_msgs/msg/Image"](
                header=h,
                height=H,
                width=W,
                encoding="rgb8",
                is_bigendian=0,
                step=3 * W,
                data=pixels.ravel(),
            )
        for topic, msg in msgs.items():
            writer.write(conns[topic], log, STORE.serialize_cdr(msg, wanted[topic]))
    writer.close()
    return path


def read_back(path: Path) -> tuple[list[np.ndarray], tuple[int, int]]:
    with imageio.get_reader(path) as reader:
        frames = [np.asarray(f)[..., :3] for f in reader]
        size = frames[0].shape[1], frames[0].shape[0]
    return frames, size


def near(pixel: np.ndarray, color: tuple[int, int, int], tol: float) -> bool:
    return float(np.abs(pixel.astype(float) - color).max()) <= tol


TOL = 26  # H.264 (yuv420p) colour error at the checked pixels; measured up to 13


@pytest.mark.parametrize("images", [True, False], ids=["images", "synthetic"])
def test_mp4_has_a_frame_per_period_and_the_overlays(tmp_path: Path, images: bool) -> None:
    bag = write_bag(tmp_path / "bag", images)
    info = render_video(bag, tmp_path / "v.mp4", fps=25, progress=False)
    assert info.recorded is images and info.frames == N and info.size == (W, H)
    frames, size = read_back(tmp_path / "v.mp4")
    assert len(frames) == N and size == (W, H)
    ud, vd = int(Y_D[0]), int(Y_D[1])
    for k in (0, N // 2):
        f, u = frames[k], round(_u(k))
        assert near(f[vd - 7, ud], DESIRED, TOL)  # the cross's vertical bar at y_d
        inside = f[vd + 3, u]  # in the feature's ring, off the trail (a row at v = v_d)
        assert near(inside, BLUE if images else OBJECT, TOL), (k, inside)
    if images:  # away from the overlays the recorded image is untouched
        assert near(frames[0][H - 5, 5], BLUE, TOL)


def test_gif_is_scaled_and_at_its_frame_rate(tmp_path: Path) -> None:
    bag = write_bag(tmp_path / "bag", images=True)
    out = tmp_path / "v.gif"
    assert main([str(bag), "-o", str(out), "--fps", "10", "--width", "80"]) == 0
    frames, size = read_back(out)
    assert size == (80, 48)
    assert len(frames) == 20  # t = 0, 0.1, ..., 1.9 of 0..1.96 s
    with imageio.get_reader(out) as reader:
        assert reader.get_meta_data()["duration"] == 100  # ms a frame


def test_bag_without_images_or_camera_info_is_refused(tmp_path: Path, capsys) -> None:
    bag = write_bag(tmp_path / "bag", images=False, camera_info=False)
    assert main([str(bag), "-o", str(tmp_path / "v.mp4")]) == 2
    assert "camera_info" in capsys.readouterr().err
    assert main([str(bag), "-o", str(tmp_path / "v.avi")]) == 2
