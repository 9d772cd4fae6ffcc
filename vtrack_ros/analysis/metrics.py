"""Tracking metrics from plain arrays, the same for bags and for the ROS-free simulator.

Inputs: ``t`` (N,) [s], ``dy`` (N, 2) image error (du, dv) [px], ``tau`` (M, n) joint torques
[N m] (any M; a bag's torque samples need not line up with its image errors).
The image error magnitude is ``|dy|`` = sqrt(du² + dv²) per sample.

- ``image_error_rms_px``, ``image_error_max_px``: RMS and max of |dy| over t ≥ settle.
- ``settle_time_s``: the first sample time after which |dy| stays below ``threshold_px``
  (default 5 px) to the end of the run; ``None`` if the last sample is not below it.
- ``torque_peak_nm``: max |τ| over the whole run and all joints.
- ``lost``: the spans in which the target was not tracked, each ``start_s``, ``length_s`` and
  ``cause``: |dy| beyond ``bound_px`` (default 300 px, about where the target leaves a 640 px
  wide image) or no image error for longer than ``gap_s`` (default 0.2 s: the controller's
  default ``feature_timeout``). Losing the target and finding it again is such an event, not
  a divergence.
- ``diverged``: not tracking at the end (the mean |dy| over the last ``end_fraction`` of the
  samples, default 10 %, above ``end_px``, default 50 px) or any non-finite |dy| or τ; also
  when there are no samples.
"""

from __future__ import annotations

from typing import Any

import numpy as np

SETTLE_THRESHOLD_PX = 5.0
LOST_BOUND_PX = 300.0
LOST_GAP_S = 0.2
DIVERGE_END_PX = 50.0
END_FRACTION = 0.1


def error_norm(dy: np.ndarray) -> np.ndarray:
    """|dy| (N,) [px] of image errors ``dy`` (N, 2)."""
    return np.linalg.norm(np.asarray(dy, dtype=float), axis=1)


def default_settle(t: np.ndarray) -> float:
    """Start of the second half of the run, when no settle time is given."""
    t = np.asarray(t, dtype=float)
    return float(t[0] + 0.5 * (t[-1] - t[0])) if len(t) else 0.0


def _after(t: np.ndarray, dy: np.ndarray, settle: float) -> np.ndarray:
    e = error_norm(dy)
    return e[np.asarray(t) >= settle]


def image_error_rms_px(t: np.ndarray, dy: np.ndarray, settle: float) -> float:
    """RMS of |dy| over t ≥ settle [px]; NaN without samples there."""
    e = _after(t, dy, settle)
    return float(np.sqrt(np.mean(e**2))) if len(e) else float("nan")


def image_error_max_px(t: np.ndarray, dy: np.ndarray, settle: float) -> float:
    """Max of |dy| over t ≥ settle [px]; NaN without samples there."""
    e = _after(t, dy, settle)
    return float(np.max(e)) if len(e) else float("nan")


def settle_time_s(
    t: np.ndarray, dy: np.ndarray, threshold_px: float = SETTLE_THRESHOLD_PX
) -> float | None:
    """First time after which |dy| < threshold_px for good [s]; None if it never settles."""
    e = error_norm(dy)
    above = np.flatnonzero(~(e < threshold_px))  # NaN counts as above
    if len(e) == 0 or (len(above) and above[-1] == len(e) - 1):
        return None
    return float(t[above[-1] + 1]) if len(above) else float(t[0])


def torque_peak_nm(tau: np.ndarray) -> float:
    """max |τ| over samples and joints [N m] (NaN ignored); NaN without samples."""
    tau = np.asarray(tau, dtype=float)
    return float(np.nanmax(np.abs(tau))) if tau.size and np.isfinite(tau).any() else float("nan")


def diverged(
    dy: np.ndarray,
    tau: np.ndarray | None = None,
    end_px: float = DIVERGE_END_PX,
    end_fraction: float = END_FRACTION,
) -> bool:
    """Non-finite values, or a mean |dy| at the end above ``end_px`` (not tracking then)."""
    e = error_norm(dy)
    if len(e) == 0 or not np.isfinite(e).all():
        return True
    if tau is not None and not np.isfinite(np.asarray(tau, dtype=float)).all():
        return True
    tail = e[-max(1, round(end_fraction * len(e))) :]
    return bool(tail.mean() > end_px)


def lost_spans(
    t: np.ndarray,
    dy: np.ndarray,
    end: float | None = None,
    bound_px: float = LOST_BOUND_PX,
    gap_s: float = LOST_GAP_S,
) -> list[dict[str, Any]]:
    """The spans without tracking, in order: ``{"start_s", "length_s", "cause"}``.

    A span runs from the first sample with |dy| beyond ``bound_px`` (or not finite), or from
    the last sample before a gap longer than ``gap_s``, to the next sample within the bound;
    touching spans are one, their causes joined. ``end`` [s]: the end of the run, when it is
    later than the last sample (a gap there longer than ``gap_s`` is a span to the end).
    """
    t = np.asarray(t, dtype=float)
    e = error_norm(dy) if len(t) else np.empty(0)
    found: list[tuple[float, float, str]] = []  # (start, end, cause)
    beyond = ~(e <= bound_px)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], beyond.astype(np.int8), [0]])))
    for i, j in zip(edges[::2], edges[1::2], strict=True):  # samples i .. j-1 beyond
        stop = t[j] if j < len(t) else t[-1]
        found.append((t[i], stop, f"image error beyond {bound_px:g} px"))
    stamps = t if end is None or not len(t) or end <= t[-1] else np.append(t, end)
    for i in np.flatnonzero(np.diff(stamps) > gap_s):
        found.append((stamps[i], stamps[i + 1], "no image error"))
    spans: list[list[Any]] = []
    for start, stop, cause in sorted(found):
        if spans and start <= spans[-1][1]:
            spans[-1][1] = max(spans[-1][1], stop)
            if cause not in spans[-1][2]:
                spans[-1][2].append(cause)
        else:
            spans.append([start, stop, [cause]])
    return [
        {"start_s": float(a), "length_s": float(b - a), "cause": ", then ".join(c)}
        for a, b, c in spans
    ]


def periods_missed(period: np.ndarray, nominal: float | None = None) -> int:
    """Control periods skipped: a step ``period`` (N,) [s] of k nominal periods missed k − 1.

    ``nominal`` defaults to the median period.
    """
    period = np.asarray(period, dtype=float)
    period = period[np.isfinite(period) & (period > 0)]
    if len(period) == 0:
        return 0
    nominal = float(np.median(period)) if nominal is None else nominal
    return int(np.maximum(np.round(period / nominal) - 1, 0).sum())


def summarize(
    t: np.ndarray,
    dy: np.ndarray,
    tau: np.ndarray | None = None,
    settle: float | None = None,
    threshold_px: float = SETTLE_THRESHOLD_PX,
) -> dict[str, Any]:
    """The summary keys shared by ``vtrack simulate``, ``vtrack demo`` and ``vtrack report``.

    ``settle`` None: the second half of the run (:func:`default_settle`).
    NaN becomes None so that the result is valid JSON.
    """
    t = np.asarray(t, dtype=float)
    dy = np.asarray(dy, dtype=float)
    settle = default_settle(t) if settle is None else float(settle)
    tau_arr = np.empty((0, 0)) if tau is None else np.asarray(tau, dtype=float)
    out = {
        "image_error_rms_px": image_error_rms_px(t, dy, settle),
        "image_error_max_px": image_error_max_px(t, dy, settle),
        "settle_time_s": settle_time_s(t, dy, threshold_px),
        "torque_peak_nm": torque_peak_nm(tau_arr),
        "diverged": diverged(dy, tau),
        "lost": lost_spans(t, dy),
        "settle_s": settle,
        "settle_threshold_px": threshold_px,
        "duration_s": float(t[-1] - t[0]) if len(t) else 0.0,
        "samples": len(t),
    }
    return {k: (None if isinstance(v, float) and not np.isfinite(v) else v) for k, v in out.items()}
