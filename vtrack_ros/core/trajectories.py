"""Target motions in 3-D (base frame, metres), shared by `vtrack simulate` and the bridge.

Every trajectory is a pure function of time: ``position(t) -> (3,)`` and ``velocity(t)``,
and ``rotation(t) -> (3, 3)``, the object's turn in the base frame from the orientation it
was placed in (the identity for a kind that only translates).
Built-in kinds move in the plane through ``center`` spanned by ``plane`` (two base-frame unit
axes, default y and z: across the view of a camera looking along +x), except ``random``,
which moves in all three axes, and ``approach`` (:data:`POSE_KINDS`), the circle plus a
motion along the plane's normal n = e1 × e2 (toward and away from a camera that looks along
it) and a roll about n. A CSV file of ``t,x,y,z`` is played back (linear interpolation, held
at the ends), absolute or, with ``relative``, as offsets from ``center``; three more columns
``roll,pitch,yaw`` [rad] turn the object about the base axes (R = R_z(yaw) R_y(pitch)
R_x(roll), the angles interpolated).
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vtrack_ros.core.jacobians import skew

KINDS = ("static", "circle", "figure8", "random", "steps")  # translations only
POSE_KINDS = ("approach",)  # kinds that also move along the line of sight and turn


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
    # approach only: along the plane's normal ± depth_amplitude [m] at depth_frequency [Hz],
    # and a roll about it of ± roll_amplitude [rad] at the same rate, both from 0 at t = 0
    depth_amplitude: float = 0.1
    depth_frequency: float = 0.2
    roll_amplitude: float = math.radians(15.0)


@dataclass
class Trajectory:
    """A target motion; ``position(t)`` is exact, ``velocity(t)`` a central difference."""

    spec: TrajectorySpec
    _csv: np.ndarray | None = field(default=None, repr=False)  # (N, 4) t, x, y, z or (N, 7)
    _random: np.ndarray | None = field(default=None, repr=False)  # (K, 3, 3): freq, amp, phase

    def __post_init__(self) -> None:
        # the spec's centre (3,), plane axes (3,) each and rate [rad/s], converted once
        s = self.spec
        self._center = np.asarray(s.center, dtype=float)
        self._e1, self._e2 = (np.asarray(a, dtype=float) for a in s.plane)
        self._w = 2.0 * math.pi * s.frequency
        normal = np.cross(self._e1, self._e2)
        size = float(np.linalg.norm(normal))
        if s.kind in POSE_KINDS and not size > 1e-9:
            raise ValueError(f"trajectory {s.kind!r}: the plane's axes {s.plane} are parallel")
        self._normal = normal / size if size > 0 else normal  # unit for the approach kind

    def position(self, t: float) -> np.ndarray:
        """Target position (3,) in the base frame at time ``t`` [s]."""
        s, c, e1, e2, w = self.spec, self._center, self._e1, self._e2, self._w
        if self._csv is not None:
            p = np.array([np.interp(t, self._csv[:, 0], self._csv[:, i]) for i in (1, 2, 3)])
            return c + p if s.relative else p
        if s.kind == "static":
            return c.copy()
        if s.kind in ("circle", "approach"):
            p = c + s.amplitude * (math.cos(w * t) * e1 + math.sin(w * t) * e2)
            if s.kind == "approach":
                p = p + s.depth_amplitude * math.sin(self._w_depth(t)) * self._normal
            return p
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

    def _w_depth(self, t: float) -> float:
        """The phase [rad] of the approach kind's motion along the normal and its roll."""
        return 2.0 * math.pi * self.spec.depth_frequency * t

    def rotation(self, t: float) -> np.ndarray:
        """The object's rotation (3, 3) in the base frame at ``t`` [s], from its placed
        orientation: about the normal for ``approach``, the CSV's roll, pitch, yaw if it has
        them, else the identity."""
        if self._csv is not None and self._csv.shape[1] == 7:
            rpy = [float(np.interp(t, self._csv[:, 0], self._csv[:, i])) for i in (4, 5, 6)]
            return rpy_matrix(*rpy)
        if self.spec.kind == "approach":
            angle = self.spec.roll_amplitude * math.sin(self._w_depth(t))
            return axis_angle_matrix(self._normal, angle)
        return np.eye(3)


def rpy_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """R (3, 3) = R_z(yaw) R_y(pitch) R_x(roll): roll, pitch, yaw [rad] about the fixed base
    axes x, y, z in that order (ROS's convention)."""
    cr, sr, cp, sp, cy, sy = (f(a) for a in (roll, pitch, yaw) for f in (math.cos, math.sin))
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def axis_angle_matrix(axis: np.ndarray, angle: float) -> np.ndarray:
    """R (3, 3) of a turn by ``angle`` [rad] about the unit ``axis`` (3,) (Rodrigues)."""
    K = skew(axis)
    return np.eye(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * (K @ K)


def load_csv(path: str | Path) -> np.ndarray:
    """Read a ``t,x,y,z`` CSV (header optional) into an (N, 4) array sorted by t, or one of
    ``t,x,y,z,roll,pitch,yaw`` into an (N, 7) array (every row with the same columns)."""
    rows: list[list[float]] = []
    with open(path, newline="") as fh:
        for i, row in enumerate(csv.reader(fh)):
            if not row or row[0].lstrip().startswith("#"):
                continue
            width = 7 if len(row) >= 7 else 4
            try:
                values = [float(v) for v in row[:width]]
            except ValueError:
                if not rows:
                    continue  # header
                raise ValueError(f"{path}: line {i + 1}: expected t,x,y,z numbers") from None
            if len(values) not in (4, 7) or not all(map(math.isfinite, values)):
                raise ValueError(
                    f"{path}: line {i + 1}: expected 4 finite numbers t,x,y,z "
                    "(or 7 with roll,pitch,yaw)"
                )
            if rows and len(values) != len(rows[0]):
                raise ValueError(
                    f"{path}: line {i + 1}: {len(values)} columns where the first row has "
                    f"{len(rows[0])}: give roll,pitch,yaw on every row or on none"
                )
            rows.append(values)
    if len(rows) < 2:
        raise ValueError(f"{path}: a trajectory needs at least 2 samples")
    data = np.array(rows)
    if np.any(np.diff(data[:, 0]) <= 0):
        raise ValueError(f"{path}: times must increase strictly")
    return data


def make_trajectory(spec: TrajectorySpec) -> Trajectory:
    """Build the trajectory of ``spec``; raises ValueError for an unknown kind or bad file."""
    if spec.kind in KINDS or spec.kind in POSE_KINDS:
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
    kinds = ", ".join((*KINDS, *POSE_KINDS))
    raise ValueError(f"unknown trajectory {spec.kind!r}: use one of {kinds} or a .csv")
