"""How the bridge's node steps the world: the time modes, the start-up hold, the stop.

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

In realtime and wallclock mode, until a valid command has arrived and the camera has a
subscriber (with ``startup_feature``: and a first /vtrack/feature came) (or
``startup_timeout`` passes) the arm is held at ``initial_positions`` and the target at its
t = 0 position: the bridge publishes every period but runs no physics, so the arm does not
fall under gravity and the target does not move away while the controller and vision are
still connecting.
"""

from __future__ import annotations

import time

import numpy as np
from rclpy.clock import Clock, ClockType

from vtrack_ros.core.plant import PlantError
from vtrack_ros.nodes.runtime import stop

THROTTLE = 2.0  # s between repeated warnings
MAX_CATCH_UP = 5  # wallclock: periods of physics a tick may catch up before dropping the rest
MAX_LAG = 0.05  # realtime: s the physics may fall behind the wall clock before it slows down
EXIT_GRACE = 0.5  # wall s between the last period of ``duration`` and the exit (delivery)


class Stepping:
    """The period loop of :class:`sim_bridge.node.SimBridge` in each time mode.

    A mixin: the world, the pacer, the actuator, the brake, the timers and the period's state
    (``k``, ``awaiting``, ``arrivals``, ``held``, ...) are the node's, set up in its
    ``__init__``; a period's messages are :class:`sim_bridge.publishing.Publishing`'s.
    """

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
