"""The arm as a rigid-body plant: pinocchio forward dynamics, RK4, zero-order-hold torque."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from vtrack_ros.core.robot import RobotModel


def add_payload(robot: RobotModel, mass: float, frame: str | None = None) -> RobotModel:
    """A copy of ``robot`` with a point mass [kg] at ``frame`` (default: the camera frame)."""
    model = robot.model.copy()
    fid = model.getFrameId(frame or robot.frame)
    f = model.frames[fid]
    joint = f.parentJoint
    payload = pin.Inertia(mass, f.placement.translation, np.eye(3) * 1e-7)
    model.inertias[joint] = model.inertias[joint] + payload
    return RobotModel(model, robot.frame, robot.friction.copy())


class Plant:
    """Integrates H q̈ + C q̇ + g + b q̇ = τ with RK4 at ``dt`` [s] (torque held over a step)."""

    def __init__(self, robot: RobotModel, q0: np.ndarray, dt: float = 1e-3) -> None:
        self.robot = robot
        self.dt = dt
        self.q = np.asarray(q0, dtype=float).copy()
        self.qd = np.zeros_like(self.q)

    def advance(self, tau: np.ndarray, duration: float) -> None:
        """Apply τ (n,) for ``duration`` seconds (a whole number of steps)."""
        steps = max(1, round(duration / self.dt))
        f = self.robot.forward_dynamics
        h = self.dt
        for _ in range(steps):
            q, v = self.q, self.qd
            a1 = f(q, v, tau)
            a2 = f(q + 0.5 * h * v, v + 0.5 * h * a1, tau)
            v2 = v + 0.5 * h * a1
            v3 = v + 0.5 * h * a2
            a3 = f(q + 0.5 * h * v2, v3, tau)
            v4 = v + h * a3
            a4 = f(q + h * v3, v4, tau)
            self.q = q + h / 6 * (v + 2 * v2 + 2 * v3 + v4)
            self.qd = v + h / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
