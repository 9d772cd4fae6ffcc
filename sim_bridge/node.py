"""ROS 2 node of the PyBullet bridge: ``ros2 run vtrack_ros sim_bridge``.

Publishes /joint_states (position, velocity, applied effort), /camera/image_raw (rgb8),
/camera/camera_info, /vtrack/ground_truth/object (PointStamped, base frame) and /clock; takes
efforts on /vtrack/effort_command (sensor_msgs/JointState, matched by name; every joint must
be named once, efforts finite) or on /effort_controller/commands (Float64MultiArray in the
URDF's joint order). A bad command is dropped with a throttled warning.

Time modes (``time_mode``):

- ``lockstep`` (sim time; the other nodes run with use_sim_time): for period k the bridge
  publishes /clock t_k, then joint states, camera (every camera period), camera info and
  ground truth, all stamped t_k, and waits for the effort command stamped t_k (the stamp of
  the joint state the controller used; a Float64MultiArray, which has no stamp, answers
  whatever period is waiting, unless stamped JointState commands come too). The command is
  held over [t_k, t_k+1) (physics substeps) and the next period follows from the
  subscription callback, so nothing blocks the executor.
  If no answer comes within ``lockstep_timeout`` wall seconds, zero torque is applied with a
  warning. Before period 0 the bridge waits (up to ``startup_timeout``) until a command
  publisher is connected and each of its topics has ``startup_subscribers.<topic>`` matched
  subscriptions (a reliable, volatile subscription matched after a message was sent never
  gets it: with a recorder and vision, the first periods would be missing from the bag or
  the first frames from vision; ``vtrack demo`` sets the counts of its nodes).
- ``realtime``: a wall-clock timer at the control period; physics follows the wall clock
  (catching up at most 5 periods, else it drops the backlog with a warning); a command acts
  from the physics step at which it was received until the next one (as on hardware: not
  before it arrived, and not only from the next period; zero torque once the command in
  force is older than ``command_timeout``), messages are
  stamped with the wall clock and no /clock is published, as with hardware. Until a valid
  command has arrived and the camera has a subscriber (or ``startup_timeout`` passes) the
  arm is held at ``initial_positions`` and the target at its t = 0 position: the bridge
  publishes every period but runs no physics, so the arm does not fall under gravity and
  the target does not move away while the controller and vision are still connecting.

Fault injection: the ``paused`` parameter (settable at run time) withholds /joint_states;
in lockstep the bridge then runs at real-time pace like ``realtime`` (latest command or
zero torque) but keeps sim time, /clock, camera and ground truth going.
``duration`` > 0 stops the node after that many sim seconds: it exits 0 half a wall second
after the last period, so that its messages are delivered.
"""

from __future__ import annotations

import sys
import time
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time as TimeMsg
from geometry_msgs.msg import PointStamped
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.time import Time
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import CameraInfo, Image, JointState
from std_msgs.msg import Float64MultiArray

from sim_bridge.world import RENDERERS, ImageOptions, World, WorldConfig
from vtrack_ros import topics
from vtrack_ros.core.robot import ModelError
from vtrack_ros.core.trajectories import KINDS, TrajectorySpec, make_trajectory
from vtrack_ros.nodes.params import Param, ParameterError, declare, watch
from vtrack_ros.nodes.runtime import run
from vtrack_ros.paths import config_path

THROTTLE = 2.0  # s between repeated warnings
MAX_CATCH_UP = 5  # periods of physics a realtime tick may catch up
EXIT_GRACE = 0.5  # wall s between the last period of ``duration`` and the exit (delivery)

PARAMS = (
    Param("urdf", "", "URDF of the arm; empty: the package's config/arm3dof.urdf"),
    Param("camera_frame", "camera_optical_frame", "URDF frame of the camera (optical frame)"),
    Param("initial_positions", [0.05, 0.0, 0.0], "joint angles at t = 0 [rad], URDF order"),
    Param("physics_rate", 1000.0, "physics steps per second [Hz]", min=100.0, max=100000.0),
    Param("control_period", 0.01, "period of joint states and commands [s]", 0.0005, 1.0),
    Param("camera_rate", 100.0, "frames per second; a divisor of 1/control_period", 0.1, 1000.0),
    Param(
        "time_mode", "lockstep", "lockstep (sim time) or realtime", choices=("lockstep", "realtime")
    ),
    Param(
        "lockstep_timeout",
        1.0,
        "lockstep: wall s to wait for a command, then zero torque",
        0.01,
        60.0,
    ),
    Param(
        "startup_timeout",
        30.0,
        "wall s to wait for a controller before t = 0 (0: none); realtime: for its first "
        "command and a camera subscriber, holding the arm still",
        0.0,
        3600.0,
    ),
    *(
        Param(
            f"startup_subscribers.{name}",
            least,
            f"lockstep: {topic} subscriptions to match before t = 0 (with a recorder: +1)",
            least,
            100,
        )
        for name, topic, least in (
            ("joint_states", topics.JOINT_STATES, 1),
            ("image", topics.IMAGE, 0),
            ("camera_info", topics.CAMERA_INFO, 0),
            ("ground_truth", topics.GROUND_TRUTH, 0),
        )
    ),
    Param(
        "command_timeout",
        0.25,
        "realtime/paused: zero torque once the latest command is older [s]",
        0.001,
        10.0,
    ),
    Param("duration", 0.0, "sim seconds after which the node exits 0 (0: run until stopped)", 0.0),
    Param("paused", False, "withhold /joint_states (fault injection); settable at run time"),
    Param("trajectory.kind", "circle", "target motion", choices=(*KINDS, "csv")),
    Param("trajectory.csv", "", "t,x,y,z file for kind csv (absolute, or relative to config/)"),
    Param(
        "trajectory.center", [0.72, 0.0, 0.15], "centre of the motion, base frame [m]", lengths=(3,)
    ),
    Param("trajectory.amplitude", 0.04, "radius / half-width / step size [m]", 0.0, 2.0),
    Param(
        "trajectory.frequency",
        0.3,
        "rate of circle and figure8, bandwidth of random [Hz]",
        0.0,
        20.0,
    ),
    Param(
        "trajectory.plane",
        [0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        "two base-frame axes of the motion plane",
        lengths=(6,),
    ),
    Param(
        "trajectory.step_period", 4.0, "time between steps [s]", 0.01, 1000.0, exclusive_min=True
    ),
    Param("trajectory.seed", 0, "seed of the random trajectory", 0),
    Param("trajectory.relative", False, "csv: offsets from the centre instead of positions"),
    Param("target.radius", 0.01, "radius of the target sphere [m]", 0.001, 0.5),
    Param(
        "target.rgb", [220.0, 30.0, 30.0], "colour of the target sphere", 0.0, 255.0, lengths=(3,)
    ),
    Param("camera.fx", 2182.0, "focal length alpha [px]", 1.0, 1e5),
    Param("camera.fy", 2186.0, "focal length gamma [px]", 1.0, 1e5),
    Param("camera.cx", 340.0, "principal point u0 [px]", -1e4, 1e4),
    Param("camera.cy", 199.0, "principal point v0 [px]", -1e4, 1e4),
    Param("camera.width", 640, "image width [px]", 16, 4096),
    Param("camera.height", 400, "image height [px]", 16, 4096),
    Param(
        "renderer",
        "fast",
        "fast (analytic sphere) or tiny (PyBullet TinyRenderer)",
        choices=RENDERERS,
    ),
    Param("image.noise_sigma", 0.0, "Gaussian image noise [grey levels]", 0.0, 100.0),
    Param("image.motion_blur", False, "average views across the exposure"),
    Param("image.exposure", 0.004, "exposure time with motion blur [s]", 0.0, 1.0),
    Param("image.drop_probability", 0.0, "probability that a frame is lost", 0.0, 1.0),
    Param("image.latency_frames", 0, "frames of camera latency", 0, 100),
    Param("image.seed", 0, "seed of noise and dropped frames", 0),
)


def _multiple(x: float, unit: float) -> int | None:
    """x / unit when it is (nearly) a whole number >= 1, else None."""
    n = round(x / unit)
    return n if n >= 1 and abs(n * unit - x) <= 1e-9 * max(1.0, x) else None


def world_config(p: dict[str, Any]) -> WorldConfig:
    """WorldConfig from the checked parameters; raises ParameterError naming a bad one."""
    kind = p["trajectory.kind"]
    if kind == "csv":
        name = p["trajectory.csv"]
        if not name:
            raise ParameterError("parameter 'trajectory.csv': needed for trajectory.kind csv")
        try:
            kind = name if name.startswith("/") else str(config_path(name))
        except FileNotFoundError as exc:
            raise ParameterError(f"parameter 'trajectory.csv': {exc}") from None
    plane = p["trajectory.plane"]
    spec = TrajectorySpec(
        kind=kind,
        center=tuple(p["trajectory.center"]),
        amplitude=p["trajectory.amplitude"],
        frequency=p["trajectory.frequency"],
        plane=(tuple(plane[:3]), tuple(plane[3:])),
        step_period=p["trajectory.step_period"],
        seed=p["trajectory.seed"],
        relative=p["trajectory.relative"],
    )
    try:
        make_trajectory(spec)
    except ValueError as exc:
        raise ParameterError(f"parameter 'trajectory.csv': {exc}") from None
    try:
        urdf = p["urdf"] or str(config_path("arm3dof.urdf"))
    except FileNotFoundError as exc:
        raise ParameterError(f"parameter 'urdf': {exc}") from None
    return WorldConfig(
        urdf=urdf,
        camera_frame=p["camera_frame"],
        q0=tuple(p["initial_positions"]),
        physics_rate=p["physics_rate"],
        intrinsics=(p["camera.fx"], p["camera.fy"], p["camera.cx"], p["camera.cy"]),
        resolution=(p["camera.width"], p["camera.height"]),
        renderer=p["renderer"],
        target_radius=p["target.radius"],
        target_rgb=tuple(round(v) for v in p["target.rgb"]),
        trajectory=spec,
        image=ImageOptions(
            noise_sigma=p["image.noise_sigma"],
            motion_blur=p["image.motion_blur"],
            exposure=p["image.exposure"],
            drop_probability=p["image.drop_probability"],
            latency_frames=p["image.latency_frames"],
            seed=p["image.seed"],
        ),
    )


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


class SimBridge(Node):
    def __init__(self) -> None:
        super().__init__("sim_bridge")
        p = declare(self, PARAMS)
        self.params = p
        config = world_config(p)
        self.steps_per_period = _multiple(p["control_period"], 1.0 / p["physics_rate"])
        if self.steps_per_period is None:
            raise ParameterError(
                "parameter 'control_period': must be a whole number of physics steps "
                f"(1/physics_rate = {1.0 / p['physics_rate']:g} s)"
            )
        self.frame_every = _multiple(1.0 / p["camera_rate"], p["control_period"])
        if self.frame_every is None:
            raise ParameterError(
                "parameter 'camera_rate': 1/camera_rate must be a whole number of control periods"
            )
        try:
            self.world = World(config)
        except ModelError as exc:
            name = "camera_frame" if "frame" in str(exc) else "urdf"
            raise ParameterError(f"parameter '{name}': {exc}") from None
        except ValueError as exc:  # the trajectory was checked in world_config
            raise ParameterError(f"parameter 'initial_positions': {exc}") from None
        self.period_ns = round(p["control_period"] * 1e9)
        self.lockstep = p["time_mode"] == "lockstep"
        self.paused = p["paused"]
        self.k = 0  # control periods done
        self.awaiting: TimeMsg | None = None  # lockstep: stamp of the period waiting for a command
        self.latest: tuple[np.ndarray, float] | None = None  # command, wall receive time
        self.arrivals: list[tuple[np.ndarray, float]] = []  # realtime: since the last tick
        self.held: tuple[np.ndarray, float] | None = None  # realtime: command in force
        self.stamped_commands = False  # a JointState command came: arrays no longer answer
        self.finished = False  # ``duration`` reached
        self.camera_info = self._camera_info()

        self.pub_clock = self.create_publisher(ClockMsg, topics.CLOCK, 10)
        self.pub_joints = self.create_publisher(JointState, topics.JOINT_STATES, 10)
        self.pub_image = self.create_publisher(Image, topics.IMAGE, 10)
        self.pub_info = self.create_publisher(CameraInfo, topics.CAMERA_INFO, 10)
        self.pub_truth = self.create_publisher(PointStamped, topics.GROUND_TRUTH, 10)
        self.sub_state = self.create_subscription(
            JointState, topics.EFFORT_COMMAND, self._on_joint_command, 10
        )
        self.sub_array = self.create_subscription(
            Float64MultiArray, topics.EFFORT_CONTROLLER, self._on_array_command, 10
        )
        watch(self, PARAMS, self._on_change)

        wall = Clock(clock_type=ClockType.STEADY_TIME)
        self.ticker = self.create_timer(p["control_period"], self._tick, clock=wall)
        self.deadline = self.create_timer(p["lockstep_timeout"], self._on_deadline, clock=wall)
        self.deadline.cancel()
        self.wall_start = time.monotonic()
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
            f"{self.frame_every} periods, renderer {p['renderer']}"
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
            self.arrivals.append(self.latest)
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

    # --- lockstep ---

    def _wait_for_peers(self) -> None:
        matched = {
            "joint_states": self.pub_joints,
            "image": self.pub_image,
            "camera_info": self.pub_info,
            "ground_truth": self.pub_truth,
        }
        connected = self.sub_state.get_publisher_count() + self.sub_array.get_publisher_count() > 0
        connected = connected and all(
            pub.get_subscription_count() >= self.params[f"startup_subscribers.{name}"]
            for name, pub in matched.items()
        )
        late = time.monotonic() >= self.startup_deadline
        if not (connected or late):
            return
        if late and not connected and self.params["startup_timeout"] > 0:
            self.get_logger().warning("no controller connected: starting anyway")
        self.startup.cancel()
        self.startup = None
        if self.paused:
            self.ticker.reset()
        else:
            self._begin_period()

    def _begin_period(self) -> None:
        """Publish period k and wait for its command."""
        stamp = self._sim_stamp()
        self._publish(stamp, clock=True)
        if not self._finished():
            self.awaiting = stamp
            self.deadline.reset()

    def _on_deadline(self) -> None:
        self.deadline.cancel()
        if self.awaiting is None:
            return
        self.get_logger().warning(
            f"no effort command for t = {self.k * self.period_ns * 1e-9:.3f} s within "
            f"{self.params['lockstep_timeout']:g} s: zero torque",
            throttle_duration_sec=THROTTLE,
        )
        self._advance(np.zeros(len(self.world.joint_names)))

    def _advance(self, tau: np.ndarray) -> None:
        self.deadline.cancel()
        self.awaiting = None
        self._step(tau)
        if not self.paused:
            self._begin_period()

    # --- realtime, and lockstep while paused ---

    def _release(self, why: str) -> None:
        """Realtime: end the start-up hold; physics follows the wall clock from now on."""
        self.holding = False
        self.wall_start = time.monotonic() - self.world.t
        self.get_logger().info(f"{why}: physics starts")

    def _tick(self) -> None:
        if self.lockstep:
            self._step(self._fresh_command())
            self._publish(self._sim_stamp(), clock=True)
            self._finished()
            return
        if self.holding and time.monotonic() >= self.startup_deadline:
            self.get_logger().warning("no command or no camera subscriber: starting anyway")
            self._release("startup_timeout")
        elif self.holding and self.latest and self.pub_image.get_subscription_count():
            self._release("first command and a camera subscriber")
        if self.holding:  # the arm and the target stay at t = 0, messages go on
            self.k += 1
            self._publish(self.get_clock().now().to_msg(), clock=False)
            return
        now = time.monotonic()
        owed = round((now - self.wall_start) / self.world.dt) - self.world.steps
        limit = MAX_CATCH_UP * self.steps_per_period
        if owed > limit:
            self.get_logger().warning(
                f"physics {owed * self.world.dt:.3f} s behind the wall clock: dropping it",
                throttle_duration_sec=THROTTLE,
            )
            self.wall_start += (owed - limit) * self.world.dt
            owed = limit
        self._physics_until(self.world.steps + owed, now)
        self.k += 1
        self._publish(self.get_clock().now().to_msg(), clock=False)
        self._finished()

    def _physics_until(self, due: int, now: float) -> None:
        """Realtime: physics up to step ``due``, each command received since the last tick
        from the step of its arrival on (the delay is the controller's, at most a period)."""
        dt = self.world.dt
        for tau, received in self.arrivals:
            n = min(round((received - self.wall_start) / dt), due) - self.world.steps
            if n > 0:
                self.world.step(self._held_torque(received), n * dt)
            self.held = (tau, received)
        self.arrivals.clear()
        if due > self.world.steps:
            self.world.step(self._held_torque(now), (due - self.world.steps) * dt)

    def _held_torque(self, at: float) -> np.ndarray:
        """Realtime: the command in force at wall time ``at``; zero once it is too old."""
        if self.held is not None and at - self.held[1] <= self.params["command_timeout"]:
            return self.held[0]
        return np.zeros(len(self.world.joint_names))

    def _fresh_command(self) -> np.ndarray:
        if self.latest is not None:
            tau, received = self.latest
            if time.monotonic() - received <= self.params["command_timeout"]:
                return tau
        return np.zeros(len(self.world.joint_names))

    # --- shared ---

    def _step(self, tau: np.ndarray) -> None:
        self.world.step(tau, self.steps_per_period * self.world.dt)
        self.k += 1

    def _finished(self) -> bool:
        """Once ``duration`` sim seconds are published: stop, exit 0 after EXIT_GRACE."""
        duration = self.params["duration"]
        if duration <= 0 or self.world.t < duration - 1e-9:
            return False
        self.get_logger().info(f"duration {duration:g} s reached at t = {self.world.t:.3f}")
        self.finished = True
        self.ticker.cancel()
        self.deadline.cancel()
        self.awaiting = None
        self.create_timer(EXIT_GRACE, self._exit, clock=Clock(clock_type=ClockType.STEADY_TIME))
        return True

    def _exit(self) -> None:
        raise SystemExit(0)

    def _sim_stamp(self) -> TimeMsg:
        return Time(nanoseconds=self.k * self.period_ns).to_msg()

    def _publish_clock(self, stamp: TimeMsg) -> None:
        self.pub_clock.publish(ClockMsg(clock=stamp))

    def _publish(self, stamp: TimeMsg, clock: bool) -> None:
        if clock:
            self._publish_clock(stamp)
        world = self.world
        if not self.paused:
            q, dq, tau = world.state()
            msg = JointState(
                name=world.joint_names,
                position=q.tolist(),
                velocity=dq.tolist(),
                effort=tau.tolist(),
            )
            msg.header.stamp = stamp
            self.pub_joints.publish(msg)
        if self.k % self.frame_every == 0:
            image = world.capture()
            if image is not None:
                self._publish_image(image, stamp)
        truth = PointStamped()
        truth.header.stamp = stamp
        truth.header.frame_id = world.base_frame
        truth.point.x, truth.point.y, truth.point.z = (float(v) for v in world.target())
        self.pub_truth.publish(truth)

    def _publish_image(self, image: np.ndarray, stamp: TimeMsg) -> None:
        msg = Image(
            height=image.shape[0],
            width=image.shape[1],
            encoding="rgb8",
            is_bigendian=0,
            step=3 * image.shape[1],
        )
        msg.data = image.tobytes()
        msg.header.stamp = stamp
        msg.header.frame_id = self.params["camera_frame"]
        self.pub_image.publish(msg)
        self.camera_info.header.stamp = stamp
        self.pub_info.publish(self.camera_info)

    def _camera_info(self) -> CameraInfo:
        cam = self.world.camera
        K = cam.K
        info = CameraInfo(width=cam.width, height=cam.height, distortion_model="plumb_bob")
        info.header.frame_id = self.params["camera_frame"]
        info.k = K.ravel().tolist()
        info.d = [0.0] * 5
        info.r = np.eye(3).ravel().tolist()
        info.p = np.hstack([K, np.zeros((3, 1))]).ravel().tolist()
        return info

    def destroy_node(self) -> None:
        self.world.close()
        super().destroy_node()


def main(argv: list[str] | None = None) -> int:
    return run(SimBridge, argv)


if __name__ == "__main__":
    sys.exit(main())
