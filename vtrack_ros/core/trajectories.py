"""Target motions in 3-D (base frame, metres), shared by `vtrack simulate` and the bridge.

Every trajectory is a pure function of time: ``position(t) -> (3,)`` and ``velocity(t)``.
Built-in kinds move in the plane through ``center`` spanned by ``plane`` (two base-frame unit
axes, default y and z: across the view of a camera looking along +x), except ``random``,
which moves in all three axes. A CSV file of ``t,x,y,z`` is played back (linear
interpolation, held at the ends), absolute or, with ``relative``, as offsets from ``center``.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

KINDS = ("static", "circle", "figure8", "random", "steps")


@dataclass(frozen=True)
class TrajectorySpec:
    """What to move and how; ``kind`` is one of :data:`KINDS` or a path to a CSV file."""

    kind: str = "circle"
    center: tuple[float, float, float] = (0.72, 0.0, 0.15)
    amplitude: float = 0.04  # m: circle radius, figure-eight half-width, random/step size
    frequency: float = 0.3  # Hz: circle and figure-eight rate; bandwidth of random
    plane: tuple[tuple[float, float, float], tuple[float, float, float]] = (
        (0.0, 1.0, 0.0),
        (0.0, 0.0, 1.0),
    )
    step_period: float = 4.0  # s between steps
    seed: int = 0
    relative: bool = False  # CSV only: offsets from center instead of absolute positions


@dataclass
class Trajectory:
    """A target motion; ``position(t)`` is exact, ``velocity(t)`` a central difference."""

    spec: TrajectorySpec
    _csv: np.ndarray | None = field(default=None, repr=False)  # (N, 4): t, x, y, z
    _random: np.ndarray | None = field(default=None, repr=False)  # (K, 3, 3): freq, amp, phase

    def __post_init__(self) -> None:
        # the spec's centre (3,), plane axes (3,) each and rate [rad/s], converted once
        s = self.spec
        self._center = np.asarray(s.center, dtype=float)
        self._e1, self._e2 = (np.asarray(a, dtype=float) for a in s.plane)
        self._w = 2.0 * math.pi * s.frequency

    def position(self, t: float) -> np.ndarray:
        """Target position (3,) in the base frame at time ``t`` [s]."""
        s, c, e1, e2, w = self.spec, self._center, self._e1, self._e2, self._w
        if self._csv is not None:
            p = np.array([np.interp(t, self._csv[:, 0], self._csv[:, i]) for i in (1, 2, 3)])
            return c + p if s.relative else p
        if s.kind == "static":
            return c.copy()
        if s.kind == "circle":
            return c + s.amplitude * (math.cos(w * t) * e1 + math.sin(w * t) * e2)
        if s.kind == "figure8":
            return c + s.amplitude * (math.sin(w * t) * e1 + 0.5 * math.sin(2 * w * t) * e2)
        if s.kind == "steps":
            k = int(t // s.step_period)
            corners = ((0, 0), (1, 0), (1, 1), (0, 1))
            a, b = corners[k % 4]
            return c + s.amplitude * (a * e1 + b * e2)
        assert self._random is not None
        freqs, amps, phases = self._random
        offset = (amps * np.sin(2 * math.pi * freqs * t + phases)).sum(axis=0)
        return c + offset

    def velocity(self, t: float, h: float = 1e-4) -> np.ndarray:
        """Target velocity (3,) [m/s] by central difference of :meth:`position`."""
        return (self.position(t + h) - self.position(t - h)) / (2.0 * h)


def load_csv(path: str | Path) -> np.ndarray:
    """Read a ``t,x,y,z`` CSV (header optional) into an (N, 4) array sorted by t."""
    rows: list[list[float]] = []
    with open(path, newline="") as fh:
        for i, row in enumerate(csv.reader(fh)):
            if not row or row[0].lstrip().startswith("#"):
                continue
            try:
                values = [float(v) for v in row[:4]]
            except ValueError:
                if not rows:
                    continue  # header
                raise ValueError(f"{path}: line {i + 1}: expected t,x,y,z numbers") from None
            if len(values) != 4 or not all(math.isfinite(v) for v in values):
                raise ValueError(f"{path}: line {i + 1}: expected 4 finite numbers t,x,y,z")
            rows.append(values)
    if len(rows) < 2:
        raise ValueError(f"{path}: a trajectory needs at least 2 samples")
    data = np.array(rows)
    if np.any(np.diff(data[:, 0]) <= 0):
        raise ValueError(f"{path}: times must increase strictly")
    return data


def make_trajectory(spec: TrajectorySpec) -> Trajectory:
    """Build the trajectory of ``spec``; raises ValueError for an unknown kind or bad file."""
    if spec.kind in KINDS:
        random = None
        if spec.kind == "random":
            # smooth, accelerating motion: 4 sinusoids per axis, frequencies up to `frequency`
            rng = np.random.default_rng(spec.seed)
            freqs = rng.uniform(0.1, 1.0, size=(4, 3)) * spec.frequency
            amps = rng.uniform(0.3, 1.0, size=(4, 3))
            amps *= spec.amplitude / amps.sum(axis=0)
            amps[:, 0] *= 0.5  # less motion along the viewing direction
            phases = rng.uniform(0, 2 * math.pi, size=(4, 3))
            random = np.stack([freqs, amps, phases])
        return Trajectory(spec, _random=random)
    path = Path(spec.kind)
    if path.suffix.lower() == ".csv" or path.is_file():
        if not path.is_file():
            raise ValueError(f"trajectory file {path} not found")
        return Trajectory(spec, _csv=load_csv(path))
    raise ValueError(f"unknown trajectory {spec.kind!r}: use one of {', '.join(KINDS)} or a .csv")
