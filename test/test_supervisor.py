"""The controller's supervisor: state transitions, freshness rules and input checks."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from vtrack_ros.core.controller import StepResult
from vtrack_ros.core.supervisor import (
    Inputs,
    Limits,
    State,
    Supervisor,
    feature_problem,
    input_problem,
    joint_sample,
    result_problem,
)

LIMITS = Limits(feature_timeout=0.2, joint_state_timeout=0.1, stamp_tolerance=0.05, fault_retry=1)
FRESH = Inputs(now=10.0, camera_ready=True, joint_received=9.99, feature_stamp=9.95)


def test_waiting_until_every_input_is_there_then_tracking() -> None:
    sup = Supervisor(LIMITS)
    for missing, reason in (
        (dict(camera_ready=False), "no camera model"),
        (dict(joint_received=None), "no joint state"),
        (dict(feature_stamp=None), "no feature"),
    ):
        assert sup.update(replace(FRESH, **missing)) is None
        assert sup.state is State.WAITING
        assert reason in sup.reason
    tr = sup.update(FRESH)
    assert (tr.previous, tr.state, sup.transitions) == (State.WAITING, State.TRACKING, 1)
    assert sup.update(FRESH) is None  # no event while nothing changes


@pytest.mark.parametrize(
    ("change", "reason"),
    [
        (dict(feature_stamp=9.79), "target lost"),
        (dict(joint_received=9.89), "joint states stale"),
        (dict(feature_outside=True), "outside the image"),
        (dict(feature_stamp=10.06), "in the future"),
    ],
)
def test_hold_on_each_stale_input_and_recovery(change: dict, reason: str) -> None:
    sup = Supervisor(LIMITS)
    sup.update(FRESH)
    tr = sup.update(replace(FRESH, **change))
    assert tr is not None and tr.state is State.HOLD and reason in tr.reason
    assert sup.update(replace(FRESH, now=10.5, **change)) is None  # still holding, no new event
    assert sup.state is State.HOLD
    back = sup.update(replace(FRESH, now=11.0, joint_received=11.0, feature_stamp=10.99))
    assert back.previous is State.HOLD and back.state is State.TRACKING
    assert sup.transitions == 3


def test_limits_are_inclusive_at_the_timeout() -> None:
    exact = Limits(feature_timeout=0.25, joint_state_timeout=0.125, stamp_tolerance=0.0625)
    assert input_problem(replace(FRESH, feature_stamp=9.75), exact) is None
    assert input_problem(replace(FRESH, joint_received=9.875), exact) is None
    assert input_problem(replace(FRESH, feature_stamp=10.0625), exact) is None
    assert input_problem(replace(FRESH, feature_stamp=9.74), exact) is not None


def test_fault_waits_fault_retry_then_tracks_again_and_zero_retry_stays() -> None:
    sup = Supervisor(LIMITS)
    sup.update(FRESH)
    tr = sup.fail(10.0, "non-finite tau")
    assert (tr.previous, tr.state) == (State.TRACKING, State.FAULT)
    assert sup.update(replace(FRESH, now=10.5, joint_received=10.5, feature_stamp=10.5)) is None
    assert sup.state is State.FAULT
    stale = replace(FRESH, now=11.5, joint_received=11.0, feature_stamp=11.5)
    assert sup.update(stale) is None  # retry time passed, but the inputs are not fresh
    tr = sup.update(replace(FRESH, now=11.5, joint_received=11.5, feature_stamp=11.5))
    assert (tr.previous, tr.state) == (State.FAULT, State.TRACKING)

    final = Supervisor(replace(LIMITS, fault_retry=0.0))
    final.update(FRESH)
    final.fail(10.0, "x")
    assert (
        final.update(replace(FRESH, now=100.0, joint_received=100.0, feature_stamp=100.0)) is None
    )
    assert final.state is State.FAULT


def test_joint_sample_maps_by_name_and_rejects_bad_messages() -> None:
    names = ["extra", "joint3", "joint1", "joint2"]
    q, qd = joint_sample(
        names, [9.0, 3.0, 1.0, 2.0], [9.0, 0.3, 0.1, 0.2], ["joint1", "joint2", "joint3"]
    )
    np.testing.assert_array_equal(q, [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(qd, [0.1, 0.2, 0.3])
    joints = ["joint1", "joint2"]
    assert "missing" in joint_sample(["joint1"], [0.0], [0.0], joints)
    assert "velocities" in joint_sample(["joint1", "joint2"], [0.0, 0.0], [], joints)
    assert "positions" in joint_sample(["joint1", "joint2"], [0.0], [0.0, 0.0], joints)
    assert "non-finite" in joint_sample(joints, [0.0, np.nan], [0.0, 0.0], joints)
    assert "non-finite" in joint_sample(joints, [0.0, 0.0], [np.inf, 0.0], joints)
    # a NaN on a joint the controller does not use is no reason to drop the message
    assert not isinstance(joint_sample([*joints, "x"], [0, 0, np.nan], [0, 0, 0], joints), str)


def test_feature_problem() -> None:
    assert feature_problem(320.0, 200.0, 10.0, 10.0, LIMITS) is None
    assert "non-finite" in feature_problem(np.nan, 200.0, 10.0, 10.0, LIMITS)
    assert "non-finite" in feature_problem(320.0, np.inf, 10.0, 10.0, LIMITS)
    assert "future" in feature_problem(320.0, 200.0, 10.06, 10.0, LIMITS)
    assert feature_problem(320.0, 200.0, 10.04, 10.0, LIMITS) is None
    assert "old" in feature_problem(320.0, 200.0, 9.7, 10.0, LIMITS)


def _result(**changes) -> StepResult:
    two, three = np.zeros(2), np.zeros(3)
    base = StepResult(
        three, two, two, three, three, 0.45, three, two, np.ones(36), False, np.zeros(3, bool)
    )
    return replace(base, **changes)


def test_result_problem() -> None:
    assert result_problem(_result()) is None
    assert "tau" in result_problem(_result(tau=np.array([0.0, np.nan, 0.0])))
    assert "x_hat" in result_problem(_result(x_hat=np.array([np.inf, 0.0, 0.0])))
    assert "behind the camera" in result_problem(_result(z_hat=-0.1))
    assert "depth" in result_problem(_result(z_hat=float("nan")))
