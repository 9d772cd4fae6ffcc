"""Coulomb friction in the model's φ: the regressor column sat(q̇_r / ε), its place in
φ, its bounds, and what adapting it buys against a plant with dry friction. Expected values are
written out here, not taken from the code under test."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from vtrack_ros.closed_loop import run
from vtrack_ros.core.adaptation import parameter_scales
from vtrack_ros.core.physical import PhysicalSet
from vtrack_ros.core.robot import RobotModel
from vtrack_ros.paths import config_path
from vtrack_ros.sim_config import SimSettings, load_config

URDF = config_path("arm3dof.urdf")
FRAME = "camera_optical_frame"
EPS = 0.02  # rad/s, the width of the smooth sign documented in core/robot.py


@pytest.fixture(scope="module")
def arm() -> RobotModel:
    return RobotModel.from_urdf(URDF, FRAME)


def test_coulomb_parameters_follow_the_viscous_friction_in_phi(arm):
    n = arm.n
    assert arm.n_phi == 13 * n
    assert arm.phi_names[-2 * n :] == [
        "joint1.friction", "joint2.friction", "joint3.friction",
        "joint1.coulomb", "joint2.coulomb", "joint3.coulomb",
    ]  # fmt: skip
    np.testing.assert_array_equal(arm.phi[-n:], 0.0)


def test_urdf_dynamics_friction_is_not_read_but_coulomb_can_be_given():
    """φ_c(0) = 0 whatever <dynamics friction> says (placeholders in published URDFs made the Z1
    diverge, core/robot.py); ``coulomb=`` sets it."""
    xml = URDF.read_text().replace('friction="0.0"', 'friction="1.0"', 1)
    np.testing.assert_array_equal(RobotModel.from_urdf(xml, FRAME).phi[-3:], 0.0)
    given = RobotModel.from_urdf(xml, FRAME, coulomb=np.array([0.015, 0.0, 0.01]))
    np.testing.assert_array_equal(given.phi[-3:], [0.015, 0.0, 0.01])


def test_regressor_of_a_coulomb_parameter_alone_is_its_smooth_sign(arm):
    """F φ with φ = 0 except joint i's Coulomb parameter c: c sat(q̇_r,i / ε) on joint i only,
    whatever q, q̇, q̈_r (the ramp inside ±ε, ±c outside)."""
    rng = np.random.default_rng(3)
    c = 0.02
    for i in range(arm.n):
        phi = np.zeros(arm.n_phi)
        phi[arm.phi_names.index(f"joint{i + 1}.coulomb")] = c
        for qd_r_i in (-0.5, -0.02, -0.004, 0.0, 0.01, 0.03, 2.0):
            q, qd, qdd_r = (rng.normal(0.0, 1.0, arm.n) for _ in range(3))
            qd_r = rng.normal(0.0, 1.0, arm.n)
            qd_r[i] = qd_r_i
            expected = np.zeros(arm.n)
            expected[i] = c * (max(-1.0, min(1.0, qd_r_i / EPS)))
            np.testing.assert_allclose(
                arm.regressor(q, qd, qd_r, qdd_r) @ phi, expected, atol=1e-15
            )
        # gravity compensation (hold) has no friction
        np.testing.assert_array_equal(arm.gravity_regressor(q) @ phi, 0.0)


def test_projection_keeps_coulomb_friction_not_negative(arm):
    phi = arm.phi.copy()
    phi[-3:] = [-0.01, 0.0, 0.02]
    out = PhysicalSet.of(arm.phi, arm.n, parameter_scales(arm.phi_names, arm.phi)).project(phi)
    np.testing.assert_array_equal(out[-3:], [0.0, 0.0, 0.02])
    np.testing.assert_array_equal(out[:-3], arm.phi[:-3])


def test_forward_dynamics_leaves_coulomb_out():
    """The model's Coulomb parameter is for the regressor only; the plant's dry friction is
    core/plant.py's stick–slip model (and the prediction's q̈ ignores it)."""
    plain = RobotModel.from_urdf(URDF, FRAME)
    dry = RobotModel(plain.model.copy(), FRAME, plain.friction.copy(), np.full(3, 0.5))
    q, qd, tau = np.array([0.1, 0.4, -0.3]), np.array([0.2, -0.1, 0.3]), np.array([0.1, 0.2, 0.0])
    np.testing.assert_array_equal(
        dry.forward_dynamics(q, qd, tau), plain.forward_dynamics(q, qd, tau)
    )


@pytest.mark.slow  # one 20 s closed loop, ~10 s wall
def test_adapted_coulomb_grows_toward_the_plants_and_tracking_improves():
    """Plant with Coulomb friction 0.02 N m on every joint, the model's starting at 0 (φ_c(0)
    = 0), the shipped gains (Coulomb scale floor 0.05 N m), the 0.3 Hz circle, 20 s.

    Measured with the shipped gains: RMS |Δy| over t ≥ 10 s 0.924 px (3.575 px with a floor of
    1e-2 N m); φ̂ Coulomb at 10 s [0.0199, 0.0073, 0.0195], at 20 s [0.0199, 0.0140, 0.0210] N m
    (joint 2, gravity-loaded, slower; with the floor 1e-2 [0.0085, 0.0001, 0.0054] at 20 s)."""
    gains, sim = load_config(None)
    settings = replace(SimSettings(**sim), coulomb=0.02, duration=20.0, settle=10.0)
    res = run(settings, gains)
    coulomb = res.phi_hat[:, -3:]
    half = np.searchsorted(res.t, 10.0)
    # joints 1 and 3 reach the plant's 0.02 within 10 s and stay there; joint 2 keeps growing
    assert np.all(np.abs(coulomb[half, [0, 2]] - 0.02) < 0.002)  # measured 0.0199, 0.0195
    assert np.all(np.abs(coulomb[-1, [0, 2]] - 0.02) < 0.002)  # measured 0.0199, 0.0210
    assert 1.4 * coulomb[half, 1] < coulomb[-1, 1] < 0.02  # measured 0.0073 -> 0.0140
    assert np.all(coulomb >= 0.0)
    rms = res.summary["image_error_rms_px"]
    assert not res.summary["diverged"]
    assert rms < 1.8  # measured 0.924 (3.575 with the floor 1e-2)


def test_coulomb_scale_zero_keeps_the_papers_phi():
    """``coulomb_scale`` 0 (config/paper_as_printed.yaml): the Coulomb parameters stay at
    φ̂(0) = 0 against a plant with dry friction, while the rest of φ̂ adapts; with the default
    they adapt (measured at 2 s: up to 0.0155 N m)."""
    gains, sim = load_config(None)
    settings = replace(SimSettings(**sim), coulomb=0.02, duration=2.0, settle=1.0)
    frozen = run(settings, gains.with_values(coulomb_scale=0.0)).phi_hat
    np.testing.assert_array_equal(frozen[:, -3:], 0.0)
    assert np.abs(frozen[-1, :-3] - frozen[0, :-3]).max() > 0
    adapting = run(settings, gains).phi_hat
    assert adapting[-1, -3:].max() > 0.005
