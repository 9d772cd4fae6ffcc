"""Actuation delay measured from the effort a driver reports back, ROS-free.

The prediction of the torque law (``Gains.prediction``: compute the command for the state
this far after its sample) must equal the time from a sample to the moment its command acts.
In lockstep that is known; against a bridge or driver on its own clock it is the sum of
transports, the wait for the controller's turn on the CPU and its compute, which on a slow
or loaded machine is several periods and varies, more than a fixed estimate can cover
(docs/results.md, "Real time").

A JointState's ``effort`` of a simulator, or of a ros2_control effort interface that echoes
the command, is the torque in force at its sample time. When it equals a command sent for
sample ``t_j`` that was not yet in force at the previous sample ``t_p``, that command began
to act in (t_p, t_k]: its delay is ``t_k − t_j − (t_k − t_p)/2`` ± half a period. The
median of the last :data:`WINDOW` such delays is the estimate. A driver that reports
measured effort matches no command: no estimate, and the caller keeps its own.
"""

from __future__ import annotations

import statistics
from collections import deque

import numpy as np

WINDOW = 50  # delays in the median
SENT = 64  # commands remembered (0.64 s at 100 Hz)
MIN_DELAYS = 5  # delays seen before there is an estimate


class DelayEstimator:
    """Median actuation delay [s] of the commands seen coming into force in the effort echo."""

    def __init__(self, max_delay: float) -> None:
        self.max_delay = max_delay
        self._sent: deque[tuple[float, bytes]] = deque(maxlen=SENT)  # (t, τ's float64 bytes)
        self._delays: deque[float] = deque(maxlen=WINDOW)
        self._in_force: float | None = None  # sample time of the command in force last time
        self._last_sample: float | None = None

    def sent(self, t: float, tau: np.ndarray) -> None:
        """A command ``tau`` (n,) computed for sample time ``t`` [s] was published."""
        if self._sent and t < self._sent[-1][0]:
            self.reset()  # time went back (a restarted simulation)
        self._sent.append((t, np.asarray(tau, dtype=np.float64).tobytes()))

    def observe(self, t: float, effort: np.ndarray) -> None:
        """The joint state of sample time ``t`` [s] reports ``effort`` (n,) in force."""
        previous, self._last_sample = self._last_sample, t
        if previous is None or t <= previous:
            self._in_force = None
            return
        key = np.asarray(effort, dtype=np.float64).tobytes()  # an echo is bit-exact
        matches = [tj for tj, sent in self._sent if sent == key]
        if len(matches) != 1:  # none (measured effort), or a repeated command: ambiguous
            self._in_force = None
            return
        t_j = matches[0]
        if self._in_force is not None and t_j > self._in_force:
            delay = t - t_j - 0.5 * (t - previous)
            if 0.0 <= delay <= self.max_delay:
                self._delays.append(delay)
        self._in_force = t_j

    @property
    def delay(self) -> float | None:
        """The median delay [s], None before :data:`MIN_DELAYS` were seen."""
        if len(self._delays) < MIN_DELAYS:
            return None
        return statistics.median(self._delays)

    def reset(self) -> None:
        self._sent.clear()
        self._delays.clear()
        self._in_force = None
        self._last_sample = None
