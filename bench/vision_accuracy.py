"""Accuracy of the detector on rendered 640x400 frames with exact sub-pixel truth.

    .venv/bin/python bench/vision_accuracy.py [--frames 40]

Tables: RMS error [px] by target diameter and noise (flat red disc, shaded red sphere,
bright blob), the bias of a disc cut by the image border by visible fraction of its diameter,
and ArUco centres by marker side. Goals: <= 0.2 px RMS noise-free, <= 0.5 px with
noise sigma = 5 grey levels, for 6-60 px diameters.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from vtrack_ros.vision import synthetic
from vtrack_ros.vision.detector import Detector, DetectorConfig

H, W = 400, 640
LIGHT = (-0.5, -0.5, -math.sqrt(0.5))


def errors(render, detect, truths) -> tuple[np.ndarray, int]:
    """(n, 2) errors (u, v) of the frames where the target was found, and the misses."""
    out, misses = [], 0
    for k, (u, v) in enumerate(truths):
        found = detect(render(u, v, k))
        if found is None:
            misses += 1
        else:
            out.append((found.u - u, found.v - v))
    return np.asarray(out).reshape(-1, 2), misses


def rms(e: np.ndarray) -> str:
    return f"{math.sqrt((e**2).sum(axis=1).mean()):.3f}" if len(e) else "-"


def table(header: tuple[str, ...], rows: list[tuple[str, ...]]) -> str:
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]
    fmt = "  ".join(f"{{:>{w}}}" for w in widths)
    line = "  ".join("-" * w for w in widths)
    return "\n".join([fmt.format(*header), line, *(fmt.format(*r) for r in rows)])


def grey(u: float, v: float, k: int, d: float, sigma: float) -> np.ndarray:
    rng = np.random.default_rng(k)
    bg = 0.45 * synthetic.texture(H, W, rng).mean(axis=-1, keepdims=True) + 70
    return synthetic.finish(synthetic.draw_disc(bg, u, v, d / 2, (245.0,)), sigma, rng)[..., 0]


def blob_rows(frames: int) -> list[tuple[str, ...]]:
    colour = Detector(DetectorConfig())
    bright = Detector(DetectorConfig(method="bright", threshold=200))

    def red(u, v, k, d, sigma):
        return synthetic.red_frame(H, W, u, v, d / 2, sigma, k)

    def shaded(u, v, k, d, sigma):
        return synthetic.red_frame(H, W, u, v, d / 2, sigma, k, LIGHT)

    cases = ((red, colour, "rgb8"), (shaded, colour, "rgb8"), (grey, bright, "mono8"))
    rows = []
    for d in (6, 8, 12, 20, 40, 60):
        rng = np.random.default_rng(d)
        truths = np.column_stack([rng.uniform(d, W - d, frames), rng.uniform(d, H - d, frames)])
        row = [f"{d}"]
        for sigma in (0.0, 5.0):
            for draw, det, enc in cases:
                e, misses = errors(
                    lambda u, v, k, draw=draw, s=sigma, d=d: draw(u, v, k, d, s),
                    lambda img, det=det, enc=enc: det.detect(img, enc),
                    truths,
                )
                row.append(rms(e) + (f" ({misses} lost)" if misses else ""))
        rows.append(tuple(row))
    return rows


def border_rows(frames: int) -> list[tuple[str, ...]]:
    """A disc cut by the left border: bias along u (inward +) and RMS, noise sigma = 5."""
    colour = Detector(DetectorConfig())
    rows = []
    for d in (6, 12, 20, 40, 60):
        row = [f"{d}"]
        for visible in (0.9, 0.7, 0.5, 0.3, 0.1):
            r = d / 2
            rng = np.random.default_rng(d)
            u = -0.5 + (2 * visible - 1) * r
            truths = [(u, v) for v in rng.uniform(d, H - d, frames)]
            e, misses = errors(
                lambda u, v, k, r=r: synthetic.red_frame(H, W, u, v, r, 5.0, k),
                lambda img: colour.detect(img, "rgb8"),
                truths,
            )
            cell = f"{e[:, 0].mean():+.3f} / {rms(e)}" if len(e) else "-"
            row.append(cell + (f" ({misses} lost)" if misses else ""))
        rows.append(tuple(row))
    return rows


def aruco_rows(frames: int) -> list[tuple[str, ...]]:
    det = Detector(DetectorConfig(method="aruco"))
    rows = []
    for side in (20, 30, 40, 80):
        rng = np.random.default_rng(side)
        truths = np.column_stack(
            [rng.uniform(side, W - side, frames), rng.uniform(side, H - side, frames)]
        )
        row = [f"{side}"]
        for sigma in (0.0, 5.0):
            e, misses = errors(
                lambda u, v, k, s=sigma, side=side: synthetic.marker_frame(
                    H, W, u, v, side, angle=0.1 * (k % 9) - 0.4, sigma=s, seed=k
                ),
                lambda img: det.detect(img, "mono8"),
                truths,
            )
            row.append(rms(e) + (f" ({misses} lost)" if misses else ""))
        rows.append(tuple(row))
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=40, help="frames per cell")
    n = parser.parse_args(argv).frames
    print(f"RMS error [px], {n} random sub-pixel positions per cell, textured background")
    head = ("diam px", "red", "red shaded", "bright", "red s=5", "shaded s=5", "bright s=5")
    print(table(head, blob_rows(n)))
    print("\ndisc cut by the image border, noise s=5: bias of u (+ = into the image) / RMS [px]")
    print("visible = fraction of the diameter inside the image; the fitted centre is reported")
    head = ("diam px", "0.9", "0.7", "0.5", "0.3", "0.1")
    print(table(head, border_rows(max(n // 2, 5))))
    print("\nArUco centre (DICT_4X4_50, rotated up to 0.4 rad): RMS [px]")
    print(table(("side px", "s=0", "s=5"), aruco_rows(max(n // 2, 5))))
    return 0


if __name__ == "__main__":
    sys.exit(main())
