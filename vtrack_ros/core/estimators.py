"""Estimates of ẏ and ÿ from timestamped, noisy, possibly irregular feature samples.

``RateEstimator`` fits a polynomial (degree 1 or 2) by least squares to the samples of the last
``window`` seconds and evaluates it, and its derivatives, at the query time, so a query later
than the newest sample extrapolates (compensating image latency). Delay: a degree-1 fit
evaluated at the newest sample has no lag on constant-velocity motion and lags an
accelerating one by about window/2 in velocity; degree 2 has no lag up to constant
acceleration but amplifies noise more (about 3× for 5+ samples).
"""

from __future__ import annotations

import bisect
import math
from collections import deque
from collections.abc import Callable
from operator import itemgetter

import numpy as np

from vtrack_ros.core.jacobians import inverse_2x2


def _inverse_gram(G: np.ndarray) -> np.ndarray:
    """G⁻¹ (m, m) of a symmetric positive definite Gram matrix G, m = 2
    (:func:`~vtrack_ros.core.jacobians.inverse_2x2`) or 3, by its adjugate in floats, several
    times faster than numpy's general solve at this size (docs/results.md, section 'Speed').
    Raises LinAlgError for a singular G."""
    if len(G) == 2:
        return inverse_2x2(G)
    (a, b, c), (_, d, e), (_, _, f) = G.tolist()
    A, B, C = d * f - e * e, c * e - b * f, b * e - c * d  # cofactors of the first row
    det = a * A + b * B + c * C
    adj = [[A, B, C], [B, a * f - c * c, b * c - a * e], [C, b * c - a * e, a * d - b * b]]
    if not det > 0.0:
        raise np.linalg.LinAlgError("singular Gram matrix")
    return np.array(adj) / det


class RateEstimator:
    """Windowed least-squares polynomial differentiator of a vector signal y(t) (k,)."""

    def __init__(self, window: float = 0.05, degree: int = 2, max_samples: int = 64) -> None:
        if window <= 0 or degree not in (1, 2):
            raise ValueError(
                f"rate estimator: window > 0 and degree 1 or 2, got {window}, {degree}"
            )
        self.window = window
        self.degree = degree
        self.samples: deque[tuple[float, np.ndarray]] = deque(maxlen=max_samples)

    def reset(self) -> None:
        self.samples.clear()

    def add(self, t: float, y: np.ndarray) -> None:
        """Add a sample y (k,) at time t [s]; a sample not newer than the last is ignored."""
        if self.samples and t <= self.samples[-1][0]:
            return
        self.samples.append((float(t), np.asarray(y, dtype=float).copy()))
        while self.samples and self.samples[0][0] < t - self.window - 1e-9:
            self.samples.popleft()

    @property
    def latest(self) -> tuple[float, np.ndarray] | None:
        return self.samples[-1] if self.samples else None

    def estimate(self, t: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(y, ẏ, ÿ) (k,) each at time t (default: the newest sample's time).

        With one sample the rates are zero; with two, the line through them.
        """
        if not self.samples:
            raise ValueError("rate estimator has no samples")
        ts = np.array([s[0] for s in self.samples])
        ys = np.array([s[1] for s in self.samples])
        t = ts[-1] if t is None else float(t)
        if len(ts) == 1:
            return ys[-1].copy(), np.zeros_like(ys[-1]), np.zeros_like(ys[-1])
        deg = min(self.degree, len(ts) - 1)
        tau = ts - t
        # least squares by the normal equations in the scaled time s = τ / max|τ| ∈ [−1, 1]
        # (τ increases: the largest |τ| is at an end), well conditioned: on 300 random
        # windows of 2–30 irregular samples, queried up to 30 ms ahead, y, ẏ, ÿ agree with
        # numpy's SVD least squares (3× the cost here) to 1.3e-11 relative
        scale = max(abs(float(tau[0])), abs(float(tau[-1])))
        s = tau / scale
        A = np.empty((len(s), deg + 1))  # columns 1, s, s² (filled: cheaper than np.stack)
        A[:, 0] = 1.0
        A[:, 1] = s
        if deg == 2:
            np.multiply(s, s, out=A[:, 2])
        c = _inverse_gram(A.T @ A) @ (A.T @ ys)  # (deg+1, k), of the scaled time
        ydd = 2.0 / scale**2 * c[2] if deg == 2 else np.zeros_like(c[0])
        return c[0], c[1] / scale, ydd


class EgoMotionRateEstimator:
    """ẏ as the image velocity the camera's own motion causes plus the object's part.

    ẏ = Ĵ q̇ + w, with Ĵ = D̂ / ẑ the image Jacobian of the estimated point (known
    without delay from the measured joint rates) and w the image velocity caused by the
    object's motion, estimated from the feature samples with the ego-motion removed:
    r(t_i) = y_i − E(t_i), E(t) = ∫ Ĵ q̇ dt, and w = ṙ by the windowed fit of
    :class:`RateEstimator` (its delay applies to w only, which changes as slowly as the
    object moves). A query later than the newest sample extrapolates y with E and the fit of
    r, and evaluates w there too, which compensates image latency with the camera motion that
    happened since and the object's motion as its fit predicts it (w taken at the newest
    sample instead lagged by the latency: 2 frames of a 0.3 Hz circle cost 1.05 px RMS).
    ``estimate`` returns ÿ without its Ĵ q̈ part (that part cancels in D̂ q̈ − ẑ ÿ of (19),
    so the controller needs no joint acceleration: pass q̈ = 0 with it).
    After a gap (the process was descheduled) E is interpolated over it between the two
    ego velocities around it (restarting from the newest feature instead, with w = 0, gave a
    larger torque after a 0.3 s stall: 0.425 against 0.407 N m, test_core_arms).
    """

    def __init__(self, window: float = 0.05, degree: int = 1, history: float = 1.0) -> None:
        self.object_rates = RateEstimator(window, degree)
        self.history = history
        self.pending: list[tuple[float, np.ndarray]] = []
        self.ego: deque[tuple[float, np.ndarray, np.ndarray]] = deque()  # t, Ĵ q̇, E(t)
        self.y_latest: tuple[float, np.ndarray] | None = None

    def reset(self) -> None:
        self.object_rates.reset()
        self.pending.clear()
        self.ego.clear()
        self.y_latest = None

    def add(self, t: float, y: np.ndarray) -> None:
        """Add a feature sample y (2,) taken at time t [s] (older than the last: ignored)."""
        if self.y_latest is not None and t <= self.y_latest[0]:
            return
        self.y_latest = (float(t), np.asarray(y, dtype=float).copy())
        self.pending.append(self.y_latest)

    @property
    def latest(self) -> tuple[float, np.ndarray] | None:
        return self.y_latest

    def _integral(self, t: float) -> np.ndarray:
        """E(t), interpolated in the ego-motion history (held flat before it starts); at a
        time of the history its value there, exactly."""
        i = bisect.bisect_right(self.ego, t, key=itemgetter(0))
        if i == 0:
            return self.ego[0][2].copy()
        t0, v0, e0 = self.ego[i - 1]
        if i == len(self.ego):
            return e0 + v0 * (t - t0) if t > t0 else e0
        t1, v1, _ = self.ego[i]
        a = (t - t0) / (t1 - t0)
        v = v0 + a * (v1 - v0)
        return e0 + 0.5 * (v0 + v) * (t - t0)

    def estimate(
        self, t: float, ego_velocity: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(y, ẏ, ÿ − Ĵ q̈) (2,) at time t, given the current ego-motion velocity Ĵ q̇ (2,)."""
        if self.y_latest is None:
            raise ValueError("rate estimator has no samples")
        v = np.asarray(ego_velocity, dtype=float)
        if not self.ego:
            self.ego.append((t, v, np.zeros(2)))
        elif t > self.ego[-1][0]:
            t0, v0, e0 = self.ego[-1]
            self.ego.append((t, v, e0 + (v0 + v) * (0.5 * (t - t0))))  # the same, a call less
        while len(self.ego) > 2 and self.ego[1][0] < t - self.history:
            self.ego.popleft()
        e_t = self._integral(t)  # E(t); the newest sample is mostly taken at t (no latency)

        def integral(ts: float) -> np.ndarray:
            return e_t if ts == t else self._integral(ts)

        for ts, ys in self.pending:
            self.object_rates.add(ts, ys - integral(ts))
        self.pending.clear()
        t_s, y_s = self.y_latest
        r_t, w, w_dot = self.object_rates.estimate(t)  # the object's part, at t
        r_s = self.object_rates.estimate(t_s)[0] if t != t_s else r_t
        y = y_s.copy() if t == t_s else y_s + ((e_t - integral(t_s)) + (r_t - r_s))
        return y, v + w, w_dot


RATE_ESTIMATORS = ("ego_motion", "polyfit")


class FeatureRates:
    """What a control step needs of the measurements: y, ẏ, ÿ (2,) and q̈ (n,) at time t.

    ``kind`` ``ego_motion`` (default) uses :class:`EgoMotionRateEstimator` and needs no q̈;
    ``polyfit`` differentiates the feature samples alone (:class:`RateEstimator`) and q̈
    from the joint rates by a line fit over the same window. ``max_accel`` [px/s²] bounds
    the magnitude of the ÿ estimate (0: no bound): a jump of the target (a step, a
    re-detection) makes the fit's ÿ spike by orders of magnitude beyond any physical image
    acceleration, and fed forward through q̈_r at the torque limit that spike can start a
    sustained joint chatter.
    """

    def __init__(
        self,
        kind: str = "ego_motion",
        window: float = 0.1,
        degree: int = 2,
        max_accel: float = 5000.0,
    ) -> None:
        if kind not in RATE_ESTIMATORS:
            raise ValueError(f"rate estimator {kind!r}: use one of {', '.join(RATE_ESTIMATORS)}")
        if max_accel < 0:
            raise ValueError(f"rate estimator max_accel must be >= 0, got {max_accel}")
        self.kind = kind
        self.max_accel = max_accel
        self.features: RateEstimator | EgoMotionRateEstimator = (
            EgoMotionRateEstimator(window, degree)
            if kind == "ego_motion"
            else RateEstimator(window, degree)
        )
        self.joints = RateEstimator(window, 1)

    def reset(self) -> None:
        self.features.reset()
        self.joints.reset()

    def add_feature(self, t: float, y: np.ndarray) -> None:
        self.features.add(t, y)

    @property
    def latest(self) -> tuple[float, np.ndarray] | None:
        """(stamp, y) of the newest feature sample."""
        return self.features.latest

    def at(
        self,
        t: float,
        qd: np.ndarray,
        image_jacobian: Callable[[np.ndarray], np.ndarray],
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(y, ẏ, ÿ, q̈) at time t; ``image_jacobian(y)`` gives Ĵ (2, n) at the newest y."""
        latest = self.latest
        if latest is None:
            raise ValueError("no feature sample yet")
        if isinstance(self.features, EgoMotionRateEstimator):
            y, yd, ydd = self.features.estimate(t, image_jacobian(latest[1]) @ qd)
            qdd = np.zeros(len(qd))  # cheaper than np.zeros_like
        else:
            self.joints.add(t, qd)
            y, yd, ydd = self.features.estimate(t)
            qdd = self.joints.estimate(t)[1]
        norm = math.sqrt(ydd @ ydd)  # np.linalg.norm's formula, without its overhead
        if self.max_accel > 0 and norm > self.max_accel:
            ydd = ydd * (self.max_accel / norm)
        return y, yd, ydd, qdd
