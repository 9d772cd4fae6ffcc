"""The arm as a plant: pinocchio dynamics, dry friction, and what a driver reports.

- :class:`Plant`: H q̈ + C q̇ + g + b q̇ = τ + τ_f, explicit midpoint (RK2) at ``dt`` (1 kHz),
  τ held over a step: two forward-dynamics (ABA) calls a step, half of RK4's four, which
  made the plant a third of `vtrack simulate`'s CPU. Second order, and exact under constant
  acceleration (q + h q̇ + ½ h² q̈). Measured against RK4 (issue 15): on the default circle
  (arm3dof, 20 s) the joints differ by ≤ 2.9e-8 rad, the image error by ≤ 1.6e-4 px, its
  RMS by 2.4e-8 px (0.146662932 → 0.146662956); swinging freely under gravity from
  q = (0.3, −0.6, 0.9) the arm is 8.4e-6 rad from an RK4 run at 0.1 ms after 1 s, and
  without friction its energy (0.80 J) drifts 1.2e-6 J in 20 s (semi-implicit Euler, one
  call a step: 1.5e-3 rad after 1 s, 0.35 px on the circle; rejected).
  τ_f is dry friction (none by default): Coulomb ``coulomb`` [N m] while a joint slides and a
  break-away torque ``stiction`` [N m] (≥ Coulomb) that a stuck joint resists, in Karnopp's
  stick–slip form: a joint whose velocity is within ``stick_velocity`` of zero, or changed sign
  over the last step, is held (q̇ᵢ = q̈ᵢ = 0) for the next step if the friction torque that
  takes is below break-away; otherwise it slides against the Coulomb torque. The stuck set is
  decided at the start of each step and the friction torque held over it, so the integration
  stays explicit and stable at 1 kHz (a smooth tanh model that stiff would need ≪ 1 ms steps).
- :class:`JointSensor`: the joint state a driver publishes each control period: positions from
  an encoder of ``encoder_bits`` per revolution and a velocity that is either the exact q̇ or
  the difference of the last two quantised positions over the period, optionally low-passed.
- :class:`Actuator`: commands in flight: each reaches the plant at its own physics step
  (actuation delay, timer jitter), the previous one is held until then, with optional noise.
"""

from __future__ import annotations

from collections import deque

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
    return RobotModel(model, robot.frame, robot.friction.copy(), robot.coulomb.copy())


def _per_joint(value: float | np.ndarray, n: int, name: str) -> np.ndarray:
    arr = np.broadcast_to(np.asarray(value, dtype=float), (n,)).copy()
    if not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise ValueError(f"{name} must be finite and ≥ 0 per joint; got {value}")
    return arr


class Plant:
    """Integrates H q̈ + C q̇ + g + b q̇ = τ + τ_f by the midpoint rule at ``dt`` [s] (module
    docstring).

    ``coulomb``, ``stiction`` [N m]: scalars or (n,); the break-away torque is
    max(coulomb, stiction). ``stuck`` (n,) says which joints stuck over the last step.
    """

    def __init__(
        self,
        robot: RobotModel,
        q0: np.ndarray,
        dt: float = 1e-3,
        coulomb: float | np.ndarray = 0.0,
        stiction: float | np.ndarray = 0.0,
        stick_velocity: float = 1e-4,
    ) -> None:
        self.robot = robot
        self.dt = dt
        self.q = np.asarray(q0, dtype=float).copy()
        self.qd = np.zeros_like(self.q)
        n = robot.n
        self.coulomb = _per_joint(coulomb, n, "coulomb friction")
        self.breakaway = np.maximum(self.coulomb, _per_joint(stiction, n, "stiction"))
        self.stick_velocity = stick_velocity
        self.stuck = np.zeros(n, dtype=bool)
        self._dry = bool(np.any(self.breakaway > 0))
        self._qd_before = self.qd.copy()

    def advance(self, tau: np.ndarray, duration: float) -> None:
        """Apply τ (n,) for ``duration`` seconds (a whole number of steps)."""
        tau = np.asarray(tau, dtype=float)
        steps = range(max(1, round(duration / self.dt)))
        if self._dry:
            for _ in steps:
                self._dry_step(tau)
            return
        self._smooth_steps(tau, len(steps))

    def _smooth_steps(self, tau: np.ndarray, steps: int) -> None:
        """``steps`` midpoint steps (:meth:`_midpoint`) of :meth:`RobotModel.forward_dynamics`
        without dry friction, written out into preallocated buffers: the plant is a sixth of
        `vtrack simulate`'s CPU and numpy's per-call cost on 3-vectors is most of it (issue 15).
        Each buffer holds (q, q̇, q̈), so the state (q, q̇) and its rate (q̇, q̈) are views of
        one array and each update is two calls on 2n entries, not four on n. Bit for bit the
        same results (test_plant)."""
        model, data, b, aba = self.robot.model, self.robot.data, self.robot.friction, pin.aba
        h = self.dt
        hh = 0.5 * h
        mul, add, sub = np.multiply, np.add, np.subtract
        n = len(self.q)
        now, mid = np.empty(3 * n), np.empty(3 * n)  # (q, q̇, q̈) at the step and its midpoint
        now[:n], now[n : 2 * n] = self.q, self.qd
        x, q, v, dx, a = now[: 2 * n], now[:n], now[n : 2 * n], now[n:], now[2 * n :]
        x_mid, q_mid, v_mid, dx_mid, a_mid = (
            mid[: 2 * n], mid[:n], mid[n : 2 * n], mid[n:], mid[2 * n :],
        )  # fmt: skip
        f, step = np.empty(n), np.empty(2 * n)
        for _ in range(steps):
            sub(tau, mul(b, v, f), f)  # τ − b q̇
            a[:] = aba(model, data, q, v, f)
            add(x, mul(dx, hh, x_mid), x_mid)  # (q, q̇) + h/2 (q̇, q̈)
            sub(tau, mul(b, v_mid, f), f)
            a_mid[:] = aba(model, data, q_mid, v_mid, f)
            add(x, mul(dx_mid, h, step), x)  # (q, q̇) + h (q̇, q̈) at the midpoint
        self.q, self.qd = q.copy(), v.copy()

    def _midpoint(self, f) -> None:
        """One step of (q, q̇)˙ = (q̇, f(q, q̇)): the rates at the half step, from Euler."""
        h, q, v = self.dt, self.q, self.qd
        v_mid = v + 0.5 * h * f(q, v)
        self.q = q + h * v_mid
        self.qd = v + h * f(q + 0.5 * h * v, v_mid)

    def _accel(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, free: np.ndarray):
        """q̈ (n,) with q̈ = 0 on the stuck joints, and the torque (n,) friction must give
        them for that (H_SF q̈_F + n_S − τ_S; 0 on the free joints)."""
        model, data = self.robot.model, self.robot.data
        H = self.robot.mass_matrix(q)
        rhs = tau - pin.nonLinearEffects(model, data, q, v) - self.robot.friction * v
        a = np.zeros_like(q)
        a[free] = np.linalg.solve(H[np.ix_(free, free)], rhs[free])
        return a, np.where(free, 0.0, H @ a - rhs)

    def _dry_step(self, tau: np.ndarray) -> None:
        """One step of the stick–slip model: decide the stuck set, then a midpoint step with
        τ_f held."""
        v = self.qd
        crossed = np.sign(v) * np.sign(self._qd_before) < 0
        candidate = (self.breakaway > 0) & ((np.abs(v) <= self.stick_velocity) | crossed)
        tau_f = -self.coulomb * np.sign(np.where(candidate, 0.0, v))  # sliding joints
        stuck = candidate.copy()
        while stuck.any():
            _, need = self._accel(self.q, np.where(stuck, 0.0, v), tau + tau_f, ~stuck)
            excess = np.where(stuck, np.abs(need) - self.breakaway, -np.inf)
            i = int(np.argmax(excess))
            if excess[i] <= 0:
                break
            stuck[i] = False  # breaks away, sliding opposite the torque that moves it
            tau_f[i] = self.coulomb[i] * np.sign(need[i])
        self.stuck = stuck
        self.qd = self._qd_before = np.where(stuck, 0.0, v)
        if stuck.any():
            self._midpoint(lambda q, w: self._accel(q, w, tau + tau_f, ~stuck)[0])
        else:
            self._midpoint(lambda q, w: self.robot.forward_dynamics(q, w, tau + tau_f))


class JointSensor:
    """The joint state a driver reports once per ``period`` [s] (module docstring).

    ``encoder_bits`` 0: exact positions, else q rounded to 2π / 2^bits. ``velocity``:
    ``"exact"`` or ``"differentiated"`` ((q_k − q_{k−1}) / period of the quantised positions,
    0 at the first sample), low-passed at ``filter_hz`` (first order, 0 = none).
    """

    SOURCES = ("exact", "differentiated")

    def __init__(
        self,
        period: float,
        encoder_bits: int = 0,
        velocity: str = "exact",
        filter_hz: float = 0.0,
    ) -> None:
        if velocity not in self.SOURCES:
            raise ValueError(f"velocity source {velocity!r} is not one of {self.SOURCES}")
        if encoder_bits < 0 or encoder_bits > 64:
            raise ValueError(f"encoder bits must be in [0, 64]; got {encoder_bits}")
        if not filter_hz >= 0:
            raise ValueError(f"velocity filter must be ≥ 0 Hz; got {filter_hz}")
        self.period = period
        self.step = 2 * np.pi / 2.0**encoder_bits if encoder_bits else 0.0
        self.velocity = velocity
        tc = 1 / (2 * np.pi * filter_hz) if filter_hz > 0 else 0.0
        self.alpha = period / (period + tc)
        self._q_prev: np.ndarray | None = None
        self._qd: np.ndarray | None = None

    def quantize(self, q: np.ndarray) -> np.ndarray:
        return np.round(q / self.step) * self.step if self.step else np.array(q, dtype=float)

    def read(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(q, q̇) as reported at this sample from the plant's true (q, q̇) (n,)."""
        q_m = self.quantize(q)
        if self.velocity == "exact":
            return q_m, np.array(qd, dtype=float)
        raw = np.zeros_like(q_m) if self._q_prev is None else (q_m - self._q_prev) / self.period
        self._q_prev = q_m
        self._qd = raw if self._qd is None else self._qd + self.alpha * (raw - self._qd)
        return q_m, self._qd.copy()


class Actuator:
    """Torque commands in flight to the plant, at physics-step resolution.

    ``send(step, tau)`` schedules τ to act from physics step ``step`` on; ``drive(plant, k0, k1)``
    advances the plant over steps [k0, k1) with the newest command due at each step (the
    previous command until then; zero before the first). ``applied`` logs (step, τ) changes.
    """

    def __init__(self, n: int) -> None:
        self.tau = np.zeros(n)
        self._queue: deque[tuple[int, np.ndarray]] = deque()
        self.applied: list[tuple[int, np.ndarray]] = []

    def send(self, step: int, tau: np.ndarray) -> None:
        # a later command due earlier (jitter) overtakes the ones queued after it
        while self._queue and self._queue[-1][0] >= step:
            self._queue.pop()
        self._queue.append((step, np.asarray(tau, dtype=float).copy()))

    def drive(self, plant: Plant, k0: int, k1: int) -> None:
        k = k0
        while k < k1:
            while self._queue and self._queue[0][0] <= k:
                self.tau = self._queue.popleft()[1]
                self.applied.append((k, self.tau))
            until = min(k1, self._queue[0][0]) if self._queue else k1
            plant.advance(self.tau, (until - k) * plant.dt)
            k = until
