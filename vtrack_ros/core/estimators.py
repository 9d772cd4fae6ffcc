"""Estimates of ẏ and ÿ from timestamped, noisy, possibly irregular feature samples.

``RateEstimator`` fits a polynomial (degree 1 or 2) by least squares to the samples of the last
``window`` seconds and evaluates it, and its derivatives, at the query time, so a query later
than the newest sample extrapolates (compensating image latency). Delay: a degree-1 fit
evaluated at the newest sample has no lag on constant-velocity motion and lags an
accelerating one by about window/2 in velocity; degree 2 has no lag up to constant
acceleration but amplifies noise more (about 3× for 5+ samples).
"""

from __future__ import annotations

from collections import deque

import numpy as np


class RateEstimator:
    """Windowed least-squares polynomial differentiator for a 2-D feature y(t)."""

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
        """Add a sample y (2,) at time t [s]; a sample not newer than the last is ignored."""
        if self.samples and t <= self.samples[-1][0]:
            return
        self.samples.append((float(t), np.asarray(y, dtype=float).copy()))
        while self.samples and self.samples[0][0] < t - self.window - 1e-9:
            self.samples.popleft()

    @property
    def latest(self) -> tuple[float, np.ndarray] | None:
        return self.samples[-1] if self.samples else None

    def estimate(self, t: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(y, ẏ, ÿ) (2,) each at time t (default: the newest sample's time).

        With one sample the rates are zero; with two, the line through them.
        """
        if not self.samples:
            raise ValueError("rate estimator has no samples")
        ts = np.array([s[0] for s in self.samples])
        ys = np.array([s[1] for s in self.samples])
        t = ts[-1] if t is None else float(t)
        if len(ts) == 1:
            return ys[-1].copy(), np.zeros(2), np.zeros(2)
        deg = min(self.degree, len(ts) - 1)
        tau = ts - t
        A = np.vander(tau, deg + 1, increasing=True)  # columns 1, τ, τ²
        coef, *_ = np.linalg.lstsq(A, ys, rcond=None)  # (deg+1, 2)
        ydd = 2.0 * coef[2] if deg == 2 else np.zeros(2)
        return coef[0], coef[1], ydd
