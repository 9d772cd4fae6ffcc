"""ROS 2 node of the PyBullet bridge: ``ros2 run vtrack_ros sim_bridge``.

Publishes /joint_states (position, velocity, applied effort), /camera/image_raw (rgb8),
/camera/camera_info, /vtrack/ground_truth/object (PointStamped, base frame) and /clock; takes
efforts on /vtrack/effort_command (sensor_msgs/JointState, matched by name; every joint must
be named once, efforts finite) or on /effort_controller/commands (Float64MultiArray in the
joints' order, the chain's root to tip, as /joint_states lists them). A bad command is dropped
with a throttled warning.

Time modes (``time_mode``):

- ``lockstep`` (sim time; the other nodes run with use_sim_time): for period k the bridge
  publishes /clock t_k, then joint states, camera (every camera period), camera info and
  ground truth, all stamped t_k, and waits for the effort command stamped t_k (the stamp of
  the joint state the controller used; a Float64MultiArray, which has no stamp, answers
  whatever period is waiting, unless stamped JointState commands come too). The command is
  held over [t_k, t_k+1) (physics substeps) and the next period follows from the
  subscription callback, so nothing blocks the executor.
  If no answer comes within ``lockstep_timeout`` wall seconds, the period runs on the
  ``command_timeout_action`` with a warning. Before period 0 the bridge waits (up to
  ``startup_timeout``) until a command publisher is connected and each of its topics has
  ``startup_subscribers.<topic>`` matched subscriptions (a reliable, volatile subscription
  matched after a message was sent never gets it: with a recorder and vision, the first periods
  would be missing from the bag or the first frames from vision; ``vtrack demo`` sets the counts
  of its nodes).
- ``realtime`` (sim time, paced to the wall clock at ≤ 1×, like Gazebo): a wall-clock timer
  at the control period runs one period of physics per tick (two to catch up a late tick);
  when the physics falls more than ``MAX_LAG`` behind the wall clock (a loaded machine, a
  stalled process) it runs slower than real time instead of jumping (:mod:`sim_bridge.pacing`).
  /clock and every stamp are sim time, so nodes with use_sim_time see continuous time; the
  achieved real-time factor is reported on /diagnostics. A command acts from the physics step
  at which it was received until the next one (as on hardware: not before it arrived, and
  not only from the next period; once the command in force is older than
  ``command_timeout``, the ``command_timeout_action`` until the next command).
- ``wallclock``: as realtime, but messages are stamped with the wall clock, no /clock is
  published (as with hardware), and physics that falls more than 5 periods behind drops the
  backlog with a warning (the world jumps: for testing a controller's stall handling).
- ``command_timeout_action``: what acts once commands stop, as a driver's safety stop:
  ``hold`` (default) holds the position at which they stopped (PD plus gravity compensation
  from the bridge's model, :mod:`sim_bridge.brake`), ``zero`` applies zero torque (the arm
  falls). A warning says when it begins, an info line when commands resume.
- ``actuation_delay`` [s] (any mode, rounded to physics steps): a command acts that long after
  the sample it was computed from (the joint state of its stamp, or its arrival for an
  array or an unknown stamp), and never before it arrived; deterministic in lockstep.

In realtime and wallclock mode, until a valid
  command has arrived and the camera has a subscriber (with ``startup_feature``: and a first
  /vtrack/feature came) (or ``startup_timeout`` passes) the
  arm is held at ``initial_positions`` and the target at its t = 0 position: the bridge
  publishes every period but runs no physics, so the arm does not fall under gravity and
  the target does not move away while the controller and vision are still connecting.

Fault injection: the ``paused`` parameter (settable at run time) withholds /joint_states;
in lockstep the bridge then runs at real-time pace like ``realtime`` (latest command or
the ``command_timeout_action``) but keeps sim time, /clock, camera and ground truth going.
``duration`` > 0 stops the node after that many sim seconds: it exits 0 half a wall second
after the last period, so that its messages are delivered.
"""

from __future__ import annotations

import math
import sys
import time
from collections import deque
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PointStamped
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.serialization import serialize_message
from rclpy.time import Time
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import CameraInfo, Image, JointState
from std_msgs.msg import Float64MultiArray

from sim_bridge.brake import Brake
from sim_bridge.pacing import Pacer
from sim_bridge.params import PARAMS, camera_link, make_world, multiple, world_config
from sim_bridge.render import encode
from vtrack_ros import cdr, topics
from vtrack_ros.core.plant import Actuator, PlantError
from vtrack_ros.nodes.params import ParameterError, declare, watch
from vtrack_ros.nodes.runtime import run, stop

THROTTLE = 2.0  # s between repeated warnings
MAX_CATCH_UP = 5  # wallclock: periods of physics a tick may catch up before dropping the rest
MAX_LAG = 0.05  # realtime: s the physics may fall behind the wall clock before it slows down
SLOW_RTF = 0.95  # realtime: /diagnostics WARN below this real-time factor
SAMPLES_KEPT = 1000  # published joint-state stamps remembered for the actuation delay
EXIT_GRACE = 0.5  # wall s between the last period of ``duration`` and the exit (delivery)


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
        self.lockstep_timeouts += 1
        self.get_logger().warning(
            f"no effort command for t = {self.k * self.period_ns * 1e-9:.3f} s within "
            f"{self.params['lockstep_timeout']:g} s: {self._stop_text()}",
            throttle_duration_sec=THROTTLE,
        )
        self._advance(None)

    def _advance(self, tau: np.ndarray | None) -> None:
        self.deadline.cancel()
        self.awaiting = None
        self._step(tau)
        if not self.paused:
            self._begin_period()

    # --- realtime and wallclock, and lockstep while paused ---

    def _release(self, why: str) -> None:
        """Realtime: end the start-up hold; physics follows the wall clock from now on. The
        newest command received during the hold acts from the first step (spread over the
        first period by arrival time, the steps before it had zero torque: a kick)."""
        self.holding = False
        self.pacer.restart(time.monotonic(), self.world.t)
        if self.arrivals:
            tau, self.held, _ = self.arrivals[-1]
            self._send(self.world.steps, tau)
            self.arrivals.clear()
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
        elif (
            self.holding
            and self.latest
            and self.pub_image.get_subscription_count()
            and self.feature_seen
        ):
            self._release("first command and a camera subscriber")
        if self.holding:  # the arm and the target stay at t = 0, messages go on
            self.k += 1
            self._publish(self._stamp(), clock=self.sim_clock)
            return
        now = time.monotonic()
        spp = self.steps_per_period
        if self.mode == "wallclock":
            owed = round(self.pacer.lag(now, self.world.t) / self.world.dt)
            if owed > MAX_CATCH_UP * spp:
                self.get_logger().warning(
                    f"physics {owed * self.world.dt:.3f} s behind the wall clock: dropping it",
                    throttle_duration_sec=THROTTLE,
                )
                self.pacer.start += (owed - MAX_CATCH_UP * spp) * self.world.dt
                owed = MAX_CATCH_UP * spp
            self._physics_until(self.world.steps + max(owed, 0), now)
            self._note_stop()
            self.k += 1
            self._publish(self._stamp(), clock=False)
            self._finished()
            return
        slipped = self.pacer.slipped
        if self.pacer.periods_due(now, self.world.t) == 0:
            return
        if self.pacer.slipped > slipped:
            self.get_logger().warning(
                f"physics {self.pacer.slipped - slipped:.3f} s behind the wall clock: running "
                f"slower than real time ({self.pacer.slipped:.3f} s in all)",
                throttle_duration_sec=THROTTLE,
            )
        self._physics_until(self.world.steps + spp, now)
        self._note_stop()
        self.k += 1
        self._publish(self._stamp(), clock=True)
        self._finished()

    def _physics_until(self, due: int, now: float) -> None:
        """Realtime/wallclock: physics up to step ``due``, over the span since the last tick.
        Each command received since then acts from the step its arrival takes in that span
        (the delay is the controller's), or from its sample's step plus the actuation delay
        if that is later; the ``command_timeout_action`` from the step at which the command
        in force became older than ``command_timeout``."""
        k0 = self.world.steps
        for tau, received, stamp in self.arrivals:
            self._time_out(received, now, due)
            arrived = self.pacer.step_in(received, now, k0, due)
            sample = self.sampled.get((stamp.sec, stamp.nanosec), arrived) if stamp else arrived
            self._send(max(arrived, sample + self.delay_steps), tau)
            self.held = received
        self.arrivals.clear()
        self._time_out(now, now, due)
        self._drive(k0, due)
        self.pacer.last = now

    def _time_out(self, at: float, now: float, due: int) -> None:
        """The ``command_timeout_action`` from the step at which the command in force is
        ``command_timeout`` old, if it is by wall time ``at`` (steps as in
        :meth:`_physics_until`)."""
        timeout = self.params["command_timeout"]
        if self.held is not None and at - self.held > timeout:
            step = self.pacer.step_in(self.held + timeout, now, self.world.steps, due)
            self._send(step, None)
            self.held = None

    def _fresh_command(self) -> np.ndarray | None:
        """Paused lockstep: the latest command, or None (the stop) once it is too old."""
        if self.latest is not None:
            tau, received = self.latest
            if time.monotonic() - received <= self.params["command_timeout"]:
                return tau
        return None

    def _send(self, step: int, tau: np.ndarray | None) -> None:
        """``tau`` (n,) acts from physics step ``step``; None: commands stopped, the
        ``command_timeout_action`` acts (the brake's hold, or zero torque)."""
        if tau is None:
            self.brake.engage(step)
            self.actuator.send(step, np.zeros(len(self.world.joint_names)))
            return
        self.brake.release(step)
        self.actuator.send(step, tau)

    def _note_stop(self) -> None:
        """Log once when a stop begins (commands stopped) and once when it ends."""
        stopped = self.brake.stopped
        if stopped == self.stopped:
            return
        self.stopped = stopped
        if stopped:
            self.get_logger().warning(f"effort commands stopped: {self._stop_text()}")
        else:
            self.get_logger().info("effort commands again: the stop ends")

    def _stop_text(self) -> str:
        if self.brake.action == "hold":
            return "holding the position (command_timeout_action hold)"
        return "zero torque (command_timeout_action zero)"

    # --- shared ---

    def _step(self, tau: np.ndarray | None) -> None:
        """Lockstep: one period of physics; ``tau`` (None: the stop, :meth:`_send`) acts from
        the period's start plus the actuation delay (the command before it until then)."""
        k0 = self.world.steps
        self._send(k0 + self.delay_steps, tau)
        self._drive(k0, k0 + self.steps_per_period)
        self.k += 1
        self._note_stop()

    def _drive(self, k0: int, k1: int) -> None:
        """Physics steps [k0, k1) with the commands in flight (through the brake); a physics
        state that is not finite ends the node (exit 1) with one error naming the joint."""
        if self.failed:
            return
        try:
            self.actuator.drive(self.brake, k0, k1)
        except PlantError as exc:
            self.failed = True
            self.get_logger().error(f"{exc}: the physics cannot go on, stopping the run")
            stop(1)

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
        self.create_timer(EXIT_GRACE, stop, clock=Clock(clock_type=ClockType.STEADY_TIME))
        return True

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
        All serialised by :mod:`vtrack_ros.cdr` (issue 15)."""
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

    def destroy_node(self) -> None:
        self.world.close()
        super().destroy_node()


def main(argv: list[str] | None = None) -> int:
    return run(SimBridge, argv)


if __name__ == "__main__":
    sys.exit(main())
