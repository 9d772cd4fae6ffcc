"""`vtrack simulate`'s plant and timing options: each has the effect it names.

Runs are 1-3 s of simulated time (about 0.2-1 s wall each)."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from dataclasses import replace

import numpy as np
import pytest

from vtrack_ros.closed_loop import known_delay_prediction, run
from vtrack_ros.core.controller import TrackingController
from vtrack_ros.core.description import load_description
from vtrack_ros.core.robot import RobotModel
from vtrack_ros.core.trajectories import TrajectorySpec
from vtrack_ros.paths import config_path
from vtrack_ros.sim_config import SimSettings, load_config
from vtrack_ros.simulate import main

GAINS, SIM = load_config(None)
BASE = replace(SimSettings(**SIM), duration=1.0, settle=0.5, depth_scale=1.0)
R = round(BASE.control_period / BASE.physics_period)  # physics steps per period
STATIC = TrajectorySpec(kind="static")


def sim(**changes):
    return run(replace(BASE, **changes), GAINS)


def test_defaults_apply_each_command_over_its_own_period():
    res = sim()
    assert res.summary["x_hat_error_initial_m"] < 1e-12  # on the ray at the true depth
    np.testing.assert_array_equal(res.tau_plant[::R][: len(res.tau)], res.tau)
    np.testing.assert_array_equal(res.q_meas, res.q)


@pytest.mark.parametrize(("delay", "steps"), [(0.0037, 4), (0.01, 10), (0.0231, 23)])
def test_actuation_delay_shows_as_the_torque_reaching_the_plant_later(delay, steps):
    res = sim(actuation_delay=delay)
    k = np.arange(len(res.tau)) * R + steps  # sample k's command acts from here
    k = k[k < len(res.tau_plant)]
    np.testing.assert_array_equal(res.tau_plant[k], res.tau[: len(k)])
    # until then the previous command acts (zero before the first)
    np.testing.assert_array_equal(res.tau_plant[k - 1][1:], res.tau[: len(k) - 1])
    assert not res.tau_plant[:steps].any()


def test_a_modelled_delay_is_given_to_the_controller_as_its_prediction():
    # the shipped config predicts nothing (lockstep has no actuation delay)
    assert GAINS.prediction == 0.0
    assert known_delay_prediction(GAINS, BASE).prediction == 0.0
    mean = known_delay_prediction(GAINS, replace(BASE, actuation_delay=0.01, timer_jitter=0.004))
    assert mean.prediction == pytest.approx(0.012)  # the delay and the jitter's mean
    given = replace(BASE, actuation_delay=0.01, prediction=0.003)
    assert known_delay_prediction(GAINS, given).prediction == 0.003
    own = GAINS.with_values(prediction=0.005)
    assert known_delay_prediction(own, replace(BASE, actuation_delay=0.02)).prediction == 0.005


def test_twenty_ms_of_actuation_delay_tracks_with_the_known_delay_predicted():
    """20 ms of actuation delay does not diverge (it does with prediction 0, checked here too)."""
    circle = replace(BASE, duration=6.0, settle=3.0, actuation_delay=0.02)
    res = run(circle, GAINS)
    assert res.summary["prediction_s"] == 0.02
    assert not res.summary["diverged"]
    assert res.summary["image_error_rms_px"] < 0.6  # measured 0.297 px (t ≥ 3 s of 6 s)
    blind = run(replace(circle, prediction=0.0), GAINS)
    assert blind.summary["diverged"]  # measured 269 px RMS


def test_timer_jitter_is_a_seeded_delay_within_its_bound():
    a = sim(timer_jitter=0.006, seed=3)
    b = sim(timer_jitter=0.006, seed=3)
    c = sim(timer_jitter=0.006, seed=4)
    np.testing.assert_array_equal(a.tau_plant, b.tau_plant)
    assert not np.array_equal(a.tau_plant, c.tau_plant)
    delays = []
    for j, tau in enumerate(a.tau[:-1]):
        (hits,) = np.nonzero((a.tau_plant[j * R : j * R + R] == tau).all(axis=1))
        delays.append(hits[0])
    assert min(delays) >= 0 and max(delays) <= 6
    assert len(set(delays)) >= 5  # spread over the 0-6 ms of the bound


def test_param_error_changes_the_plant_only_and_zero_is_the_model():
    ref, zero = sim(), sim(param_error=0.0, seed=5)
    np.testing.assert_array_equal(ref.tau, zero.tau)
    a, b = sim(param_error=0.3, seed=5), sim(param_error=0.3, seed=6)
    assert not np.allclose(a.q, ref.q) and not np.allclose(a.q, b.q)
    # the controller's φ̂(0) is still the URDF's
    np.testing.assert_allclose(a.phi_hat[0], ref.phi_hat[0], rtol=0.05)


@pytest.mark.parametrize("option", ["coulomb", "stiction"])
def test_dry_friction_above_the_torque_limits_holds_the_arm_still(option):
    res = sim(**{option: 5.0}, q0=(0.05, 0.3, -0.2))  # effort limits are 1-2 N m
    np.testing.assert_array_equal(res.q, np.tile([0.05, 0.3, -0.2], (len(res.q), 1)))
    assert np.abs(res.tau).max() > 0.1  # the controller pushes, the joints do not move


def test_coulomb_friction_needs_more_torque_to_track():
    ref, dry = sim(duration=2.0), sim(duration=2.0, coulomb=0.05)
    extra = np.abs(dry.tau[100:]).mean(axis=0) - np.abs(ref.tau[100:]).mean(axis=0)
    assert extra[0] > 0.02  # joint 1 turns back and forth on the circle: measured 0.043


def test_encoder_quantises_what_the_controller_sees():
    res = sim(encoder_bits=10)
    step = 2 * np.pi / 1024
    np.testing.assert_allclose(res.q_meas / step, np.round(res.q_meas / step), atol=1e-9)
    assert np.abs(res.q_meas - res.q).max() <= step / 2 + 1e-12


def test_differentiated_velocity_is_the_difference_of_measured_positions():
    res = sim(encoder_bits=14, velocity_source="differentiated")
    dt = BASE.control_period
    np.testing.assert_allclose(res.qd_meas[1:], np.diff(res.q_meas, axis=0) / dt, atol=1e-12)
    assert not res.qd_meas[0].any()


def test_torque_noise_has_its_size_and_is_seeded():
    sigma = 0.01
    a, b = sim(torque_noise=sigma, seed=2), sim(torque_noise=sigma, seed=2)
    np.testing.assert_array_equal(a.tau_plant, b.tau_plant)
    noise = a.tau_plant[::R][: len(a.tau)] - a.tau
    assert noise.std() == pytest.approx(sigma, rel=0.1)  # measured 0.0103 (303 samples)
    assert abs(noise.mean()) < 3 * sigma / np.sqrt(noise.size)


def test_plant_urdf_with_a_heavier_link_needs_its_gravity(tmp_path):
    """Static target, frozen φ̂: at rest the torque differs by the difference in gravity."""
    urdf = config_path("arm3dof.urdf").read_text()
    heavy = urdf.replace('<mass value="0.167"/>', '<mass value="0.25"/>')
    assert heavy != urdf
    path = tmp_path / "heavy.urdf"
    path.write_text(heavy)
    kw = dict(trajectory=STATIC, controller_type="no_adaptation", duration=3.0)
    ref, res = sim(**kw), sim(**kw, plant_urdf=str(path))
    robot = load_description("arm3dof")
    heavy_model = RobotModel.from_urdf(path, robot.camera_link, list(robot.joints))
    dg = heavy_model.gravity(res.q[-1]) - robot.robot_model().gravity(res.q[-1])
    assert abs(dg[1]) > 0.05
    # the controller's own gravity model is the same in both runs, so the extra torque it gives
    # at rest goes to the extra gravity; its feedback parts differ by the steady-state error
    # measured: off by 0.23 % of Δg on joint 2
    np.testing.assert_allclose(res.tau[-1] - ref.tau[-1], dg, atol=0.005 * abs(dg[1]))
    assert res.summary["plant_urdf"] == str(path)


def test_plant_urdf_must_have_the_controllers_joints(tmp_path):
    other = config_path("arm3dof.urdf").read_text().replace('"joint3"', '"wrist"')
    path = tmp_path / "other.urdf"
    path.write_text(other)
    with pytest.raises(ValueError, match="joint"):
        sim(plant_urdf=str(path))


def test_x_hat_offset_moves_the_start_off_the_ray_and_the_observer_brings_it_back():
    kw = dict(trajectory=STATIC, duration=3.0, x_hat_offset=0.05)
    paper, frozen = sim(**kw), sim(**kw, controller_type="no_observer")
    assert paper.summary["x_hat_error_initial_m"] == pytest.approx(0.05, abs=1e-9)
    assert paper.summary["x_hat_error_final_m"] < 0.0025  # measured 1.1 mm
    t_conv = paper.summary["x_hat_converged_s"]
    assert 0.0 < t_conv < 3.0
    err = np.linalg.norm(paper.x_hat - paper.x_true, axis=1)
    assert err[paper.t >= t_conv].max() < 0.005 <= err[paper.t < t_conv].max()
    # no_observer keeps x̂(0): the error stays 5 cm, and never converges
    assert frozen.summary["x_hat_error_final_m"] == pytest.approx(0.05, abs=1e-9)
    assert frozen.summary["x_hat_converged_s"] is None
    assert frozen.summary["x_hat_error_rms_m"] == pytest.approx(0.05, abs=1e-9)
    assert paper.summary["x_hat_error_rms_m"] < 0.0027  # t ≥ 0.5 s: measured 1.33 mm


def test_cli_takes_the_options_and_reports_x_hat(capsys, tmp_path):
    code = main([
        "--duration", "1", "--trajectory", "static", "--param-error", "0.2", "--coulomb",
        "0.01", "--stiction", "0.02", "--encoder-bits", "16", "--velocity-source",
        "differentiated", "--velocity-filter", "50", "--torque-noise", "0.001",
        "--x-hat-offset", "0.02", "--actuation-delay", "0.004", "--timer-jitter", "0.002",
        "--out", str(tmp_path),
    ])  # fmt: skip
    out = capsys.readouterr().out
    assert code in (0, 1), out  # tracking is tested above; here: every option arrives
    assert "|x̂ − x|" in out
    summary = json.loads((tmp_path / "summary.json").read_text())
    expected = {"param_error": 0.2, "coulomb_nm": 0.01, "stiction_nm": 0.02,
                "encoder_bits": 16, "velocity_source": "differentiated",
                "torque_noise_nm": 0.001, "x_hat_offset_m": 0.02, "actuation_delay_s": 0.004,
                "timer_jitter_s": 0.002}  # fmt: skip
    assert {k: summary[k] for k in expected} == expected
    assert main(["--duration", "1", "--param-error", "1.5"]) == 2
    assert "[0, 1)" in capsys.readouterr().out


def massless_wrist_urdf(tmp_path) -> str:
    """arm3dof with link 3 and the camera massless, joint 3 without armature or damping: its
    inertia matrix is singular, the plant's first step is not finite."""
    root = ET.fromstring(config_path("arm3dof.urdf").read_text())
    for link in root.findall("link"):
        if link.get("name") in ("link3", "camera_optical_frame"):
            link.find("inertial/mass").set("value", "0")
            for key in ("ixx", "iyy", "izz"):
                link.find("inertial/inertia").set(key, "0")
    for joint in root.findall("joint"):
        if joint.get("name") == "joint3":
            joint.find("dynamics").set("damping", "0")
    for trans in root.findall("transmission"):
        if trans.find("joint").get("name") == "joint3":
            root.remove(trans)
    path = tmp_path / "massless_wrist.urdf"
    path.write_text(ET.tostring(root, encoding="unicode"))
    return str(path)


def test_a_plant_that_fails_ends_the_run_as_diverged_with_the_cause(tmp_path, capsys):
    """Not an error exit: the summary is written, with the cause; exit 1 as for any divergence."""
    res = sim(plant_urdf=massless_wrist_urdf(tmp_path))
    cause = (
        "plant: state not finite at t = 0.001 s (joint joint3: no inertia, armature or damping "
        "in the URDF)"
    )
    assert res.summary["diverged"] and res.summary["failure"] == cause
    assert res.summary["samples"] == 1 and res.tau_plant.shape == (0, 3)  # t = 0, no step
    out = tmp_path / "run"
    code = main(
        ["--duration", "1", "--plant-urdf", massless_wrist_urdf(tmp_path), "--out", str(out)]
    )
    printed = capsys.readouterr().out
    assert code == 1, printed
    assert f"DIVERGED ({cause})" in printed
    assert json.loads((out / "summary.json").read_text())["failure"] == cause


def test_a_numerical_failure_of_the_controller_ends_the_run_as_diverged(monkeypatch):
    """A singular matrix in a control step (here made to happen at t = 0.3 s) ends the run as
    a diverged one whose summary names it; the periods before it are kept."""
    step, calls = TrackingController.step, []

    def failing(self, *args, **kwargs):
        calls.append(1)
        if len(calls) > 30:  # one a period from t = 0
            raise np.linalg.LinAlgError("Singular matrix")
        return step(self, *args, **kwargs)

    monkeypatch.setattr(TrackingController, "step", failing)
    res = sim()
    assert res.summary["diverged"]
    assert res.summary["failure"] == "controller: Singular matrix at t = 0.300 s"
    assert res.t[-1] == pytest.approx(0.29) and res.summary["image_error_rms_px"] is None
    assert res.tau_plant.shape == (300, 3)
    calls.clear()
    calls.extend([1] * 30)  # fails at t = 0, before any command
    early = sim()
    assert early.summary["failure"] == "controller: Singular matrix at t = 0.000 s"
    assert early.summary["samples"] == 0 and early.tau_plant.shape == (0, 3)
    monkeypatch.undo()
    assert not sim(duration=0.29).summary["diverged"]  # it tracked until then
