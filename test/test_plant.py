"""The plant that is not the model: perturbed parameters, dry friction, encoder, differentiated
velocity, commands in flight; viscous friction integrated stably for any damping, and a plant
that fails saying where. Expected values are written out here."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from damped_arm import CAMERA, JOINTS, damped_arm_urdf

from vtrack_ros.core.description import read_urdf
from vtrack_ros.core.perturb import perturb_parameters
from vtrack_ros.core.plant import Actuator, JointSensor, Plant, PlantError
from vtrack_ros.core.robot import RobotModel
from vtrack_ros.paths import config_path

URDF = config_path("arm3dof.urdf")
FRAME = "camera_optical_frame"


@pytest.fixture(scope="module")
def arm() -> RobotModel:
    return RobotModel.from_urdf(URDF, FRAME)


def spinner(friction: float = 0.0) -> RobotModel:
    """Joint 1 alone (vertical axis: no gravity), joints 2 and 3 locked at 0."""
    return RobotModel.from_urdf(URDF, FRAME, joints=["joint1"], friction=np.array([friction]))


def body_checks(p: np.ndarray) -> tuple[float, float, float]:
    """(mass, least eigenvalue of the pseudo-inertia, least triangle margin) of 10 parameters
    (m, m c, I about the body origin), computed from the formulas, not from pinocchio."""
    m, h = p[0], p[1:4]
    Ixx, Ixy, Iyy, Ixz, Iyz, Izz = p[4:]
    I_o = np.array([[Ixx, Ixy, Ixz], [Ixy, Iyy, Iyz], [Ixz, Iyz, Izz]])
    c = h / m
    I_c = I_o - m * (np.dot(c, c) * np.eye(3) - np.outer(c, c))  # parallel axes
    Sigma_o = 0.5 * np.trace(I_o) * np.eye(3) - I_o
    J = np.block([[Sigma_o, h[:, None]], [h[None, :], np.array([[m]])]])
    k = np.linalg.eigvalsh(I_c)
    triangle = min(k[0] + k[1] - k[2], k[0] + k[2] - k[1], k[1] + k[2] - k[0])
    return m, np.linalg.eigvalsh(J).min(), triangle


@pytest.mark.parametrize("F", [0.3, 0.9])
def test_perturbed_parameters_stay_physical_for_many_seeds(arm, F):
    n = arm.n
    arm = RobotModel(arm.model.copy(), FRAME, arm.friction.copy(), np.full(n, 0.02))  # Coulomb
    phi0 = arm.phi
    ratios = []
    for seed in range(60):
        plant = perturb_parameters(arm, F, seed)
        phi = plant.phi
        for b in range(n):
            m, least, triangle = body_checks(phi[10 * b : 10 * b + 10])
            assert m > 0
            assert least > -1e-12  # link 1 is flat (Ixx + Iyy = Izz): only semi-definite
            assert triangle > -1e-12
            pseudo = np.linalg.eigvalsh(plant.model.inertias[b + 1].toPseudoInertia().toMatrix())
            assert pseudo.min() > -1e-12
            if b > 0:  # links 2 and 3 are solid bodies: strictly definite
                assert least > 0 and pseudo.min() > 0
        arm_fric = phi[-3 * n :]  # armature, viscous and Coulomb friction
        assert np.all(arm_fric >= 0)
        r = phi / np.where(phi0 == 0, 1, phi0)
        masses = r[[10 * b for b in range(n)]]
        assert np.all(np.abs(masses - 1) <= F)
        assert np.all(np.abs(r[-3 * n :] - 1) <= F)
        ratios.append(masses)
    ratios = np.array(ratios)
    # independent per body, not one common scale: the bodies' mass factors differ
    assert np.std(ratios[:, 0] - ratios[:, 1]) > 0.2 * F
    # spread over the allowed range (uniform in [1-F, 1+F]: std F/√3)
    assert np.std(ratios) == pytest.approx(F / np.sqrt(3), rel=0.3)


def test_zero_error_is_the_original_and_seeds_repeat(arm):
    np.testing.assert_allclose(perturb_parameters(arm, 0.0, 7).phi, arm.phi, rtol=1e-12, atol=1e-15)
    a, b = perturb_parameters(arm, 0.3, 7).phi, perturb_parameters(arm, 0.3, 7).phi
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, perturb_parameters(arm, 0.3, 8).phi)
    with pytest.raises(ValueError, match=r"\[0, 1\)"):
        perturb_parameters(arm, 1.0, 0)


def test_coulomb_friction_opposes_motion_with_its_size():
    robot = spinner()  # no viscous friction: the torque balance is H ω̇ = τ − c sgn(ω)
    H = robot.mass_matrix(np.zeros(1))[0, 0]
    c, T = 0.02, 0.5
    for tau in (0.05, -0.05):
        plant = Plant(robot, np.zeros(1), coulomb=c)
        plant.advance(np.array([tau]), T)
        expected = (tau - c * np.sign(tau)) * T / H
        assert plant.qd[0] == pytest.approx(expected, rel=1e-9)
        assert plant.q[0] == pytest.approx(0.5 * expected * T, rel=1e-12)  # midpoint: exact
    # coasting from ω0 with τ = 0: decelerates at c / H, stops at t = H ω0 / c and stays
    plant = Plant(robot, np.zeros(1), coulomb=c)
    plant.qd[:] = 0.5
    t_stop = H * 0.5 / c
    t_half = round(0.5 * t_stop / plant.dt) * plant.dt  # advance takes whole steps
    plant.advance(np.zeros(1), t_half)
    assert plant.qd[0] == pytest.approx(0.5 - c / H * t_half, rel=1e-9)
    plant.advance(np.zeros(1), t_stop)
    assert plant.qd[0] == 0.0 and plant.stuck[0]
    assert plant.q[0] == pytest.approx(0.5 * 0.5 * t_stop, rel=1e-6)  # measured 4.8e-7


def test_stiction_holds_below_break_away_and_releases_above():
    robot = spinner()
    H = robot.mass_matrix(np.zeros(1))[0, 0]
    plant = Plant(robot, np.zeros(1), coulomb=0.02, stiction=0.05)
    plant.advance(np.array([0.045]), 1.0)
    assert plant.q[0] == 0.0 and plant.qd[0] == 0.0 and plant.stuck[0]
    plant.advance(np.array([0.055]), 0.2)  # slides against Coulomb, not stiction
    assert plant.qd[0] == pytest.approx((0.055 - 0.02) * 0.2 / H, rel=1e-12)


def test_stiction_holds_the_arm_against_gravity(arm):
    q0 = np.array([0.05, 0.4, -0.3])
    g = arm.gravity(q0)  # joint 1 has none; joints 2, 3 carry the arm
    held = Plant(arm, q0, stiction=1.2 * np.abs(g).max())
    held.advance(np.zeros(3), 0.5)
    np.testing.assert_array_equal(held.q, q0)
    assert held.stuck.all()
    weak = Plant(arm, q0, stiction=np.array([0.0, 0.5, 1.2]) * np.abs(g))
    weak.advance(np.zeros(3), 0.2)
    assert np.sign(weak.q[1] - q0[1]) == -np.sign(g[1])  # falls the way gravity pulls
    assert abs(weak.q[1] - q0[1]) > 0.01


def free_swing(dt: float) -> tuple[Plant, RobotModel]:
    """The arm without friction falling from q = (0.3, −0.6, 0.9) with τ = 0."""
    arm = RobotModel.from_urdf(URDF, FRAME, friction=np.zeros(3))
    return Plant(arm, np.array([0.3, -0.6, 0.9]), dt=dt), arm


def test_integrator_conserves_the_energy_of_a_free_swing():
    """Kinetic ½ q̇ᵀ H q̇ plus potential energy (pinocchio's, not the integrator's) stays put
    while the arm swings through its whole range for 2 s."""
    plant, arm = free_swing(1e-3)

    def energy() -> float:
        kinetic = 0.5 * plant.qd @ arm.mass_matrix(plant.q) @ plant.qd
        return kinetic + pin.computePotentialEnergy(arm.model, arm.data, plant.q)

    e0, drift = energy(), []
    for _ in range(200):
        plant.advance(np.zeros(3), 0.01)
        drift.append(energy() - e0)
    assert e0 == pytest.approx(0.805, abs=1e-3)
    assert np.abs(plant.q - [0.3, -0.6, 0.9]).max() > 1.0  # it did swing
    assert np.abs(drift).max() < 2e-6  # measured 1.04e-6 J (midpoint; RK4: 1.9e-12 J)


def test_integrator_is_second_order():
    """Halving the step quarters the error against a run at 1/16 of the step (1 s of the
    free swing): the midpoint rule's h², not Euler's h."""

    def q_at_1s(dt: float) -> np.ndarray:
        plant, _ = free_swing(dt)
        plant.advance(np.zeros(3), 1.0)
        return plant.q

    ref = q_at_1s(1e-3 / 16)
    e1, e2 = (np.abs(q_at_1s(dt) - ref).max() for dt in (1e-3, 5e-4))
    assert e1 < 1e-5  # measured 4.4e-6 rad at 1 ms
    assert e1 / e2 == pytest.approx(4.0, rel=0.1)  # measured 4.02


def test_encoder_quantisation_step():
    sensor = JointSensor(0.01, encoder_bits=12)
    step = 2 * np.pi / 4096
    q = np.linspace(-0.3, 0.3, 10001)
    qm = sensor.quantize(q)
    np.testing.assert_allclose(qm / step, np.round(qm / step), atol=1e-9)
    assert np.abs(qm - q).max() <= step / 2 + 1e-15
    assert len(np.unique(np.round(qm / step))) == pytest.approx(0.6 / step, abs=2)


def test_differentiated_velocity_is_the_backward_difference():
    A, w, T = 0.2, 2 * np.pi * 0.7, 0.01
    sensor = JointSensor(T, velocity="differentiated")
    out = [sensor.read(np.array([A * np.sin(w * k * T)]), np.zeros(1))[1][0] for k in range(200)]
    t = np.arange(1, 200) * T
    expected = 2 * A / T * np.cos(w * (t - T / 2)) * np.sin(w * T / 2)  # sin a − sin b
    np.testing.assert_allclose(out[1:], expected, atol=1e-12)
    assert out[0] == 0.0
    # half a period late against the exact rate: 0.5 T ω A at most
    assert np.abs(np.array(out[1:]) - A * w * np.cos(w * t)).max() <= 0.5 * T * w**2 * A * 1.01


def test_velocity_filter_halves_power_at_its_cutoff():
    T, fc = 0.001, 5.0
    sensor = JointSensor(T, velocity="differentiated", filter_hz=fc)
    w = 2 * np.pi * fc
    t = np.arange(4000) * T
    out = np.array([sensor.read(np.array([np.sin(w * tk)]), np.zeros(1))[1][0] for tk in t])
    late = out[2000:]
    gain = (late.max() - late.min()) / 2 / w
    assert gain == pytest.approx(1 / np.sqrt(2), rel=0.02)  # measured 0.702


def test_quantised_differentiated_velocity_error_is_bounded():
    bits, T = 16, 0.01
    sensor = JointSensor(T, encoder_bits=bits, velocity="differentiated")
    v = 0.37
    out = [sensor.read(np.array([v * k * T]), np.zeros(1))[1][0] for k in range(100)]
    step = 2 * np.pi / 2**bits
    assert np.abs(np.array(out[1:]) - v).max() <= step / T + 1e-12
    assert np.mean(out[1:]) == pytest.approx(v, abs=step / T / 50)


def test_actuator_applies_each_command_from_its_step():
    robot = spinner()
    plant = Plant(robot, np.zeros(1))
    act = Actuator(1)
    act.send(3, np.array([0.1]))
    act.send(8, np.array([-0.1]))
    act.drive(plant, 0, 3)
    assert plant.q[0] == 0.0  # nothing applied yet: the first command acts at step 3
    act.drive(plant, 3, 12)
    assert [(k, float(t[0])) for k, t in act.applied] == [(3, 0.1), (8, -0.1)]
    H = robot.mass_matrix(np.zeros(1))[0, 0]
    assert plant.qd[0] == pytest.approx((0.1 * 5 - 0.1 * 4) * plant.dt / H, rel=1e-9)
    act.send(20, np.array([1.0]))
    act.send(15, np.array([2.0]))  # due earlier: overtakes the one queued before it
    act.drive(plant, 12, 25)
    assert [k for k, _ in act.applied[-1:]] == [15]


def test_bad_plant_options_are_refused(arm):
    with pytest.raises(ValueError, match="coulomb"):
        Plant(arm, np.zeros(3), coulomb=-0.1)
    with pytest.raises(ValueError, match="velocity source"):
        JointSensor(0.01, velocity="estimated")
    with pytest.raises(ValueError, match="encoder bits"):
        JointSensor(0.01, encoder_bits=-1)


def test_pinocchio_agrees_with_the_formulas_on_the_pseudo_inertia(arm):
    """The pseudo-inertia written out in body_checks is pinocchio's (guards the helper)."""
    for b in range(1, arm.n + 1):
        inertia = arm.model.inertias[b]
        p = inertia.toDynamicParameters()
        least = np.linalg.eigvalsh(pin.PseudoInertia.FromInertia(inertia).toMatrix()).min()
        assert body_checks(p)[1] == pytest.approx(least, abs=1e-12)


@pytest.mark.parametrize("friction", [None, 0.0], ids=["damped", "undamped"])
def test_smooth_steps_are_the_rosenbrock_step_bit_for_bit(friction):
    """The written-out steps without dry friction are :meth:`Plant._step` of pinocchio's ABA
    of the stages' model, to the last bit, over 500 steps of changing torque: with the URDF's
    damping, and without (then the explicit midpoint rule)."""
    b = None if friction is None else np.full(3, friction)
    arm = RobotModel.from_urdf(URDF, FRAME, friction=b)
    fast, plain = Plant(arm, np.array([0.3, -0.6, 0.9])), Plant(arm, np.array([0.3, -0.6, 0.9]))
    model, data = plain._model, plain._data
    for k in range(50):
        tau = np.array([np.sin(k), 2.0 * np.cos(0.5 * k), -1.5]) * 3.0
        fast.advance(tau, 10 * fast.dt)
        for _ in range(10):
            plain._step(tau, lambda q, v, f: pin.aba(model, data, q, v, f))
    assert np.array_equal(fast.q, plain.q) and np.array_equal(fast.qd, plain.qd)
    assert not np.allclose(fast.q, [0.3, -0.6, 0.9])  # it moved
    assert fast.steps == 500 and fast.t == pytest.approx(0.5)


def tiago_arm() -> RobotModel:
    """TIAGo's 7-joint arm as installed (example-robot-data): arm_7's own inertia is 4e-6 kg m²
    and every joint has 1 N m s/rad of damping, so h b / I is 250 at 1 ms."""
    _, xml, _ = read_urdf(
        "package://example-robot-data/robots/tiago_description/robots/tiago_no_hand.urdf"
    )
    return RobotModel.from_urdf(xml, "arm_7_link", [f"arm_{i}_joint" for i in range(1, 8)])


def test_tiago_arm_held_by_gravity_compensation_stays_still():
    """τ = g(q0) from rest: the exact motion is none. Integrating its damping explicitly, the
    plant's state was not finite after 10 ms (arm_7 at −3410 rad/s after 5 ms)."""
    robot = tiago_arm()
    q0 = np.array([0.2, 0.3, -0.5, 1.0, 0.5, 0.3, 0.1])
    H = robot.mass_matrix(q0)
    assert 1e-3 * robot.friction[6] / H[6, 6] > 200  # the stiff joint (250)
    plant = Plant(robot, q0)
    plant.advance(robot.gravity(q0), 0.5)
    assert np.abs(plant.q - q0).max() < 1e-12  # measured 0 rad
    assert np.abs(plant.qd).max() < 1e-12  # measured 7.9e-16 rad/s


@pytest.mark.parametrize("damping", [0.002, 0.02, 0.2, 2.0, 20.0, 2000.0])
def test_a_damped_wrist_decays_as_its_time_constant_says_for_any_damping(damping):
    """A generated arm's roll wrist (axial inertia 2e-5 kg m², decoupled from the other joints
    at q = 0) spinning at 1 rad/s against b = 0.002-2000 N m s/rad under a torque of 0.01 N m:
    q̇ = τ/b + (q̇0 − τ/b) e^(−b t / I), h b / I from 0.1 to 1e5. The explicit midpoint rule
    gave a state that was not finite from b = 0.2 on (h b / I = 10)."""
    robot = RobotModel.from_urdf(damped_arm_urdf(damping), CAMERA)
    q0 = np.zeros(3)
    inertia = robot.mass_matrix(q0)[2, 2]
    lam, v_ss, v0, h = damping / inertia, 0.01 / damping, 1.0, 1e-3
    plant = Plant(robot, q0)
    plant.qd[:] = [0.0, 0.0, v0]
    tau = robot.gravity(q0) + np.array([0.0, 0.0, 0.01])
    err_v, err_q = [], []
    for k in range(1, 201):
        plant.advance(tau, h)
        t = k * h
        err_v.append(plant.qd[2] - (v_ss + (v0 - v_ss) * np.exp(-lam * t)))
        err_q.append(plant.q[2] - (v_ss * t + (v0 - v_ss) * (1 - np.exp(-lam * t)) / lam))
        assert np.abs(plant.q[:2]).max() < 1e-12 and np.abs(plant.qd[:2]).max() < 1e-12
    err_v, err_q = np.abs(err_v), np.abs(err_q)
    # second order where h b / I is small, the step's factor (|R| ≤ 0.21 from h b / I = 3 on)
    # where it is not: measured 5.9e-4, 8.6e-3, 0.19, 0.044, 4.8e-3, 4.9e-5
    assert err_v.max() < 0.4 * v0
    if h * lam > 1:
        assert err_v[20:].max() < 1e-9  # the steady velocity τ/b is exact (measured ≤ 3e-15)
    # the position leads by up to 0.71 h |q̇0 − τ/b| once (the first stage's velocity is not
    # implicit), never more: measured 2.4e-5 ... 7.07e-4 rad
    assert err_q.max() < 0.75 * h * abs(v0 - v_ss) + 3e-5


def test_with_damping_the_plant_is_second_order():
    """The free swing of test_integrator_is_second_order with 0.5 N m s/rad on every joint
    (h b / I ≈ 0.05 at 1 ms): halving the step still quarters the error."""

    def q_at_1s(dt: float) -> np.ndarray:
        arm = RobotModel.from_urdf(URDF, FRAME, friction=np.full(3, 0.5))
        plant = Plant(arm, np.array([0.3, -0.6, 0.9]), dt=dt)
        plant.advance(np.zeros(3), 1.0)
        return plant.q

    ref = q_at_1s(1e-3 / 16)
    e1, e2 = (np.abs(q_at_1s(dt) - ref).max() for dt in (1e-3, 5e-4))
    assert abs(q_at_1s(1e-3)[1] - (-0.6)) > 0.1  # it moved
    assert e1 < 2e-6  # measured 1.1e-6 rad at 1 ms
    assert e1 / e2 == pytest.approx(4.0, rel=0.1)  # measured 4.04


def test_a_plant_that_fails_says_when_and_at_which_joint():
    """A wrist without inertia or damping (H singular) and a torque that is not finite raise
    PlantError naming the time and the joint, from the smooth and the stick–slip steps."""
    robot = RobotModel.from_urdf(damped_arm_urdf(0.0, wrist_mass=0.0, camera_mass=0.0), CAMERA)
    why = r"joint wrist_roll: no inertia, armature or damping in the URDF"
    with pytest.raises(PlantError, match=rf"^plant: state not finite at t = 0\.001 s \({why}\)$"):
        Plant(robot, np.zeros(3)).advance(robot.gravity(np.zeros(3)), 0.01)
    dry = Plant(robot, np.zeros(3), coulomb=0.01)
    dry.advance(robot.gravity(dry.q), 0.005)  # the wrist stays stuck
    singular = rf"^plant: inertia matrix singular at t = 0\.005 s \({why}"
    with pytest.raises(PlantError, match=singular):
        dry.advance(robot.gravity(dry.q) + np.array([0.0, 0.0, 0.1]), 0.01)  # it breaks away
    assert dry.steps == 5 and np.isfinite(dry.q).all()  # stays at the state that failed
    plant = Plant(RobotModel.from_urdf(damped_arm_urdf(0.5), CAMERA), np.zeros(3))
    plant.advance(np.zeros(3), 0.012)
    bad = np.array([0.0, np.nan, 0.0])
    with pytest.raises(PlantError, match=rf"t = 0\.013 s \(joint {JOINTS[1]}: torque not finite"):
        plant.advance(bad, 0.01)
