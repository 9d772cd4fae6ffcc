"""Safe adaptation: φ̂ projected onto physically consistent parameters in the metric of K5, no
adaptation while τ saturates, a hold whose gravity is physical.

Physical consistency is judged by pinocchio's own ``PseudoInertia`` (a body's 4×4 pseudo-inertia
⪰ 0) and ``Inertia``, not by the module under test; optimality of the projection by the
variational inequality of a projection onto a convex set, against points of the set built here.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from vtrack_ros.core.adaptation import parameter_scales
from vtrack_ros.core.camera import Camera
from vtrack_ros.core.controller import TrackingController
from vtrack_ros.core.gains import ControllerOptions, Gains
from vtrack_ros.core.physical import (
    PhysicalSet,
    _dual_active_set,
    _exhaustive_active_set,
    body_parameters,
    pseudo_inertia,
)
from vtrack_ros.core.robot import RobotModel
from vtrack_ros.paths import config_path


@pytest.fixture(scope="module")
def robot() -> RobotModel:
    return RobotModel.from_urdf(config_path("arm3dof.urdf"), "camera_optical_frame")


@pytest.fixture(scope="module")
def physical(robot) -> PhysicalSet:
    return PhysicalSet.of(robot.phi, robot.n, parameter_scales(robot.phi_names, robot.phi))


def body(m: float, c, I_c) -> np.ndarray:
    """10 parameters (pinocchio's order, inertia about the body origin) of a rigid body."""
    return pin.Inertia(m, np.asarray(c, float), np.asarray(I_c, float)).toDynamicParameters()


def least_eigenvalue(params: np.ndarray) -> float:
    """Least eigenvalue of pinocchio's pseudo-inertia of one body, relative to its largest."""
    J = pin.PseudoInertia.FromDynamicParameters(params).toMatrix()
    eig = np.linalg.eigvalsh(J)
    return float(eig[0] / eig[-1])


def test_pseudo_inertia_is_pinocchios_and_inverts(robot):
    rng = np.random.default_rng(1)
    for params in [robot.phi[:10], robot.phi[20:30], rng.normal(size=10)]:
        J = pin.PseudoInertia.FromDynamicParameters(params).toMatrix()
        np.testing.assert_allclose(pseudo_inertia(params), J, atol=1e-15)
        np.testing.assert_allclose(body_parameters(J), params, atol=1e-15)


def test_a_physical_phi_is_left_unchanged_bit_for_bit(robot, physical):
    phi = robot.phi
    assert physical.contains(phi)
    assert physical.project(phi) is phi


def non_physical(robot: RobotModel) -> list[np.ndarray]:
    """φ̂ with one body made non-physical in three ways (and the others as the URDF's)."""
    rod = robot.phi.copy()
    rod[24:30] = body(rod[20], rod[21:24] / rod[20], np.diag([1e-4, 1e-4, 5e-4]))[4:]  # Izz >
    # Ixx + Iyy about the centre of mass: no mass distribution has it
    light = robot.phi.copy()
    light[10] = 0.002  # below 10 % of 0.167 kg, centre of mass m c / m 80 times farther out
    light[14] -= 5e-4  # and Ixx about the origin down
    negative = robot.phi.copy()
    negative[20:24] *= -1.0  # m and m c of body 3 negated
    return [rod, light, negative]


@pytest.mark.parametrize("case", range(3), ids=["triangle", "light-and-Ixx", "negative-mass"])
def test_projection_is_physical_and_the_nearest_point_in_the_K5_metric(robot, physical, case):
    x = non_physical(robot)[case]
    assert not physical.contains(x)
    y = physical.project(x)
    W = physical.weights  # K5 up to γ/h̄: diag(1/scale²)
    np.testing.assert_allclose(W, parameter_scales(robot.phi_names, robot.phi)[:30] ** -2.0)
    for i in range(robot.n):
        b = y[10 * i : 10 * i + 10]
        assert least_eigenvalue(b) >= -1e-9
        assert b[0] >= 0.1 * robot.phi[10 * i] * (1 - 1e-9)
    # y is the projection onto the convex set C iff ⟨W(x − y), p − y⟩ ≤ 0 for every p in C.
    # Points of C: y plus a point mass on any body (pseudo-inertias add, and those of point
    # masses generate every physical one), and the URDF's φ (physical; C is convex).
    rng = np.random.default_rng(case)
    W = np.concatenate([W, np.ones(robot.n_phi - 30)])  # friction entries: any metric
    g = W * (x - y)

    def cosine(p: np.ndarray) -> float:
        return float(g @ (p - y) / np.sqrt(g @ g * ((p - y) @ (p - y))))

    worst = -np.inf
    for _ in range(300):
        p = y.copy()
        i = rng.integers(robot.n)
        p[10 * i : 10 * i + 10] += body(
            rng.uniform(1e-3, 0.3), rng.normal(0, 0.1, 3), np.zeros((3, 3))
        )
        worst = max(worst, cosine(p))
    assert worst <= 1e-9  # measured
    assert cosine(robot.phi) <= 1e-9  # measured
    # what the Lyapunov argument of (33) needs: no farther from a physical φ in the K5 metric
    for truth in (robot.phi, 1.3 * robot.phi):
        assert (y - truth) @ (W * (y - truth)) <= (x - truth) @ (W * (x - truth))
    # the test can fail: a physical point that is not the nearest one, the eigenvalues of
    # the unweighted pseudo-inertia clipped, breaks the inequality for the URDF's φ
    i = int(physical.outside(x)[0])
    eig, V = np.linalg.eigh(pseudo_inertia(x[10 * i : 10 * i + 10]))
    clipped = x.copy()
    clipped[10 * i : 10 * i + 10] = body_parameters(V @ np.diag(np.maximum(eig, 0.0)) @ V.T)
    gc = W * (x - clipped)
    assert gc @ (robot.phi - clipped) > 0 or gc @ (y - clipped) > 0


def test_armature_friction_not_negative_and_massless_bodies_left_alone(robot, physical):
    phi = robot.phi.copy()
    phi[30:] = -1.0  # armature, viscous and Coulomb friction
    assert robot.phi_names[36:] == ["joint1.coulomb", "joint2.coulomb", "joint3.coulomb"]
    out = physical.project(phi)
    np.testing.assert_array_equal(out[:30], robot.phi[:30])
    np.testing.assert_array_equal(out[30:], 0.0)
    zero = np.zeros(robot.n_phi)
    nothing = PhysicalSet.of(zero, 3, np.ones(robot.n_phi))
    assert np.all(np.isnan(nothing.min_mass))
    x = zero.copy()
    x[0] = -1.0  # a negative mass of a body that was massless at the start: left alone
    np.testing.assert_array_equal(nothing.project(x), x)


def test_no_adaptation_while_the_torque_saturates(robot):
    q, qd = np.array([0.05, 0.1, -0.1]), np.array([3.0, -3.0, 3.0])
    y, yd = np.array([600.0, 10.0]), np.zeros(2)
    phis = {}
    for safe in (True, False):
        ctrl = TrackingController(robot, Camera.paper(), Gains(anti_windup=safe),
                                  ControllerOptions(torque_limit=robot.effort_limit))  # fmt: skip
        result = ctrl.step(q, qd, y, yd, 0.01)
        assert result.saturated
        phis[safe] = ctrl.phi_hat
    np.testing.assert_array_equal(phis[True], robot.phi)
    assert np.abs(phis[False] - robot.phi).max() > 0


def test_a_deferred_step_sends_the_same_torque_and_finishes_to_the_same_state(robot):
    """step(deferred=True) gives the torque before x̂ and φ̂ are integrated (a node sends it
    first); finish() then, or the next step or hold, integrates them: the same
    torques and states as plain steps, bit for bit (a step left unfinished every 4th, a hold
    after the 17th)."""
    plain, deferred = (TrackingController(robot, Camera.paper(), Gains()) for _ in range(2))
    t = np.arange(24) * 0.01
    for k, tk in enumerate(t):
        q = np.array([0.05, 0.4, -0.3]) + 0.2 * np.sin([tk, 2 * tk, 3 * tk])
        qd = 0.2 * np.array([1, 2, 3]) * np.cos([tk, 2 * tk, 3 * tk])
        y, yd = np.array([340.0 + 30 * np.sin(5 * tk), 210.0]), np.array([150 * np.cos(5 * tk), 0])
        if k == 17:
            np.testing.assert_array_equal(deferred.hold(q, qd, 0.3), plain.hold(q, qd, 0.3))
            continue
        phi = plain.phi_hat.copy()  # what τ uses (a pending integration is done first)
        want = plain.step(q, qd, y, yd, 0.01)
        got = deferred.step(q, qd, y, yd, 0.01, deferred=True)
        np.testing.assert_array_equal(got.tau, want.tau)
        np.testing.assert_array_equal(got.phi_hat, phi)  # not integrated yet
        np.testing.assert_array_equal(deferred.phi_hat, phi)
        if k == 11:  # the rates' image Jacobian, asked before the next step, sees it done
            np.testing.assert_array_equal(deferred.image_jacobian(q, y), plain.image_jacobian(q, y))
        if k % 4 == 3:
            continue  # left to the next step (or the hold, or image_jacobian)
        got = deferred.finish(got)
        assert np.abs(got.phi_hat - phi).max() > 0 and np.abs(got.x_hat - want.x_hat).max() == 0
        for name in ("dy", "s_y", "s_q", "qd_r", "z_hat", "x_hat", "xi", "phi_hat"):
            np.testing.assert_array_equal(getattr(got, name), getattr(want, name), name)
        assert deferred.finish(got) is got  # nothing pending: unchanged
    np.testing.assert_array_equal(deferred.finish(got).phi_hat, plain.phi_hat)  # k = 23's


def test_hold_gravity_is_that_of_the_projected_physical_phi(robot):
    """φ̂ with a negative mass of link 3: the hold compensates the gravity (pinocchio's RNEA)
    of the projected φ̂, whose link 3 is physical with at least 10 % of its initial mass."""
    ctrl = TrackingController(robot, Camera.paper(), Gains())
    q = np.array([0.05, 0.4, -0.3])
    ctrl.phi_hat = robot.phi.copy()
    ctrl.phi_hat[20:24] *= -1.0  # m and m c of body 3 negated: c unchanged, m < 0
    link3 = ctrl.physical.project(ctrl.phi_hat)[20:30]
    assert least_eigenvalue(link3) >= -1e-9 and link3[0] >= 0.1 * robot.phi[20]
    model = robot.model.copy()
    model.inertias[3] = pin.Inertia.FromDynamicParameters(link3)
    expected = pin.computeGeneralizedGravity(model, model.createData(), q)
    np.testing.assert_allclose(ctrl.hold(q, np.zeros(3), 0.0), expected, atol=1e-12)


def test_membership_shortcut_agrees_with_the_eigenvalues(robot):
    """outside() skips the eigenvalues when Weyl's bound from the last computed point shows
    every body inside: along random walks of φ̂ (projected back each step) it names the same
    bodies as a set without that history. Link 1 of the arm is a flat disk (its pseudo-inertia
    is singular, on the boundary of C), so the walks start from the arm with 50 g more at
    2 cm off that plane on link 1: deep inside, where the shortcut is taken, then out."""
    phi0 = robot.phi.copy()
    phi0[:10] += body(0.05, [0.0, 0.0, 0.02], np.zeros((3, 3)))
    scales = parameter_scales(robot.phi_names, phi0)
    walking = PhysicalSet.of(phi0, robot.n, scales)
    rng = np.random.default_rng(3)
    phi, left, skipped = phi0.copy(), 0, 0
    for step in range(600):
        phi = phi + rng.normal(0.0, 1.0, phi.size) * scales * (2e-4 if step < 300 else 0.02)
        before = walking.hints.get("reference")
        fresh = PhysicalSet.of(phi0, robot.n, scales)
        np.testing.assert_array_equal(walking.outside(phi), fresh.outside(phi))
        skipped += walking.hints.get("reference") is before
        left += len(fresh.outside(phi)) > 0
        phi = walking.project(phi)
    assert skipped > 90 and left > 150  # measured 189 steps skipped, 309 outside C


def test_the_active_set_method_finds_the_exhaustive_searchs_multipliers():
    """The projection's small programme (min ½ μᵀQμ − rᵀμ, μ ≥ 0, Q = G Gᵀ of unit rows): the
    Lawson-Hanson active-set method gives the same μ as the search over all 2^k active sets
    (too slow for a control step when φ̂ presses against C), on random programmes of
    the projection's size (k ≤ 7 cuts in 10 dimensions), some with dependent rows. The KKT
    conditions are checked here, not by the solvers."""
    rng = np.random.default_rng(5)
    for trial in range(300):
        k = int(rng.integers(1, 8))
        G = rng.normal(size=(k, 10))
        if trial % 5 == 0 and k > 2:
            G[-1] = G[0] + G[1]  # a dependent cut
        G /= np.linalg.norm(G, axis=1)[:, None]
        Q, r = G @ G.T, rng.normal(size=k)
        slack = 1e-14 + 1e-11 * np.abs(r).max()
        fast, slow = _dual_active_set(Q, r, slack), _exhaustive_active_set(Q, r, slack)
        assert fast is not None
        assert np.all(fast >= 0) and np.all(Q @ fast >= r - 1e-9)  # feasible
        assert np.allclose((Q @ fast - r)[fast > 0], 0.0, atol=1e-9)  # complementary
        if slow is None:  # the search has no empty set: every row already met, μ = 0
            assert np.all(r <= 0) and np.all(fast == 0)
            continue
        # the point (Gᵀμ) is unique even where μ is not (dependent rows)
        np.testing.assert_allclose(G.T @ fast, G.T @ slow, atol=1e-9)  # measured <= 4.4e-16


def test_new_gains_at_run_time_keep_the_adaptation(robot):
    """set_gains on a controller whose posture is known (a parameter changed while it runs)
    derives K5⁻¹ again: the same gains give the same K5⁻¹, a doubled γ twice it where no
    link is raised to the loop's floor at rest (core.gains.adaptation_gain), more than the
    same where one is."""
    ctrl = TrackingController(robot, Camera.paper(), Gains(), q_posture=np.zeros(robot.n))
    before = ctrl.Gamma.copy()
    assert np.all(before > 0)
    ctrl.set_gains(Gains())
    np.testing.assert_array_equal(ctrl.Gamma, before)
    ctrl.set_gains(Gains(adapt_gain=2 * Gains().adapt_gain))
    ratio = ctrl.Gamma / before
    assert np.all((ratio > 1 - 1e-12) & (ratio < 2 + 1e-12))
    assert np.count_nonzero(np.isclose(ratio, 2, rtol=1e-12)) > 0  # the joints' and a link's
