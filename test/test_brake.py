"""The bridge's stop once commands stop (``command_timeout_action``, :mod:`sim_bridge.brake`):
``hold`` keeps a moving arm at the position where its commands stopped, ``zero`` lets it fall.
On every shipped arm, from a motion none of them was tuned for."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from sensor_msgs.msg import JointState

from sim_bridge.brake import Brake
from sim_bridge.world import World, WorldConfig
from vtrack_ros import topics
from vtrack_ros.core.description import load_description
from vtrack_ros.core.plant import Actuator
from vtrack_ros.core.robot import RobotModel
from vtrack_ros.nodes.runtime import seconds
from vtrack_ros.paths import config_path

pytestmark = pytest.mark.filterwarnings("ignore:link link1. URDF inertia")
MOVING = 200  # physics steps (0.2 s) of a torque that is no hold: the arm moves when it stops
HELD = 2000  # physics steps (2 s) after the stop


def world_of(robot: str) -> World:
    return World(replace(WorldConfig.of(load_description(robot)), renderer="fast"))


def stopped(robot: str, action: str, seed: int) -> tuple[Brake, np.ndarray, np.ndarray]:
    """The arm driven by its gravity torque plus a random one for ``MOVING`` steps, then the
    stop for ``HELD`` steps: the brake, q and q̇ when the stop began."""
    world = world_of(robot)
    brake, actuator = Brake(world, action), Actuator(len(world.joint_names))
    q, _, _ = world.state()
    model, m = world.model, [world.joint_names.index(n) for n in world.model.joint_names]
    rng = np.random.default_rng(seed)
    # gravity plus a random acceleration of up to 20 rad/s² per joint, by its inertia
    tau = np.empty(len(q))
    tau[m] = model.gravity(q[m]) + np.diag(model.mass_matrix(q[m])) * rng.uniform(-20, 20, len(q))
    actuator.send(0, tau)
    actuator.drive(brake, 0, MOVING)
    q_stop, dq_stop, _ = world.state()
    brake.engage(MOVING)
    actuator.send(MOVING, np.zeros_like(q))
    actuator.drive(brake, MOVING, MOVING + HELD)
    return brake, q_stop, dq_stop


@pytest.mark.parametrize("robot", ["arm3dof", "ur5", "panda"])
@pytest.mark.parametrize("seed", [1, 2])
def test_hold_keeps_a_moving_arm_where_its_commands_stopped(robot: str, seed: int) -> None:
    brake, q_stop, dq_stop = stopped(robot, "hold", seed)
    q, dq, _ = brake.world.state()
    assert np.abs(dq_stop).max() > 1.0  # it was moving (measured 2.4-34 rad/s)
    np.testing.assert_array_equal(brake.q_stop, q_stop)
    # back at q* and still after 2 s (measured |q - q*| ≤ 9.7e-8 rad, |q̇| ≤ 6.3e-11 rad/s,
    # the Panda; 1e-15 to 7e-14 rad on the others)
    assert np.abs(q - q_stop).max() < 2e-7
    assert np.abs(dq).max() < 1.3e-10
    brake.world.close()


@pytest.mark.parametrize("robot", ["arm3dof", "ur5", "panda"])
def test_zero_lets_the_arm_fall(robot: str) -> None:
    brake, q_stop, _ = stopped(robot, "zero", 1)
    q, _, tau = brake.world.state()
    assert brake.q_stop is None and not np.any(tau)
    assert np.abs(q - q_stop).max() > 0.6  # under gravity (measured 1.2-5.8 rad)
    brake.world.close()


def test_a_command_ends_the_hold_at_its_step() -> None:
    """Commands again from step 100: the command acts from there, not the hold."""
    with world_of("arm3dof") as world, world_of("arm3dof") as reference:
        brake, actuator = Brake(world, "hold"), Actuator(3)
        brake.engage(0)
        actuator.send(0, np.zeros(3))
        actuator.drive(brake, 0, 100)
        brake.release(100)
        tau = np.array([0.1, -0.2, 0.05])
        actuator.send(100, tau)
        actuator.drive(brake, 100, 150)
        assert not brake.holding(100) and brake.holding(99)
        q, _, applied = world.state()
        np.testing.assert_array_equal(applied, tau)
        # the reference held by the same law for 100 steps, then the same command
        ref = Brake(reference, "hold")
        for _ in range(100):
            reference.step(ref.hold_torque(*reference.state()[:2]), reference.dt)
        reference.step(tau, 0.05)
        np.testing.assert_array_equal(q, reference.state()[0])


def test_an_unknown_action_is_refused() -> None:
    with world_of("arm3dof") as world, pytest.raises(ValueError, match="hold, zero"):
        Brake(world, "coast")


COMMANDED = 50  # joint states answered (0.5 s of physics) before the commands stop


@pytest.mark.ros
@pytest.mark.timeout(90)
@pytest.mark.parametrize("action", ["hold", "zero"])
def test_the_bridge_stops_the_arm_as_its_action_says(processes, probe_factory, action) -> None:
    """A wall-clock bridge (the real arm's driver) commanded with gravity compensation for
    ``COMMANDED`` joint states, then no more (a controller gone): after ``command_timeout``
    the arm holds where the commands stopped with ``hold`` and falls with ``zero``; the log
    says when the stop began."""
    robot = RobotModel.from_urdf(str(config_path("arm3dof.urdf")), "camera_optical_frame")
    sent: list[float] = []  # stamps answered

    def answer(msg: JointState) -> list[JointState] | None:
        if len(sent) >= COMMANDED:
            return None
        sent.append(seconds(msg.header.stamp))
        cmd = JointState(name=list(msg.name), effort=robot.gravity(np.array(msg.position)).tolist())
        cmd.header.stamp = msg.header.stamp
        return [cmd]

    probe = probe_factory(answer)
    proc = processes.node(
        "sim_bridge", "-p", "renderer:=fast", "-p", "time_mode:=wallclock",
        "-p", "startup_timeout:=20.0", "-p", "command_timeout:=0.2", "-p", "duration:=2.5",
        "-p", f"command_timeout_action:={action}",
    )  # fmt: skip
    probe.spin_while_running(proc, 60.0)
    log = processes.log(proc)
    assert proc.returncode == 0, log
    assert len(sent) == COMMANDED, log
    assert "effort commands stopped" in log and f"command_timeout_action {action}" in log, log
    states = probe.got[topics.JOINT_STATES]
    t = np.array([seconds(m.header.stamp) for m in states])
    q = np.array([m.position for m in states])
    last = q[t <= sent[-1]][-1]  # where the commands stopped
    after = q[t >= sent[-1] + 0.7]  # 0.5 s into the stop and on
    assert len(after) > 50, (t[0], sent[-1], t[-1])
    sag = np.abs(after - last).max()
    print(f"{action}: {sag:.3g} rad from where the commands stopped")
    if action == "hold":
        # still under gravity compensation when the stop began, held there: measured 8.3e-16
        # rad in 2 runs (rounding)
        assert sag < 1e-12, sag
    else:
        assert sag > 1.2, sag  # measured 2.41 rad in 2 runs
