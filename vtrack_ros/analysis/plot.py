"""``vtrack plot BAG [-o figure.png]``: a figure in the manner of the paper's Fig. 3.

(a) image errors du, dv [px] over time, with a zoom on t ≥ settle; (b) the estimated object
position x̂ (x, y, z) [m] against the ground truth (dashed) when the bag has it; (c) the
estimated dynamic parameters φ̂, each divided by its initial value when their magnitudes differ
by more than a factor of 10 (the axis label says so).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from vtrack_ros.analysis.bag import BagError, Recording, Series, load
from vtrack_ros.analysis.metrics import default_settle

COLORS = ("tab:blue", "tab:orange", "tab:green")
PHI_TITLE = r"(c) estimated dynamic parameters $\hat\phi$"
LEGEND_MAX = 12  # more parameters than this: no legend, the count goes into the title


def normalised(phi: np.ndarray) -> tuple[np.ndarray, bool]:
    """φ̂ (N, p) divided by |φ̂(0)| per column when magnitudes differ by > 10×; (array, divided).

    A column whose initial value is 0 is divided by its largest magnitude instead (or 1).
    """
    first = np.abs(phi[0])
    nonzero = first[first > 0]
    if len(nonzero) < 2 or nonzero.max() <= 10 * nonzero.min():
        return phi, False
    peak = np.nanmax(np.abs(phi), axis=0)
    scale = np.where(first > 0, first, np.where(peak > 0, peak, 1.0))
    return phi / scale, True


def _missing(ax: Axes, what: str) -> None:
    ax.text(0.5, 0.5, f"no {what} in this bag", ha="center", va="center", transform=ax.transAxes)


def _errors(ax: Axes, err: Series | None, settle: float) -> None:
    ax.set_ylabel("image error [px]")
    ax.set_title("(a) image errors", loc="left")
    if err is None:
        _missing(ax, "image error")
        return
    for i, name in enumerate(("u", "v")):
        ax.plot(err.t, err.v[:, i], color=COLORS[i], lw=1.2, label=f"$\\Delta {name}$")
    ax.axhline(0.0, color="0.6", lw=0.6)
    ax.legend(loc="upper right")
    late = err.t >= settle
    if late.sum() > 1 and settle > err.t[0]:
        inset = ax.inset_axes((0.45, 0.12, 0.38, 0.5))
        for i in range(2):
            inset.plot(err.t[late], err.v[late, i], color=COLORS[i], lw=0.9)
        inset.set_title(f"zoom: t ≥ {settle:.3g} s [px]", fontsize=8)
        inset.tick_params(labelsize=7)
        inset.grid(alpha=0.3)


def _object(ax: Axes, est: Series | None, truth: Series | None) -> None:
    ax.set_ylabel("object position [m]")
    ax.set_title(
        r"(b) estimated object position $\hat{x}$ (solid), ground truth (dashed)", loc="left"
    )
    if est is None and truth is None:
        _missing(ax, "object estimate")
        return
    for i, axis in enumerate("xyz"):
        if est is not None:
            ax.plot(est.t, est.v[:, i], color=COLORS[i], lw=1.2, label=f"$\\hat{{x}}_{axis}$")
        if truth is not None:
            ax.plot(
                truth.t, truth.v[:, i], color=COLORS[i], lw=1.0, ls="--", label=f"${axis}$ true"
            )
    ax.legend(loc="upper right", ncol=3, fontsize=8)  # one column per axis


def _parameters(ax: Axes, phi: Series | None) -> None:
    ax.set_title(PHI_TITLE, loc="left")
    if phi is None or phi.v.shape[1] == 0:
        ax.set_ylabel(r"$\hat\phi$")
        _missing(ax, "φ̂")
        return
    values, divided = normalised(phi.v)
    ax.set_ylabel(r"$\hat\phi_k\,/\,|\hat\phi_k(0)|$" if divided else r"$\hat\phi_k$ [SI units]")
    p = values.shape[1]
    cmap = matplotlib.colormaps["tab10" if p <= 10 else "tab20"]
    for k in range(p):
        ax.plot(
            phi.t, values[:, k], color=cmap(k % cmap.N), lw=1.0, label=f"$\\hat\\phi_{{{k + 1}}}$"
        )
    if p <= LEGEND_MAX:
        ax.legend(loc="best", ncol=min(p, 6), fontsize=8)
    else:
        ax.set_title(f"{PHI_TITLE} ({p} parameters)", loc="left")


def figure(rec: Recording, settle: float | None = None, title: str | None = None) -> Figure:
    """The three-panel figure of a recording."""
    err = rec.get("image_error")
    if settle is None:
        settle = default_settle(err.t) if err is not None else 0.0
    fig = Figure(figsize=(8.5, 10), layout="constrained")  # no pyplot: Agg, no global state
    axes = fig.subplots(3, 1, sharex=True)
    _errors(axes[0], err, settle)
    _object(axes[1], rec.get("object_estimate"), rec.get("ground_truth"))
    _parameters(axes[2], rec.get("phi_hat"))
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(title or f"vtrack run: {rec.path.parent.name}/{rec.path.name}")
    return fig


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="vtrack plot", description=__doc__.splitlines()[0])
    parser.add_argument("bag", type=Path, help="rosbag2 bag directory")
    parser.add_argument(
        "-o", "--output", type=Path, help="image file (default: figure.png next to the bag)"
    )
    parser.add_argument(
        "--settle", type=float, help="start of the zoom [s] (default: half the run)"
    )
    parser.add_argument("--title", help="figure title")
    args = parser.parse_args(argv)
    out = args.output or args.bag.resolve().parent / "figure.png"
    try:
        rec = load(args.bag)
    except BagError as exc:
        print(f"vtrack plot: {exc}", file=sys.stderr)
        return 2
    figure(rec, args.settle, args.title).savefig(out, dpi=130)
    print(out)
    return 0
