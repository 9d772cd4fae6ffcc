"""Where to look next: a constant-velocity prediction from the last detections."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from vtrack_ros.vision.detector import Detection, Window


@dataclass
class Predictor:
    """Search windows from the last two detections (times in seconds, e.g. image stamps).

    The window is centred on the constant-velocity prediction; its half size is
    ``max(min_window, window_scale * radius)`` plus the predicted displacement (the error of a
    wrong velocity is of that order). After ``max_misses`` frames in a row without the target,
    or a time that does not increase, the history is forgotten and the full image is searched.
    ``window_scale`` 1.5: the blob and half its radius again around the prediction (the
    detector's time grows with the window's pixels, docs/results.md "Speed"; a blob the window
    cuts is searched in the full image).
    """

    window_scale: float = 1.5
    min_window: float = 24.0
    max_misses: int = 5
    _history: list[tuple[float, Detection]] = field(default_factory=list, init=False, repr=False)
    _misses: int = field(default=0, init=False, repr=False)

    def window(self, t: float) -> Window | None:
        """The window to search first in the image taken at ``t``, or None (full image)."""
        if not self._history or t <= self._history[-1][0]:
            return None
        t1, last = self._history[-1]
        du = dv = 0.0
        if len(self._history) == 2:
            t0, first = self._history[0]
            rate = (t - t1) / (t1 - t0)
            du, dv = (last.u - first.u) * rate, (last.v - first.v) * rate
        half = max(self.min_window, self.window_scale * last.radius) + math.hypot(du, dv)
        return Window(last.u + du, last.v + dv, half)

    def update(self, t: float, detection: Detection | None) -> None:
        """Record the outcome for the image taken at ``t``."""
        if self._history and t <= self._history[-1][0]:
            self.reset()
        if detection is None:
            self._misses += 1
            if self._misses >= self.max_misses:
                self.reset()
            return
        self._misses = 0
        self._history = [*self._history[-1:], (t, detection)]

    def reset(self) -> None:
        """Forget the history: the next image is searched in full."""
        self._history = []
        self._misses = 0
