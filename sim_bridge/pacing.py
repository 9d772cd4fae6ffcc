"""Pacing of the realtime bridge to the wall clock at ≤ 1× real time, ROS-free.

Sim time follows the wall clock, ``sim ≈ factor · (wall − start)``: ``factor`` is the target
real-time factor (1, or less on a machine that cannot run the loop at 1×, as Gazebo's
``real_time_factor``), and the ticks come every T / factor of wall time. Each tick of the
bridge's wall timer (one control period T of sim time) asks :meth:`Pacer.periods_due` how
many periods of physics to run: one, or none when the physics is ahead of the wall clock (an
early tick). It never runs two in one tick to catch up: the second would run on a command the
controller has not had the chance to answer, a period of extra actuation delay. When ticks
come late or are skipped (a loaded machine, a descheduled process) the physics falls behind;
past ``max_lag`` the schedule slips (``start`` moves, ``slipped`` counts it), so sim time
simply ran slower than the wall clock, as Gazebo below a real-time factor of 1. Sim time
never jumps.

Within a tick, a command that arrived at wall time r acts from the step that r takes in the
period just simulated, the span from the previous tick to this one (:meth:`Pacer.step_in`):
on schedule that is the step due at r; behind schedule, it keeps the delay the controller
had, instead of deferring the command to a later period.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class Pacer:
    """``start``: wall time [s] at which sim time 0 was due; ``slipped``: total wall s lost;
    ``last``: wall time of the previous tick that ran physics."""

    period: float  # s, the control period
    max_lag: float  # sim s the physics may fall behind before the schedule slips
    start: float = 0.0
    slipped: float = 0.0
    last: float = 0.0
    factor: float = 1.0  # target sim s per wall s, in (0, 1]

    @property
    def tick(self) -> float:
        """Wall seconds between ticks: one period at the target factor."""
        return self.period / self.factor

    def restart(self, now: float, sim: float) -> None:
        """Put sim time ``sim`` on schedule at wall time ``now`` (after a start-up hold)."""
        self.start = now - sim / self.factor
        self.last = now - self.tick

    def lag(self, now: float, sim: float) -> float:
        """How far [sim s] sim time ``sim`` is behind the schedule at wall time ``now``."""
        return (now - self.start) * self.factor - sim

    def periods_due(self, now: float, sim: float) -> int:
        """Periods of physics to run at wall time ``now`` with sim time at ``sim`` (0 or 1)."""
        lag = self.lag(now, sim)
        if lag > self.max_lag:
            self.start += lag / self.factor
            self.slipped += lag / self.factor
        return 0 if lag < -0.5 * self.period else 1

    def step_in(self, wall: float, now: float, k0: int, k1: int) -> int:
        """The step in [k0, k1] that wall time ``wall`` takes when the steps k0 .. k1 are the
        span from the previous tick to ``now`` (before it: k0; after: k1)."""
        span = now - self.last
        frac = (wall - self.last) / span if span > 0 else 1.0
        return k0 + min(max(round(frac * (k1 - k0)), 0), k1 - k0)
