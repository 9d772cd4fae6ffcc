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

from vtrack_ros.analysis.bag import BagError, Recording, Series, open_run

COLORS = ("tab:blue", "tab:orange", "tab:green")
PHI_TITLE = r"(c) estimated dynamic parameters $\hat\phi$"
SHOWN_MAX = 8  # parameters drawn at most: those that change most (the paper shows "part")
OUTSIDE = {"loc": "upper left", "bbox_to_anchor": (1.01, 1.0), "fontsize": 9}  # legends


ZERO_RELATIVE = 1e-9  # |φ̂(0)| below this × the largest |φ̂(0)| counts as a zero start


def _starts(phi: np.ndarray) -> np.ndarray:
    """|φ̂(0)| per column (p,), with round-off starts (e.g. 1e-17 after one step) set to 0."""
    first = np.abs(phi[0])
    return np.where(first > ZERO_RELATIVE * np.nanmax(first, initial=0.0), first, 0.0)


def _scales(phi: np.ndarray) -> np.ndarray:
    """Size of each column (p,): |φ̂(0)|, or the largest |φ̂| when φ̂(0) = 0 (or 1)."""
    first = _starts(phi)
    peak = np.nanmax(np.abs(phi), axis=0)
    return np.where(first > 0, first, np.where(peak > 0, peak, 1.0))


def normalised(phi: np.ndarray) -> tuple[np.ndarray, bool]:
    """φ̂ (N, p) divided by |φ̂(0)| per column when magnitudes differ by > 10×; (array, divided).

    A column whose initial value is 0 (or round-off of 0) is divided by its largest magnitude
    instead (or 1).
    """
    first = _starts(phi)
    nonzero = first[first > 0]
    if len(nonzero) < 2 or nonzero.max() <= 10 * nonzero.min():
        return phi, False
    return phi / _scales(phi), True


def most_changed(phi: np.ndarray, count: int = SHOWN_MAX) -> np.ndarray:
    """Indices of the (at most ``count``) columns of φ̂ (N, p) that change most, relative to
    their size (|φ̂(0)|, or the largest |φ̂| when φ̂(0) = 0); constant columns are left out,
    columns with φ̂(0) ≠ 0 come first (their ratio to the initial guess means something)."""
    first = _starts(phi)
    change = np.nanmax(np.abs(phi - phi[0]), axis=0) / _scales(phi)
    moving = np.flatnonzero(change > 1e-9)
    order = np.lexsort((-change[moving], first[moving] == 0))
    return np.sort(moving[order][:count])


def gapped(t: np.ndarray, v: np.ndarray, factor: float = 5.0) -> tuple[np.ndarray, np.ndarray]:
    """``t`` (N,), ``v`` (N, k) with a NaN row in every gap longer than ``factor`` × the median
    step, so that lines are not drawn across periods without data (target lost, hold)."""
    if len(t) < 3:
        return t, v
    dt = np.diff(t)
    gaps = np.flatnonzero(dt > factor * np.median(dt))
    if len(gaps) == 0:
        return t, v
    t = np.insert(t.astype(float), gaps + 1, t[gaps] + 0.5 * dt[gaps])
    v = np.insert(v.astype(float), gaps + 1, np.nan, axis=0)
    return t, v


def _missing(ax: Axes, what: str) -> None:
    ax.text(0.5, 0.5, f"no {what} in this bag", ha="center", va="center", transform=ax.transAxes)


def _errors(ax: Axes, err: Series | None, settle: float) -> None:
    ax.set_ylabel("image error [px]")
    ax.set_title("(a) image errors", loc="left")
    if err is None:
        _missing(ax, "image error")
        return
    t, v = gapped(err.t, err.v)
    for i, name in enumerate(("u", "v")):
        ax.plot(t, v[:, i], color=COLORS[i], lw=1.2, label=f"$\\Delta {name}$")
    ax.axhline(0.0, color="0.6", lw=0.6)
    ax.legend(**OUTSIDE)
    late = t >= settle
    if np.isfinite(v[late]).sum() > 2 and settle > t[0]:
        inset = ax.inset_axes((0.45, 0.12, 0.38, 0.5))
        for i in range(2):
            inset.plot(t[late], v[late, i], color=COLORS[i], lw=0.9)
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
    t, v = gapped(est.t, est.v) if est is not None else (None, None)
    for i, axis in enumerate("xyz"):
        if v is not None:
            ax.plot(t, v[:, i], color=COLORS[i], lw=1.2, label=f"$\\hat{{x}}_{axis}$")
        if truth is not None:
            ax.plot(
                truth.t, truth.v[:, i], color=COLORS[i], lw=1.0, ls="--", label=f"${axis}$ true"
            )
    ax.legend(**OUTSIDE)


def _parameters(ax: Axes, phi: Series | None) -> None:
    ax.set_title(PHI_TITLE, loc="left")
    if phi is None or phi.v.shape[1] == 0:
        ax.set_ylabel(r"$\hat\phi$")
        _missing(ax, "φ̂")
        return
    p = phi.v.shape[1]
    shown = most_changed(phi.v)
    if len(shown) == 0:  # nothing adapts: show them all, flat
        shown = np.arange(min(p, SHOWN_MAX))
    values, divided = normalised(phi.v[:, shown])
    ax.set_ylabel(r"$\hat\phi_k\,/\,|\hat\phi_k(0)|$" if divided else r"$\hat\phi_k$ [SI units]")
    cmap = matplotlib.colormaps["tab10" if len(shown) <= 10 else "tab20"]
    for i, k in enumerate(shown):
        label = f"$\\hat\\phi_{{{k + 1}}}$"
        ax.plot(phi.t, values[:, i], color=cmap(i % cmap.N), lw=1.0, label=label)
    ax.legend(**OUTSIDE)
    if len(shown) < p:
        what = "that change most" if len(shown) == SHOWN_MAX else "that change"
        ax.set_title(f"{PHI_TITLE}: the {len(shown)} of {p} {what}", loc="left")


def figure(rec: Recording, settle: float | None = None, title: str | None = None) -> Figure:
    """The three-panel figure of a recording."""
    err = rec.get("image_error")
    settle = rec.default_settle() if settle is None else settle
    fig = Figure(figsize=(9.5, 10), layout="constrained")  # no pyplot: Agg, no global state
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
    parser.add_argument(
        "bag", type=Path, help="rosbag2 bag directory (or vtrack simulate --out DIR)"
    )
    parser.add_argument(
        "-o",
        "--output",
        type=Path,
        help="image file (default: figure.png next to the bag, or in the simulation dir)",
    )
    parser.add_argument(
        "--settle", type=float, help="start of the zoom [s] (default: half the run)"
    )
    parser.add_argument("--title", help="figure title")
    args = parser.parse_args(argv)
    try:
        rec = open_run(args.bag)
    except BagError as exc:
        print(f"vtrack plot: {exc}", file=sys.stderr)
        return 2
    is_bag = (rec.path / "metadata.yaml").exists()
    out = args.output or (rec.path.resolve().parent if is_bag else rec.path) / "figure.png"
    figure(rec, args.settle, args.title).savefig(out, dpi=130)
    print(out)
    return 0
