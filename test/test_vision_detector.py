"""The ROS-free detector on rendered frames with exact sub-pixel truth."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from vtrack_ros.vision import blobs, synthetic
from vtrack_ros.vision.detector import Detection, Detector, DetectorConfig, Window
from vtrack_ros.vision.image import ImageError, bayer, from_buffer, mosaic_origin, to_grey, to_rgb
from vtrack_ros.vision.tracking import Predictor

H, W = 400, 640  # the camera's default resolution
DIAMETERS = (6, 8, 12, 20, 40, 60)
COLOUR = Detector(DetectorConfig())


def rms(errors: list[tuple[float, float]]) -> float:
    e = np.asarray(errors)
    return float(np.sqrt((e**2).sum(axis=1).mean()))


def positions(n: int, margin: float, seed: int) -> np.ndarray:
    """(n, 2) random sub-pixel (u, v) at least ``margin`` px inside the image."""
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(margin, W - margin, n), rng.uniform(margin, H - margin, n)])


def grey_frame(u: float, v: float, d: float, level: float, sigma: float, seed: int) -> np.ndarray:
    """(H, W) uint8: a disc of grey ``level`` on the texture squeezed to grey 90-160."""
    rng = np.random.default_rng(seed)
    bg = 0.45 * synthetic.texture(H, W, rng).mean(axis=-1, keepdims=True) + 70
    return synthetic.finish(synthetic.draw_disc(bg, u, v, d / 2, (level,)), sigma, rng)[..., 0]


@pytest.mark.parametrize("sigma, goal", [(0.0, 0.2), (5.0, 0.5)])
@pytest.mark.parametrize("diameter", DIAMETERS)
def test_colour_blob_accuracy(diameter: float, sigma: float, goal: float) -> None:
    errors = []
    for k, (u, v) in enumerate(positions(8, diameter, seed=diameter)):
        found = COLOUR.detect(synthetic.red_frame(H, W, u, v, diameter / 2, sigma, k), "rgb8")
        assert found is not None
        assert not found.truncated and found.quality > 0.8
        assert found.radius == pytest.approx(diameter / 2, rel=0.1)
        errors.append((found.u - u, found.v - v))
    assert rms(errors) <= goal


@pytest.mark.parametrize("method, level, threshold", [("bright", 245.0, 200), ("dark", 15.0, 60)])
@pytest.mark.parametrize("diameter", (6, 20, 60))
def test_bright_and_dark_blobs(method: str, level: float, threshold: int, diameter: float) -> None:
    detector = Detector(DetectorConfig(method=method, threshold=threshold))
    for sigma, goal in ((0.0, 0.2), (5.0, 0.5)):
        errors = []
        for k, (u, v) in enumerate(positions(6, diameter, seed=3)):
            found = detector.detect(grey_frame(u, v, diameter, level, sigma, k), "mono8")
            assert found is not None
            errors.append((found.u - u, found.v - v))
        assert rms(errors) <= goal


def test_shaded_sphere_found_with_default_range() -> None:
    """The bridge's red sphere is lit from one side: shading must neither lose nor pull it."""
    light = (-0.5, -0.5, -math.sqrt(0.5))
    for d in (12, 30, 60):
        for k, (u, v) in enumerate(positions(4, d, seed=d)):
            frame = synthetic.red_frame(H, W, u, v, d / 2, 5.0, k, light=light)
            found = COLOUR.detect(frame, "rgb8")
            assert found is not None
            assert math.hypot(found.u - u, found.v - v) < 0.3


@pytest.mark.parametrize("diameter", (8, 20, 60))
@pytest.mark.parametrize("side", ("left", "right", "top", "bottom"))
def test_partly_outside_the_border(side: str, diameter: float) -> None:
    """Half the disc outside: the fitted disc centre is reported, not the visible centroid."""
    r = diameter / 2
    u, v = {
        "left": (-0.5, 201.3),
        "right": (W - 0.5, 177.6),
        "top": (301.7, -0.5),
        "bottom": (333.2, H - 0.5),
    }[side]
    for sigma in (0.0, 5.0):
        found = COLOUR.detect(synthetic.red_frame(H, W, u, v, r, sigma, seed=1), "rgb8")
        assert found is not None and found.truncated
        assert math.hypot(found.u - u, found.v - v) < 0.3
        assert found.radius == pytest.approx(r, rel=0.05)
        assert found.quality == pytest.approx(0.5, abs=0.05)  # the visible fraction


def test_mostly_outside_still_points_outside() -> None:
    u, v, r = -5.0, 150.2, 15.0  # a third of the diameter visible
    found = COLOUR.detect(synthetic.red_frame(H, W, u, v, r, seed=2), "rgb8")
    assert found is not None and found.truncated and found.u < 0
    assert abs(found.u - u) < 0.5 and abs(found.v - v) < 0.2


def test_corner_cut_is_flagged() -> None:
    found = COLOUR.detect(synthetic.red_frame(H, W, 2.0, 3.0, 10.0, seed=3), "rgb8")
    assert found is not None and found.truncated and found.quality == 0.0


def two_targets(seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    image = synthetic.texture(H, W, rng)
    image = synthetic.draw_disc(image, 150.3, 120.8, 12.0, synthetic.RED)
    image = synthetic.draw_disc(image, 470.6, 300.1, 7.0, synthetic.RED)
    return synthetic.finish(image, 5.0, rng)


def test_two_candidates_largest_without_prediction() -> None:
    found = COLOUR.detect(two_targets(), "rgb8")
    assert found is not None and found.candidates == 2
    assert math.hypot(found.u - 150.3, found.v - 120.8) < 0.2


def test_two_candidates_nearest_to_prediction() -> None:
    frame = two_targets()
    inside = COLOUR.detect(frame, "rgb8", Window(465.0, 305.0, 30.0))
    assert inside is not None and inside.windowed and inside.candidates == 1
    assert math.hypot(inside.u - 470.6, inside.v - 300.1) < 0.2
    # a prediction near the small one whose window holds neither: full image, nearest wins
    outside = COLOUR.detect(frame, "rgb8", Window(420.0, 250.0, 10.0))
    assert outside is not None and not outside.windowed and outside.candidates == 2
    assert math.hypot(outside.u - 470.6, outside.v - 300.1) < 0.2


def test_window_cutting_the_blob_falls_back_to_full_image() -> None:
    frame = synthetic.red_frame(H, W, 320.4, 200.2, 20.0, 5.0, seed=4)
    full = COLOUR.detect(frame, "rgb8")
    cut = COLOUR.detect(frame, "rgb8", Window(345.0, 200.0, 12.0))
    assert full is not None and cut is not None and not cut.windowed
    assert (cut.u, cut.v) == (full.u, full.v)
    inside = COLOUR.detect(frame, "rgb8", Window(323.0, 198.0, 40.0))
    assert inside is not None and inside.windowed
    assert inside.u == pytest.approx(full.u, abs=1e-9) and inside.v == pytest.approx(full.v)


def test_no_target_is_an_answer() -> None:
    rng = np.random.default_rng(5)
    empty = synthetic.finish(synthetic.texture(H, W, rng), 5.0, rng)
    assert COLOUR.detect(empty, "rgb8") is None
    assert COLOUR.detect(empty, "rgb8", Window(300.0, 200.0, 30.0)) is None
    # a red bar is not round, a red speck is too small
    bar = synthetic.texture(H, W, rng)
    bar[100:106, 200:300] = synthetic.RED
    speck = synthetic.draw_disc(synthetic.texture(H, W, rng), 400.0, 300.0, 1.2, synthetic.RED)
    for image in (bar, speck):
        assert COLOUR.detect(synthetic.finish(image, 0.0, rng), "rgb8") is None
    grey = Detector(DetectorConfig(method="bright", threshold=200))
    assert grey.detect(grey_frame(300.0, 200.0, 20.0, 140.0, 5.0, 6), "mono8") is None


@pytest.mark.parametrize("encoding", ["bgr8", "rgba8", "bgra8"])
def test_colour_encodings_agree(encoding: str) -> None:
    rgb = synthetic.red_frame(H, W, 210.3, 99.9, 9.0, 5.0, seed=7)
    converted = {
        "bgr8": cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR),
        "rgba8": cv2.cvtColor(rgb, cv2.COLOR_RGB2RGBA),
        "bgra8": cv2.cvtColor(rgb, cv2.COLOR_RGB2BGRA),
    }[encoding]
    assert np.array_equal(to_rgb(converted, encoding), rgb)
    reference, found = COLOUR.detect(rgb, "rgb8"), COLOUR.detect(converted, encoding)
    assert found is not None and reference is not None
    assert (found.u, found.v) == (reference.u, reference.v)


def test_mono16_big_and_little_endian() -> None:
    mono = grey_frame(111.1, 222.2, 16.0, 245.0, 0.0, seed=8)
    wide = mono.astype(np.uint16) * 257  # full 16-bit range
    detector = Detector(DetectorConfig(method="bright", threshold=200))
    reference = detector.detect(mono, "mono8")
    for order, big in (("<u2", False), (">u2", True)):
        raw = wide.astype(order).tobytes()
        pixels = from_buffer("mono16", H, W, 2 * W, raw, big)
        assert np.array_equal(to_grey(pixels, "mono16"), mono)
        found = detector.detect(pixels, "mono16")
        assert found is not None and reference is not None
        assert (found.u, found.v) == (reference.u, reference.v)


def test_from_buffer_with_padded_rows() -> None:
    rgb = synthetic.red_frame(H, W, 50.5, 60.5, 5.0, seed=9)
    step = W * 3 + 64
    padded = np.zeros((H, step), np.uint8)
    padded[:, : W * 3] = rgb.reshape(H, -1)
    pixels = from_buffer("rgb8", H, W, step, padded.tobytes())
    assert np.array_equal(pixels, rgb)


@pytest.mark.parametrize(
    "encoding, height, width, step, size, words",
    [
        ("yuv422", 4, 4, 8, 32, "unsupported encoding"),
        ("bayer_rggb16", 4, 4, 8, 32, "unsupported encoding"),
        ("rgb8", 4, 4, 12, 47, "step x height"),
        ("rgb8", 4, 4, 12, 0, "step x height"),
        ("rgb8", 4, 4, 11, 44, "does not fit"),
        ("mono16", 4, 4, 7, 28, "does not fit"),
        ("mono8", 0, 4, 4, 0, "empty"),
    ],
)
def test_bad_buffers_are_rejected(encoding, height, width, step, size, words) -> None:
    with pytest.raises(ImageError, match=words):
        from_buffer(encoding, height, width, step, bytes(size))


def test_colour_method_needs_colour() -> None:
    with pytest.raises(ImageError, match="colour image"):
        COLOUR.detect(np.zeros((H, W), np.uint8), "mono8")


@pytest.mark.parametrize("side, goal", [(20.0, 0.5), (40.0, 0.2), (80.0, 0.2)])
def test_aruco_centre(side: float, goal: float) -> None:
    detector = Detector(DetectorConfig(method="aruco", aruco_id=7))
    errors = []
    for k, (u, v) in enumerate(positions(5, side, seed=int(side))):
        frame = synthetic.marker_frame(H, W, u, v, side, 7, angle=0.2 * k - 0.4, sigma=5.0, seed=k)
        found = detector.detect(frame, "mono8", Window(u + 3, v - 2, side * 2))
        assert found is not None and found.windowed
        errors.append((found.u - u, found.v - v))
    assert rms(errors) <= goal
    other = Detector(DetectorConfig(method="aruco", aruco_id=3))
    assert other.detect(synthetic.marker_frame(H, W, 300.0, 200.0, 40.0, 7), "mono8") is None


def test_circularity_of_shapes() -> None:
    yy, xx = np.mgrid[0:80, 0:80]
    disc = ((xx - 40.3) ** 2 + (yy - 39.6) ** 2 <= 30**2).astype(np.uint8)
    ellipse = (((xx - 40) / 30) ** 2 + ((yy - 40) / 15) ** 2 <= 1).astype(np.uint8)
    square = np.zeros((80, 80), np.uint8)
    square[10:70, 10:70] = 1
    ring = disc & ((xx - 40.3) ** 2 + (yy - 39.6) ** 2 > 20**2)
    assert blobs.circularity(disc) == pytest.approx(1.0, abs=0.02)
    assert blobs.circularity(square) == pytest.approx(0.955, abs=0.02)
    assert blobs.circularity(ellipse) == pytest.approx(0.5, abs=0.03)  # axis ratio
    assert blobs.circularity(ring) < 0.6


@pytest.mark.parametrize("t", [-0.9, -0.5, 0.0, 0.4, 0.95])
def test_truncated_disc_inverts_the_segment_formulas(t: float) -> None:
    radius = 17.0
    area, offset = blobs._segment(t)
    d, r = blobs.truncated_disc(area * radius**2, (t + offset) * radius)
    assert d == pytest.approx(t * radius, abs=1e-6) and r == pytest.approx(radius, rel=1e-6)


def detection(u: float, v: float, radius: float = 5.0) -> Detection:
    return Detection(u, v, math.pi * radius**2, radius, 1.0, 1, False, True)


def test_predictor_constant_velocity_and_reset() -> None:
    p = Predictor(window_scale=3.0, min_window=10.0, max_misses=2)
    assert p.window(0.0) is None
    p.update(0.00, detection(100.0, 50.0))
    first = p.window(0.01)
    assert first == Window(100.0, 50.0, 15.0)
    p.update(0.01, detection(102.0, 49.0))
    w = p.window(0.03)  # two steps ahead at (2, -1) per 10 ms
    assert (w.u, w.v) == pytest.approx((106.0, 47.0))
    assert w.half == pytest.approx(15.0 + math.hypot(4.0, 2.0))
    assert p.window(0.01) is None  # not later than the last detection
    p.update(0.02, None)
    assert p.window(0.03) is not None  # one miss keeps the prediction
    p.update(0.03, None)
    assert p.window(0.04) is None  # max_misses in a row: full image
    p.update(0.05, detection(1.0, 1.0))
    p.update(0.04, detection(2.0, 2.0))  # time went back (bag loop): start again
    assert p.window(0.05) == Window(2.0, 2.0, 15.0)


def test_other_hue_ranges() -> None:
    """A green target with its own HSV range: the chroma direction follows the range's hue."""
    detector = Detector(DetectorConfig(hsv_low=(50, 120, 40), hsv_high=(70, 255, 255)))
    assert blobs.hue_centre(50, 70) == pytest.approx(math.radians(120))
    assert blobs.hue_centre(170, 10) == pytest.approx(0.0, abs=1e-12)
    rng = np.random.default_rng(11)
    image = synthetic.draw_disc(synthetic.texture(H, W, rng), 250.4, 130.7, 7.0, (40, 200, 30))
    image = synthetic.draw_disc(image, 400.0, 300.0, 7.0, synthetic.RED)
    found = detector.detect(synthetic.finish(image, 5.0, rng), "rgb8")
    assert found is not None and found.candidates == 1
    assert math.hypot(found.u - 250.4, found.v - 130.7) < 0.2


def test_degenerate_images_do_not_raise() -> None:
    """Blobs that fill the image or have no contrast: an answer, never an exception."""
    bright = Detector(DetectorConfig(method="bright", min_area=1, min_circularity=0.0))
    white = np.full((13, 10), 255, np.uint8)
    found = bright.detect(white, "mono8")
    assert found is not None and (found.u, found.v) == (4.5, 6.0)
    red = np.zeros((13, 10, 4), np.uint8)
    red[..., 0], red[..., 3] = 220, 255
    assert COLOUR.detect(red, "rgba8") is not None
    for shape in ((1, 1), (2, 3), (1, 40)):
        assert bright.detect(np.zeros(shape, np.uint8), "mono8", Window(0.0, 0.0, 5.0)) is None


@pytest.mark.parametrize("encoding", ["bayer_rggb8", "bayer_bggr8", "bayer_gbrg8", "bayer_grbg8"])
def test_bayer_mosaic_gives_the_rgb8_feature(encoding: str) -> None:
    """A mosaic (a third of rgb8's bytes) finds the target as rgb8 does, a little less exact.

    Measured (8 frames per diameter 6-60 px, noise 0 and 5, rggb and grbg): RMS error
    rgb8 <= 0.03 px, mosaic <= 0.12 px; mosaic - rgb8 at most 0.20 px. Every second frame
    uses a window at odd coordinates, which the detector moves to the mosaic's even grid.
    """
    rng = np.random.default_rng(11)
    errors, gaps = [], []
    for k, diameter in enumerate((6, 12, 20, 40, 6, 12, 20, 40)):
        u, v = rng.uniform(diameter, W - diameter), rng.uniform(diameter, H - diameter)
        rgb = synthetic.red_frame(H, W, u, v, diameter / 2, 5.0 * (k % 2), k)
        window = Window(u + 0.7, v - 0.4, 24.0 + diameter) if k % 2 else None
        reference = COLOUR.detect(rgb, "rgb8")
        found = COLOUR.detect(bayer(rgb, encoding), encoding, window)
        assert found is not None and reference is not None
        assert found.windowed == (window is not None)
        errors.append((found.u - u, found.v - v))
        gaps.append(math.hypot(found.u - reference.u, found.v - reference.v))
    assert rms(errors) <= 0.25
    assert max(gaps) <= 0.4


def test_bayer_demosaics_each_colour_order() -> None:
    rgb = np.zeros((6, 8, 3), np.uint8)
    rgb[...] = (200, 50, 10)
    for encoding in ("bayer_rggb8", "bayer_bggr8", "bayer_gbrg8", "bayer_grbg8"):
        mosaic = bayer(rgb, encoding)
        assert mosaic.shape == (6, 8)
        assert to_rgb(mosaic, encoding)[2:4, 2:6].tolist() == rgb[2:4, 2:6].tolist()
        assert to_rgb(mosaic[1:, 1:], encoding)[2, 2].tolist() != [200, 50, 10]  # odd crop
        assert mosaic_origin(encoding, 5, 3) == (4, 2)
    assert mosaic_origin("rgb8", 5, 3) == (5, 3)


def test_refine_median_is_numpys():
    """refine's one-partition median is np.median's, bit for bit, odd and even."""
    rng = np.random.default_rng(4)
    for n in (1, 2, 3, 10, 11, 500, 501):
        a = rng.normal(size=n).astype(np.float32)
        assert blobs._median(a) == float(np.median(a))
