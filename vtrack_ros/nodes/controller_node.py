"""The controller node: the paper's observer, adaptation and torque law over ROS 2.

Subscribes ``/joint_states`` (matched by name to the ``joints`` parameter; extra joints
ignored), ``/vtrack/feature`` (PointStamped u, v [px], stamped with the image time) and
``/camera/camera_info`` (intrinsics; the ``intrinsics`` / ``image_size`` parameters override).
Every period it publishes ``/vtrack/effort_command`` (JointState: names in ``joints`` order,
efforts), optionally ``/effort_controller/commands`` (Float64MultiArray, same order), its
state (image error, s_y, ξ, ẑ, x̂ in the base frame, φ̂, timing) and ``/diagnostics``.

It steps on a timer at ``rate_hz`` or, with ``sync_inputs``, on each joint state and its
feature (:mod:`~vtrack_ros.nodes.controller_inputs`); what it publishes is
:mod:`~vtrack_ros.nodes.controller_outputs`. This module is the node's shell (parameters,
topics, timers) and its period: the supervisor's state, then the law's step or a hold.

The math is :class:`~vtrack_ros.core.controller.TrackingController` with ẏ, ÿ from
:class:`~vtrack_ros.core.estimators.FeatureRates`, exactly as in ``vtrack simulate``; the
states and input rules are :mod:`vtrack_ros.core.supervisor`. Before the first joint state
there is nothing to command and nothing is published.
"""

from __future__ import annotations

import sys
import time
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, JointState
from std_msgs.msg import Float64MultiArray

from vtrack_ros import topics
from vtrack_ros.core.baselines import make_controller
from vtrack_ros.core.camera import Camera
from vtrack_ros.core.controller import StepResult, TrackingController
from vtrack_ros.core.delay import DelayEstimator
from vtrack_ros.core.estimators import FeatureRates
from vtrack_ros.core.gains import ControllerOptions, Gains
from vtrack_ros.core.supervisor import (
    Inputs,
    Limits,
    State,
    Supervisor,
    Transition,
    result_problem,
)
from vtrack_ros.nodes.controller_inputs import ControllerInputs
from vtrack_ros.nodes.controller_outputs import ControllerOutputs, StateOutputs
from vtrack_ros.nodes.controller_params import (
    LIMITS,
    PARAMS,
    camera_from_params,
    gains_from,
    hand_eye,
    initial_phi,
    load_robot,
    posture,
    torque_limit,
)
from vtrack_ros.nodes.params import ParameterError, declare, watch
from vtrack_ros.nodes.runtime import run


class ControllerNode(ControllerInputs, ControllerOutputs, Node):
    """Parameters, messages, timers; the control law is the core's, the rules the supervisor's."""

    def __init__(self, **kwargs: Any) -> None:
        """``kwargs`` go to :class:`rclpy.node.Node` (e.g. ``parameter_overrides`` in tests)."""
        super().__init__("controller", **kwargs)
        p = self._p = declare(self, PARAMS)
        self.robot = load_robot(p)
        n = self.robot.n
        self._joints = p["joints"] or self.robot.joint_names
        self._out = [self.robot.joint_names.index(j) for j in self._joints]  # model -> joints
        self._gains = gains_from(p, n, Gains(), self._out)  # prediction: the parameter's
        self._options = ControllerOptions(
            p["controller_type"], torque_limit(p, self.robot, self._joints)
        )
        self._phi0 = initial_phi(p, self.robot)
        self._T_ec = hand_eye(p)
        self._base_frame = p["base_frame"] or self.robot.model.frames[1].name
        fixed = camera_from_params(p, self._T_ec)
        self.camera_ready = fixed is not None
        self.controller = self._make_controller(fixed or Camera.paper(self._T_ec))
        self.rates = FeatureRates(
            p["rate_estimator"], p["rate_window"], p["rate_degree"], p["max_image_accel"]
        )
        self.supervisor = Supervisor(Limits(**{k: p[k] for k in LIMITS}))
        self._period = 1.0 / p["rate_hz"]
        self._sync = p["sync_inputs"]

        self._joint: tuple[np.ndarray, np.ndarray, float] | None = None  # q, qd, arrival
        self._joint_stamp = 0.0  # header stamp of that joint state [s]
        self._joint_wall = time.monotonic()  # wall time of the newest joint state (or start)
        self._stalled = False  # sync: no joint state for stall_timeout wall s, reported
        self._pending: tuple[float, Any] | None = None  # sync: joint state (t, stamp) to answer
        self._seen = -np.inf  # sync: newest stamp of a feature message (even a dropped one)
        self._outside = False  # the newest feature message was outside the image
        self._last_t: float | None = None  # sample time of the last command
        self._last_track_t: float | None = None  # sample time of the last tracking step
        self._hold_q: np.ndarray | None = None  # joint position at which hold / fault began
        self.counts = dict.fromkeys(
            ("steps", "hold_steps", "saturated", "overruns", "late_periods",
             "dropped_joint_states", "dropped_features", "dropped_camera_info", "faults",
             "skipped_joint_states"), 0,
        )  # fmt: skip
        self._compute: list[float] = []
        self._horizons: list[float] = []  # measured predictions since the last report [s]
        # the delay in the joint states' effort echo: only for prediction_measured (read-only)
        self._delay = DelayEstimator(p["max_prediction"]) if p["prediction_measured"] else None
        self._at_limit: list[str] = []  # joints held at a position limit in the last step
        # the last event and its stamp [s], repeated in every report: an event message
        # published before a late subscriber (a restarted process, a recorder) matched is lost
        self._last_event: tuple[str, str] | None = None
        self._first_waits = 0  # sync_wait expiries while no feature or camera came yet
        self._due = False  # timer: the period's step waits for its joint state
        self._gains_logged = False

        self._pub_effort = self.create_publisher(
            JointState, topics.EFFORT_COMMAND, topics.PERIOD_DEPTH
        )
        self._pub_array = (
            self.create_publisher(Float64MultiArray, topics.EFFORT_CONTROLLER, topics.PERIOD_DEPTH)
            if p["publish_ros2_control"]
            else None
        )
        self._pub_diag = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, 10)
        self._state = StateOutputs(self, p, self._base_frame)
        self.create_subscription(JointState, topics.JOINT_STATES, self._on_joint_state, 10)
        self._feature_sub = self.create_subscription(
            PointStamped, topics.FEATURE, self._on_feature, 10
        )
        self._info_sub = None  # camera_info, until the camera model is known
        if not self.camera_ready:
            self._info_sub = self.create_subscription(
                CameraInfo, topics.CAMERA_INFO, self._on_camera_info, 10
            )
        self.create_timer(self._period, self._on_timer)
        steady = Clock(clock_type=ClockType.STEADY_TIME)  # goes on while sim time stands still
        self.create_timer(p["diagnostics_period"], self._report, clock=steady)
        if self._sync:
            self.create_timer(p["stall_timeout"] / 4, self._on_stall_check, clock=steady)
        wait = p["sync_wait"] or 1.0  # (never started with sync_wait 0)
        self._sync_timer = self.create_timer(wait, self._on_sync_wait, clock=steady)
        self._sync_timer.cancel()
        watch(self, PARAMS, self._on_change)
        trigger = "each joint state" if self._sync else f"{p['rate_hz']:g} Hz timer"
        camera = "parameters" if self.camera_ready else "camera_info"
        self.get_logger().info(
            f"{p['controller_type']} controller, joints {self._joints}, steps on {trigger}, "
            f"camera from {camera}"
        )

    # --- start-up and parameters ------------------------------------------------------------

    def _make_controller(self, camera: Camera) -> TrackingController:
        y_d = np.asarray(self._p["y_d"], dtype=float) if self._p["y_d"] else None
        controller = make_controller(
            self.robot,
            camera,
            self._gains,
            self._options,
            self._phi0,
            y_d,
            posture(self._p, self.robot, self._joints),
        )
        if self._p["x_hat0"]:
            controller.reset(np.asarray(self._p["x_hat0"], dtype=float))
        return controller

    def _on_change(self, changed: dict[str, Any]) -> str | None:
        try:
            gains = gains_from(changed, self.robot.n, self.controller.gains, self._out)
        except ParameterError as exc:
            return str(exc)
        self._p = {**self._p, **changed}
        self._gains = gains
        self.controller.set_gains(gains)
        if "y_d" in changed:
            y_d = changed["y_d"]
            self.controller.y_d = (
                np.asarray(y_d, dtype=float) if y_d else self.controller.camera.principal_point
            )
        self.supervisor.limits = Limits(**{k: self._p[k] for k in LIMITS})
        self.get_logger().info(f"parameters changed: {changed}")
        return None

    # --- one period -------------------------------------------------------------------------

    def _control(self, t: float, stamp: Any) -> None:
        """Command for sample time ``t`` [s] (the clock, or the joint state's stamp in sync)."""
        start = time.perf_counter()
        self._take_features()
        now = self._now()
        if self._last_t is not None and t < self._last_t - 1.0:
            self.get_logger().warning(f"time went back from {self._last_t:.3f} to {t:.3f} s")
            self.rates.reset()
            self._last_track_t = None
            self._seen = -np.inf
        latest = self.rates.latest
        transition = self.supervisor.update(
            Inputs(
                now,
                self.camera_ready,
                None if self._joint is None else self._joint[2],
                None if latest is None else latest[0],
                self._outside,
            )
        )
        if transition is not None:
            self._on_transition(transition)
        if self._joint is None:
            return
        q, qd, received = self._joint
        if now - received > self.supervisor.limits.joint_state_timeout:
            qd = np.zeros_like(qd)  # velocity unknown: gravity compensation at the last q
        result = None
        if self.supervisor.state is State.TRACKING:
            result = self._track(t, q, qd, now)
        tau = result.tau if result is not None else self._hold(q, qd)
        compute = time.perf_counter() - start
        self._send(t, stamp, tau, tracking=result is not None)
        if result is not None:  # x̂ and φ̂ integrated after τ went out: off the loop's path
            start = time.perf_counter()
            result = self._finish(result, now)
            compute += time.perf_counter() - start
        self._publish(t, stamp, result, compute, now)

    def _track(self, t: float, q: np.ndarray, qd: np.ndarray, now: float) -> StepResult | None:
        last = self._last_track_t
        # the true elapsed time (after a stall too); the core caps and sub-steps it
        dt = t - last if last is not None and t > last else self._period
        controller = self.controller
        try:
            y, yd, ydd, qdd = self.rates.at(t, qd, lambda y: controller.image_jacobian(q, y))
            h = self._horizon()
            result = controller.step(q, qd, y, yd, dt, qdd=qdd, ydd=ydd, horizon=h, deferred=True)
            problem = result_problem(result)
        except (FloatingPointError, ValueError, np.linalg.LinAlgError) as exc:
            problem = f"controller step failed: {exc}"
        if problem is None:
            self._last_track_t = t
            self._note_limits(result)
            if not self._gains_logged:
                self._gains_logged = True
                self.get_logger().info(f"gains at the posture: {controller.gain_summary()}")
            return result
        self._fail(problem, now)
        return None

    def _finish(self, result: StepResult, now: float) -> StepResult | None:
        """The step's integration of x̂ and φ̂ (the core's ``finish``); None if it failed."""
        try:
            result = self.controller.finish(result)
            problem = result_problem(result)
        except (FloatingPointError, ValueError, np.linalg.LinAlgError) as exc:
            problem = f"controller update failed: {exc}"
        if problem is None:
            return result
        self._fail(problem, now)
        return None

    def _fail(self, problem: str, now: float) -> None:
        """A step or its update failed: φ̂ back to φ̂(0) if it is not finite, x̂ reset, FAULT."""
        controller = self.controller
        self.counts["faults"] += 1
        if not np.all(np.isfinite(controller.phi_hat)):
            controller.phi_hat = controller.phi0.copy()
        controller.reset(np.asarray(self._p["x_hat0"], dtype=float) if self._p["x_hat0"] else None)
        self._on_transition(self.supervisor.fail(now, problem))

    def _horizon(self) -> float | None:
        """``prediction_measured``: how far ahead the command acts, ``prediction`` plus the
        joint state's age now (at most ``max_prediction``); else None (the core predicts its
        constant ``prediction``). The age: the wall time since it arrived (a command acts
        when it reaches a bridge or driver on its own clock), or, when the clock has gone on
        since its stamp (the node took it late), the clock's time since the stamp if larger.
        Where the joint states echo the commands in their efforts (a simulator, an effort
        interface reporting its command), the measured delay from sample to action
        (:class:`DelayEstimator`) when it is longer: on a slow machine the fixed part
        under-estimated it by half and the loop diverged."""
        if not self._p["prediction_measured"]:
            return None
        age = time.monotonic() - self._joint_wall
        behind = self._now() - self._joint_stamp
        if behind <= self.supervisor.limits.joint_state_timeout:  # the stamp is on this clock
            age = max(age, behind)
        h = self.controller.gains.prediction + age
        echoed = self._delay.delay  # the delay seen in the effort echo, where there is one
        h = min(h if echoed is None else max(h, echoed), self._p["max_prediction"])
        self._horizons.append(h)
        return h

    def _note_limits(self, result: StepResult) -> None:
        """Joints held at a position limit: a warning when the set changes, WARN in
        /diagnostics while it is not empty."""
        at = [self.robot.joint_names[i] for i in np.flatnonzero(result.at_limit)]
        if at != self._at_limit:
            if at:
                self.get_logger().warning(f"joints held at a position limit: {at}")
            else:
                self.get_logger().info("no joint at a position limit any more")
            self._at_limit = at
            self._report(event=f"joints at a position limit: {at}")

    def _hold(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        try:
            tau = self.controller.hold(q, qd, self._p["hold_damping"])
            if self._hold_q is not None and self._p["hold_stiffness"] > 0:
                limit = self._options.torque_limit
                tau = np.clip(tau + self._p["hold_stiffness"] * (self._hold_q - q), -limit, limit)
            return tau
        except FloatingPointError as exc:
            self.get_logger().error(f"hold torque not finite ({exc}): zero torque")
            return np.zeros(self.robot.n)

    def _on_transition(self, tr: Transition) -> None:
        text = f"{tr.previous.value} -> {tr.state.value}: {tr.reason}"
        stopped = tr.state in (State.HOLD, State.FAULT) and self._joint is not None
        if tr.previous is State.TRACKING or not stopped:
            self._hold_q = self._joint[0].copy() if stopped else None
        if tr.state is State.TRACKING:
            self.get_logger().info(text)
            latest = self.rates.latest  # no stale ẏ: restart the rates from the newest sample
            self.rates.reset()
            if latest is not None:
                self.rates.add_feature(*latest)
            self._last_track_t = None
        elif tr.state is State.FAULT:
            self.get_logger().error(text)
        else:
            self.get_logger().warning(text)
        self._report(event=text)

    def destroy_node(self) -> None:
        self._state.destroy()
        super().destroy_node()


def main(argv: list[str] | None = None) -> int:
    return run(ControllerNode, argv)


if __name__ == "__main__":
    sys.exit(main())
