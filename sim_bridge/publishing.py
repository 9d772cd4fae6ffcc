"""What the bridge's node publishes each period, and its /diagnostics.

Period k: the camera frame (every ``frame_every`` periods, stamped with its capture time
``image.latency_frames`` frames back) with its camera_info, /clock (sim time modes),
/joint_states (not while ``paused``) and the target's true position, all stamped t_k and
serialised by :mod:`vtrack_ros.cdr`. /diagnostics: time mode, sim time, the real-time factor.
"""

from __future__ import annotations

import math
import time

import numpy as np
from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.time import Time
from sensor_msgs.msg import CameraInfo

from sim_bridge.params import camera_link
from sim_bridge.render import encode
from vtrack_ros import cdr

SLOW_RTF = 0.95  # realtime: /diagnostics WARN below this real-time factor
SAMPLES_KEPT = 1000  # published joint-state stamps remembered for the actuation delay


class Publishing:
    """The messages of :class:`sim_bridge.node.SimBridge`.

    A mixin: the publishers, the world and the period's counters are the node's.
    """

    def _sim_stamp(self) -> TimeMsg:
        return Time(nanoseconds=self.k * self.period_ns).to_msg()

    def _stamp(self) -> TimeMsg:
        """The stamp of the period published now: sim time, or the wall clock (wallclock)."""
        return self._sim_stamp() if self.sim_clock else self.get_clock().now().to_msg()

    def _report(self) -> None:
        """/diagnostics: time mode, sim time, the real-time factor since the last report."""
        now, sim = time.monotonic(), self.world.t
        last, self.rtf_window = self.rtf_window, (now, sim)
        rtf = (sim - last[1]) / (now - last[0]) if last and now > last[0] else math.nan
        running = not (self.holding or self.finished or self.startup is not None)
        target = self.pacer.factor
        slow = self.mode == "realtime" and running and rtf < SLOW_RTF * target
        message = "finished" if self.finished else "running" if running else "waiting"
        if slow:
            message = f"real-time factor {rtf:.2f}: slower than its target {target:g}"
        status = DiagnosticStatus(
            level=DiagnosticStatus.WARN if slow else DiagnosticStatus.OK,
            name="vtrack/sim_bridge",
            message=message,
            hardware_id="sim_bridge",
            values=[
                KeyValue(key=k, value=str(v))
                for k, v in (
                    ("time_mode", self.mode),
                    ("sim_time_s", f"{sim:.3f}"),
                    ("real_time_factor", f"{rtf:.3f}"),
                    ("target_real_time_factor", f"{target:g}"),
                    ("slipped_s", f"{self.pacer.slipped:.3f}"),
                    ("lockstep_timeouts", self.lockstep_timeouts),
                    ("actuation_delay_steps", self.delay_steps),
                )
            ],
        )
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self.pub_diagnostics.publish(msg)

    def _publish_clock(self, stamp: TimeMsg) -> None:
        self.pub_clock.publish(cdr.clock((stamp.sec, stamp.nanosec)))

    def _publish(self, stamp: TimeMsg, clock: bool) -> None:
        """Period ``stamp``'s messages; the camera frame first: the vision node's detection
        is the longest link of the lockstep chain, and it starts while the rest goes out.
        All serialised by :mod:`vtrack_ros.cdr`."""
        world = self.world
        if self.k % self.frame_every == 0:
            image = world.capture()
            self.frame_stamps.append(stamp)
            if image is not None:  # rendered image.latency_frames frames ago: its stamp then
                self._publish_image(image, self.frame_stamps[0])
        if clock:
            self._publish_clock(stamp)
        self.sampled[(stamp.sec, stamp.nanosec)] = world.steps
        if len(self.sampled) > SAMPLES_KEPT:
            del self.sampled[next(iter(self.sampled))]
        at = (stamp.sec, stamp.nanosec)
        if not self.paused:
            q, dq, tau = world.state()
            self.pub_joints.publish(
                cdr.joint_state(at, world.joint_names, q.tolist(), dq.tolist(), tau.tolist())
            )
        self.pub_truth.publish(cdr.stamped_xyz(at, world.base_frame, world.target().tolist()))

    def _publish_image(self, image: np.ndarray, stamp: TimeMsg) -> None:
        encoding = self.params["image.encoding"]
        data, step = encode(image, encoding)
        height, width = image.shape[:2]
        at = (stamp.sec, stamp.nanosec)
        prefix = cdr.image_prefix(
            at, camera_link(self.params), height, width, encoding, step, len(data)
        )
        self.pub_image.publish(b"".join((prefix, data)))
        self.pub_info.publish(cdr.with_stamp(self._info_raw, at))

    def _camera_info(self) -> CameraInfo:
        cam = self.world.camera
        K = cam.K
        info = CameraInfo(width=cam.width, height=cam.height, distortion_model="plumb_bob")
        info.header.frame_id = camera_link(self.params)
        info.k = K.ravel().tolist()
        info.d = [0.0] * 5
        info.r = np.eye(3).ravel().tolist()
        info.p = np.hstack([K, np.zeros((3, 1))]).ravel().tolist()
        return info
