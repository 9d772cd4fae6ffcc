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
from dataclasses import fields
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Point, PointStamped, Vector3, Vector3Stamped
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from vtrack_ros import topics
from vtrack_ros.core.camera import Camera, intrinsic_matrix
from vtrack_ros.core.controller import StepResult, TrackingController
from vtrack_ros.core.estimators import RATE_ESTIMATORS, FeatureRates
from vtrack_ros.core.gains import CONTROLLER_TYPES, ControllerOptions, GainError, Gains
from vtrack_ros.core.robot import ModelError, RobotModel
from vtrack_ros.core.supervisor import (
    Inputs,
    Limits,
    State,
    Supervisor,
    Transition,
    feature_problem,
    joint_sample,
    result_problem,
)
from vtrack_ros.nodes.params import Param, ParameterError, declare, watch
from vtrack_ros.nodes.runtime import ERROR, OK, WARN, diagnostic, run, seconds
from vtrack_ros.paths import config_path

THROTTLE = 2.0  # s between repeated warnings
G = Gains()  # defaults of the gains
GAIN_NAMES = tuple(f.name for f in fields(Gains))
STRUCTURE = dict(read_only=True)  # fixed at start: changing them needs a new node
LIMITS = ("feature_timeout", "joint_state_timeout", "stamp_tolerance", "fault_retry")

PARAMS = (
    Param("controller_type", "paper", "the paper's controller or a baseline",
          choices=CONTROLLER_TYPES, **STRUCTURE),
    Param("rate_hz", 100.0, "control rate (timer mode) [Hz]", min=1.0, max=10000.0, **STRUCTURE),
    Param("joints", ["joint1", "joint2", "joint3"],
          "controlled joints, the order of the published efforts; [] = all of the URDF",
          **STRUCTURE),
    Param("robot_description", "", "URDF XML (takes precedence over urdf_path)", **STRUCTURE),
    Param("urdf_path", "", "URDF file; empty: the package's config/arm3dof.urdf", **STRUCTURE),
    Param("camera_frame", "camera_optical_frame", "URDF frame the camera is mounted on",
          **STRUCTURE),
    Param("hand_eye", [], "camera pose in camera_frame, 4x4 row-major (16); [] = identity",
          lengths=(0, 16), **STRUCTURE),
    Param("base_frame", "", "frame_id of object_estimate; empty: the URDF's root link",
          **STRUCTURE),
    Param("use_camera_info", True, "take intrinsics and image size from camera_info",
          **STRUCTURE),
    Param("intrinsics", [], "fx, fy, cx, cy [px] overriding camera_info; [] = camera_info",
          lengths=(0, 4), **STRUCTURE),
    Param("image_size", [], "width, height [px] overriding camera_info; [] = camera_info",
          lengths=(0, 2), min=1.0, **STRUCTURE),
    Param("y_d", [], "desired image position u, v [px]; [] = the principal point",
          lengths=(0, 2)),
    Param("phi0", [], "initial φ̂ in the model's order (10 per body, armature, friction "
          "per joint); [] = the URDF's", **STRUCTURE),
    Param("phi0_scale", 1.0, "factor on the initial φ̂", min=0.0, exclusive_min=True,
          **STRUCTURE),
    Param("x_hat0", [], "initial x̂ in the base frame [m]; [] = on the first measured ray at "
          "nominal_depth", lengths=(0, 3), **STRUCTURE),
    Param("torque_limit", [], "|τ| limit per joint in joints order [N m]; [] = the URDF's",
          min=0.0, exclusive_min=True, **STRUCTURE),
    Param("lam", G.lam, "λ of s_y = ẏ + λ Δy [1/s], per image axis", min=0.0,
          exclusive_min=True, per_axis=2),
    Param("K1", G.K1, "joint gain on s_q [N m s/rad], per joint", min=0.0, exclusive_min=True,
          per_axis=0),
    Param("K2", G.K2, "image gain on D̂ᵀ ẑ s_y, per image axis", min=0.0, per_axis=2),
    Param("K3", G.K3, "gain of sgn(s_q) [N m], per joint", min=0.0, per_axis=0),
    Param("boundary", G.boundary, "boundary layer of sgn(s_q) [rad/s]; 0 = sgn", min=0.0),
    Param("K4", G.K4, "observer gain [1/s], per image axis", min=0.0, exclusive_min=True,
          per_axis=2),
    Param("adapt_gain", G.adapt_gain, "adaptation gain γ: K5⁻¹ = γ diag(scale²); 0 = none",
          min=0.0),
    Param("accel_weight", G.accel_weight, "weight of the estimated-acceleration part of q̈_r",
          min=0.0, max=1.0),
    Param("pinv_damping", G.pinv_damping, "damping μ of the pseudo-inverse of D̂ [px m/rad]",
          min=0.0, exclusive_min=True),
    Param("phi_bound", G.phi_bound, "|φ̂ − φ̂(0)| ≤ phi_bound · scale; 0 = unbounded", min=0.0),
    Param("ibvs_kv", G.ibvs_kv, "kinematic_ibvs: velocity loop gain [1/s]", min=0.0,
          exclusive_min=True),
    Param("nominal_depth", G.nominal_depth, "depth of the initial x̂ on the first ray [m]",
          min=0.0, exclusive_min=True),
    Param("rate_estimator", "ego_motion", "how ẏ, ÿ are estimated", choices=RATE_ESTIMATORS,
          **STRUCTURE),
    Param("rate_window", 0.1, "window of the rate fit [s]", min=0.0, exclusive_min=True,
          max=10.0, **STRUCTURE),
    Param("rate_degree", 2, "degree of the rate fit", min=1, max=2, **STRUCTURE),
    Param("max_image_accel", 5000.0, "bound on |ÿ| of the rate fit [px/s²]; 0 = none",
          min=0.0, **STRUCTURE),
    Param("feature_timeout", 0.2, "hold when the newest feature is older [s]", min=0.0,
          exclusive_min=True),
    Param("joint_state_timeout", 0.1, "hold when the newest joint state is older [s]",
          min=0.0, exclusive_min=True),
    Param("stamp_tolerance", 0.05, "how far a feature stamp may be ahead of the clock [s]",
          min=0.0),
    Param("fault_retry", 1.0, "s in fault before tracking is tried again; 0 = stay", min=0.0),
    Param("hold_damping", 0.2, "joint damping of the hold torque [N m s/rad]", min=0.0),
    Param("hold_stiffness", 0.0, "hold: stiffness toward the joint position at which hold began "
          "[N m/rad]; 0 = gravity compensation and damping only", min=0.0),
    Param("publish_ros2_control", False, "also publish /effort_controller/commands",
          **STRUCTURE),
    Param("sync_inputs", False, "step on each joint state (bridge lockstep) instead of a timer",
          **STRUCTURE),
    Param("sync_wait", 0.05, "sync: wall s to wait for the feature of a joint state's stamp",
          min=0.0, exclusive_min=True, max=10.0, **STRUCTURE),
    Param("stall_timeout", 1.0, "sync: wall s without a joint state before hold and a report "
          "(the sim clock stands still when the bridge is gone)", min=0.0, exclusive_min=True,
          **STRUCTURE),
    Param("diagnostics_period", 1.0, "period of /diagnostics [s]", min=0.01, max=3600.0,
          **STRUCTURE),
)  # fmt: skip


def load_robot(p: dict[str, Any]) -> RobotModel:
    """The controller's robot model; raises ParameterError naming the parameter at fault."""
    source = "robot_description" if p["robot_description"] else "urdf_path"
    try:
        urdf = p["robot_description"] or p["urdf_path"] or str(config_path("arm3dof.urdf"))
        joints = p["joints"] or None
        if joints and len(set(joints)) != len(joints):
            raise ParameterError(f"parameter 'joints': a joint is named twice in {joints}")
        return RobotModel.from_urdf(urdf, p["camera_frame"], joints)
    except (ModelError, FileNotFoundError) as exc:
        text = str(exc)
        name = {"frame": "camera_frame", "joint": "joints"}.get(text.split(" ")[0], source)
        raise ParameterError(f"parameter '{name}': {text}") from None


def gains_from(p: dict[str, Any], n: int, base: Gains = G) -> Gains:
    """Gains from parameter values (only those named in ``p`` change ``base``)."""
    changes = {k: v for k, v in p.items() if k in GAIN_NAMES}
    for name, value in changes.items():
        try:
            base.with_values(**{name: value}).validated(n)
        except GainError as exc:
            raise ParameterError(f"parameter '{name}': {exc}") from None
    try:
        return base.with_values(**changes).validated(n)
    except GainError as exc:
        raise ParameterError(f"parameters {sorted(changes)}: {exc}") from None


def hand_eye(p: dict[str, Any]) -> np.ndarray:
    """T_ec (4, 4) from the row-major parameter (identity when empty), checked."""
    T = np.asarray(p["hand_eye"], dtype=float).reshape(4, 4) if p["hand_eye"] else np.eye(4)
    try:
        return Camera.from_intrinsics(1.0, 1.0, 0.0, 0.0, T_ec=T).T_ec
    except ValueError as exc:
        raise ParameterError(f"parameter 'hand_eye': {exc}") from None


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
        self._gains = gains_from(p, n, Gains())
        self._options = ControllerOptions(p["controller_type"], self._torque_limit(p))
        self._phi0 = self._initial_phi(p)
        self._T_ec = hand_eye(p)
        self._base_frame = p["base_frame"] or self.robot.model.frames[1].name
        fixed = self._camera_from_params(p)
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
             "dropped_joint_states", "dropped_features", "dropped_camera_info", "faults"), 0,
        )  # fmt: skip
        self._compute: list[float] = []

        self._pub_effort = self.create_publisher(JointState, topics.EFFORT_COMMAND, 10)
        self._pub_array = (
            self.create_publisher(Float64MultiArray, topics.EFFORT_CONTROLLER, 10)
            if p["publish_ros2_control"]
            else None
        )
        pub = self.create_publisher
        self._pub_vec = {
            name: pub(Vector3Stamped, name, 10)
            for name in (topics.IMAGE_ERROR, topics.S_Y, topics.XI, topics.Z_HAT, topics.TIMING)
        }
        self._pub_object = pub(PointStamped, topics.OBJECT_ESTIMATE, 10)
        self._pub_phi = pub(Float64MultiArray, topics.PHI_HAT, 10)
        self._pub_diag = pub(DiagnosticArray, topics.DIAGNOSTICS, 10)
        self.create_subscription(JointState, topics.JOINT_STATES, self._on_joint_state, 10)
        self.create_subscription(PointStamped, topics.FEATURE, self._on_feature, 10)
        self.create_subscription(CameraInfo, topics.CAMERA_INFO, self._on_camera_info, 10)
        self.create_timer(self._period, self._on_timer)
        steady = Clock(clock_type=ClockType.STEADY_TIME)  # goes on while sim time stands still
        self.create_timer(p["diagnostics_period"], self._report, clock=steady)
        if self._sync:
            self.create_timer(p["stall_timeout"] / 4, self._on_stall_check, clock=steady)
        self._sync_timer = self.create_timer(p["sync_wait"], self._on_sync_wait, clock=steady)
        self._sync_timer.cancel()
        watch(self, PARAMS, self._on_change)
        trigger = "each joint state" if self._sync else f"{p['rate_hz']:g} Hz timer"
        camera = "parameters" if self.camera_ready else "camera_info"
        self.get_logger().info(
            f"{p['controller_type']} controller, joints {self._joints}, steps on {trigger}, "
            f"camera from {camera}"
        )

    # --- start-up ---------------------------------------------------------------------------

    def _torque_limit(self, p: dict[str, Any]) -> np.ndarray:
        if not p["torque_limit"]:
            return self.robot.effort_limit
        if len(p["torque_limit"]) != self.robot.n:
            raise ParameterError(
                f"parameter 'torque_limit': {len(p['torque_limit'])} values for "
                f"{self.robot.n} joints {self._joints}"
            )
        limit = np.empty(self.robot.n)
        limit[self._out] = p["torque_limit"]
        return limit

    def _initial_phi(self, p: dict[str, Any]) -> np.ndarray:
        phi = np.asarray(p["phi0"], dtype=float) if p["phi0"] else self.robot.phi
        if phi.shape != (self.robot.n_phi,):
            raise ParameterError(
                f"parameter 'phi0': {phi.size} values, the model has {self.robot.n_phi}: "
                + ", ".join(self.robot.phi_names)
            )
        return phi * p["phi0_scale"]

    def _camera_from_params(
        self, p: dict[str, Any], k: np.ndarray | None = None, size: tuple[int, int] | None = None
    ) -> Camera | None:
        """The camera from parameters, completed by camera_info's ``k`` (3, 3) and size."""
        if not p["use_camera_info"]:
            for name in ("intrinsics", "image_size"):
                if not p[name]:
                    raise ParameterError(f"parameter '{name}': needed with use_camera_info false")
        if p["intrinsics"]:
            try:
                intrinsic_matrix(*p["intrinsics"])
            except ValueError as exc:
                raise ParameterError(f"parameter 'intrinsics': {exc}") from None
        fx_fy_cx_cy = p["intrinsics"] or (
            None if k is None else [k[0, 0], k[1, 1], k[0, 2], k[1, 2]]
        )
        wh = [round(v) for v in p["image_size"]] or (None if size is None else list(size))
        if fx_fy_cx_cy is None or wh is None:
            return None
        return Camera.from_intrinsics(*fx_fy_cx_cy, *wh, T_ec=self._T_ec)  # ValueError: bad k

    def _make_controller(self, camera: Camera) -> TrackingController:
        y_d = np.asarray(self._p["y_d"], dtype=float) if self._p["y_d"] else None
        controller = TrackingController(
            self.robot, camera, self._gains, self._options, self._phi0, y_d
        )
        if self._p["x_hat0"]:
            controller.reset(np.asarray(self._p["x_hat0"], dtype=float))
        return controller

    # --- inputs -----------------------------------------------------------------------------

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _drop(self, kind: str, reason: str) -> None:
        self.counts[f"dropped_{kind}"] += 1
        self.get_logger().warning(f"{kind} dropped: {reason}", throttle_duration_sec=THROTTLE)

    def _on_joint_state(self, msg: JointState) -> None:
        sample = joint_sample(msg.name, msg.position, msg.velocity, self.robot.joint_names)
        if isinstance(sample, str):
            self._drop("joint_states", sample)
            return
        self._joint = (*sample, self._now())
        self._joint_stamp = seconds(msg.header.stamp)
        self._joint_wall = time.monotonic()
        self._stalled = False
        if not self._sync:
            return
        t = seconds(msg.header.stamp)
        self._pending = (t, msg.header.stamp)
        if self._seen >= t:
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
        pending = self._pending
        if pending is not None and self._seen >= pending[0]:
            self._answer_pending()

    def _on_camera_info(self, msg: CameraInfo) -> None:
        if self.camera_ready:
            return
        k = np.asarray(msg.k, dtype=float).reshape(3, 3)
        try:
            camera = self._camera_from_params(self._p, k, (msg.width, msg.height))
        except ValueError as exc:
            self._drop("camera_info", str(exc))
            return
        if camera is None or msg.width == 0 or msg.height == 0:
            self._drop("camera_info", f"no image size ({msg.width}x{msg.height})")
            return
        self.controller = self._make_controller(camera)
        self.camera_ready = True
        latest = self.rates.latest
        self._outside = latest is not None and not camera.in_image(latest[1])
        self.get_logger().info(
            f"camera from camera_info: K {np.round(camera.K[:2].ravel(), 2).tolist()}, "
            f"{camera.width}x{camera.height}, y_d {self.controller.y_d.tolist()}"
        )

    def _on_change(self, changed: dict[str, Any]) -> str | None:
        try:
            gains = gains_from(changed, self.robot.n, self.controller.gains)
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
        """Timer mode: one period. Sync mode: a watchdog, hold commands once joint states stop
        (a fresh joint state is answered by its own step, with its stamp)."""
        now = self._now()
        joint_stale = self._joint is not None and (
            now - self._joint[2] > self.supervisor.limits.joint_state_timeout
        )
        if not self._sync or joint_stale:
            self._control(self._sample_time(now), self.get_clock().now().to_msg())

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
        self._publish(now, self.get_clock().now().to_msg(), tau, None, 0.0, now)

    def _on_sync_wait(self) -> None:
        self._sync_timer.cancel()
        if self._pending is not None:
            self._answer_pending()

    def _answer_pending(self) -> None:
        self._sync_timer.cancel()
        t, stamp = self._pending
        self._pending = None
        self._control(t, stamp)

    # --- one period -------------------------------------------------------------------------

    def _control(self, t: float, stamp: Any) -> None:
        """Command for sample time ``t`` [s] (the clock, or the joint state's stamp in sync)."""
        start = time.perf_counter()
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
        self._publish(t, stamp, tau, result, compute, now)

    def _track(self, t: float, q: np.ndarray, qd: np.ndarray, now: float) -> StepResult | None:
        last = self._last_track_t
        dt = t - last if last is not None and 0 < t - last <= 5 * self._period else self._period
        controller = self.controller
        try:
            y, yd, ydd, qdd = self.rates.at(t, qd, lambda y: controller.image_jacobian(q, y))
            result = controller.step(q, qd, y, yd, dt, qdd=qdd, ydd=ydd)
            problem = result_problem(result)
        except (FloatingPointError, ValueError, np.linalg.LinAlgError) as exc:
            problem = f"controller step failed: {exc}"
        if problem is None:
            self._last_track_t = t
            return result
        self.counts["faults"] += 1
        if not np.all(np.isfinite(controller.phi_hat)):
            controller.phi_hat = controller.phi0.copy()
        controller.reset(np.asarray(self._p["x_hat0"], dtype=float) if self._p["x_hat0"] else None)
        self._on_transition(self.supervisor.fail(now, problem))
        return None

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

    def _publish(
        self,
        t: float,
        stamp: Any,
        tau: np.ndarray,
        result: StepResult | None,
        compute: float,
        now: float,
    ) -> None:
        effort = tau[self._out].tolist()
        command = JointState(name=list(self._joints), effort=effort)
        command.header.stamp = stamp
        self._pub_effort.publish(command)
        if self._pub_array is not None:
            self._pub_array.publish(Float64MultiArray(data=effort))
        period = np.nan if self._last_t is None else t - self._last_t
        self._last_t = t
        self.counts["steps" if result is not None else "hold_steps"] += 1
        self.counts["overruns"] += compute > self._period
        self.counts["late_periods"] += bool(period > 1.5 * self._period)
        self._compute.append(compute)
        latest = self.rates.latest
        age = np.nan if latest is None else now - latest[0]
        vec = self._pub_vec
        vec[topics.TIMING].publish(_vector(stamp, compute, period, age))
        phi = Float64MultiArray(data=self.controller.phi_hat.tolist())
        phi.layout.dim = [MultiArrayDimension(label="phi_hat", size=len(phi.data), stride=1)]
        self._pub_phi.publish(phi)
        if result is None:
            return
        self.counts["saturated"] += result.saturated
        vec[topics.IMAGE_ERROR].publish(_vector(stamp, *result.dy))
        vec[topics.S_Y].publish(_vector(stamp, *result.s_y))
        vec[topics.XI].publish(_vector(stamp, *result.xi))
        vec[topics.Z_HAT].publish(_vector(stamp, result.z_hat))
        x = PointStamped(point=Point(x=result.x_hat[0], y=result.x_hat[1], z=result.x_hat[2]))
        x.header.stamp, x.header.frame_id = stamp, self._base_frame
        self._pub_object.publish(x)

    def _report(self, event: str | None = None) -> None:
        """/diagnostics: state, counts, compute time since the last report; also on events."""
        state = self.supervisor.state
        level = {State.TRACKING: OK, State.FAULT: ERROR}.get(state, WARN)
        compute = self._compute
        if event is None:
            self._compute = []
        values: dict[str, object] = {
            "state": state.value,
            "reason": self.supervisor.reason,
            "transitions": self.supervisor.transitions,
            **self.counts,
            "compute_median_ms": f"{1e3 * statistics.median(compute):.3f}" if compute else "nan",
            "compute_max_ms": f"{1e3 * max(compute):.3f}" if compute else "nan",
        }
        if event is not None:
            values["event"] = event
        self._pub_diag.publish(diagnostic(self, level, f"{state.value}: {self.supervisor.reason}",
                                          values))  # fmt: skip


def _vector(stamp: Any, x: float, y: float = 0.0, z: float = 0.0) -> Vector3Stamped:
    msg = Vector3Stamped(vector=Vector3(x=float(x), y=float(y), z=float(z)))
    msg.header.stamp = stamp
    return msg


def main(argv: list[str] | None = None) -> int:
    return run(ControllerNode, argv)


if __name__ == "__main__":
    sys.exit(main())
