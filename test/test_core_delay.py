"""The actuation delay measured from the effort echo (vtrack_ros.core.delay)."""

from __future__ import annotations

import numpy as np
import pytest

from vtrack_ros.core.delay import MIN_DELAYS, DelayEstimator

T = 0.01  # s, the period of joint states and commands


def run(delays: np.ndarray, echo: bool = True) -> DelayEstimator:
    """Command k, for sample kT, comes into force ``delays[k]`` s after it (a driver on its
    own clock); each joint state reports the command in force at its sample (or, without
    ``echo``, a measured effort that matches no command)."""
    est = DelayEstimator(max_delay=0.05)
    rng = np.random.default_rng(1)
    taus = rng.normal(size=(len(delays), 3))
    start = np.arange(len(delays)) * T + delays  # when each command begins to act
    for k in range(len(delays)):
        t = k * T
        acting = np.flatnonzero(start <= t + 1e-12)
        effort = taus[acting[-1]] if len(acting) else np.zeros(3)
        est.observe(t, effort if echo else effort + 1e-3)
        est.sent(t, taus[k])
    return est


@pytest.mark.parametrize("delay", [0.001, 0.004, 0.023, 0.031])
def test_a_constant_delay_is_found_within_half_a_period(delay: float) -> None:
    est = run(np.full(100, delay))
    assert est.delay is not None
    assert abs(est.delay - delay) <= T / 2 + 1e-12, est.delay


def test_a_jittered_delay_gives_its_median() -> None:
    """Delays uniform in 15-35 ms: the median of the estimates is the median delay, 25 ms,
    to within a period (measured 25.0 ms)."""
    delays = np.random.default_rng(0).uniform(0.015, 0.035, 400)
    est = run(delays)
    assert est.delay == pytest.approx(0.025, abs=T)


def test_a_measured_effort_gives_no_estimate() -> None:
    assert run(np.full(100, 0.02), echo=False).delay is None


def test_no_estimate_before_enough_delays_and_after_time_goes_back() -> None:
    assert run(np.full(MIN_DELAYS, 0.02)).delay is None
    est = run(np.full(50, 0.02))
    est.sent(0.0, np.ones(3))  # a restarted simulation: sample times start again
    assert est.delay is None


def test_repeated_commands_are_ambiguous_and_skipped() -> None:
    """A hold sends the same torque each period: which one is in force is unknown."""
    est = DelayEstimator(max_delay=0.05)
    for k in range(50):
        est.observe(k * T, np.ones(3))
        est.sent(k * T, np.ones(3))
    assert est.delay is None
