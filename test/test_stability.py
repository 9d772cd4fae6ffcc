"""The sampled loops' bounds (core/stability.py, core/gains.py) against the held dynamics
written out here, and the gains derived from the model inside them on named and generated
arms: SO-101's 4e-5 kg m² wrist, generated arms with light wrists, damping and armature."""

from __future__ import annotations

import math

import numpy as np
import pytest
from arm_factory import write_arm

from vtrack_ros import simulate
from vtrack_ros.core.controller import TrackingController
from vtrack_ros.core.description import load_description
from vtrack_ros.core.gains import (
    ADAPT_LOOP_GAIN,
    ADAPT_STEP,
    ControllerOptions,
    Gains,
    coulomb_limit,
)
from vtrack_ros.core.robot import RobotModel
from vtrack_ros.core.stability import (
    analyse,
    period_multiplier,
    stable_physics_step,
    stable_velocity_gain,
)
from vtrack_ros.paths import config_path

SO101 = """urdf: package://example-robot-data/robots/so_arm_description/urdf/so101.urdf
joints: [shoulder_pan, shoulder_lift, elbow_flex, wrist_flex, wrist_roll]
camera_link: gripper_frame_link
q0: [0.0, 0.0, 0.0, 0.0, 0.0]
"""


def held_multiplier(m: float, b: float, k: float, h: float) -> float:
    """v(h)/v(0) of m v̇ = −b v − k v(0), integrated in 10⁴ Euler steps."""
    v, dt = 1.0, h / 10_000
    for _ in range(10_000):
        v += dt * (-b * v - k * 1.0) / m
    return v


@pytest.mark.parametrize(
    ("m", "b"), [(4e-5, 0.0), (4e-5, 0.2), (1e-3, 1.0), (0.5, 0.0), (4e-6, 1.0), (0.02, 0.02)]
)
def test_velocity_gain_bound_is_where_the_held_loop_turns_unstable(m: float, b: float):
    h = 0.01
    k_max = stable_velocity_gain(m, b, h)
    assert k_max >= max(2 * m / h, b) * (1 - 1e-12)  # friction only widens the range
    for k in (0.3 * k_max, 0.99 * k_max, 1.01 * k_max):
        mu = period_multiplier(m, b, k, h)
        assert mu == pytest.approx(held_multiplier(m, b, k, h), abs=2e-3 * max(1.0, abs(mu)))
    assert abs(period_multiplier(m, b, 0.99 * k_max, h)) < 1.0
    assert abs(period_multiplier(m, b, 1.01 * k_max, h)) > 1.0
    assert stable_physics_step(m, b) == (math.inf if b == 0 else 2 * m / b)


def test_coulomb_limit_is_half_of_where_the_held_double_integrator_turns_unstable():
    """m v̇ = −k_v v − k_p e held over a period (exact: e⁺ = e + h v + h²u/2m,
    v⁺ = v + h u/m, u = −k_v v − k_p e at the sample), k_v = m·rate + K,
    k_p = rate (K + φ_c/ε): the spectral radius crosses 1 at twice coulomb_limit."""
    h, rate, eps = 0.01, 20.0, 0.02
    for m, a in ((4e-5, 0.5), (2e-4, 0.35), (0.011, 0.338), (1.0, 0.3)):
        K = a * m / h
        limit = coulomb_limit(np.array([m]), np.array([a]), h, rate, eps)[0]

        def radius(c: float, m: float = m, K: float = K) -> float:
            k_v, k_p = m * rate + K, rate * (K + c / eps)
            held = np.array([[h * h / (2 * m)], [h / m]])  # (e, v) per unit of u
            step = np.array([[1.0, h], [0.0, 1.0]]) + held @ np.array([[-k_p, -k_v]])
            return float(np.abs(np.linalg.eigvals(step)).max())

        assert radius(limit) < 1.0
        assert radius(1.98 * limit) < 1.0 < radius(2.02 * limit)


def so101(tmp_path) -> str:
    path = tmp_path / "so101.yaml"
    path.write_text(SO101)
    return str(path)


def test_so101_wrist_with_its_own_inertia_is_inside_the_sampled_limit(tmp_path):
    """The floor alone would give wrist_roll (4.1e-5 kg m²) the gain of 1e-3 kg m²: a per-period
    gain h·30·1e-3/4.1e-5 ≈ 7.3; derived from its own inertia every mode is below 1."""
    gains, _ = simulate.load_config(None)
    d = load_description(so101(tmp_path), gains.nominal_depth)
    robot = d.robot_model()
    H = robot.mass_matrix(d.q0)
    assert 0.01 * gains.bandwidth * gains.inertia_floor / H[4, 4] > 2  # the floor alone: unstable
    ctrl = TrackingController(robot, d.camera(), gains, q_posture=d.q0)
    report = analyse(ctrl, 0.01)
    assert report.mode_loop_gains.max() < 0.6  # measured 0.569 (0.5 + the image term)
    assert report.verdict == "warnings"  # the light wrists and the slowed adaptation
    named = {p.joint for p in report.problems}
    assert {"wrist_roll", "adapt_gain"} <= named


def test_so101_tracks_without_a_torque_reversal_every_period(tmp_path):
    """With the floor's gain wrist_roll's torque alternates sign every period, ±10 N m in 4-6
    periods (diverged in 0.06 s); with its own inertia's gain the SO-101 tracks (measured
    0.80 px exact over t ≥ 2 s of 4 s, 0.40 px over 10-20 s)."""
    gains, _ = simulate.load_config(None)
    settings = simulate.SimSettings(duration=4.0, robot=so101(tmp_path), settle=2.0)
    run = simulate.run(settings, gains)
    assert not run.summary["diverged"]
    assert run.summary["image_error_rms_px"] < 1.6  # measured 0.80
    flips = np.mean(np.diff(np.sign(run.tau[20:, 4])) != 0)
    assert flips < 0.1  # no reversal every period (measured 0: wrist_roll's τ keeps its sign)


@pytest.mark.parametrize("seed", [1, 3, 5, 7, 9, 14, 16, 21, 22])
def test_generated_arms_get_gains_inside_every_sampled_bound(seed, tmp_path):
    gains, _ = simulate.load_config(None)
    d = load_description(write_arm(seed, tmp_path), gains.nominal_depth)
    robot = d.robot_model()
    ctrl = TrackingController(
        robot, d.camera(), gains, ControllerOptions(torque_limit=robot.effort_limit),
        q_posture=d.q0,
    )  # fmt: skip
    report = analyse(ctrl, 0.01)
    assert report.verdict != "refused"
    assert report.mode_loop_gains.max() < 0.6  # measured ≤ 0.583 on seeds 1-25
    assert report.mode_loop_gains.min() > 0.29  # h·bandwidth = 0.3 at least
    for j in report.joints:
        assert j.loop_gain < 1.0
    limit = ctrl.phi_bounds[1][-robot.n :]
    np.testing.assert_array_less(limit, ctrl.coulomb_limit * (1 + 1e-12))


def cut_level(share: np.ndarray, total: float) -> float:
    """c with Σ min(share, c) = total, by bisection."""
    lo, hi = 0.0, float(share.max())
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if np.minimum(share, mid).sum() < total else (lo, mid)
    return 0.5 * (lo + hi)


def test_adaptation_step_is_bounded_per_parameter_and_for_the_loop(tmp_path):
    """A light arm (hobby3, seed 14: adaptation loop 5.5 per period at rest unbounded): a step
    is (33)'s with each parameter's part of h·tr(K_s⁻¹FK5⁻¹Fᵀ) cut to a common level so the
    parts add up to ADAPT_LOOP_GAIN, and no parameter moves by more than ADAPT_STEP of its
    scale; (33)'s own step where the loop is below the bound."""
    gains, _ = simulate.load_config(None)
    gains = gains.with_values(physical_projection=False, phi_bound=0.0)
    d = load_description(write_arm(14, tmp_path), gains.nominal_depth)
    robot = d.robot_model()
    ctrl = TrackingController(robot, d.camera(), gains, q_posture=d.q0)
    F = robot.gravity_regressor(d.q0)
    report = analyse(ctrl, 0.01)
    assert report.adaptation_loop > 2.0  # measured 5.45
    D = ctrl.posture_image_jacobian()
    K_s = ctrl.K1 + D.T @ ctrl.K2 @ D
    share = 0.01 * ctrl.Gamma * np.einsum("ij,ji->i", F.T @ np.linalg.inv(K_s), F)
    assert share.sum() == pytest.approx(report.adaptation_loop, rel=1e-9)
    cut = np.minimum(1.0, cut_level(share, ADAPT_LOOP_GAIN) / np.maximum(share, 1e-300))
    friction = slice(-2 * robot.n, None)  # clipped at 0 from φ̂(0) = 0
    for s_q, factor in ((np.full(robot.n, 1e-4), cut), (np.full(robot.n, 1.0), cut)):
        ctrl.phi_hat = ctrl.phi0.copy()
        ctrl._adapt(F, s_q, 0.01)
        step = ctrl.phi_hat - ctrl.phi0
        free = 0.01 * ctrl.Gamma * (F.T @ s_q) * factor
        assert np.all(np.abs(step) <= ADAPT_STEP * ctrl.scales * (1 + 1e-12))
        assert np.all(step * free <= 0)  # along −K5⁻¹Fᵀs_q, never reversed
        small = np.abs(free) < ADAPT_STEP * ctrl.scales
        small[friction] = False
        np.testing.assert_allclose(step[small], -free[small], rtol=1e-6, atol=1e-15)
    assert np.count_nonzero(cut < 1) < len(cut) // 2  # most parameters keep their gain


def test_a_joint_without_inertia_is_refused_by_name_and_the_controller_still_builds():
    """arm3dof with link 3 and the camera massless and no armature on joint 3: H₃₃ = 0."""
    urdf = (config_path("arm3dof.urdf")).read_text()
    for mass in ("0.1", "0.02"):
        urdf = urdf.replace(f'<mass value="{mass}"/>', '<mass value="0.0"/>')
    for inertia in (
        'ixx="0.000005" ixy="0" ixz="0" iyy="0.0001376" iyz="0" izz="0.0001376"',
        'ixx="0.000002" ixy="0" ixz="0" iyy="0.000002" iyz="0" izz="0.000002"',
    ):
        urdf = urdf.replace(inertia, 'ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"')
    robot = RobotModel.from_urdf(urdf, "camera_optical_frame", armature=np.array([0.01, 0.01, 0]))
    d = load_description("arm3dof", 0.45)
    assert robot.mass_matrix(d.q0)[2, 2] == 0.0
    ctrl = TrackingController(robot, d.camera(), Gains(), q_posture=d.q0)
    assert np.all(np.linalg.eigvalsh(ctrl.K1) > 0)  # positive definite, as (46) needs
    report = analyse(ctrl, 0.01)
    assert report.verdict == "refused"
    refused = [p for p in report.problems if p.level == "refused"]
    assert [p.joint for p in refused] == ["joint3"]
    assert "armature" in refused[0].fix and "lock" in refused[0].fix
