"""Tests that could catch a wrong law: q̈_r (19)–(20) against the time derivative of
q̇_r, the adaptation (33) by the paper's Lyapunov function (41), the observer's ξ → 0 at the
rate K4 (30)–(32).

Expected values are computed here, independently of the controller: the image y(t) and its
rates from pinocchio's forward kinematics and the camera matrix written out, time derivatives
by finite differences, the regressor from pinocchio's RNEA regressor, the plant by pinocchio's
ABA. The controller is driven through its public ``step``; the q̈_r of a step is read where
the torque law hands it to ``RobotModel.regressor``.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from vtrack_ros.core import jacobians as jac
from vtrack_ros.core.adaptation import parameter_scales
from vtrack_ros.core.camera import Camera
from vtrack_ros.core.controller import TrackingController
from vtrack_ros.core.gains import REST_RAISE, Gains
from vtrack_ros.core.robot import COULOMB_EPS, RobotModel
from vtrack_ros.paths import config_path

FRAME = "camera_optical_frame"
CAMERA = Camera.paper()  # hand-eye identity: the camera frame is the URDF's optical frame
TARGET = np.array([0.72, 0.0, 0.15])  # 0.45 m in front of the camera at q = 0
Q0 = np.array([0.05, 0.0, 0.0])
DT = 0.01  # s, the controller's period


def arm() -> RobotModel:
    return RobotModel.from_urdf(config_path("arm3dof.urdf"), FRAME)


class Scene:
    """The camera on the arm, written out with pinocchio: pose, projection, B."""

    def __init__(self, robot: RobotModel) -> None:
        self.model = robot.model
        self.data = self.model.createData()
        self.fid = self.model.getFrameId(FRAME)

    def pose(self, q: np.ndarray) -> np.ndarray:
        """T_e(q) (4, 4): the camera frame in the base frame."""
        pin.framesForwardKinematics(self.model, self.data, q)
        return self.data.oMf[self.fid].homogeneous @ CAMERA.T_ec

    def project(self, q: np.ndarray, x: np.ndarray) -> np.ndarray:
        """y (2,) [px] of base-frame point x (3,): K p / p_z with p = T_e⁻¹ x."""
        p = np.linalg.solve(self.pose(q), np.append(x, 1.0))[:3]
        return (CAMERA.K @ p)[:2] / p[2]

    def B(self, q: np.ndarray, y: np.ndarray) -> np.ndarray:
        """B = (P − y m3ᵀ) T_e⁻¹ (2, 4), eq. (5), with M = K [I 0] (hand-eye identity)."""
        M = CAMERA.K @ np.eye(3, 4)
        return (M[:2] - np.outer(y, M[2])) @ np.linalg.inv(self.pose(q))


def rates(f, t: float, h: float = 1e-3) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(f, ḟ, f̈) at t by fourth-order central differences of a smooth f(t)."""
    v = [f(t + k * h) for k in (-2, -1, 0, 1, 2)]
    first = (v[0] - 8 * v[1] + 8 * v[3] - v[4]) / (12 * h)
    second = (-v[0] + 16 * v[1] - 30 * v[2] + 16 * v[3] - v[4]) / (12 * h * h)
    return v[2], first, second


# a smooth motion of the arm and of the target (the camera moves, the object moves)
AMPLITUDE = np.array([0.1, 0.15, -0.1])  # rad
OMEGA = np.array([2.0, 3.0, 2.5])  # rad/s


def joint_motion(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """q, q̇, q̈ (3,) at t."""
    s, c = np.sin(OMEGA * t), np.cos(OMEGA * t)
    return Q0 + AMPLITUDE * s, AMPLITUDE * OMEGA * c, -AMPLITUDE * OMEGA**2 * s


def target_motion(t: float) -> np.ndarray:
    """x (3,) at t: a 3 cm, 0.5 Hz circle across the line of sight."""
    w = 2 * np.pi * 0.5
    return TARGET + np.array([0.0, 0.03 * np.sin(w * t), 0.03 * np.cos(w * t)])


def recording_regressor(robot: RobotModel, calls: list) -> None:
    """Make ``robot.regressor`` record its arguments (q, q̇, q̇_r, q̈_r): those of the torque."""
    regressor = robot.regressor

    def recorded(*args):
        calls.append(tuple(np.array(a, dtype=float) for a in args))
        return regressor(*args)

    robot.regressor = recorded


def along_trajectory(accel_weight: float, steps: int = 40):
    """Step the controller along the moving camera and target with the true q̈, ÿ given,
    x̂ started 2 cm across the line of sight. (q̇_r (steps, n), the q̈_r the torque used (steps, n),
    x̂ before each step, the inputs (q, q̇, y, ẏ) of each step, the controller)."""
    robot = arm()
    scene = Scene(robot)
    ctrl = TrackingController(robot, CAMERA, Gains(accel_weight=accel_weight))
    used: list[np.ndarray] = []
    recording_regressor(robot, used)
    ctrl.reset(target_motion(0.0) + np.array([0.0, 0.015, -0.015]))
    qd_r, x_hat, inputs = [], [], []
    for k in range(steps):
        t = k * DT
        q, qd, qdd = joint_motion(t)
        y, yd, ydd = rates(lambda s: scene.project(joint_motion(s)[0], target_motion(s)), t)
        x_hat.append(ctrl.x_hat.copy())
        inputs.append((q, qd, y, yd))
        qd_r.append(ctrl.step(q, qd, y, yd, DT, qdd=qdd, ydd=ydd).qd_r)
    assert len(used) == steps  # one regressor per step: the torque's
    return np.array(qd_r), np.array([c[3] for c in used]), x_hat, inputs, ctrl


def test_qdd_r_is_the_time_derivative_of_qd_r_along_a_trajectory() -> None:
    """(19)–(20): with the true q̈, ÿ as acceleration inputs (accel_weight 1), the q̈_r the
    torque uses equals d q̇_r/dt, the central difference of the controller's q̇_r over
    consecutive periods along a moving camera and target, with x̂ started off the ray (so
    the observer moves x̂ and the x̂̇ part of q̈_r matters)."""
    qd_r, used, x_hat, inputs, ctrl = along_trajectory(1.0)
    derivative = (qd_r[2:] - qd_r[:-2]) / (2 * DT)
    error = np.abs(derivative - used[1:-1]).max()
    assert np.abs(used).max() > 1.0  # measured 3.37 rad/s²: a real acceleration
    assert error < 2.5e-3  # measured 1.15e-3 rad/s² (O(dt²) of the difference, Euler x̂)

    # what the test would see of a wrong law: the part of d q̇_r/dt that comes from x̂̇
    # (measured 0.060 rad/s²) is far above the tolerance
    x_part = 0.0
    for k in range(1, len(inputs) - 1):
        q, qd, y, yd = inputs[k]
        T_e, J = ctrl.robot.kinematics(q)
        ahead = ctrl.nominal_velocity(q, T_e, J, y, qd, yd, x_hat[k + 1])[0]
        behind = ctrl.nominal_velocity(q, T_e, J, y, qd, yd, x_hat[k - 1])[0]
        x_part = max(x_part, np.abs(ahead - behind).max() / (2 * DT))
    assert x_part > 10 * 2.5e-3


def test_qdd_r_without_the_acceleration_part_is_not_the_derivative() -> None:
    """The same trajectory with accel_weight 0: q̈_r misses D̂⁺(D̂ q̈ − ẑ ÿ) and is off by
    far more than the tolerance above (so that test does check the acceleration part)."""
    qd_r, used, *_ = along_trajectory(0.0)
    derivative = (qd_r[2:] - qd_r[:-2]) / (2 * DT)
    assert np.abs(derivative - used[1:-1]).max() > 0.19  # measured 0.382 rad/s²


def slotine_li_regressor(model: pin.Model, q, qd, qd_r, qdd_r) -> np.ndarray:
    """F (n, 13 n) with F φ = H q̈_r + C(q, q̇) q̇_r + g + b q̇_r + f_c sat(q̇_r/ε), from
    pinocchio's RNEA regressor Y0 (10 per body), the Christoffel term polarised, then the
    armature, viscous and Coulomb friction columns (the last the model's addition to the
    paper, ε its COULOMB_EPS)."""
    data = model.createData()
    zero = np.zeros(model.nv)

    def Y0(v, a):
        return pin.computeJointTorqueRegressor(model, data, q, v, a).copy()

    bodies = Y0(zero, qdd_r) + 0.25 * (Y0(qd + qd_r, zero) - Y0(qd - qd_r, zero))
    dry = np.clip(qd_r / COULOMB_EPS, -1.0, 1.0)
    return np.hstack([bodies, np.diag(qdd_r), np.diag(qd_r), np.diag(dry)])


def mass_matrix(model: pin.Model, q: np.ndarray) -> np.ndarray:
    H = pin.crba(model, model.createData(), q)
    return np.triu(H) + np.triu(H, 1).T


K1 = np.array([0.6, 0.5, 0.3])  # N m s/rad, about what the model gives at Q0 (0.67 0.52 0.33)
K2 = np.array([4e-8, 2e-8])  # about the model's diagonal (4.5e-8, 2.0e-8)
K4 = 5.0
LAM = 20.0
ADAPT = 8.4  # γ


def adaptation_gain(robot: RobotModel, phi0: np.ndarray, used: np.ndarray) -> np.ndarray:
    """K5⁻¹ (n_phi,) as documented (Gains, core.gains.adaptation_gain), checked against the
    controller's ``used``: γ scale² / h̄, h̄ the mean diagonal of H(Q0) (floored at 1e-3 kg m²),
    a joint's armature and viscous friction over its own H_kk instead, each link's body
    parameters raised by one factor in [1, REST_RAISE]; returns ``used``."""
    n = robot.n
    inertia = np.maximum(np.diag(mass_matrix(robot.model, Q0)), 1e-3)
    base = ADAPT * parameter_scales(robot.phi_names, phi0) ** 2 / np.mean(inertia)
    joint = base[10 * n :].copy()
    joint[: 2 * n] *= np.tile(np.mean(inertia) / inertia, 2)
    assert used[10 * n :] == pytest.approx(joint, rel=1e-9)
    raised = (used[: 10 * n] / base[: 10 * n]).reshape(n, 10)
    assert np.allclose(raised, raised[:, :1]) and np.all(raised >= 1 - 1e-12)
    assert np.all(raised <= REST_RAISE * (1 + 1e-12))
    return used


def least_pseudo_inertia(phi: np.ndarray, n: int) -> float:
    """The least eigenvalue of pinocchio's pseudo-inertia over the n bodies of φ, each relative
    to its largest (< 0: no mass distribution has these parameters)."""
    least = np.inf
    for b in range(n):
        J = pin.PseudoInertia.FromDynamicParameters(phi[10 * b : 10 * b + 10]).toMatrix()
        eig = np.linalg.eigvalsh(J)
        least = min(least, eig[0] / eig[-1])
    return float(least)


def lyapunov_run(
    adaptation: float, duration: float, projection: bool = False, offset: float = 0.0
) -> dict[str, np.ndarray]:
    """The paper's loop on a static target, noise-free: the plant is the controller's own
    URDF (pinocchio ABA with viscous friction and, like the URDF, no dry friction, RK4 at
    1 kHz, torque held over each 10 ms period),
    φ̂(0) = 0.5 φ, x̂(0) the true point moved ``offset`` [m] across the line of sight. q̈ is
    not known when the torque is computed: q̈ = 0 is passed, and ÿ as its part without q̈
    (the image's second derivative along the joint rates held fixed), which makes q̈_r exact
    for x̂ = x (ξ = 0) and leaves (D̂ − ẑ J) q̈, J the true image Jacobian, out otherwise.

    ``adaptation`` +1: the controller adapts by itself (``projection``: with physical_projection,
    the projection onto physical parameters, else (33) as printed); −1: it does not (γ = 0)
    and the test integrates φ̂ with the wrong sign of (33). Returns per period: V of (41), its
    predicted rate −(s_qᵀK1s_q + ẑ²s_yᵀK2s_y + ξᵀK4ξ) of (46), and the relative error of
    the controller's φ̂ step against −dt K5⁻¹ Fᵀ s_q."""
    robot = arm()
    scene = Scene(robot)
    model = robot.model
    phi = robot.phi
    gains = Gains(
        K1=tuple(K1), K2=tuple(K2), K4=K4, lam=LAM, phi_bound=0.0,
        adapt_gain=ADAPT if adaptation > 0 else 0.0, physical_projection=projection,
    )  # fmt: skip
    ctrl = TrackingController(robot, CAMERA, gains, phi0=0.5 * phi, q_posture=Q0)
    Gamma = adaptation_gain(robot, 0.5 * phi, ctrl.Gamma) if adaptation > 0 else None
    if Gamma is None:  # the test adapts with the controller's K5⁻¹ had it adapted
        Gamma = adaptation_gain(robot, 0.5 * phi, TrackingController(
            robot, CAMERA, gains.with_values(adapt_gain=ADAPT), phi0=0.5 * phi, q_posture=Q0
        ).Gamma)  # fmt: skip
    calls: list = []
    recording_regressor(robot, calls)
    side = np.cross(TARGET - scene.pose(Q0)[:3, 3], [0.0, 0.0, 1.0])
    ctrl.reset(TARGET + offset * side / np.linalg.norm(side))
    q, qd = Q0.copy(), np.zeros(3)
    data = model.createData()

    def qdd(q, qd, tau):
        return pin.aba(model, data, q, qd, tau - robot.friction * qd)

    out = {"V": [], "V_dot": [], "step_error": [], "least": [], "longer": [], "reversed": []}
    for _ in range(round(duration / DT)):
        y = scene.project(q, TARGET)
        _, yd, ydd = rates(lambda s, q=q, qd=qd: scene.project(q + s * qd, TARGET), 0.0)
        phi_hat, x_hat = ctrl.phi_hat.copy(), np.append(ctrl.x_hat, 1.0)  # at the sample
        r = ctrl.step(q, qd, y, yd, DT, qdd=np.zeros(3), ydd=ydd)
        xi = scene.B(q, y) @ x_hat
        z_hat = np.linalg.solve(scene.pose(q), x_hat)[2]
        z_s_y = z_hat * (yd + LAM * (y - CAMERA.principal_point))
        err = phi_hat - phi
        H = mass_matrix(model, q)
        out["V"].append(0.5 * (r.s_q @ H @ r.s_q + xi @ xi + err @ (err / Gamma)))
        out["V_dot"].append(-(r.s_q @ (K1 * r.s_q) + z_s_y @ (K2 * z_s_y) + K4 * xi @ xi))
        out["least"].append(least_pseudo_inertia(ctrl.phi_hat, robot.n))
        change = -DT * Gamma * (slotine_li_regressor(model, *calls[-1]).T @ r.s_q)
        if adaptation > 0 and not projection:
            step = ctrl.phi_hat - phi_hat
            out["step_error"].append(np.abs(step - change).max() / np.abs(change).max())
            out["longer"].append((np.abs(step) - np.abs(change)).max() / np.abs(change).max())
            out["reversed"].append(np.count_nonzero(step * change < 0))
        elif adaptation < 0:
            ctrl.phi_hat = phi_hat - change  # the wrong sign
        h = 1e-3
        for _ in range(round(DT / h)):  # RK4
            k1q, k1v = qd, qdd(q, qd, r.tau)
            k2q, k2v = qd + h / 2 * k1v, qdd(q + h / 2 * k1q, qd + h / 2 * k1v, r.tau)
            k3q, k3v = qd + h / 2 * k2v, qdd(q + h / 2 * k2q, qd + h / 2 * k2v, r.tau)
            k4q, k4v = qd + h * k3v, qdd(q + h * k3q, qd + h * k3v, r.tau)
            q = q + h / 6 * (k1q + 2 * k2q + 2 * k3q + k4q)
            qd = qd + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
    return {k: np.array(v) for k, v in out.items()}


@pytest.mark.parametrize(
    ("offset", "end_ratio", "dissipation_rel"),
    [
        # measured: V 0.0275 -> 0.0147 (0.53x); drop 0.01283 against 0.01156 (11.0 %: the
        # zero-order hold at 10 ms); largest ΔV −8.1e-9
        pytest.param(0.0, 0.6, 0.3, id="x_hat-on-the-point"),
        # measured: V 239.6 -> 0.0146 (6.1e-5x, ½ξᵀξ in px² m² dominates at first); drop 239.62
        # against 233.78 (2.5 %, Euler on ξ); largest ΔV −4.3e-8
        pytest.param(0.01, 1.4e-4, 0.05, id="x_hat-1cm-off-the-ray"),
    ],
)
def test_adaptation_makes_the_papers_lyapunov_function_decrease(
    offset: float, end_ratio: float, dissipation_rel: float
) -> None:
    """(33) with (23) and (30): V = ½(s_qᵀHs_q + ξᵀξ + Δφᵀ K5 Δφ) (41) never increases, it
    drops by the integral of s_qᵀK1s_q + ẑ²s_yᵀK2s_y + ξᵀK4ξ (46, K3 = 0), and each period
    the controller moves φ̂ by −dt K5⁻¹ Fᵀ s_q with F written out here, or, where the sampled
    loop's bound shortens it (the first periods, φ̂(0) = 0.5 φ), by a part of it parameter by
    parameter, never longer nor reversed."""
    run = lyapunov_run(+1.0, 2.0, offset=offset)
    V = run["V"]
    assert np.diff(V).max() <= 0.0  # decreasing at every period
    assert V[-1] < end_ratio * V[0]
    drop = V[0] - V[-1]
    dissipated = -np.trapezoid(run["V_dot"], dx=DT)
    assert drop == pytest.approx(dissipated, rel=dissipation_rel)
    exact = run["step_error"] < 3e-11  # measured 1.8e-12 (relative)
    assert np.mean(exact) > 0.9 and np.all(exact[12:])  # measured: all but the first 11
    assert run["longer"].max() < 3e-11 and run["reversed"].max() == 0  # rounding: 1.7e-12


def test_physical_projection_keeps_the_lyapunov_function_non_increasing() -> None:
    """With the projection onto physical parameters (core/physical.py), V of (41) never
    increases: the true φ is physical, and the projection in the adaptation's metric K5
    brings φ̂ no farther from it. In this run (33) alone takes φ̂ out of the physical set
    (a body's pseudo-inertia gets a negative eigenvalue), so the projection acts."""
    free = lyapunov_run(+1.0, 2.0, projection=False)
    assert min(free["least"]) < -5e-3  # measured −1.76e-2 (relative; the flat link 1)
    run = lyapunov_run(+1.0, 2.0, projection=True)
    assert min(run["least"]) >= -1e-9  # physical at every period
    assert np.diff(run["V"]).max() <= 0.0
    assert run["V"][-1] < 0.6 * run["V"][0]  # measured 0.50x (0.53x without the projection)


def test_adaptation_with_the_wrong_sign_makes_it_grow() -> None:
    """The same loop with φ̂̇ = +K5⁻¹ Fᵀ s_q: V grows (the loop then diverges)."""
    V = lyapunov_run(-1.0, 0.2)["V"]  # (by 0.3 s the arm reaches a singular image Jacobian)
    assert np.diff(V).max() > 0.0  # measured 0.15 in one period
    assert V[-1] > 8 * V[0]  # measured 0.0275 -> 0.465 in 0.2 s (16.9x)


MOVING_RATE_TOL = 1.2e-3  # the moving-camera case's tolerance on the decay rate


def static(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return Q0, np.zeros(3), np.zeros(3)


def xi_decay(camera, target, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Run the observer from x̂(0) 3 cm off the first ray with K4 = (3, 7) along the given
    camera (joint) and target motions. Per axis: |ξ(0)|, the relative error of the fitted
    decay rate against Euler's −ln(1 − K4ᵢ dt)/dt, the largest residual of the log fit (each
    over three of that axis's time constants)."""
    robot = arm()
    scene = Scene(robot)
    K4 = np.array([3.0, 7.0])
    ctrl = TrackingController(robot, CAMERA, Gains(K4=tuple(K4)))
    x0 = target(0.0)
    ray = x0 - scene.pose(camera(0.0)[0])[:3, 3]
    side = np.cross(ray, [1.0, 1.0, 0.3])
    ctrl.reset(x0 + 0.03 * side / np.linalg.norm(side))
    steps = round(3.0 / K4.min() / dt)  # three time constants of the slower axis
    t = np.arange(steps) * dt
    xi = []
    for tk in t:
        q, qd, qdd = camera(tk)
        y, yd, ydd = rates(lambda s: scene.project(camera(s)[0], target(s)), tk)
        xi.append(scene.B(q, y) @ np.append(ctrl.x_hat, 1.0))
        ctrl.step(q, qd, y, yd, dt, qdd=qdd, ydd=ydd)
    xi = np.abs(np.array(xi))
    rate_error, residual = np.zeros(2), np.zeros(2)
    for i, k4 in enumerate(K4):
        n = round(3.0 / k4 / dt)
        slope, offset = np.polyfit(t[:n], np.log(xi[:n, i]), 1)
        rate_error[i] = -slope / (-np.log(1.0 - k4 * dt) / dt) - 1.0
        residual[i] = np.abs(np.log(xi[:n, i]) - (slope * t[:n] + offset)).max()
    return xi[0], rate_error, residual


@pytest.mark.parametrize(
    ("camera", "target", "dt", "rate_tol", "fit_tol"),
    [
        # measured: rate within 8.7e-13 of Euler's, log residual 8.3e-13 (rounding)
        pytest.param(static, lambda t: TARGET, DT, 1e-9, 1e-9, id="static"),
        # measured: 5.9e-4 and 2.6e-4 (the two axes), residual 7.9e-4
        pytest.param(
            joint_motion, lambda t: TARGET, DT, MOVING_RATE_TOL, 1.6e-3, id="moving-camera"
        ),
        # measured: 3.1e-2 and 2.5e-3, residual 1.7e-2: the target's acceleration enters the
        # Euler step as a forcing O(dt) (at 10 ms the rate is 37 % off), hence 1 ms here
        pytest.param(joint_motion, target_motion, 0.001, 0.065, 0.035, id="moving-both"),
    ],
)
def test_observer_error_decays_at_the_rate_K4(camera, target, dt, rate_tol, fit_tol) -> None:
    """(30)–(32): from x̂(0) off the measured ray, each axis of ξ = B [x̂; 1] (B written out
    here) decays as exp(−K4ᵢ t). The controller integrates x̂ by Euler once per period, so
    the exact rate of the sampled ξ is −ln(1 − K4ᵢ dt)/dt = K4ᵢ (1 + K4ᵢ dt/2 + …) (1.5 % and
    3.7 % above K4 at 10 ms); the fit is compared with that."""
    xi0, rate_error, residual = xi_decay(camera, target, dt)
    assert np.all(xi0 > 10.0)  # measured 18 and 63 px m: both axes start off the ray
    assert np.abs(rate_error).max() < rate_tol, rate_error
    assert residual.max() < fit_tol, residual


def test_observer_check_sees_a_law_without_B_dot(monkeypatch) -> None:
    """The moving-camera case above with Ḃ taken as 0 in the controller (a wrong (30)): the
    rate is off by several times that case's tolerance (so the check can fail)."""
    monkeypatch.setattr(jac, "B_dot_x", lambda *args: np.zeros(2))  # Ḃ [x̂; 1], as (30) uses it
    rate_error = xi_decay(joint_motion, lambda t: TARGET, DT)[1]
    assert np.abs(rate_error).max() > 5 * MOVING_RATE_TOL  # measured 7.7e-3
