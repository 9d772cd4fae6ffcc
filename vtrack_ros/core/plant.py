"""The arm as a plant: pinocchio dynamics, dry friction, and what a driver reports.

- :class:`Plant`: H q̈ + C q̇ + g + B q̇ = τ + τ_f (H with the motors' armature, B = diag(b) the
  URDF's viscous friction) at ``dt`` (1 kHz), τ held over a step, by the explicit midpoint rule
  (RK2) with the friction taken linearly implicitly: a two-stage Rosenbrock (W-) method whose
  Jacobian is the friction's, −H⁻¹B, (I − γ h J) k₁ = f(y), (I − γ h J) k₂ = f(y + ½ h k₁) −
  γ h J k₁, y ← y + h k₂, γ = 1 − 1/√2. Each stage is one forward-dynamics (ABA) call of the
  model with armature I_a + γ h b (:func:`damped_model`): it solves (H + γ h B) q̈ = τ − C q̇ − g
  − B w, with w = q̇ in the first stage and q̇ − γ h q̈₁ at the midpoint. Second order for any
  damping (a W-method is second order whatever its Jacobian), and L-stable in the friction: a
  joint whose damping time constant I/b is below the step (h b / I > 2, where the explicit rule
  blows up) decays, by a factor a step of at most 0.21 in size from h b / I = 3 on and → 0 as
  h b / I → ∞, and a steady velocity τ/b is exact. Of the two γ that make it L-stable,
  1 ± 1/√2, the smaller has the smaller error: the factor goes negative above h b / I ≈ 2.4 (a
  velocity that decays alternating in sign; down to −0.21 at h b / I ≈ 8).
  With b = 0 it is the explicit midpoint rule to the last bit; measurements (accuracy against a
  0.1 ms reference, cost, the alternative of a step chosen from the time constants):
  docs/results.md, "Plant integrator".
  τ_f is dry friction (none by default): Coulomb ``coulomb`` [N m] while a joint slides and a
  break-away torque ``stiction`` [N m] (≥ Coulomb) that a stuck joint resists, in Karnopp's
  stick–slip form: a joint whose velocity is within ``stick_velocity`` of zero, or changed sign
  over the last step, is held (q̇ᵢ = q̈ᵢ = 0) for the next step if the friction torque that
  takes is below break-away; otherwise it slides against the Coulomb torque. The stuck set is
  decided at the start of each step and the friction torque held over it, so the integration
  stays explicit in it and stable at 1 kHz (a smooth tanh model that stiff would need ≪ 1 ms
  steps).
  A state that is not finite after a step (a joint without inertia or damping, a torque that
  is not finite) or a singular inertia matrix raises :class:`PlantError`, which names the time
  and the joint.
- :class:`JointSensor`: the joint state a driver publishes each control period: positions from
  an encoder of ``encoder_bits`` per revolution and a velocity that is either the exact q̇ or
  the difference of the last two quantised positions over the period, optionally low-passed.
- :class:`Actuator`: commands in flight: each reaches the plant at its own physics step
  (actuation delay, timer jitter), the previous one is held until then, with optional noise.
"""

from __future__ import annotations

import math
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


# γ of the L-stable two-stage Rosenbrock method (module docstring): the factor a step of a
# damped joint, R(z) = 1 − 2zw + (½z² + z)w² with z = h b / I and w = 1 / (1 + γ z), is 0 at z → ∞
GAMMA = 1.0 - 1.0 / np.sqrt(2.0)


class PlantError(RuntimeError):
    """The plant cannot go on (state not finite, singular inertia matrix); the message says
    when and at which joint."""


def damped_model(robot: RobotModel, h: float) -> pin.Model:
    """A copy of ``robot``'s pinocchio model with armature I_a + h b: its ABA at (q, q̇,
    τ − B w) is the q̈ of (H + h B) q̈ = τ − C q̇ − g − B w, the linearly implicit step of the
    viscous friction B = diag(b) over h [s] (H with I_a)."""
    model = robot.model.copy()
    model.armature = np.asarray(robot.model.armature, dtype=float) + h * robot.friction
    return model


def culprit(
    model: pin.Model, data: pin.Data, names: list[str], q: np.ndarray, qd: np.ndarray, tau
) -> str:
    """The joint to blame for a plant that failed from the state (q, q̇) (n,) under τ (n,):
    the first with a torque that is not finite, else one without inertia, armature or damping
    (a zero on the diagonal of ``model``'s H: a :func:`damped_model`), else the fastest."""
    bad = np.flatnonzero(~np.isfinite(tau))
    if len(bad):
        return f"joint {names[bad[0]]}: torque not finite"
    d = np.diag(pin.crba(model, data, q))
    inert = d <= 1e-12 * np.abs(d).max()
    if inert.any():
        return f"joint {names[np.argmax(inert)]}: no inertia, armature or damping in the URDF"
    return f"joint {names[int(np.argmax(np.abs(qd)))]}"


class Plant:
    """Integrates H q̈ + C q̇ + g + B q̇ = τ + τ_f at ``dt`` [s] (module docstring).

    ``coulomb``, ``stiction`` [N m]: scalars or (n,); the break-away torque is
    max(coulomb, stiction). ``stuck`` (n,) says which joints stuck over the last step;
    ``steps`` counts the steps taken.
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
        self.steps = 0
        self._dry = bool(np.any(self.breakaway > 0))
        self._qd_before = self.qd.copy()
        self._model = damped_model(robot, GAMMA * dt)  # the stages' H + γ h B
        self._data = self._model.createData()

    @property
    def t(self) -> float:
        """Time [s] since the start."""
        return self.steps * self.dt

    def advance(self, tau: np.ndarray, duration: float) -> None:
        """Apply τ (n,) for ``duration`` seconds (a whole number of steps); raises
        :class:`PlantError` when the plant fails (module docstring)."""
        tau = np.asarray(tau, dtype=float)
        steps = max(1, round(duration / self.dt))
        start = (self.q, self.qd, self.stuck, self._qd_before)  # steps replace, never write them
        if not self._steps(tau, steps):
            self.q, self.qd, self.stuck, self._qd_before = start
            for _ in range(steps):  # again one step at a time, to name the step that failed
                before = (self.q, self.qd, self.stuck, self._qd_before)
                if not self._steps(tau, 1):
                    self.q, self.qd, self.stuck, self._qd_before = before  # the last finite
                    raise PlantError(self._not_finite(tau))
                self.steps += 1
            return
        self.steps += steps

    def _steps(self, tau: np.ndarray, steps: int) -> bool:
        """``steps`` steps; False if the state may not be finite after them (|(q, q̇)|² is not:
        one call, a careful look only then)."""
        if not self._dry:
            return self._smooth_steps(tau, steps)
        for k in range(steps):
            try:
                self._dry_step(tau)
            except np.linalg.LinAlgError:
                self.steps += k  # the steps done: the plant stays at the state that failed
                raise PlantError(
                    f"plant: inertia matrix singular at t = {self.t:.3f} s ({self._culprit(tau)})"
                ) from None
        return math.isfinite(self.q @ self.q + self.qd @ self.qd)

    def _not_finite(self, tau: np.ndarray) -> str:
        """What failed in the step from the (finite) state at t."""
        why = self._culprit(tau)
        return f"plant: state not finite at t = {self.t + self.dt:.3f} s ({why})"

    def _culprit(self, tau: np.ndarray) -> str:
        """:func:`culprit` at the plant's state."""
        return culprit(self._model, self._data, self.robot.joint_names, self.q, self.qd, tau)

    def _smooth_steps(self, tau: np.ndarray, steps: int) -> bool:
        """``steps`` Rosenbrock steps (:meth:`_step`) without dry friction, written out into
        preallocated buffers: numpy's per-call cost on short vectors is most of the plant's.
        Each buffer holds (q, q̇, q̈), so the state (q, q̇) and its rate (q̇, q̈) are views of
        one array and each update is two calls on 2n entries, not four on n; without damping
        the torque is τ itself. Bit for bit the same results (test_plant). Returns whether
        |(q, q̇)|² is finite."""
        model, data, b, aba = self._model, self._data, self.robot.friction, pin.aba
        h = self.dt
        hh, c = 0.5 * h, (0.5 - GAMMA) * h * b
        mul, add, sub = np.multiply, np.add, np.subtract
        n = len(self.q)
        now, mid = np.empty(3 * n), np.empty(3 * n)  # (q, q̇, q̈) at the step and its midpoint
        now[:n], now[n : 2 * n] = self.q, self.qd
        x, q, v, dx, a = now[: 2 * n], now[:n], now[n : 2 * n], now[n:], now[2 * n :]
        x_mid, q_mid, v_mid, dx_mid, a_mid = (
            mid[: 2 * n], mid[:n], mid[n : 2 * n], mid[n:], mid[2 * n :],
        )  # fmt: skip
        f, cba, step = tau.copy(), np.empty(n), np.empty(2 * n)
        damped = bool(b.any())
        for _ in range(steps):
            if damped:
                sub(tau, mul(b, v, f), f)  # τ − B q̇
            a[:] = aba(model, data, q, v, f)
            add(x, mul(dx, hh, x_mid), x_mid)  # (q, q̇) + h/2 (q̇, q̈₁)
            if damped:
                sub(f, mul(c, a, cba), f)  # − (½ − γ) h B q̈₁
            a_mid[:] = aba(model, data, q_mid, v_mid, f)
            add(x, mul(dx_mid, h, step), x)  # (q, q̇) + h (q̇, q̈₂) at the midpoint
        self.q, self.qd = q.copy(), v.copy()
        return math.isfinite(x @ x)

    def _step(self, tau: np.ndarray, accel) -> None:
        """One step of (q, q̇)˙ = (q̇, q̈) with τ held (module docstring): ``accel(q, q̇, f)``
        is the q̈ of (H + γ h B) q̈ = f − C q̇ − g; f = τ − B q̇ in the first stage, and
        τ − B w, w = q̇_mid − γ h q̈₁ = q̇ + (½ − γ) h q̈₁, at the midpoint."""
        h, q, v, b = self.dt, self.q, self.qd, self.robot.friction
        f = tau - b * v
        a = accel(q, v, f)
        v_mid = v + 0.5 * h * a
        self.q = q + h * v_mid
        self.qd = v + h * accel(q + 0.5 * h * v, v_mid, f - (0.5 - GAMMA) * h * b * a)

    def _accel(self, q: np.ndarray, v: np.ndarray, f: np.ndarray, free: np.ndarray):
        """q̈ (n,) of (H + γ h B) q̈ = f − C q̇ − g with q̈ = 0 on the stuck joints, and the
        torque (n,) friction must give them for that (H_SF q̈_F + n_S − f_S; 0 on the free
        joints)."""
        model, data = self._model, self._data
        H = pin.crba(model, data, q)
        H = np.triu(H) + np.triu(H, 1).T
        rhs = f - pin.nonLinearEffects(model, data, q, v)
        a = np.zeros_like(q)
        a[free] = np.linalg.solve(H[np.ix_(free, free)], rhs[free])
        return a, np.where(free, 0.0, H @ a - rhs)

    def _dry_step(self, tau: np.ndarray) -> None:
        """One step of the stick–slip model: decide the stuck set, then a step (:meth:`_step`)
        with τ_f held."""
        v = self.qd
        crossed = np.sign(v) * np.sign(self._qd_before) < 0
        candidate = (self.breakaway > 0) & ((np.abs(v) <= self.stick_velocity) | crossed)
        tau_f = -self.coulomb * np.sign(np.where(candidate, 0.0, v))  # sliding joints
        stuck = candidate.copy()
        while stuck.any():
            v_s = np.where(stuck, 0.0, v)
            f = tau + tau_f - self.robot.friction * v_s
            _, need = self._accel(self.q, v_s, f, ~stuck)
            excess = np.where(stuck, np.abs(need) - self.breakaway, -np.inf)
            i = int(np.argmax(excess))
            if excess[i] <= 0:
                break
            stuck[i] = False  # breaks away, sliding opposite the torque that moves it
            tau_f[i] = self.coulomb[i] * np.sign(need[i])
        self.stuck = stuck
        self.qd = self._qd_before = np.where(stuck, 0.0, v)
        if stuck.any():
            self._step(tau + tau_f, lambda q, v, f: self._accel(q, v, f, ~stuck)[0])
        else:
            model, data = self._model, self._data
            self._step(tau + tau_f, lambda q, v, f: pin.aba(model, data, q, v, f))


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
