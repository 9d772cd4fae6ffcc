"""The controller node's inputs and what triggers its step (mixed into its node).

Inputs: ``/joint_states`` (matched by name to the model's joints), ``/vtrack/feature`` (u, v
[px], stamped with the image time) and ``/camera/camera_info`` until the camera model is
known; each is judged by :mod:`vtrack_ros.core.supervisor`'s input rules, a bad message
dropped, counted and logged.

Triggers: a timer at ``rate_hz`` on the node clock (sim time with ``use_sim_time``), or, with
``sync_inputs`` (the bridge's lockstep), a joint state stamped t together with the feature
stamped t, or ``sync_wait`` wall seconds after that joint state if no such feature comes; the
command then carries the joint state's stamp t. In sync mode the timer only acts as a watchdog
(hold commands, stamped with the clock, once joint states stop).
"""

from __future__ import annotations

import time

import numpy as np
from geometry_msgs.msg import PointStamped
from sensor_msgs.msg import CameraInfo, JointState

from vtrack_ros.core.supervisor import effort_sample, feature_problem, joint_sample
from vtrack_ros.nodes.controller_params import camera_from_params
from vtrack_ros.nodes.runtime import seconds, take_all

THROTTLE = 2.0  # s between repeated warnings
FIRST_WAIT = 10  # sync: the first step waits up to this many sync_wait for its inputs
BACKLOG = 1.5  # sync: periods a joint state's stamp may be behind the clock before it is skipped
CLOCK_LAG = 5.0  # s: joint states stamped further ahead of the node clock are on another clock


class ControllerInputs:
    """The input callbacks and triggers of the controller node (:mod:`.controller_node`).

    A mixin: the state (``_joint``, ``_joint_stamp``, ``_pending``, ``_seen``, ...) is the
    node's, set up in its ``__init__``; a step is the node's ``_control(t, stamp)``.
    """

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

    def _take_features(self) -> None:
        """Take every feature still queued before a step. The executor runs one callback per
        subscription and pass: a node that fell behind (start-up, a loaded machine) stepped
        with a backlog of features, on one 0.1 s old while newer ones waited."""
        for msg, _ in take_all(self._feature_sub):
            self._on_feature(msg)
