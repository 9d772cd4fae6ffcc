"""Gains from the model, the null-space posture and the joint limits, on arms nobody tuned for.

Unit tests of :func:`~vtrack_ros.core.gains.model_gains` (against pinocchio's crba called
here), of the null-space projector and of the limit bounds; then short closed loops (4 s
sim, pinocchio plant at 1 kHz, controller at 100 Hz, the 4 cm 0.3 Hz circle at 0.45 m) on
the UR5 and the Panda of example-robot-data and on the Unitree Z1 (an arm no config ships),
all with the gains of the shipped config/controller.yaml.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from vtrack_ros.commands import simulate
from vtrack_ros.core import jacobians as jac
from vtrack_ros.core.baselines import make_controller
from vtrack_ros.core.camera import Camera, initial_x_hat
from vtrack_ros.core.controller import MAX_ELAPSED, TrackingController
from vtrack_ros.core.estimators import FeatureRates
from vtrack_ros.core.gains import ControllerOptions, Gains, model_gains
from vtrack_ros.core.plant import Plant
from vtrack_ros.core.redundancy import (
    JointLimits,
    _damped_bounds,
    limit_velocity,
    null_space_projector,
    posture_velocity,
)
from vtrack_ros.core.robot import RobotModel
from vtrack_ros.core.trajectories import TrajectorySpec, make_trajectory
from vtrack_ros.paths import config_path

ROBOTS_DIR = Path(np.__file__).resolve().parents[1] / "cmeel.prefix/share/example-robot-data/robots"


@dataclass(frozen=True)
class Arm:
    """A robot as config/robots/*.yaml describes one: URDF, joints, camera link, hand-eye, q0."""

    urdf: Path
    camera_link: str
    joints: list[str] | None
    hand_eye: tuple[float, ...]
    q0: tuple[float, ...]

    def build(self) -> tuple[RobotModel, Camera, np.ndarray, TrajectorySpec]:
        """Model, camera, q0 and the circle 0.45 m along the optical axis at q0, in the
        plane of the image axes."""
        robot = RobotModel.from_urdf(self.urdf, self.camera_link, self.joints)
        camera = Camera.paper(np.array(self.hand_eye, dtype=float).reshape(4, 4))
        q0 = np.array(self.q0)
        T_c = robot.kinematics(q0)[0] @ camera.T_ec
        center = (T_c @ np.array([0.0, 0.0, 0.45, 1.0]))[:3]
        plane = (tuple(T_c[:3, 0]), tuple(T_c[:3, 1]))
        return robot, camera, q0, TrajectorySpec(center=tuple(center), plane=plane)


ARMS = {  # ur5 and panda as config/robots/{ur5,panda}.yaml; z1 is shipped by nobody
    "ur5": Arm(
        ROBOTS_DIR / "ur_description/urdf/ur5_robot.urdf",
        "tool0",
        None,
        (-1, 0, 0, 0, 0, -1, 0, 0.03, 0, 0, 1, 0.02, 0, 0, 0, 1),
        (-0.03, -1.8, 1.77, 0.03, 1.54, 0.0),
    ),
    "panda": Arm(
        ROBOTS_DIR / "panda_description/urdf/panda.urdf",
        "panda_hand",
        [f"panda_joint{i}" for i in range(1, 8)],  # the fingers locked
        (0, -1, 0, 0.06, 1, 0, 0, 0, 0, 0, 1, 0.04, 0, 0, 0, 1),
        (0.0, -0.19, 0.0, -2.3, 0.0, 2.98, 0.785),
    ),
    "z1": Arm(  # camera along link06's x axis, image x along −y
        ROBOTS_DIR / "z1_description/urdf/z1.urdf",
        "link06",
        [f"joint{i}" for i in range(1, 7)],  # the gripper locked
        (0, 0, 1, 0.05, -1, 0, 0, 0, 0, -1, 0, 0.03, 0, 0, 0, 1),
        (0.0, 1.2, -1.0, -0.2, 0.0, 0.0),
    ),
}


def shipped_gains() -> Gains:
    return simulate.load_config(config_path("controller.yaml"))[0]


@dataclass
class Run:
    rms: float  # px, over the second half
    q: np.ndarray  # (N, n)
    at_limit: np.ndarray  # (N, n) bool
    controller: TrackingController


def track(
    robot: RobotModel,
    camera: Camera,
    q0: np.ndarray,
    spec: TrajectorySpec,
    gains: Gains,
    phi_scale: float = 1.0,
    controller_type: str = "paper",
    duration: float = 4.0,
) -> Run:
    """Closed loop as `vtrack simulate` runs it (exact, immediate features)."""
    controller = make_controller(
        robot,
        camera,
        gains,
        ControllerOptions(controller_type, robot.effort_limit),
        phi0=robot.phi * phi_scale,
    )
    plant = Plant(robot, q0, 1e-3)
    target = make_trajectory(spec)
    rates = FeatureRates("ego_motion", 0.1, 2, 5000.0)
    dt = 0.01
    errors, qs, limits = [], [], []
    for k in range(round(duration / dt) + 1):
        t = k * dt
        y, z = camera.project(robot.kinematics(plant.q)[0], target.position(t))
        assert z > 0 and np.all(np.isfinite(y)), f"target lost at t = {t:.2f} s"
        rates.add_feature(t, y)
        yy, yd, ydd, qdd = rates.at(
            t, plant.qd, lambda y, q=plant.q: controller.image_jacobian(q, y)
        )
        result = controller.step(plant.q, plant.qd, yy, yd, dt, qdd=qdd, ydd=ydd)
        errors.append(np.linalg.norm(y - controller.y_d))
        qs.append(plant.q.copy())
        limits.append(result.at_limit)
        plant.advance(result.tau, dt)
    e = np.array(errors)[len(errors) // 2 :]
    return Run(float(np.sqrt(np.mean(e**2))), np.array(qs), np.array(limits), controller)


# --- gains from the model ---------------------------------------------------------------------


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_model_gains_give_the_bandwidths_with_H_from_crba(name):
    """K1 = ω₁ H(q0) and D H⁻¹ Dᵀ K2 = ω₂ I, with H from pinocchio's crba called here."""
    robot, camera, q0, _ = ARMS[name].build()
    data = robot.model.createData()
    H = pin.crba(robot.model, data, q0)
    H = np.triu(H) + np.triu(H, 1).T  # crba fills the upper triangle; armature included
    ctrl = TrackingController(robot, camera, Gains(bandwidth=25.0, image_bandwidth=6.0))
    ctrl.set_posture(q0)
    assert np.diag(H).min() > 1e-3  # no floor applies to these arms
    np.testing.assert_allclose(ctrl.K1, 25.0 * H, rtol=1e-12)
    T_e, J = robot.kinematics(q0)
    x = initial_x_hat(camera, T_e, camera.principal_point, 0.45)
    D = jac.D_matrix(camera, T_e, J, camera.principal_point, x)
    np.testing.assert_allclose(D @ np.linalg.solve(H, D.T) @ ctrl.K2, 6.0 * np.eye(2), atol=1e-9)
    assert np.all(np.linalg.eigvalsh(ctrl.K2) > 0)


def test_inertia_floor_raises_light_modes_only_as_far_as_the_sampled_loop_holds():
    """A mode lighter than inertia_floor is raised toward it by at most the factor that keeps
    h·λ(H⁻¹K1) ≤ 0.5 (the floor's own 1e-3 kg m² would give a 1e-6 kg m² joint a per-period
    gain of 100); heavier modes keep K1 = bandwidth·H."""
    H = np.diag([2.0, 0.5, 1e-6])
    D = np.array([[1000.0, 200.0, 5.0], [0.0, 900.0, 3.0]])
    K1, _ = model_gains(H, D, 10.0, 5.0, inertia_floor=1e-3, period=0.01)
    np.testing.assert_allclose(np.diag(K1), [20.0, 5.0, 5e-5])  # 10 · (2, 0.5, 5 · 1e-6)
    rng = np.random.default_rng(3)
    for _ in range(20):
        A = rng.normal(size=(5, 5))
        Q = np.linalg.qr(A)[0]
        m = 10.0 ** rng.uniform(-6, 0, 5)
        H = (Q * m) @ Q.T
        D = rng.normal(0.0, 500.0, (2, 5))
        for bw, h in ((30.0, 0.01), (30.0, 0.002), (80.0, 0.01)):
            K1, K2 = model_gains(H, D, bw, 5.0, inertia_floor=1e-3, period=h)
            g = h * np.linalg.eigvals(np.linalg.solve(H, K1)).real
            assert g.max() <= max(h * bw, 0.5) * (1 + 1e-9)
            assert g.min() >= h * bw * (1 - 1e-9)  # never below the bandwidth's own gain
            g_img = h * np.linalg.eigvals(np.linalg.solve(H, K1 + D.T @ K2 @ D)).real
            assert g_img.max() <= max(h * bw, 0.5) * (1 + 5.0 / bw) * (1 + 1e-6)


def test_explicit_gains_keep_their_meaning():
    robot, camera, q0, _ = ARMS["ur5"].build()
    ctrl = TrackingController(robot, camera, Gains(K1=0.5, K2=(5e-8, 6e-8)))
    ctrl.set_posture(q0)
    np.testing.assert_array_equal(ctrl.K1, 0.5 * np.eye(6))
    np.testing.assert_array_equal(ctrl.K2, np.diag([5e-8, 6e-8]))


def test_gain_summary_names_every_joint():
    robot, camera, q0, _ = ARMS["panda"].build()
    ctrl = TrackingController(robot, camera, Gains(), q_posture=q0)
    text = ctrl.gain_summary()
    assert "from the model" in text
    assert all(j in text for j in robot.joint_names)
    assert "per-period loop gain at most 0.35 (h = 0.01 s" in text  # 0.3 + 0.05, Gains()


# --- redundancy ---------------------------------------------------------------------------------


def test_null_space_projector_identities():
    """D (I − D⁺D) = 0 for the exact pseudo-inverse; I − D⁺D is symmetric and idempotent;
    the posture term moves q only where D does not see it."""
    rng = np.random.default_rng(11)
    for n in (3, 6, 7):
        D = rng.normal(0.0, 1000.0, (2, n))
        D_pinv = jac.damped_pinv(D, 1e-9)
        N = null_space_projector(D, D_pinv)
        np.testing.assert_allclose(D @ N, 0.0, atol=1e-9 * np.abs(D).max())
        np.testing.assert_allclose(N, N.T, atol=1e-12)
        np.testing.assert_allclose(N @ N, N, atol=1e-12)
        assert round(np.trace(N)) == n - 2
        dq = rng.normal(0.0, 0.3, n)
        v = posture_velocity(D, D_pinv, dq, np.zeros(n), 2.0)
        np.testing.assert_allclose(D @ v, 0.0, atol=1e-9 * np.abs(D).max())
        assert v @ dq < 0  # toward the posture
    # with the damped pinv the projector leaks a little into the image directions
    D = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    N = null_space_projector(D, jac.damped_pinv(D, 1.0))
    assert np.abs(D @ N).max() == pytest.approx(0.5)


def test_limit_velocity_bounds_speed_toward_a_limit_and_the_velocity_limit():
    limits = JointLimits(np.array([-1.0, -1.0, -np.inf]), np.array([1.0, 1.0, np.inf]),
                         np.array([2.0, 2.0, 3.0]))  # fmt: skip
    q = np.array([0.9, -0.5, 100.0])
    qd_r = limit_velocity(np.array([5.0, -5.0, -5.0]), q, limits, gain=5.0, margin=0.02)
    np.testing.assert_allclose(qd_r, [5.0 * (1.0 - 0.02 - 0.9), -2.0, -3.0])
    # a joint beyond limit − margin is sent back, even when q̇_r asked for the other way
    q = np.array([0.995, -1.05, 0.0])
    qd_r = limit_velocity(np.array([1.0, -1.0, 0.0]), q, limits, gain=5.0, margin=0.02)
    np.testing.assert_allclose(qd_r, [5.0 * (0.98 - 0.995), 5.0 * (0.05 + 0.02), 0.0])
    near = limits.near(np.array([0.985, 0.0, 1e9]), 0.02)
    np.testing.assert_array_equal(near, [True, False, False])


def test_limit_velocity_in_the_free_zone_is_the_general_bound_bit_for_bit():
    """limit_velocity's shortcut (all joints in JointLimits.free_zone: the bounds are ±v) gives
    the general bounds' q̇_r bit for bit, for q across, near and beyond the ranges and q̇_r
    beyond the velocity limits; a continuous joint is always in the zone, a joint without a
    velocity limit never."""
    rng = np.random.default_rng(11)
    for velocity in ([4.0, 4.0, 3.0], [4.0, 4.0, np.inf]):
        limits = JointLimits(np.array([-2.8, -1.6, -np.inf]), np.array([2.8, 1.6, np.inf]),
                             np.array(velocity))  # fmt: skip
        shortcuts = 0
        for _ in range(3000):
            q = rng.uniform(-3.0, 3.0, 3) * rng.choice([0.3, 1.0])
            qd_r = rng.normal(0.0, 4.0, 3)
            low, high, _ = limits.free_zone(5.0, 0.02)
            shortcuts += bool(np.all((q >= low) & (q <= high)))
            np.testing.assert_array_equal(
                limit_velocity(qd_r, q, limits, 5.0, 0.02),
                _damped_bounds(qd_r, q, limits, 5.0, 0.02),
            )
        # measured 1586 of the 3000 in the zone with a velocity limit on every joint
        assert shortcuts > 1000 if np.isfinite(velocity).all() else shortcuts == 0


def test_urdf_limits_are_read_and_continuous_joints_are_free():
    robot, *_ = ARMS["panda"].build()
    limits = JointLimits.of(robot)
    assert limits.upper[3] == pytest.approx(-0.0698)
    assert limits.velocity[0] == pytest.approx(2.175)
    ur5 = RobotModel.from_urdf(ARMS["ur5"].urdf, "tool0")
    assert np.all(np.isfinite(JointLimits.of(ur5).upper))  # ±2π in this URDF


def test_a_joint_is_held_at_its_limit_and_never_crosses_it():
    """The 3-DOF arm with joint 1 (the base yaw) limited below at 0 rad: the circle needs
    q1 in about ±0.055 rad, so on half of it the joint runs into its limit; it is held
    inside and reported there, and nowhere else (the image error grows where it cannot
    follow, and the loop stays stable)."""
    text = config_path("arm3dof.urdf").read_text()
    old = '<limit lower="-2.8" upper="2.8" effort="1.0" velocity="4.0"/>'
    assert text.count(old) == 1
    limited = text.replace(old, '<limit lower="0.0" upper="2.8" effort="1.0" velocity="4.0"/>')
    q0, spec = np.array([0.05, 0.0, 0.0]), TrajectorySpec()
    run = track(RobotModel.from_urdf(limited, "camera_optical_frame"), Camera.paper(), q0, spec,
                shipped_gains(), duration=4.0)  # fmt: skip
    q1 = run.q[:, 0]
    assert q1.min() >= 0.0  # measured 0.0202 (the margin 0.02 holds it there)
    held = run.at_limit[:, 0]
    assert 0.3 < held.mean() < 0.9 and not run.at_limit[:, 1:].any()  # measured 0.70
    free = track(RobotModel.from_urdf(text, "camera_optical_frame"), Camera.paper(), q0, spec,
                 shipped_gains(), duration=4.0)  # fmt: skip
    assert free.q[:, 0].min() < -0.03  # without the limit joint 1 does go there
    assert run.rms < 170.0  # measured 84 px: the target stays in view, nothing diverges


# --- closed loops on arms nobody tuned for -------------------------------------------------------

# RMS over t ≥ 2 s of 4 s [px], measured: exact and 0.5× parameters (the 20 s runs of the
# issue's goals are in the report; 4 s leave the 0.5× runs still adapting)
MEASURED = {"ur5": (0.233, 0.505), "panda": (0.195, 4.282), "z1": (0.502, 1.495)}


@pytest.mark.parametrize("name", ["ur5", "panda", "z1"])
def test_shipped_gains_track_the_circle_on_arms_nobody_tuned_for(name):
    robot, camera, q0, spec = ARMS[name].build()
    gains = shipped_gains()
    exact = track(robot, camera, q0, spec, gains)
    half = track(robot, camera, q0, spec, gains, phi_scale=0.5)
    frozen = track(robot, camera, q0, spec, gains, phi_scale=0.5, controller_type="no_adaptation")
    print(f"{name}: RMS exact {exact.rms:.3f}, 0.5x {half.rms:.3f}, "
          f"no_adaptation 0.5x {frozen.rms:.3f} px")  # fmt: skip
    m_exact, m_half = MEASURED[name]
    assert exact.rms <= min(2 * m_exact, 1.0)
    assert half.rms <= 2 * m_half
    # no_adaptation is ≥ 8.9x worse here (Panda: 38.1 vs 4.3 px, still adapting at 4 s; the
    # issue's ≥ 10x is met over 20 s: 42.6 vs 1.46 px); asserted with margin
    assert frozen.rms >= 5 * half.rms
    limits = exact.controller.limits
    for run in (exact, half, frozen):
        assert np.all(run.q >= limits.lower) and np.all(run.q <= limits.upper)
    # the null space holds the posture: no joint wanders off (measured max |q − q0|)
    assert np.abs(exact.q - q0).max() < 0.3


# --- prediction over the actuation delay ------------------------------------------------------


def test_prediction_matches_the_plant_one_period_ahead():
    """predict(h) with the command that acts over h gives q, q̇ and y at t + h as the plant
    (same model) and the camera have them: worst errors measured 2.7e-7 rad, 8.2e-5 rad/s,
    0.017 px on the 3-DOF arm tracking the circle."""
    robot = RobotModel.from_urdf(config_path("arm3dof.urdf"), "camera_optical_frame")
    camera = Camera.paper()
    ctrl = TrackingController(robot, camera, shipped_gains(), ControllerOptions("paper"))
    plant = Plant(robot, np.array([0.05, 0.0, 0.0]), 1e-3)
    target = make_trajectory(TrajectorySpec())
    rates = FeatureRates()
    worst = np.zeros(3)
    for k in range(100):
        t = 0.01 * k
        y, _ = camera.project(robot.kinematics(plant.q)[0], target.position(t))
        rates.add_feature(t, y)
        yy, yd, ydd, qdd = rates.at(t, plant.qd, lambda y, q=plant.q: ctrl.image_jacobian(q, y))
        ctrl.step(plant.q, plant.qd, yy, yd, 0.01, qdd=qdd, ydd=ydd)  # sets last_tau
        q_p, qd_p, y_p, _ = ctrl.predict(plant.q, plant.qd, yy, yd, qdd, ydd, 0.01, 0.01)
        plant.advance(ctrl.last_tau, 0.01)
        y1, _ = camera.project(robot.kinematics(plant.q)[0], target.position(t + 0.01))
        if k >= 5:  # after the start, whose first ẏ estimate has no history
            errors = [np.abs(q_p - plant.q).max(), np.abs(qd_p - plant.qd).max(),
                      np.abs(y_p - y1).max()]  # fmt: skip
            worst = np.maximum(worst, errors)
    assert worst[0] < 5e-7 and worst[1] < 1.6e-4 and worst[2] < 0.035, worst


# --- a stalled controller process ---------------------------------------------------------------


def test_a_long_step_is_capped_and_sub_stepped():
    """dt of a step after a stall: x̂ and φ̂ move as over MAX_ELAPSED, not over 0.3 s; the
    observer is sub-stepped, so ξ shrinks like e^(−K4 t) (over 0.02 s at K4 = 5: two Euler
    sub-steps leave 0.95² = 0.9025 ξ, the exact flow e^(−0.1) = 0.905)."""
    robot = RobotModel.from_urdf(config_path("arm3dof.urdf"), "camera_optical_frame")
    camera = Camera.paper()
    q, qd = np.array([0.05, 0.1, -0.1]), np.array([0.2, -0.1, 0.3])
    y, yd = np.array([380.0, 210.0]), np.array([30.0, -20.0])
    ends = {}
    for dt in (MAX_ELAPSED, 0.3):
        ctrl = TrackingController(robot, camera, Gains(K4=5.0), ControllerOptions("paper"))
        T_e = robot.kinematics(q)[0]
        ctrl.reset(initial_x_hat(camera, T_e, y, 0.45) + np.array([0.0, 0.02, 0.0]))
        xi0 = jac.B_matrix(camera, T_e, y) @ jac.homogeneous(ctrl.x_hat)
        ctrl.step(q, np.zeros(3), y, np.zeros(2), dt)
        xi1 = jac.B_matrix(camera, T_e, y) @ jac.homogeneous(ctrl.x_hat)
        ends[dt] = (ctrl.x_hat.copy(), ctrl.phi_hat.copy(), float(xi1 @ xi0 / (xi0 @ xi0)))
        ctrl.step(q, qd, y, yd, 0.01)  # and it goes on
    np.testing.assert_array_equal(ends[0.3][0], ends[MAX_ELAPSED][0])
    np.testing.assert_array_equal(ends[0.3][1], ends[MAX_ELAPSED][1])
    assert ends[0.3][2] == pytest.approx(0.95**2, abs=1e-6)  # two sub-steps of 0.01 s


def test_after_a_stall_of_0_3_s_the_loop_resumes_without_a_torque_spike():
    """Tracking the circle, the controller stalls 0.3 s (the driver keeps its last command,
    the camera keeps sending); on resume the queued features are in, the step's dt is the
    true 0.31 s. The torque after resume stays within 10 % of the largest torque of the
    tracking before (measured 0.407 against 0.378 N m), and the error (6.2 px at resume) is
    below 2 px again within 1 s."""
    robot = RobotModel.from_urdf(config_path("arm3dof.urdf"), "camera_optical_frame")
    camera = Camera.paper()
    ctrl = TrackingController(
        robot, camera, shipped_gains(), ControllerOptions("paper", robot.effort_limit)
    )
    plant = Plant(robot, np.array([0.05, 0.0, 0.0]), 1e-3)
    target = make_trajectory(TrajectorySpec())
    rates = FeatureRates()
    stall = (2.0, 2.3)
    last_t, tau = None, np.zeros(3)
    log = []
    for k in range(400):
        t = 0.01 * k
        y, _ = camera.project(robot.kinematics(plant.q)[0], target.position(t))
        rates.add_feature(t, y)
        if not stall[0] <= t < stall[1]:
            yy, yd, ydd, qdd = rates.at(t, plant.qd, lambda y, q=plant.q: ctrl.image_jacobian(q, y))
            dt = 0.01 if last_t is None else t - last_t
            tau = ctrl.step(plant.q, plant.qd, yy, yd, dt, qdd=qdd, ydd=ydd).tau
            last_t = t
            log.append((t, np.linalg.norm(y - ctrl.y_d), np.abs(tau).max()))
        plant.advance(tau, 0.01)
    t, e, peak = np.array(log).T
    before = peak[(t > 1.0) & (t < stall[0])].max()
    after = peak[t >= stall[1]]
    assert after.max() <= 1.1 * before
    recovered = t[(t >= stall[1]) & (e < 2.0)]
    assert len(recovered) and recovered[0] - stall[1] < 1.0
    assert np.all(e[t >= recovered[0]] < 2.0)


def test_prediction_over_two_periods_uses_both_commands_in_flight():
    """With 20 ms of delay at 100 Hz the command of two periods ago acts first, then the last
    one: predict(0.02) matches the plant driven by the two in turn (measured 4.3e-5 rad,
    5.8e-3 rad/s: second-order Taylor steps of 10 ms), where taking the last command for the
    whole 20 ms is off by 7.5e-3 rad."""
    robot = RobotModel.from_urdf(config_path("arm3dof.urdf"), "camera_optical_frame")
    ctrl = TrackingController(robot, Camera.paper(), shipped_gains())
    q, qd = np.array([0.05, 0.3, -0.2]), np.array([0.2, -0.4, 0.5])
    older, newer = np.array([0.3, -0.8, 0.1]), np.array([-0.2, 0.1, 0.4])
    ctrl.sent.extend([older, newer])
    y, yd = np.array([350.0, 190.0]), np.zeros(2)
    q_p, qd_p, _, _ = ctrl.predict(q, qd, y, yd, None, None, 0.02, 0.01)
    plant = Plant(robot, q, 1e-4)
    plant.qd = qd.copy()
    plant.advance(older, 0.01)
    plant.advance(newer, 0.01)
    assert np.abs(q_p - plant.q).max() < 8.6e-5
    assert np.abs(qd_p - plant.qd).max() < 1.2e-2
    one = ctrl.predict(q, qd, y, yd, None, None, 0.02, 0.02)[0]  # as if only `newer` acted
    assert np.abs(one - plant.q).max() > 50 * np.abs(q_p - plant.q).max()
