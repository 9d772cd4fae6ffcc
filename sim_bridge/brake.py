"""What the bridge applies once commands stop (``command_timeout_action``): a driver's stop.

A real arm's driver does not let the arm fall when its commands stop: its safety stop holds the
position. ``hold`` does that here: from the physics step at which the command in force went
stale until the next command acts, each physics step applies

    τ = g(q) + ω² H_d (q* − q) − 2 ζ ω H_d q̇

g(q) the gravity of the bridge's own model of the arm (the URDF's parameters: the plant's),
q* the position at the step the stop began, H_d the diagonal of H(q*) (armature included),
so that each joint alone is a critically damped second-order system of bandwidth ω whatever the
arm's size (PD plus exact gravity compensation holds any arm still for any positive gains,
Takegaki & Arimoto 1981). ``zero`` applies zero torque instead: the arm falls under gravity.
Efforts are clipped to the URDF's limits by the world, as every command is.
"""

from __future__ import annotations

import math

import numpy as np

from sim_bridge.world import World

ACTIONS = ("hold", "zero")
HOLD_BANDWIDTH = 2 * math.pi * 5.0  # ω [rad/s]: 5 Hz, a fifth of the 1 kHz physics' Nyquist
HOLD_DAMPING = 1.0  # ζ: critically damped, no overshoot past q*


class Brake:
    """The plant :class:`vtrack_ros.core.plant.Actuator` drives (``advance``, ``dt``): the world,
    with the stop applied over the spans between :meth:`engage` and :meth:`release`.

    Joint vectors in the world's ``joint_names`` order.
    """

    def __init__(self, world: World, action: str) -> None:
        if action not in ACTIONS:
            raise ValueError(f"command_timeout_action {action!r}: use one of {', '.join(ACTIONS)}")
        self.world = world
        self.action = action
        model = world.model
        names = world.joint_names
        self._to_model = [names.index(n) for n in model.joint_names]  # world -> model order
        self.engaged_at: int | None = None  # physics step the stop begins at, while engaged
        self.released_at: int | None = None  # step the next command acts from
        self.q_stop: np.ndarray | None = None  # (n,) q*, once the physics reached the stop
        self._gains: tuple[np.ndarray, np.ndarray] | None = None  # (Kp, Kd) (n,)

    @property
    def dt(self) -> float:
        return self.world.dt

    @property
    def stopped(self) -> bool:
        """Commands stopped and none since: the stop is (or will be) in force."""
        return self.engaged_at is not None and self.released_at is None

    def engage(self, step: int) -> None:
        """Commands stopped: the stop acts from physics step ``step`` (already engaged: kept)."""
        if not self.stopped:
            self.engaged_at, self.released_at = step, None
            self.q_stop = self._gains = None

    def release(self, step: int) -> None:
        """A command acts from physics step ``step``: the stop ends there."""
        if self.stopped:
            self.released_at = max(step, self.engaged_at)

    def holding(self, step: int) -> bool:
        """Whether the hold law acts at physics step ``step``."""
        return (
            self.action == "hold"
            and self.engaged_at is not None
            and self.engaged_at <= step
            and (self.released_at is None or step < self.released_at)
        )

    def advance(self, tau: np.ndarray, duration: float) -> None:
        """The world over ``duration`` [s] (whole physics steps) with ``tau`` (n,), or with the
        hold law at each step the stop holds (the Actuator's spans begin at its steps)."""
        world = self.world
        steps = max(1, round(duration / world.dt))
        if not self.holding(world.steps):
            world.advance(tau, steps * world.dt)
            return
        for _ in range(steps):
            world.advance(self.hold_torque(*world.state()[:2]), world.dt)

    def hold_torque(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """τ (n,) of the hold law at q, q̇ (n,); the first call of a stop fixes q* = q."""
        model, m = self.world.model, self._to_model
        if self.q_stop is None or self._gains is None:
            self.q_stop = q.copy()
            H_d = np.empty(len(q))
            H_d[m] = np.diag(model.mass_matrix(q[m]))
            w, z = HOLD_BANDWIDTH, HOLD_DAMPING
            self._gains = (w * w * H_d, 2.0 * z * w * H_d)
        Kp, Kd = self._gains
        g = np.empty(len(q))
        g[m] = model.gravity(q[m])
        return g + Kp * (self.q_stop - q) - Kd * dq
