"""Safety supervision of the controller: input checks and the waiting/tracking/hold/fault states.

ROS-free, so every rule is unit-tested without a node. Times are seconds on one clock (the
node's clock, which is sim time with ``use_sim_time``).

- ``waiting``: not all inputs have been seen yet (camera model, a joint state, a feature).
- ``tracking``: every input is fresh; the controller's ``step`` runs.
- ``hold``: an input went stale or the feature left the image after tracking had started
  (or the node saw the inputs stall, :meth:`Supervisor.stall`); gravity compensation with
  the current φ̂ plus damping, observer and adaptation frozen.
- ``fault``: the core produced a non-finite or meaningless result; hold torque, and after
  ``fault_retry`` seconds with fresh inputs tracking is tried again (0: stay in fault).

Fresh means: the newest valid joint state arrived at most ``joint_state_timeout`` ago (by
arrival time, so drivers with unsynchronised or zero stamps still work), and the newest
valid feature is stamped at most ``feature_timeout`` ago (by stamp: the image time).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from enum import StrEnum

import numpy as np

from vtrack_ros.core.controller import StepResult


class State(StrEnum):
    WAITING = "waiting"
    TRACKING = "tracking"
    HOLD = "hold"
    FAULT = "fault"


@dataclass(frozen=True)
class Limits:
    """Freshness rules [s]."""

    feature_timeout: float = 0.2
    joint_state_timeout: float = 0.1
    stamp_tolerance: float = 0.05  # a stamp may be this far ahead of the clock
    fault_retry: float = 1.0  # 0: a fault is final


@dataclass(frozen=True)
class Inputs:
    """What the supervisor judges at time ``now``; None = never received."""

    now: float
    camera_ready: bool
    joint_received: float | None  # arrival time of the newest valid joint state
    feature_stamp: float | None  # stamp of the newest valid feature
    feature_outside: bool = False  # the newest feature message was outside the image


@dataclass(frozen=True)
class Transition:
    previous: State
    state: State
    reason: str
    time: float


def input_problem(inputs: Inputs, limits: Limits) -> str | None:
    """Why the inputs do not allow tracking, or None when they all are fresh."""
    if not inputs.camera_ready:
        return "no camera model yet (camera_info or intrinsics)"
    if inputs.joint_received is None:
        return "no joint state yet"
    joint_age = inputs.now - inputs.joint_received
    if joint_age > limits.joint_state_timeout:
        return f"joint states stale ({joint_age:.3f} s old)"
    if inputs.feature_outside:
        return "feature outside the image"
    if inputs.feature_stamp is None:
        return "no feature yet"
    age = inputs.now - inputs.feature_stamp
    if age > limits.feature_timeout:
        return f"target lost (feature {age:.3f} s old)"
    if age < -limits.stamp_tolerance:
        return f"feature stamped {-age:.3f} s in the future"
    return None


class Supervisor:
    """The state machine; ``update`` and ``fail`` return a :class:`Transition` when it moves."""

    def __init__(self, limits: Limits) -> None:
        self.limits = limits
        self.state = State.WAITING
        self.reason = "no inputs yet"
        self.since = -math.inf  # time of the last transition
        self.transitions = 0

    def update(self, inputs: Inputs) -> Transition | None:
        """Judge the inputs at ``inputs.now``; move between waiting, tracking and hold."""
        problem = input_problem(inputs, self.limits)
        if self.state is State.FAULT:
            retry = self.limits.fault_retry
            if problem is None and retry > 0 and inputs.now - self.since >= retry:
                return self._move(State.TRACKING, "inputs fresh after a fault", inputs.now)
            return None
        if problem is None:
            if self.state is State.TRACKING:
                return None
            return self._move(State.TRACKING, "inputs fresh", inputs.now)
        if self.state is State.TRACKING:
            return self._move(State.HOLD, problem, inputs.now)
        self.reason = problem
        return None

    def stall(self, now: float, reason: str) -> Transition | None:
        """The inputs stopped in a way the clock cannot see (a sim clock that stands still):
        tracking goes to hold; any other state only takes the reason."""
        if self.state is State.TRACKING:
            return self._move(State.HOLD, reason, now)
        self.reason = reason
        return None

    def fail(self, now: float, reason: str) -> Transition:
        """The core failed: enter (or stay in, restarting the retry delay) fault."""
        return self._move(State.FAULT, reason, now)

    def _move(self, state: State, reason: str, now: float) -> Transition:
        transition = Transition(self.state, state, reason, now)
        self.state, self.reason, self.since = state, reason, now
        self.transitions += 1
        return transition


def joint_sample(
    names: Sequence[str],
    position: Sequence[float],
    velocity: Sequence[float],
    joints: Sequence[str],
) -> tuple[np.ndarray, np.ndarray] | str:
    """(q, q̇) (n,) in ``joints`` order from a JointState's fields, or why it is rejected.

    Extra joints are ignored; every joint of ``joints`` must be named, with a finite position
    and velocity; position and velocity must have one entry per name.
    """
    if len(position) != len(names) or len(velocity) != len(names):
        return f"{len(names)} names, {len(position)} positions, {len(velocity)} velocities"
    index = {name: i for i, name in enumerate(names)}
    missing = [j for j in joints if j not in index]
    if missing:
        return f"joint {missing[0]!r} missing (got {list(names)})"
    rows = [index[j] for j in joints]
    q = np.array([position[i] for i in rows], dtype=float)
    qd = np.array([velocity[i] for i in rows], dtype=float)
    if not (np.isfinite(q).all() and np.isfinite(qd).all()):
        return f"non-finite position or velocity {q.tolist()}, {qd.tolist()}"
    return q, qd


def effort_sample(
    names: Sequence[str], effort: Sequence[float], joints: Sequence[str]
) -> np.ndarray | None:
    """A JointState's efforts (n,) in ``joints`` order, or None when it has none for each
    name, misses a joint or has a non-finite one (efforts are optional in a JointState)."""
    if len(effort) != len(names):
        return None
    index = {name: i for i, name in enumerate(names)}
    if any(j not in index for j in joints):
        return None
    tau = np.array([effort[index[j]] for j in joints], dtype=float)
    return tau if np.isfinite(tau).all() else None


def feature_problem(u: float, v: float, stamp: float, now: float, limits: Limits) -> str | None:
    """Why a feature sample (u, v) [px] stamped ``stamp`` must be dropped, or None."""
    if not (math.isfinite(u) and math.isfinite(v)):
        return f"non-finite feature ({u}, {v})"
    if stamp > now + limits.stamp_tolerance:
        return f"feature stamped {stamp - now:.3f} s in the future"
    if stamp < now - limits.feature_timeout:
        return f"feature {now - stamp:.3f} s old (feature_timeout {limits.feature_timeout:g} s)"
    return None


def result_problem(result: StepResult) -> str | None:
    """Why a core step's result must not be used (non-finite, target behind the camera)."""
    for name in ("tau", "x_hat", "phi_hat", "s_y", "xi"):
        if not np.isfinite(getattr(result, name)).all():
            return f"controller produced a non-finite {name}"
    if not (math.isfinite(result.z_hat) and result.z_hat > 0):
        return f"estimated depth {result.z_hat:g} m: the estimate is behind the camera"
    return None
