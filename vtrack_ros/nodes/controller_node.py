"""The controller node: the paper's observer, adaptation and torque law over ROS 2.

Subscribes ``/joint_states`` (matched by name to the ``joints`` parameter; extra joints
ignored), ``/vtrack/feature`` (PointStamped u, v [px], stamped with the image time) and
``/camera/camera_info`` (intrinsics; the ``intrinsics`` / ``image_size`` parameters override).
Every period it publishes ``/vtrack/effort_command`` (JointState: names in ``joints`` order,
efforts), optionally ``/effort_controller/commands`` (Float64MultiArray, same order), its
state (image error, s_y, ξ, ẑ, x̂ in the base frame, φ̂, timing) and ``/diagnostics``.

Triggers: a timer at ``rate_hz`` on the node clock (sim time with ``use_sim_time``), or, with
``sync_inputs`` (the bridge's lockstep), a joint state stamped t together with the feature
stamped t, or ``sync_wait`` wall seconds after that joint state if no such feature comes; the
command then carries the joint state's stamp t. In sync mode the timer only acts as a watchdog
(hold commands, stamped with the clock, once joint states stop).

The math is :class:`~vtrack_ros.core.controller.TrackingController` with ẏ, ÿ from
:class:`~vtrack_ros.core.estimators.FeatureRates`, exactly as in ``vtrack simulate``; the
states and input rules are :mod:`vtrack_ros.core.supervisor`. Before the first joint state
there is nothing to command and nothing is published.
"""

from __future__ import annotations

import statistics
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

from vtrack_ros import cdr, topics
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
    effort_sample,
    feature_problem,
    joint_sample,
    result_problem,
)
from vtrack_ros.nodes.controller_outputs import StateOutputs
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
from vtrack_ros.nodes.runtime import (
    ERROR,
    OK,
    WARN,
    diagnostic,
    run,
    seconds,
    take_all,
)

THROTTLE = 2.0  # s between repeated warnings
FIRST_WAIT = 10  # sync: the first step waits up to this many sync_wait for its inputs
BACKLOG = 1.5  # sync: periods a joint state's stamp may be behind the clock before it is skipped
CLOCK_LAG = 5.0  # s: joint states stamped further ahead of the node clock are on another clock


class ControllerNode(Node):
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

    # --- start-up ---------------------------------------------------------------------------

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

    # --- inputs -----------------------------------------------------------------------------

    def _now(self) -> float:
        """The node clock, or the newest joint state's stamp when that is ahead of it by less
        than CLOCK_LAG: a realtime node whose /clock lags (rclpy's best-effort, depth-1 /clock
        subscription fell 0.1-1.2 s behind the joint states on a loaded machine; fresh
        features were then dropped as "stamped in the future" and the loop diverged)."""
        now = self.get_clock().now().nanoseconds * 1e-9
        return self._joint_stamp if 0.0 < self._joint_stamp - now <= CLOCK_LAG else now

    def _drop(self, kind: str, reason: str) -> None:
        self.counts[f"dropped_{kind}"] += 1
        self.get_logger().warning(f"{kind} dropped: {reason}", throttle_duration_sec=THROTTLE)

    def _on_joint_state(self, msg: JointState) -> None:
        sample = joint_sample(msg.name, msg.position, msg.velocity, self.robot.joint_names)
        if isinstance(sample, str):
            self._drop("joint_states", sample)
            return
        self._joint_stamp = seconds(msg.header.stamp)
        self._joint = (*sample, self._now())
        if self._delay is not None:
            effort = effort_sample(msg.name, msg.effort, self._joints)
            if effort is not None:
                self._delay.observe(self._joint_stamp, effort)
        self._joint_wall = time.monotonic()
        self._stalled = False
        behind = self._now() - self._joint_stamp
        if BACKLOG * self._period < behind <= self.supervisor.limits.joint_state_timeout:
            # the clock is ahead: a newer joint state is queued behind this one (the node
            # fell behind, descheduled on a loaded machine); step on that one, not on each
            # (timer mode too: after a 0.3 s stall it stepped on each of the ten queued ones)
            self.counts["skipped_joint_states"] += 1
            return
        if not self._sync:
            if self._due:  # the timer ticked before this joint state came
                self._on_timer()
            return
        late = self._pending is not None
        self._pending = (self._joint_stamp, msg.header.stamp)
        if late or self._sync_ready():
            # late: the previous joint state never got its feature (realtime). This one is
            # answered at once, with its own stamp and data (the older one is superseded),
            # so that joint states every period cannot keep postponing the sync_wait timer
            self._answer_pending()
        else:
            self._sync_timer.reset()

    def _on_feature(self, msg: PointStamped) -> None:
        t, y = seconds(msg.header.stamp), np.array([msg.point.x, msg.point.y])
        problem = feature_problem(y[0], y[1], t, self._now(), self.supervisor.limits)
        latest = self.rates.latest
        if problem is None and latest is not None and t <= latest[0]:
            problem = f"stamp {t:.3f} s not newer than the last feature's {latest[0]:.3f} s"
        if problem is None and self.camera_ready and not self.controller.camera.in_image(y):
            self._outside = True
            problem = f"({y[0]:.1f}, {y[1]:.1f}) outside the image"
        if problem is not None:
            self._drop("features", problem)
        else:
            self._outside = False
            self.rates.add_feature(t, y)
        # sync: the feature of the pending joint state's stamp (even a bad one) is in
        if t <= self._now() + self.supervisor.limits.stamp_tolerance:
            self._seen = max(self._seen, t)
        if self._sync_ready():
            self._answer_pending()

    def _on_camera_info(self, msg: CameraInfo) -> None:
        if self.camera_ready:
            return
        k = np.asarray(msg.k, dtype=float).reshape(3, 3)
        try:
            camera = camera_from_params(self._p, self._T_ec, k, (msg.width, msg.height))
        except ValueError as exc:
            self._drop("camera_info", str(exc))
            return
        if camera is None or msg.width == 0 or msg.height == 0:
            self._drop("camera_info", f"no image size ({msg.width}x{msg.height})")
            return
        self.controller = self._make_controller(camera)
        self.camera_ready = True
        # the model is fixed from now on: no more camera_info (100 Hz from the bridge, each
        # deserialised for nothing, CPU a loaded machine takes from the control loop)
        self.destroy_subscription(self._info_sub)
        latest = self.rates.latest
        self._outside = latest is not None and not camera.in_image(latest[1])
        self.get_logger().info(
            f"camera from camera_info: K {np.round(camera.K[:2].ravel(), 2).tolist()}, "
            f"{camera.width}x{camera.height}, y_d {self.controller.y_d.tolist()}"
        )
        if self._sync_ready():
            self._answer_pending()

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

    # --- triggers ---------------------------------------------------------------------------

    def _on_timer(self) -> None:
        """Timer mode: one period, on the newest joint state; when that was stepped on
        already, on the next one as soon as it comes (a second step on one sample integrated
        x̂ and φ̂ over a period twice; skipping it held the command two periods: on sim time
        the timer ticks with /clock, just before the period's joint state). Sync mode: a
        watchdog, hold commands once joint states stop (a fresh joint state is answered by
        its own step, with its stamp)."""
        now = self._now()
        joint_stale = self._joint is not None and (
            now - self._joint[2] > self.supervisor.limits.joint_state_timeout
        )
        if self._sync and not joint_stale:
            return
        t = self._sample_time(now)
        if not joint_stale and t == self._last_t:
            self._due = True  # stepped on already: step on the next joint state when it comes
            return
        self._due = False
        self._control(t, self.get_clock().now().to_msg())

    def _sample_time(self, now: float) -> float:
        """Timer mode: the time the step is for. The fresh joint state's stamp, so that q, q̇
        and the image extrapolated to that time agree (stepping at the clock with a state up
        to a period older made the real-time loop diverge); the clock when the stamp is unset
        or not within joint_state_timeout of it (another clock)."""
        stamp = self._joint_stamp
        if stamp > 0 and abs(now - stamp) <= self.supervisor.limits.joint_state_timeout:
            return stamp
        return now

    def _on_stall_check(self) -> None:
        """Sync: joint states (and with them sim time) stopped: hold at the last position,
        say so; the next joint state is judged as usual."""
        silent = time.monotonic() - self._joint_wall
        if self._stalled or self._joint is None or silent <= self._p["stall_timeout"]:
            return
        self._stalled = True
        now = self._now()
        reason = f"no joint state for {silent:.1f} s wall time (bridge or driver stopped?)"
        transition = self.supervisor.stall(now, reason)
        if transition is not None:
            self._on_transition(transition)
        else:
            self._report(event=reason)
        q = self._joint[0]
        tau = self._hold(q, np.zeros_like(q))
        stamp = self.get_clock().now().to_msg()
        self._send(now, stamp, tau, tracking=False)
        self._publish(now, stamp, None, 0.0, now)

    def _sync_ready(self) -> bool:
        """Sync: the pending joint state has its feature and the camera model is known (the
        bridge's first camera_info may be taken after the first joint state and feature);
        otherwise the step waits, at most sync_wait. With sync_wait 0 it never waits."""
        pending = self._pending
        if pending is None:
            return False
        return self._p["sync_wait"] == 0 or (self._seen >= pending[0] and self.camera_ready)

    def _on_sync_wait(self) -> None:
        """sync_wait is over. Before the first feature and camera model ever came (the vision
        node's first frame takes longest) the first step waits up to FIRST_WAIT sync_waits."""
        self._first_waits += 1
        first = self._seen == -np.inf or not self.camera_ready
        if first and self._pending is not None and self._first_waits < FIRST_WAIT:
            return  # the timer fires again after another sync_wait
        self._sync_timer.cancel()
        if self._pending is not None:
            self._answer_pending()

    def _answer_pending(self) -> None:
        self._sync_timer.cancel()
        t, stamp = self._pending
        self._pending = None
        self._control(t, stamp)

    # --- one period -------------------------------------------------------------------------

    def _take_features(self) -> None:
        """Take every feature still queued before a step. The executor runs one callback per
        subscription and pass: a node that fell behind (start-up, a loaded machine) stepped
        with a backlog of features, on one 0.1 s old while newer ones waited."""
        for msg, _ in take_all(self._feature_sub):
            self._on_feature(msg)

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

    # --- outputs ----------------------------------------------------------------------------

    def _send(self, t: float, stamp: Any, tau: np.ndarray, tracking: bool) -> None:
        """The command τ (n,) for sample time ``t`` [s] on the effort topics; ``tracking``:
        the law's (else a hold's)."""
        self.counts["steps" if tracking else "hold_steps"] += 1
        effort = tau[self._out].tolist()
        self._pub_effort.publish(
            cdr.joint_state((stamp.sec, stamp.nanosec), self._joints, effort=effort)
        )
        if self._delay is not None:
            self._delay.sent(t, np.array(effort))
        if self._pub_array is not None:
            self._pub_array.publish(cdr.float64_array(effort))

    def _publish(
        self, t: float, stamp: Any, result: StepResult | None, compute: float, now: float
    ) -> None:
        """The period's counts, and its state when due (after :meth:`_send`); ``compute``
        [s]: the step's time, up to the command and of its update after."""
        period = np.nan if self._last_t is None else t - self._last_t
        self._last_t = t
        self.counts["overruns"] += compute > self._period
        self.counts["late_periods"] += bool(period > 1.5 * self._period)
        self._compute.append(compute)
        if result is not None:
            self.counts["saturated"] += result.saturated
        if not self._state.due():
            return
        latest = self.rates.latest
        age = np.nan if latest is None else now - latest[0]
        view = None
        if self._joint is not None:
            view = (self.robot, self.controller.camera, self._joint[0], self.controller.y_d)
        self._state.publish(stamp, (compute, period, age), self.controller.phi_hat, result, view)

    def destroy_node(self) -> None:
        self._state.destroy()
        super().destroy_node()

    def _report(self, event: str | None = None) -> None:
        """/diagnostics: state, counts, compute time since the last report; also on events.
        Every report repeats the last event (``last_event``, ``last_event_stamp`` [s])."""
        state = self.supervisor.state
        # waiting for the first inputs is the normal start-up, not a warning; hold is
        level = {State.TRACKING: OK, State.WAITING: OK, State.FAULT: ERROR}.get(state, WARN)
        if level == OK and self._at_limit:
            level = WARN
        compute, horizons = self._compute, self._horizons
        if event is None:
            self._compute, self._horizons = [], []
        values: dict[str, object] = {
            "state": state.value,
            "reason": self.supervisor.reason,
            "transitions": self.supervisor.transitions,
            **self.counts,
            "compute_median_ms": f"{1e3 * statistics.median(compute):.3f}" if compute else "nan",
            "compute_max_ms": f"{1e3 * max(compute):.3f}" if compute else "nan",
            "prediction_median_ms": f"{1e3 * statistics.median(horizons):.3f}"
            if horizons
            else f"{1e3 * self.controller.gains.prediction:.3f}",
            "at_position_limit": ", ".join(self._at_limit),
        }
        if event is not None:
            values["event"] = event
            # the node's time as the supervisor sees it: a restarted node's /clock can still
            # be 0 at its first transition (two controllers' starts then had one stamp)
            self._last_event = (event, f"{self._now():.9f}")
        if self._last_event is not None:
            values["last_event"], values["last_event_stamp"] = self._last_event
        message = f"{state.value}: {self.supervisor.reason}"
        if self._at_limit:
            message += f"; at a position limit: {', '.join(self._at_limit)}"
        self._pub_diag.publish(diagnostic(self, level, message, values))


def main(argv: list[str] | None = None) -> int:
    return run(ControllerNode, argv)


if __name__ == "__main__":
    sys.exit(main())
