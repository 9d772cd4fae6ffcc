"""ROS 2 node of the PyBullet bridge: ``ros2 run vtrack_ros sim_bridge``.

Publishes /joint_states (position, velocity, applied effort), /camera/image_raw (rgb8),
/camera/camera_info, /vtrack/ground_truth/object (PointStamped, base frame) and /clock; takes
efforts on /vtrack/effort_command (sensor_msgs/JointState, matched by name; every joint must
be named once, efforts finite) or on /effort_controller/commands (Float64MultiArray in the
joints' order, the chain's root to tip, as /joint_states lists them). A bad command is dropped
with a throttled warning.

How it steps in each ``time_mode`` (lockstep, realtime, wallclock), the start-up hold and
what acts once commands stop: :mod:`sim_bridge.stepping`; what goes out each period:
:mod:`sim_bridge.publishing`. This module is the node's shell: parameters, topics, timers,
the commands taken in.

Fault injection: the ``paused`` parameter (settable at run time) withholds /joint_states;
in lockstep the bridge then runs at real-time pace like ``realtime`` (latest command or
the ``command_timeout_action``) but keeps sim time, /clock, camera and ground truth going.
``duration`` > 0 stops the node after that many sim seconds: it exits 0 half a wall second
after the last period, so that its messages are delivered.
"""

from __future__ import annotations

import sys
import time
from collections import deque
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import CameraInfo, Image, JointState
from std_msgs.msg import Float64MultiArray

from sim_bridge.brake import Brake
from sim_bridge.pacing import Pacer
from sim_bridge.params import PARAMS, make_world, multiple, world_config
from sim_bridge.publishing import Publishing
from sim_bridge.stepping import MAX_LAG, THROTTLE, Stepping
from vtrack_ros import topics
from vtrack_ros.core.plant import Actuator
from vtrack_ros.nodes.params import ParameterError, declare, watch
from vtrack_ros.nodes.runtime import run


def efforts_from_joint_state(msg: JointState, names: list[str]) -> np.ndarray | str:
    """Efforts (n,) in ``names`` order from a command, or the reason to reject it."""
    if len(msg.effort) != len(msg.name):
        return f"{len(msg.name)} names but {len(msg.effort)} efforts"
    if sorted(msg.name) != sorted(names):
        return f"names {list(msg.name)} are not the joints {names} (each once)"
    tau = np.array([msg.effort[list(msg.name).index(n)] for n in names], dtype=float)
    return tau if np.all(np.isfinite(tau)) else f"non-finite effort {tau.tolist()}"


def efforts_from_array(msg: Float64MultiArray, n: int) -> np.ndarray | str:
    """Efforts (n,) from a Float64MultiArray in joint order, or the reason to reject it."""
    if len(msg.data) != n:
        return f"{len(msg.data)} values for {n} joints"
    tau = np.asarray(msg.data, dtype=float)
    return tau if np.all(np.isfinite(tau)) else f"non-finite effort {tau.tolist()}"


class SimBridge(Stepping, Publishing, Node):
    """The bridge: its parameters, topics and timers, the commands it takes; it steps the world
    as :class:`Stepping` and publishes as :class:`Publishing`."""

    def __init__(self) -> None:
        super().__init__("sim_bridge")
        p = declare(self, PARAMS)
        self.params = p
        config = world_config(p)
        self.steps_per_period = multiple(p["control_period"], 1.0 / p["physics_rate"])
        if self.steps_per_period is None:
            raise ParameterError(
                "parameter 'control_period': must be a whole number of physics steps "
                f"(1/physics_rate = {1.0 / p['physics_rate']:g} s)"
            )
        self.frame_every = multiple(1.0 / p["camera_rate"], p["control_period"])
        # the stamps of the last frames rendered: a frame delivered image.latency_frames later
        # carries its capture time, as a camera driver stamps it (stamped on delivery, the
        # latency was hidden from the controller's compensation: in realtime one frame of it
        # left the arm 84-104 px off the target in 10 of 10 runs)
        self.frame_stamps: deque[TimeMsg] = deque(maxlen=p["image.latency_frames"] + 1)
        if self.frame_every is None:
            raise ParameterError(
                "parameter 'camera_rate': 1/camera_rate must be a whole number of control periods"
            )
        self.world = make_world(p, config)
        self.period_ns = round(p["control_period"] * 1e9)
        self.mode = p["time_mode"]
        self.lockstep = self.mode == "lockstep"
        self.sim_clock = self.mode != "wallclock"  # /clock and sim-time stamps
        self.paused = p["paused"]
        self.k = 0  # control periods published
        self.awaiting: TimeMsg | None = None  # lockstep: stamp of the period waiting for a command
        self.latest: tuple[np.ndarray, float] | None = None  # command, wall receive time
        # realtime/wallclock: commands since the last tick (τ, wall receive time, stamp)
        self.arrivals: list[tuple[np.ndarray, float, TimeMsg | None]] = []
        self.held: float | None = None  # wall receive time of the command in force
        self.actuator = Actuator(len(self.world.joint_names))
        self.brake = Brake(self.world, p["command_timeout_action"])  # the plant actuator drives
        self.stopped = False  # a stop logged as begun
        self.delay_steps = round(p["actuation_delay"] / self.world.dt)
        self.sampled: dict[tuple[int, int], int] = {}  # stamp -> physics step of the sample
        factor = p["real_time_factor"] if self.mode == "realtime" else 1.0
        self.pacer = Pacer(p["control_period"], MAX_LAG, factor=factor)
        self.rtf_window: tuple[float, float] | None = None  # (wall, sim) of the last report
        self.lockstep_timeouts = 0
        self.stamped_commands = False  # a JointState command came: arrays no longer answer
        self.finished = False  # ``duration`` reached
        self.failed = False  # the physics failed (PlantError): the node is ending
        self.camera_info = self._camera_info()
        self._info_raw = serialize_message(self.camera_info)  # stamped per frame (cdr)

        self.pub_clock = self.create_publisher(ClockMsg, topics.CLOCK, topics.PERIOD_DEPTH)
        self.pub_joints = self.create_publisher(
            JointState, topics.JOINT_STATES, topics.PERIOD_DEPTH
        )
        self.pub_image = self.create_publisher(Image, topics.IMAGE, 10)
        self.pub_info = self.create_publisher(CameraInfo, topics.CAMERA_INFO, topics.PERIOD_DEPTH)
        self.pub_truth = self.create_publisher(
            PointStamped, topics.GROUND_TRUTH, topics.PERIOD_DEPTH
        )
        self.sub_state = self.create_subscription(
            JointState, topics.EFFORT_COMMAND, self._on_joint_command, 10
        )
        self.sub_array = self.create_subscription(
            Float64MultiArray, topics.EFFORT_CONTROLLER, self._on_array_command, 10
        )
        # realtime: a first feature before physics starts (startup_feature)
        self.feature_seen = not p["startup_feature"]
        if not self.feature_seen:
            self.sub_feature = self.create_subscription(
                PointStamped, topics.FEATURE, self._on_feature, 1
            )
        watch(self, PARAMS, self._on_change)

        wall = Clock(clock_type=ClockType.STEADY_TIME)
        self.ticker = self.create_timer(self.pacer.tick, self._tick, clock=wall)
        self.deadline = self.create_timer(p["lockstep_timeout"], self._on_deadline, clock=wall)
        self.deadline.cancel()
        self.pub_diagnostics = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, 10)
        self.create_timer(p["diagnostics_period"], self._report, clock=wall)
        self.pacer.restart(time.monotonic(), 0.0)
        self.startup = None
        # realtime: physics and the target wait for the first command (or startup_timeout)
        self.holding = not self.lockstep and p["startup_timeout"] > 0
        self.startup_deadline = time.monotonic() + p["startup_timeout"]
        if self.lockstep:
            self.ticker.cancel()
            self._publish_clock(self._sim_stamp())
            self.startup = self.create_timer(0.05, self._wait_for_peers, clock=wall)
        self.get_logger().info(
            f"{p['time_mode']} bridge: joints {self.world.joint_names}, control period "
            f"{p['control_period']:g} s, {self.steps_per_period} physics steps, camera every "
            f"{self.frame_every} periods, renderer {p['renderer']}, actuation delay "
            f"{self.delay_steps} physics steps"
        )

    # --- parameters and inputs ---

    def _on_change(self, changed: dict[str, Any]) -> str | None:
        if set(changed) - {"paused"}:
            return "only 'paused' can change at run time"
        self.paused = changed["paused"]
        self.get_logger().info(f"paused: {self.paused}")
        if self.lockstep and not self.finished:
            if self.startup is not None:
                pass  # the period loop starts once the peers are connected
            elif self.paused:
                self.deadline.cancel()
                self.awaiting = None
                self.ticker.reset()
            else:
                self.ticker.cancel()
                self._begin_period()
        return None

    def _on_joint_command(self, msg: JointState) -> None:
        tau = efforts_from_joint_state(msg, self.world.joint_names)
        if not isinstance(tau, str):
            self.stamped_commands = True
        self._on_command(tau, msg.header.stamp)

    def _on_feature(self, msg: PointStamped) -> None:
        self.feature_seen = True
        self.destroy_subscription(self.sub_feature)

    def _on_array_command(self, msg: Float64MultiArray) -> None:
        self._on_command(efforts_from_array(msg, len(self.world.joint_names)), None)

    def _on_command(self, tau: np.ndarray | str, stamp: TimeMsg | None) -> None:
        if isinstance(tau, str):
            self.get_logger().warning(
                f"effort command rejected: {tau}", throttle_duration_sec=THROTTLE
            )
            return
        self.latest = (tau, time.monotonic())
        if not self.lockstep:
            self.arrivals.append((tau, self.latest[1], stamp))
        if not self.lockstep or self.awaiting is None:
            return
        if stamp is None and self.stamped_commands:
            return  # a controller sending both: the stamped command answers the period
        if stamp is not None and stamp != self.awaiting:
            self.get_logger().warning(
                f"effort command stamped {stamp.sec}.{stamp.nanosec:09d} while waiting for "
                f"{self.awaiting.sec}.{self.awaiting.nanosec:09d}: ignored",
                throttle_duration_sec=THROTTLE,
            )
            return
        self._advance(tau)

    def destroy_node(self) -> None:
        self.world.close()
        super().destroy_node()


def main(argv: list[str] | None = None) -> int:
    return run(SimBridge, argv)


if __name__ == "__main__":
    sys.exit(main())
