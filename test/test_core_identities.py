"""Every identity of equations.md on random inputs with fixed seeds."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from vtrack_ros.core import jacobians as jac
from vtrack_ros.core.camera import Camera
from vtrack_ros.core.controller import TrackingController
from vtrack_ros.core.gains import Gains
from vtrack_ros.core.redundancy import JointLimits
from vtrack_ros.core.robot import RobotModel
from vtrack_ros.paths import config_path

UR5 = (
    Path(np.__file__).resolve().parents[1]
    / "cmeel.prefix/share/example-robot-data/robots/ur_description/urdf/ur5_robot.urdf"
)
CASES = 20


def arm3() -> tuple[RobotModel, Camera]:
    return RobotModel.from_urdf(config_path("arm3dof.urdf"), "camera_optical_frame"), Camera.paper()


def ur5() -> tuple[RobotModel, Camera]:
    """UR5 with the camera on tool0, looking along tool0's z (already an optical-style frame)."""
    T_ec = np.eye(4)
    T_ec[:3, 3] = [0.0, 0.03, 0.02]
    return RobotModel.from_urdf(UR5, "tool0"), Camera.paper(T_ec)


ROBOTS = [pytest.param(arm3, id="arm3dof"), pytest.param(ur5, id="ur5")]


def sample(robot: RobotModel, camera: Camera, rng: np.random.Generator):
    """Random q, q̇, ẏ and a point x in front of the camera, with its image y."""
    q = rng.uniform(-1.0, 1.0, robot.n)
    qd = rng.normal(0.0, 1.0, robot.n)
    T_e, J = robot.kinematics(q)
    p_c = np.array([rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05), rng.uniform(0.3, 0.8)])
    x = (T_e @ camera.T_ec @ np.append(p_c, 1.0))[:3]
    y, _ = camera.project(T_e, x)
    yd = rng.normal(0.0, 50.0, 2)
    return q, qd, T_e, J, x, y, yd


@pytest.mark.parametrize("make", ROBOTS)
def test_B_annihilates_the_true_point(make):
    robot, camera = make()
    rng = np.random.default_rng(1)
    for _ in range(CASES):
        _, _, T_e, _, x, y, _ = sample(robot, camera, rng)
        B = jac.B_matrix(camera, T_e, y)
        assert np.abs(B @ jac.homogeneous(x)).max() < 1e-9 * np.abs(B).max()


@pytest.mark.parametrize("make", ROBOTS)
def test_property_2_holds_for_any_rho(make):
    """z(q, ρ) ẏ − D(q, y, ρ) q̇ = −Ḃ(q, y) ρ for arbitrary ρ, y, ẏ."""
    robot, camera = make()
    rng = np.random.default_rng(2)
    for _ in range(CASES):
        _, qd, T_e, J, _, y, yd = sample(robot, camera, rng)
        rho = rng.normal(0.0, 1.0, 3)
        lhs = jac.depth(camera, T_e, rho) * yd - jac.D_matrix(camera, T_e, J, y, rho) @ qd
        rhs = -jac.B_dot(camera, T_e, J, y, qd, yd) @ jac.homogeneous(rho)
        np.testing.assert_allclose(lhs, rhs, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("make", ROBOTS)
def test_D_matches_finite_differences(make):
    robot, camera = make()
    rng = np.random.default_rng(3)
    h = 1e-6
    for _ in range(CASES):
        q, _, T_e, J, x, y, _ = sample(robot, camera, rng)
        A = jac.image_row_matrix(camera, y)
        fd = np.zeros((2, robot.n))
        for i in range(robot.n):
            e = np.zeros(robot.n)
            e[i] = h
            Tp, Tm = robot.kinematics(q + e)[0], robot.kinematics(q - e)[0]
            fd[:, i] = A @ (jac.inverse_pose(Tp) - jac.inverse_pose(Tm)) @ np.append(x, 1) / (2 * h)
        D = jac.D_matrix(camera, T_e, J, y, x)
        np.testing.assert_allclose(D, fd, atol=1e-6 * np.abs(D).max())


@pytest.mark.parametrize("make", ROBOTS)
def test_B_dot_matches_finite_differences(make):
    robot, camera = make()
    rng = np.random.default_rng(4)
    h = 1e-6
    for _ in range(CASES):
        q, qd, T_e, J, _, y, yd = sample(robot, camera, rng)
        Bp = jac.B_matrix(camera, robot.kinematics(q + h * qd)[0], y + h * yd)
        Bm = jac.B_matrix(camera, robot.kinematics(q - h * qd)[0], y - h * yd)
        Bd = jac.B_dot(camera, T_e, J, y, qd, yd)
        np.testing.assert_allclose(Bd, (Bp - Bm) / (2 * h), atol=1e-6 * np.abs(Bd).max())


@pytest.mark.parametrize("make", ROBOTS)
def test_D_has_rank_2_away_from_singularities(make):
    robot, camera = make()
    rng = np.random.default_rng(5)
    for _ in range(CASES):
        _, _, T_e, J, x, y, _ = sample(robot, camera, rng)
        s = np.linalg.svd(jac.D_matrix(camera, T_e, J, y, x), compute_uv=False)
        assert s[1] > 1e-3 * s[0]


@pytest.mark.parametrize("make", ROBOTS)
def test_D_hat_s_q_equals_z_hat_s_y_for_any_x_hat(make):
    """(36): D̂ s_q = ẑ s_y, whatever x̂ is (here: off the ray), up to the pinv damping, with
    the null-space posture term on (it lies in the null space of D̂) and the posture away
    from q; the joint limits are lifted (they bound q̇_r and the image task gives way)."""
    robot, camera = make()
    ctrl = TrackingController(robot, camera, Gains(pinv_damping=1e-9, null_gain=3.0))
    free = np.full(robot.n, np.inf)
    ctrl.limits = JointLimits(-free, free, free)
    rng = np.random.default_rng(6)
    for _ in range(CASES):
        q, qd, T_e, J, x, y, yd = sample(robot, camera, rng)
        ctrl.set_posture(q + rng.normal(0.0, 0.5, robot.n))
        x_hat = x + rng.normal(0.0, 0.05, 3)
        qd_r, _, D, z = ctrl.nominal_velocity(q, T_e, J, y, qd, yd, x_hat)
        s_y = yd + ctrl.lam * (y - ctrl.y_d)
        np.testing.assert_allclose(D @ (qd - qd_r), z * s_y, rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize("make", ROBOTS)
def test_observer_gives_xi_dot_equal_minus_K4_xi(make):
    """Under x̂̇ of (30), ξ = B [x̂; 1] obeys ξ̇ = −K4 ξ (time derivative along q̇, ẏ, x̂̇)."""
    robot, camera = make()
    ctrl = TrackingController(robot, camera, Gains(K4=(3.0, 7.0)))
    rng = np.random.default_rng(7)
    h = 1e-6
    for _ in range(CASES):
        q, qd, T_e, J, x, y, yd = sample(robot, camera, rng)
        ctrl.reset(x + rng.normal(0.0, 0.05, 3))
        x_hat_dot, xi = ctrl.observer_rate(T_e, J, y, qd, yd)

        def xi_at(t: float, q=q, qd=qd, y=y, yd=yd, x_hat_dot=x_hat_dot) -> np.ndarray:
            T = robot.kinematics(q + t * qd)[0]
            return jac.B_matrix(camera, T, y + t * yd) @ np.append(ctrl.x_hat + t * x_hat_dot, 1)

        xi_dot = (xi_at(h) - xi_at(-h)) / (2 * h)
        np.testing.assert_allclose(xi_dot, -ctrl.K4 * xi, atol=1e-5 * (1 + np.abs(xi).max()))


@pytest.mark.parametrize("make", ROBOTS)
def test_regressor_matches_pinocchio_dynamics(make):
    """F(q, q̇, q̇_r, q̈_r) φ = H q̈_r + C(q, q̇) q̇_r + g + b q̇_r, with H from crba."""
    robot, _ = make()
    rng = np.random.default_rng(8)
    phi = robot.phi
    for _ in range(CASES):
        q, qd, qd_r, qdd_r = (rng.normal(0.0, 1.0, robot.n) for _ in range(4))
        ref = (
            robot.mass_matrix(q) @ qdd_r
            + robot.coriolis(q, qd) @ qd_r
            + robot.gravity(q)
            + robot.friction * qd_r
        )
        np.testing.assert_allclose(robot.regressor(q, qd, qd_r, qdd_r) @ phi, ref, atol=1e-10)
        np.testing.assert_allclose(robot.gravity_regressor(q) @ phi, robot.gravity(q), atol=1e-12)


def test_christoffel_coriolis_makes_H_dot_minus_2C_skew():
    """The C that the regressor reproduces is the one with Ḣ − 2C skew-symmetric (Property 1)."""
    robot, _ = arm3()
    rng = np.random.default_rng(9)
    h = 1e-6
    for _ in range(CASES):
        q, qd = rng.normal(0.0, 1.0, 3), rng.normal(0.0, 1.0, 3)
        H_dot = (robot.mass_matrix(q + h * qd) - robot.mass_matrix(q - h * qd)) / (2 * h)
        N = H_dot - 2 * robot.coriolis(q, qd)
        np.testing.assert_allclose(N, -N.T, atol=1e-7)


def test_arm_parameters_are_the_papers():
    robot, _ = arm3()
    phi = dict(zip(robot.phi_names, robot.phi, strict=True))
    assert phi["joint2.m"] == pytest.approx(0.167)
    assert phi["joint3.m"] == pytest.approx(0.1 + 0.02)  # link 3 plus the camera body
    assert phi["joint1.Izz"] == pytest.approx(0.005)
    np.testing.assert_allclose(robot.model.armature, 0.01)
    np.testing.assert_allclose(robot.friction, 0.02)


def test_model_results_are_not_overwritten_by_the_next_call():
    """kinematics, forward_dynamics and the regressor hand out pinocchio's results without a
    copy (it returns new arrays): an earlier result must survive a later call, which the
    plant's integrator stages and a control step's several kinematics rely on."""
    robot, _ = arm3()
    q1, q2, v = np.array([0.1, -0.4, 0.7]), np.array([-0.6, 0.3, 1.1]), np.array([0.5, -0.2, 0.1])
    T1, J1 = robot.kinematics(q1)
    a1 = robot.forward_dynamics(q1, v, np.zeros(3))
    F1 = robot.regressor(q1, v, v, v)
    kept = [x.copy() for x in (T1, J1, a1, F1)]
    robot.kinematics(q2)
    robot.forward_dynamics(q2, -v, np.ones(3))
    robot.regressor(q2, -v, v, -v)
    for before, after in zip(kept, (T1, J1, a1, F1), strict=True):
        np.testing.assert_array_equal(before, after)


def test_inverse_pose_is_kept_only_for_a_pose_that_cannot_change():
    """inverse_pose hands the kept inverse out again for the read-only pose kinematics gave;
    a writable pose may change between calls, so its inverse is computed every time."""
    robot, _ = arm3()
    T, _ = robot.kinematics(np.array([0.2, -0.3, 0.4]))
    assert not T.flags.writeable
    Ti = jac.inverse_pose(T)
    assert jac.inverse_pose(T) is Ti and not Ti.flags.writeable
    np.testing.assert_allclose(Ti @ T, np.eye(4), atol=1e-15)
    W = T.copy()
    first = jac.inverse_pose(W)
    W[:3, 3] += [0.1, -0.2, 0.05]
    second = jac.inverse_pose(W)
    np.testing.assert_allclose(second @ W, np.eye(4), atol=1e-15)
    assert np.abs(second - first).max() > 0.05


def test_kinematics_is_kept_for_the_same_q_only():
    """kinematics hands out its kept, read-only (T_e, J) again for an equal q (another array),
    and computes them anew for a different q."""
    robot, _ = arm3()
    q = np.array([0.2, -0.3, 0.4])
    T, J = robot.kinematics(q)
    assert not T.flags.writeable and not J.flags.writeable
    T2, J2 = robot.kinematics(q.copy())
    assert T2 is T and J2 is J
    T3, J3 = robot.kinematics(q + np.array([0.0, 0.0, 1e-12]))
    assert T3 is not T and J3 is not J
    fresh = RobotModel.from_urdf(config_path("arm3dof.urdf"), "camera_optical_frame")
    T4, J4 = fresh.kinematics(q + np.array([0.0, 0.0, 1e-12]))
    np.testing.assert_array_equal(T3, T4)
    np.testing.assert_array_equal(J3, J4)


def test_small_solves_match_numpy():
    """inverse_2x2 (the observer's B₃B₃ᵀ system, D̂'s damped pseudo-inverse), the rate fit's
    Gram inverse and Camera.project's pose inverse, written out for speed, agree with numpy's
    general routines to rounding; singular systems raise LinAlgError as numpy's do."""
    from vtrack_ros.core.estimators import _inverse_gram

    rng = np.random.default_rng(15)
    for _ in range(CASES):
        A, b = rng.normal(size=(2, 2)), rng.normal(size=2)
        np.testing.assert_allclose(jac.inverse_2x2(A) @ b, np.linalg.solve(A, b), rtol=1e-10)
        for m in (2, 3):
            V = rng.normal(size=(10, m))
            G = V.T @ V
            np.testing.assert_allclose(_inverse_gram(G), np.linalg.inv(G), rtol=1e-9, atol=1e-12)
    with pytest.raises(np.linalg.LinAlgError):
        jac.inverse_2x2(np.array([[1.0, 2.0], [2.0, 4.0]]))
    with pytest.raises(np.linalg.LinAlgError):
        _inverse_gram(np.ones((3, 3)))
    robot, camera = arm3()
    for _ in range(CASES):
        _, _, T, _, x, _, _ = sample(robot, camera, rng)
        xh = np.append(x, 1.0)
        p = camera.M @ np.linalg.solve(T, xh)
        for point in (x, xh, 2.0 * xh):
            y, _ = camera.project(T, point)
            np.testing.assert_allclose(y, p[:2] / p[2], rtol=1e-12)
        assert camera.project(T, x)[1] == pytest.approx(p[2], rel=1e-12)
