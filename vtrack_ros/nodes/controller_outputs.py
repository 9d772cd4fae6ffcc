"""What the controller node publishes: the command, its state topics and /diagnostics.

The command (:class:`ControllerOutputs`, mixed into the node): ``/vtrack/effort_command``
(JointState: names in ``joints`` order, efforts) and, with ``publish_ros2_control``,
``/effort_controller/commands`` (Float64MultiArray, same order); the period's counts and
timing; ``/diagnostics`` every ``diagnostics_period`` and on each event.

The state (:class:`StateOutputs`), per published period (every ``state_decimation``-th
command): ``/vtrack/timing`` (compute time, period, feature age), ``/vtrack/phi_hat`` and,
while tracking, the image error, s_y, ξ, ẑ, x̂ (``/vtrack/object_estimate``, base frame) and,
with every ``markers_decimation``-th of those, the RViz markers (x̂, the true target from
``/vtrack/ground_truth/object`` when a simulator publishes it, the line of sight through the
feature). Message building only: the values come from the core's
:class:`~vtrack_ros.core.controller.StepResult`. All but the markers and /diagnostics go out
serialised by :mod:`vtrack_ros.cdr`, cheaper than a message object each.
"""

from __future__ import annotations

import statistics
from typing import Any

import numpy as np
from geometry_msgs.msg import PointStamped, Vector3Stamped
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray
from visualization_msgs.msg import MarkerArray

from vtrack_ros import cdr, topics
from vtrack_ros.core.camera import Camera
from vtrack_ros.core.controller import StepResult
from vtrack_ros.core.robot import RobotModel
from vtrack_ros.core.supervisor import State
from vtrack_ros.nodes import markers
from vtrack_ros.nodes.runtime import ERROR, OK, WARN, diagnostic, polled, side_node, take_newest

VECTORS = (topics.IMAGE_ERROR, topics.S_Y, topics.XI, topics.Z_HAT, topics.TIMING)


class StateOutputs:
    """The state publishers of ``node`` and the decimation of them."""

    def __init__(self, node: Node, p: dict[str, Any], base_frame: str) -> None:
        pub = node.create_publisher
        depth = topics.PERIOD_DEPTH
        self._vec = {name: pub(Vector3Stamped, name, depth) for name in VECTORS}
        self._object = pub(PointStamped, topics.OBJECT_ESTIMATE, depth)
        self._phi = pub(Float64MultiArray, topics.PHI_HAT, depth)
        self._markers = pub(MarkerArray, markers.TOPIC, depth) if p["publish_markers"] else None
        self._base_frame = base_frame
        self._state_every, self._markers_every = p["state_decimation"], p["markers_decimation"]
        self._periods = 0  # periods offered (state topics with every state_every-th)
        self._truth: np.ndarray | None = None  # (3,) base frame, from a simulator
        # the markers' true target: the newest, taken when markers go out (no callback each
        # period); without markers, no companion node
        self._side = side_node(node) if self._markers is not None else None
        self._truth_sub = (
            polled(node, self._side, PointStamped, topics.GROUND_TRUTH, 1) if self._side else None
        )

    def due(self) -> bool:
        """Count one period; whether its state goes out (every ``state_decimation``-th)."""
        self._periods += 1
        return (self._periods - 1) % self._state_every == 0

    def publish(
        self,
        stamp: Any,
        timing: tuple[float, float, float],
        phi_hat: np.ndarray,
        result: StepResult | None,
        view: tuple[RobotModel, Camera, np.ndarray, np.ndarray] | None,
    ) -> None:
        """The state of a period :meth:`due` said goes out.

        ``timing``: (compute [s], period [s], feature age [s]); ``phi_hat`` (p,); ``result``:
        the tracking step (None in hold: timing and φ̂ only); ``view``: (robot, camera, q (n,),
        y_d (2,)) for the markers, None without a joint state.
        """
        vec, at = self._vec, (stamp.sec, stamp.nanosec)
        vec[topics.TIMING].publish(cdr.stamped_xyz(at, "", timing))
        self._phi.publish(cdr.float64_array(phi_hat.tolist(), "phi_hat"))
        if result is None:
            return
        vec[topics.IMAGE_ERROR].publish(cdr.stamped_xyz(at, "", (*result.dy, 0.0)))
        vec[topics.S_Y].publish(cdr.stamped_xyz(at, "", (*result.s_y, 0.0)))
        vec[topics.XI].publish(cdr.stamped_xyz(at, "", (*result.xi, 0.0)))
        vec[topics.Z_HAT].publish(cdr.stamped_xyz(at, "", (result.z_hat, 0.0, 0.0)))
        self._object.publish(cdr.stamped_xyz(at, self._base_frame, result.x_hat.tolist()))
        published = (self._periods - 1) // self._state_every
        if self._markers is not None and view is not None and published % self._markers_every == 0:
            self._publish_markers(stamp, result, *view)

    def _publish_markers(
        self,
        stamp: Any,
        result: StepResult,
        robot: RobotModel,
        cam: Camera,
        q: np.ndarray,
        y_d: np.ndarray,
    ) -> None:
        """x̂, the true target (if known) and the line of sight through this step's feature."""
        taken = take_newest(self._truth_sub)
        if taken is not None:
            p = taken[0].point
            self._truth = np.array([p.x, p.y, p.z])
        T_e, _ = robot.kinematics(q)
        K = cam.K
        ray = markers.feature_ray(
            T_e @ cam.T_ec, (K[0, 0], K[1, 1], K[0, 2], K[1, 2]), result.dy + y_d
        )
        self._markers.publish(
            markers.tracking_markers(
                self._base_frame, stamp, result.x_hat, self._truth, ray,
                ray_length=2.0 * result.z_hat,
            )
        )  # fmt: skip

    def destroy(self) -> None:
        if self._side is not None:
            self._side.destroy_node()


class ControllerOutputs:
    """The command and /diagnostics of the controller node (:mod:`.controller_node`).

    A mixin: the publishers (``_pub_effort``, ``_pub_array``, ``_pub_diag``, ``_state``: a
    :class:`StateOutputs`), the counts and the supervisor are the node's, set up in its
    ``__init__``.
    """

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
