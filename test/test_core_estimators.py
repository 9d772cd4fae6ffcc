"""Rate estimators: exact on polynomials, irregular stamps, latency, ego-motion removal."""

from __future__ import annotations

import numpy as np
import pytest

from vtrack_ros.core.estimators import EgoMotionRateEstimator, FeatureRates, RateEstimator


def test_quadratic_fit_is_exact_on_a_parabola_with_irregular_stamps():
    rng = np.random.default_rng(0)
    ts = np.cumsum(rng.uniform(0.005, 0.015, 12))
    est = RateEstimator(window=0.06, degree=2)
    for t in ts:
        est.add(t, np.array([3.0 + 2.0 * t + 5.0 * t**2, -(t**2)]))
    t = ts[-1] + 0.01  # one frame later: extrapolated
    y, yd, ydd = est.estimate(t)
    np.testing.assert_allclose(y, [3.0 + 2.0 * t + 5.0 * t**2, -(t**2)], atol=1e-9)
    np.testing.assert_allclose(yd, [2.0 + 10.0 * t, -2 * t], atol=1e-9)
    np.testing.assert_allclose(ydd, [10.0, -2.0], atol=1e-7)


def test_line_fit_lags_an_accelerating_signal_by_half_the_window():
    """The documented delay: ẏ of a degree-1 fit is ẏ(t − window/2) for constant ÿ."""
    est = RateEstimator(window=0.05, degree=1)
    for k in range(30):
        t = 0.01 * k
        est.add(t, np.array([0.5 * 100.0 * t**2]))
    _, yd, _ = est.estimate()
    assert yd[0] == pytest.approx(100.0 * (0.29 - 0.025), rel=1e-6)


def test_old_and_repeated_samples_are_ignored_and_empty_raises():
    est = RateEstimator()
    with pytest.raises(ValueError, match="no samples"):
        est.estimate()
    est.add(1.0, np.array([1.0, 1.0]))
    est.add(0.5, np.array([9.0, 9.0]))
    est.add(1.0, np.array([9.0, 9.0]))
    y, yd, _ = est.estimate()
    np.testing.assert_array_equal(y, [1.0, 1.0])
    np.testing.assert_array_equal(yd, [0.0, 0.0])


def test_ego_motion_estimator_separates_camera_and_object_motion():
    """y(t) = ∫ v_ego + w t: ẏ = v_ego(now) + w even when v_ego changes step to step."""
    est = EgoMotionRateEstimator(window=0.05, degree=1)
    w = np.array([7.0, -3.0])
    rng = np.random.default_rng(1)
    y, t_prev, v_prev = np.array([100.0, 50.0]), 0.0, np.zeros(2)
    est.add(0.0, y)
    est.estimate(0.0, v_prev)
    for k in range(1, 40):
        t = 0.01 * k
        v = rng.normal(0.0, 200.0, 2)  # jerky camera motion, known exactly
        y = y + 0.5 * (v_prev + v) * (t - t_prev) + w * (t - t_prev)
        est.add(t, y)
        y_hat, yd_hat, _ = est.estimate(t, v)
        np.testing.assert_allclose(y_hat, y, atol=1e-9)
        if k > 5:
            np.testing.assert_allclose(yd_hat, v + w, atol=1e-6)
        t_prev, v_prev = t, v


def test_ego_motion_estimator_compensates_latency_with_the_camera_motion():
    est = EgoMotionRateEstimator(window=0.05, degree=1)
    v = np.array([50.0, 0.0])
    for k in range(10):
        t = 0.01 * k
        if k < 9:
            est.add(t, np.array([50.0 * t, 0.0]))  # the newest frame is one period late
        y_hat, _, _ = est.estimate(t, v)
    np.testing.assert_allclose(y_hat, [50.0 * 0.09, 0.0], atol=1e-9)


def test_feature_rates_bound_the_acceleration_of_a_jump():
    rates = FeatureRates("polyfit", window=0.05, degree=2, max_accel=5000.0)
    for k in range(6):
        rates.add_feature(0.01 * k, np.array([0.0 if k < 5 else 190.0, 0.0]))
    _, _, ydd, _ = rates.at(0.05, np.zeros(3), lambda y: np.zeros((2, 3)))
    assert np.linalg.norm(ydd) == pytest.approx(5000.0)
    with pytest.raises(ValueError, match="use one of ego_motion, polyfit"):
        FeatureRates("kalman")


def test_ego_motion_estimate_at_a_later_time_takes_the_object_rate_there():
    """Two frames of latency on an object accelerating in the image (camera still): the
    estimate at the query time is y and ẏ there, not the rate of the newest sample (which
    lagged by 20 ms of 1000 px/s²: 20 px/s of s_y, 1 px of image error at λ = 20)."""
    est = EgoMotionRateEstimator(window=0.1, degree=2)
    for k in range(20):
        t = 0.01 * k
        est.add(t, np.array([0.5 * 1000.0 * t**2, 0.0]))
        est.estimate(t, np.zeros(2))
    t = 0.19 + 0.02  # the newest sample is 2 frames old
    y, yd, ydd = est.estimate(t, np.zeros(2))
    np.testing.assert_allclose(y, [0.5 * 1000.0 * t**2, 0.0], atol=1e-6)
    np.testing.assert_allclose(yd, [1000.0 * t, 0.0], atol=1e-6)
    np.testing.assert_allclose(ydd, [1000.0, 0.0], atol=1e-6)
