"""Read a rosbag2 bag into numpy time series, one per controller/vision/robot signal.

Works on any rosbag2 bag ``rosbags`` reads (MCAP or sqlite3; from ``vtrack node recorder`` or
``ros2 bag record``) that holds some of the topics of :mod:`vtrack_ros.topics`; series whose
topic is absent are simply missing from :attr:`Recording.series`.

Time: a message's time is its header stamp. Messages without a header (``Float64MultiArray``)
or with a zero stamp get their bag log time mapped onto the stamp clock through the messages
that have both (so a wall-clock ``ros2 bag record`` of a sim-time run still lines up).
``t = 0`` is the first image error (the controller's first step), or the earliest message if
the bag has no image error.

:func:`open_run` also reads the ``timeseries.npz`` of ``vtrack simulate --out DIR`` into the
same :class:`Recording`, so that plots and metrics of ROS and ROS-free runs compare directly.
A bag without ``metadata.yaml`` (recorder killed) is refused with the command that recovers it.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.typesys import Stores, get_typestore

from vtrack_ros import topics


class BagError(ValueError):
    """The path is not a bag ``rosbags`` can read; the message says why."""


@dataclass(frozen=True)
class Series:
    """One signal: ``t`` (N,) [s] since :attr:`Recording.t0`, ``v`` (N, k), column ``labels``."""

    t: np.ndarray
    v: np.ndarray
    labels: tuple[str, ...]


@dataclass(frozen=True)
class Diagnostic:
    """One ``DiagnosticStatus`` of a ``/diagnostics`` message."""

    t: float
    name: str
    level: int
    message: str
    values: dict[str, str]


@dataclass(frozen=True)
class Recording:
    """What a bag holds, as arrays."""

    path: Path
    t0: float  # stamp [s] of t = 0
    series: dict[str, Series]
    diagnostics: list[Diagnostic]
    counts: dict[str, int]  # messages per topic, every topic of the bag
    types: dict[str, str] = field(default_factory=dict)  # topic -> message type

    def get(self, name: str) -> Series | None:
        return self.series.get(name)

    def end(self) -> float:
        """Time [s] of the last sample of any series (0 for an empty recording)."""
        return max((float(s.t[-1]) for s in self.series.values() if len(s.t)), default=0.0)

    def default_settle(self) -> float:
        """Half-way between the first image error (t = 0) and the end of the recording."""
        return 0.5 * self.end()


def _vector(msg: Any) -> Any:
    return msg.point if hasattr(msg, "point") else msg.vector


@dataclass(frozen=True)
class Signal:
    """How a series comes out of a topic: ``row(msg)`` (k,) values, fixed or per-message labels."""

    topic: str
    row: Callable[[Any], list[float]]
    labels: tuple[str, ...] | Callable[[Any], list[str]]


def _xy(msg: Any) -> list[float]:
    v = _vector(msg)
    return [v.x, v.y]


def _xyz(msg: Any) -> list[float]:
    v = _vector(msg)
    return [v.x, v.y, v.z]


def _names(msg: Any) -> list[str]:
    return list(msg.name)


SIGNALS: dict[str, Signal] = {
    "feature": Signal(topics.FEATURE, _xy, ("u", "v")),
    "image_error": Signal(topics.IMAGE_ERROR, _xy, ("du", "dv")),
    "joint_position": Signal(topics.JOINT_STATES, lambda m: list(m.position), _names),
    "joint_velocity": Signal(topics.JOINT_STATES, lambda m: list(m.velocity), _names),
    "joint_effort": Signal(topics.JOINT_STATES, lambda m: list(m.effort), _names),
    "effort_command": Signal(topics.EFFORT_COMMAND, lambda m: list(m.effort), _names),
    "ground_truth": Signal(topics.GROUND_TRUTH, _xyz, ("x", "y", "z")),
    "object_estimate": Signal(topics.OBJECT_ESTIMATE, _xyz, ("x", "y", "z")),
    "phi_hat": Signal(topics.PHI_HAT, lambda m: list(m.data), ()),
    "z_hat": Signal(topics.Z_HAT, lambda m: [_vector(m).x], ("z_hat",)),
    "s_y": Signal(topics.S_Y, _xy, ("x", "y")),
    "xi": Signal(topics.XI, _xy, ("x", "y")),
    "timing": Signal(topics.TIMING, _xyz, ("compute", "period", "feature_age")),
}
"""Series name -> where it comes from. Unit of each: see :mod:`vtrack_ros.topics`."""


@dataclass
class _Rows:
    """Messages of one series as read: log time [ns], stamp [s] (NaN: none), values, names."""

    log: list[int] = field(default_factory=list)
    stamp: list[float] = field(default_factory=list)
    rows: list[list[float]] = field(default_factory=list)
    names: list[list[str]] = field(default_factory=list)
    labels: list[str] = field(default_factory=list)


@dataclass
class _Raw:
    """Everything :func:`_read` takes out of a bag, before the time axis is made."""

    rows: dict[str, _Rows]
    diagnostics: list[tuple[int, float, Any]] = field(default_factory=list)
    log: list[int] = field(default_factory=list)  # every message read, for the clock map
    stamp: list[float] = field(default_factory=list)
    counts: dict[str, int] = field(default_factory=dict)
    types: dict[str, str] = field(default_factory=dict)


def _stamp(msg: Any) -> float:
    header = getattr(msg, "header", None)
    if header is None:
        return np.nan
    return header.stamp.sec + 1e-9 * header.stamp.nanosec


def _clock_map(log: np.ndarray, stamp: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
    """Log time [ns] -> stamp time [s], from pairs of both; slope 1 beyond the pairs."""
    ok = np.isfinite(stamp) & (stamp > 0)  # a zero stamp may be an unset header
    if not ok.any():
        return lambda x: 1e-9 * np.asarray(x, dtype=float)
    order = np.argsort(log[ok], kind="stable")
    xs = 1e-9 * log[ok][order].astype(float)
    ys = np.maximum.accumulate(stamp[ok][order])

    def mapped(x: np.ndarray) -> np.ndarray:
        x = 1e-9 * np.asarray(x, dtype=float)
        y = np.interp(x, xs, ys)
        y = np.where(x < xs[0], ys[0] + (x - xs[0]), y)
        return np.where(x > xs[-1], ys[-1] + (x - xs[-1]), y)

    return mapped


def _matrix(rows: _Rows) -> np.ndarray:
    """Rows of varying length to (N, k), NaN-padded; placed by joint name when named."""
    labels = rows.labels
    width = len(labels) if labels else max(len(r) for r in rows.rows)
    out = np.full((len(rows.rows), width), np.nan)
    for i, (r, names) in enumerate(zip(rows.rows, rows.names, strict=True)):
        if names and names != labels:
            for name, value in zip(names, r, strict=False):
                if name in labels:
                    out[i, labels.index(name)] = value
        else:
            n = min(width, len(r))
            out[i, :n] = r[:n]
    return out


def _read(path: Path, signals: Mapping[str, Signal], diag_topic: str) -> _Raw:
    by_topic: dict[str, list[str]] = {}
    for name, sig in signals.items():
        by_topic.setdefault(sig.topic, []).append(name)
    raw = _Raw({name: _Rows() for name in signals})
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        for conn in reader.connections:
            raw.counts[conn.topic] = raw.counts.get(conn.topic, 0) + conn.msgcount
            raw.types[conn.topic] = conn.msgtype
        wanted = [c for c in reader.connections if c.topic in by_topic or c.topic == diag_topic]
        bad: set[str] = set()
        for conn, log, data in reader.messages(connections=wanted):
            if conn.topic in bad:
                continue
            msg = reader.deserialize(data, conn.msgtype)
            stamp = _stamp(msg)
            raw.log.append(log)
            raw.stamp.append(stamp)
            if conn.topic == diag_topic:
                raw.diagnostics.append((log, stamp, msg))
            for name in by_topic.get(conn.topic, ()):
                sig, rows = signals[name], raw.rows[name]
                try:
                    row = [float(x) for x in sig.row(msg)]
                    names = [] if isinstance(sig.labels, tuple) else sig.labels(msg)
                except (AttributeError, TypeError, ValueError):
                    warnings.warn(f"{conn.topic}: {conn.msgtype} is no {name}", stacklevel=3)
                    bad.add(conn.topic)
                    break
                if not rows.labels:
                    rows.labels = list(sig.labels) if isinstance(sig.labels, tuple) else names
                rows.log.append(log)
                rows.stamp.append(stamp)
                rows.rows.append(row)
                rows.names.append(names)
    return raw


def load(path: str | Path, remap: Mapping[str, str] | None = None) -> Recording:
    """Read the bag at ``path`` (a bag directory, or a file in it).

    ``remap``: series name (or ``"diagnostics"``) -> topic, for bags of remapped topics.
    Raises :class:`BagError` when ``rosbags`` cannot read it.
    """
    path = Path(path)
    if path.is_file():
        path = path.parent
    if path.is_dir() and not (path / "metadata.yaml").exists() and any(path.glob("*.mcap")):
        raise BagError(
            f"{path} has no metadata.yaml (was the recorder killed?); "
            f"make it readable with: python -m vtrack_ros.analysis.recover {path}"
        )
    remap = remap or {}
    signals = {n: replace(s, topic=remap.get(n, s.topic)) for n, s in SIGNALS.items()}
    try:
        raw = _read(path, signals, remap.get("diagnostics", topics.DIAGNOSTICS))
    except (AnyReaderError, OSError) as exc:
        raise BagError(f"{path}: {exc}") from None

    clock = _clock_map(np.array(raw.log, dtype=np.int64), np.array(raw.stamp))

    def times(log: list[int], stamp: list[float]) -> np.ndarray:
        """Stamps where the topic is stamped (t = 0 is a stamp in a sim-time run), else the
        log time on the stamp clock (a topic whose headers are all zero is unstamped)."""
        s = np.array(stamp, dtype=float)
        if not np.any(s > 0):
            s = np.where(s == 0, np.nan, s)
        return np.where(np.isfinite(s), s, clock(np.array(log, dtype=np.int64)))

    t_of = {name: times(r.log, r.stamp) for name, r in raw.rows.items() if r.rows}
    diag_t = times([d[0] for d in raw.diagnostics], [d[1] for d in raw.diagnostics])
    if "image_error" in t_of:
        t0 = float(t_of["image_error"].min())
    else:
        t0 = float(min([t.min() for t in t_of.values()] + list(diag_t), default=0.0))

    series: dict[str, Series] = {}
    for name, t in t_of.items():
        rows = raw.rows[name]
        v = _matrix(rows)
        labels = tuple(rows.labels) or tuple(f"{name}[{i}]" for i in range(v.shape[1]))
        order = np.argsort(t, kind="stable")
        series[name] = Series(t[order] - t0, v[order], labels)
    diagnostics = [
        Diagnostic(float(t) - t0, st.name, _level(st.level), st.message, _values(st))
        for t, (_, _, msg) in zip(diag_t, raw.diagnostics, strict=True)
        for st in msg.status
    ]
    return Recording(path, t0, series, diagnostics, raw.counts, raw.types)


def _level(level: Any) -> int:
    return level[0] if isinstance(level, bytes | bytearray) else int(level)


def _values(status: Any) -> dict[str, str]:
    return {kv.key: kv.value for kv in status.values}


SIMULATION = "timeseries.npz"  # what `vtrack simulate --out DIR` writes
_FROM_SIMULATION = {  # npz key -> series name
    "dy": "image_error",
    "x_hat": "object_estimate",
    "x_true": "ground_truth",
    "phi_hat": "phi_hat",
    "tau": "effort_command",
    "q": "joint_position",
}


def from_arrays(path: Path, t: np.ndarray, arrays: Mapping[str, np.ndarray]) -> Recording:
    """A recording of series sampled at ``t`` (N,): name -> (N, k) values (names of SIGNALS)."""
    t = np.asarray(t, dtype=float)
    t0 = float(t[0]) if len(t) else 0.0
    series = {}
    for name, v in arrays.items():
        v = np.asarray(v, dtype=float).reshape(len(t), -1)
        labels = SIGNALS[name].labels
        if not isinstance(labels, tuple) or len(labels) != v.shape[1]:
            labels = tuple(f"{name}[{i}]" for i in range(v.shape[1]))
        series[name] = Series(t - t0, v, labels)
    return Recording(path, t0, series, [], {})


def open_run(path: str | Path) -> Recording:
    """A bag (see :func:`load`), or the ``timeseries.npz`` of ``vtrack simulate`` (or its dir)."""
    path = Path(path)
    npz = path / SIMULATION if path.is_dir() else path
    if npz.suffix == ".npz" and npz.exists() and not (npz.parent / "metadata.yaml").exists():
        with np.load(npz) as data:
            arrays = {name: data[key] for key, name in _FROM_SIMULATION.items() if key in data}
            return from_arrays(npz.parent, data["t"], arrays)
    return load(path)
