"""``vtrack plot BAG [-o figure.png]``: a figure in the manner of the paper's Fig. 3.

(a) image errors du, dv [px] over time, with a zoom on t ≥ settle; (b) the estimated object
position x̂ (x, y, z) [m] against the ground truth (dashed) when the bag has it; (c) the
estimated dynamic parameters φ̂ in their units, grouped by kind as the paper's Fig. 3(c) shows
them: masses [kg], first moments [kg m], inertias and armature [kg m²], friction (viscous
[N m s/rad], Coulomb [N m]); the few of each kind that change most. A φ̂ whose length is not
the controller's layout (13 per joint) is drawn as it is, in one axis.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure, SubFigure

from vtrack_ros.analysis.bag import BagError, Recording, Series, open_run
from vtrack_ros.core.adaptation import parameter_scales
from vtrack_ros.core.robot import INERTIA_NAMES

COLORS = ("tab:blue", "tab:orange", "tab:green")
PHI_TITLE = r"(c) estimated dynamic parameters $\hat\phi$"
SHOWN_MAX = 8  # parameters drawn at most: those that change most (the paper shows "part")
SHOWN_PER_KIND = 4  # the same in each axis of a kind
# φ̂'s kinds, in RobotModel.phi_names' layout: 10 per body (m, m c, I), then per joint
# armature, viscous and Coulomb friction
KINDS = (
    ("masses [kg]", ("m",)),
    ("first moments m c [kg m]", ("mcx", "mcy", "mcz")),
    ("inertias, armature [kg m²]", ("Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz", "armature")),
    ("friction: viscous [N m s/rad], Coulomb [N m]", ("friction", "coulomb")),
)
# (symbol, subscript) of each kind in the legends
SYMBOLS = {"m": ("m", ""), "mcx": ("mc", "x"), "mcy": ("mc", "y"), "mcz": ("mc", "z"),
           "armature": ("I", "a"), "friction": ("f", "v"), "coulomb": ("f", "c")}  # fmt: skip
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


def phi_layout(p: int) -> list[str] | None:
    """Names "joint.kind" (p,) of φ̂'s entries in the controller's layout (joints numbered from
    1), or None when p is not 13 per joint."""
    if p == 0 or p % 13:
        return None
    joints = [str(j + 1) for j in range(p // 13)]
    names = [f"{j}.{k}" for j in joints for k in INERTIA_NAMES]
    return names + [f"{j}.{k}" for k in ("armature", "friction", "coulomb") for j in joints]


def _symbol(name: str) -> str:
    """Legend label of "joint.kind", e.g. the joint-2 body's Ixy: $\\hat I_{xy,2}$."""
    joint, kind = name.split(".")
    symbol, sub = SYMBOLS.get(kind, ("I", kind[1:]))
    return f"$\\hat{{{symbol}}}_{{{sub + ',' if sub else ''}{joint}}}$"


def kind_groups(phi: np.ndarray) -> list[tuple[str, np.ndarray, list[str]]] | None:
    """Per kind of :data:`KINDS`: (axis label, the indices of φ̂ (N, p) shown, their labels):
    the at most SHOWN_PER_KIND that change most relative to the controller's scale of each
    parameter (:func:`~vtrack_ros.core.adaptation.parameter_scales`); None for another layout."""
    names = phi_layout(phi.shape[1])
    if names is None:
        return None
    scales = parameter_scales(names, _starts(phi))
    change = np.nanmax(np.abs(phi - phi[0]), axis=0) / scales
    groups = []
    for label, kinds in KINDS:
        members = np.array([i for i, n in enumerate(names) if n.split(".")[1] in kinds])
        moving = members[change[members] > 1e-9]
        shown = moving[np.argsort(-change[moving])][:SHOWN_PER_KIND]
        if len(shown) == 0:  # nothing of this kind adapts: its first few, flat
            shown = members[:SHOWN_PER_KIND]
        shown = np.sort(shown)
        groups.append((label, shown, [_symbol(names[i]) for i in shown]))
    return groups


def _kind_axes(
    sub: SubFigure, sharex: Axes, phi: Series, groups: list[tuple[str, np.ndarray, list[str]]]
) -> list[Axes]:
    """Panel (c), one axis per kind of parameter (``groups`` of :func:`kind_groups`), in
    physical units."""
    axes = sub.subplots(2, 2, sharex=sharex, squeeze=False).ravel()
    for ax, (label, shown, symbols) in zip(axes, groups, strict=True):
        cmap = matplotlib.colormaps["tab10"]
        for i, (k, symbol) in enumerate(zip(shown, symbols, strict=True)):
            ax.plot(phi.t, phi.v[:, k], color=cmap(i), lw=1.0, label=symbol)
        ax.set_title(label, loc="left", fontsize=9)
        ax.legend(fontsize=7, loc="best", ncol=2)
    return list(axes)


def _parameters(ax: Axes, phi: Series | None) -> None:
    """Panel (c) in one axis: φ̂ of an unknown layout as it is (or the lack of it)."""
    ax.set_title(PHI_TITLE, loc="left")
    if phi is None or phi.v.shape[1] == 0:
        ax.set_ylabel(r"$\hat\phi$")
        _missing(ax, "φ̂")
        return
    p = phi.v.shape[1]
    shown = most_changed(phi.v)
    if len(shown) == 0:  # nothing adapts: show them all, flat
        shown = np.arange(min(p, SHOWN_MAX))
    ax.set_ylabel(r"$\hat\phi_k$ [SI units]")
    cmap = matplotlib.colormaps["tab10" if len(shown) <= 10 else "tab20"]
    for i, k in enumerate(shown):
        label = f"$\\hat\\phi_{{{k + 1}}}$"
        ax.plot(phi.t, phi.v[:, k], color=cmap(i % cmap.N), lw=1.0, label=label)
    ax.legend(**OUTSIDE)
    if len(shown) < p:
        what = "that change most" if len(shown) == SHOWN_MAX else "that change"
        ax.set_title(f"{PHI_TITLE}: the {len(shown)} of {p} {what}", loc="left")


def figure(rec: Recording, settle: float | None = None, title: str | None = None) -> Figure:
    """The three-panel figure of a recording."""
    err = rec.get("image_error")
    settle = rec.default_settle() if settle is None else settle
    fig = Figure(figsize=(9.5, 12), layout="constrained")  # no pyplot: Agg, no global state
    top, bottom = fig.subfigures(2, 1, height_ratios=(2.0, 1.7))
    a, b = top.subplots(2, 1, sharex=True)
    _errors(a, err, settle)
    _object(b, rec.get("object_estimate"), rec.get("ground_truth"))
    phi = rec.get("phi_hat")
    groups = None if phi is None else kind_groups(phi.v)
    if phi is not None and groups is not None:
        bottom.suptitle(f"{PHI_TITLE}, by kind", x=0.01, ha="left", fontsize="large")
        axes = [a, b, *_kind_axes(bottom, a, phi, groups)]
        for ax in axes[-2:]:
            ax.set_xlabel("time [s]")
    else:
        c = bottom.subplots(1, 1, sharex=a)
        _parameters(c, phi)
        c.set_xlabel("time [s]")
        axes = [a, b, c]
    for ax in axes:
        ax.grid(alpha=0.3)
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
