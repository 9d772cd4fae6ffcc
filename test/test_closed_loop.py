"""Deterministic closed-loop runs of the ROS-free simulator (pinocchio plant, 100 Hz control)."""

from __future__ import annotations

import json
from functools import cache

import numpy as np
import pytest

from vtrack_ros import simulate
from vtrack_ros.core.trajectories import TrajectorySpec
from vtrack_ros.paths import config_path
from vtrack_ros.sim_config import SimSettings, load_config

GAINS, SIM = load_config(None)  # the shipped config/controller.yaml


@cache
def run(kind: str = "circle", **kw) -> dict:
    settings = SimSettings(**{**SIM, "trajectory": TrajectorySpec(kind=kind), "settle": 10.0, **kw})
    return simulate.run(settings, GAINS).summary


def test_static_target_converges_below_a_tenth_of_a_pixel():
    s = run("static", duration=10.0, settle=5.0)
    assert not s["diverged"]
    assert s["image_error_max_px"] < 0.1


def test_circle_with_half_parameters_is_tracked_by_adaptation():
    """4 cm, 0.3 Hz circle at 0.45 m, every dynamic parameter at 0.5×: ≤ 1.5 px RMS."""
    s = run(param_scale=0.5)
    assert not s["diverged"]
    assert s["image_error_rms_px"] <= 1.5


@pytest.mark.parametrize("baseline", ["no_adaptation", "kinematic_ibvs"])
def test_baselines_are_at_least_five_times_worse(baseline):
    paper = run(param_scale=0.5)["image_error_rms_px"]
    other = run(param_scale=0.5, controller_type=baseline)["image_error_rms_px"]
    assert other >= 5 * paper


@pytest.mark.parametrize("depth_scale", [0.5, 1.0, 1.5, 2.0])
def test_initial_depth_estimates_from_half_to_twice_converge(depth_scale):
    s = run(depth_scale=depth_scale)
    assert not s["diverged"]
    assert s["image_error_rms_px"] < 1.0


def test_noise_and_one_frame_latency_stay_below_two_pixels():
    s = run(noise_px=0.5, latency_steps=1)
    assert not s["diverged"]
    assert s["image_error_rms_px"] <= 2.0


def test_same_seed_same_run_and_noise_depends_on_the_seed():
    a = simulate.run(SimSettings(duration=2.0, noise_px=0.5, seed=1), GAINS)
    b = simulate.run(SimSettings(duration=2.0, noise_px=0.5, seed=1), GAINS)
    c = simulate.run(SimSettings(duration=2.0, noise_px=0.5, seed=2), GAINS)
    np.testing.assert_array_equal(a.q, b.q)
    assert not np.array_equal(a.q, c.q)


def test_simulate_command_writes_summary_and_time_series(tmp_path, capsys):
    code = simulate.main(
        ["--trajectory", "figure8", "--duration", "3", "--settle", "1", "--out", str(tmp_path)]
    )
    assert code == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    for key in ("image_error_rms_px", "image_error_max_px", "settle_time_s", "torque_peak_nm"):
        assert key in summary
    assert summary["diverged"] is False
    series = np.load(tmp_path / "timeseries.npz")
    assert series["dy"].shape == (301, 2)
    assert series["phi_hat"].shape == (301, 13 * 3)  # per joint 10 + armature, viscous, Coulomb
    assert "RMS" in capsys.readouterr().out


def test_simulate_command_reports_bad_input_in_one_line(tmp_path, capsys):
    assert simulate.main(["--trajectory", str(tmp_path / "missing.csv")]) == 2
    assert "not found" in capsys.readouterr().out
    bad = tmp_path / "bad.yaml"
    bad.write_text("controller:\n  ros__parameters:\n    K9: 1.0\n")
    assert simulate.main(["--config", str(bad), "--duration", "1"]) == 2
    assert "unknown setting 'K9'" in capsys.readouterr().out


def test_the_arm_settles_after_every_step_of_the_target():
    """4 cm steps (about 190 px) saturate the torque; after each one the error returns to
    below a pixel (no sustained chatter at the torque limit)."""
    settings = SimSettings(**{**SIM, "trajectory": TrajectorySpec(kind="steps"), "duration": 20.0})
    result = simulate.run(settings, GAINS)
    error = np.linalg.norm(result.dy, axis=1)
    for t_step in (0.0, 4.0, 8.0, 12.0, 16.0):
        assert error[round((t_step + 1.5) * 100)] < 1.0, f"not settled after the step at {t_step} s"


@pytest.mark.parametrize("robot", ["ur5", "panda"])
def test_other_robots_start_with_the_target_at_the_principal_point(robot):
    """The description places the target on the optical axis at q0 and the plant, the
    controller's model and the camera mount come from it: with a static target and exact
    parameters the image error starts at 0 and stays there (measured: 4e-13 px at t = 0,
    3e-12 px max over 1 s: rounding only)."""
    static = {"trajectory": TrajectorySpec(kind="static"), "controller_type": "no_adaptation"}
    settings = SimSettings(**{**SIM, **static, "robot": robot, "duration": 1.0, "settle": 0.0})
    result = simulate.run(settings, GAINS)
    assert np.linalg.norm(result.dy[0]) < 1e-9
    assert result.summary["image_error_max_px"] < 1e-9
    assert result.summary["robot"] == robot and result.summary["joint_limit_excess_rad"] == {}
    assert result.q.shape[1] == {"ur5": 6, "panda": 7}[robot]


def test_simulate_command_takes_a_robot_file(tmp_path, capsys):
    """--robot FILE.yaml: here the arm3dof turned 0.1 rad, the target on its optical axis."""
    robot = tmp_path / "turned.yaml"
    robot.write_text(
        f"urdf: {config_path('arm3dof.urdf')}\n"
        "camera_link: camera_optical_frame\nq0: [0.1, 0.0, 0.0]\n"
    )
    code = simulate.main(
        ["--robot", str(robot), "--trajectory", "static", "--duration", "1", "--settle", "0"]
    )
    out = capsys.readouterr().out
    assert code == 0 and "(turned)" in out
    assert simulate.main(["--robot", "nao", "--duration", "1"]) == 2
    assert "unknown robot 'nao'" in capsys.readouterr().out


def test_an_arm_nobody_ships_tracks_from_a_robot_yaml_with_the_shipped_gains(tmp_path):
    """A robot YAML written here for the Unitree Z1 of example-robot-data (no config
    of this package knows it), run by `vtrack simulate --robot FILE.yaml` with the shipped
    config/controller.yaml. Measured over t >= 2 s of 4 s: 0.783 px exact, 1.344 px with
    0.5x parameters, no_adaptation at 0.5x 66 px (diverged)."""
    robot = tmp_path / "z1.yaml"
    robot.write_text(
        "urdf: package://example-robot-data/robots/z1_description/urdf/z1.urdf\n"
        "joints: [joint1, joint2, joint3, joint4, joint5, joint6]  # the gripper locked\n"
        "camera_link: link06\n"
        "hand_eye: [0, 0, 1, 0.05, -1, 0, 0, 0, 0, -1, 0, 0.03, 0, 0, 0, 1]\n"
        "q0: [0.0, 1.2, -1.0, -0.2, 0.0, 0.0]\n"
    )
    base = {**SIM, "robot": str(robot), "duration": 4.0, "settle": 2.0}
    exact = simulate.run(SimSettings(**base), GAINS).summary
    half = simulate.run(SimSettings(**{**base, "param_scale": 0.5}), GAINS).summary
    no_adaptation = {"param_scale": 0.5, "controller_type": "no_adaptation"}
    frozen = simulate.run(SimSettings(**{**base, **no_adaptation}), GAINS).summary
    assert exact["robot"] == "z1" and not exact["diverged"] and not half["diverged"]
    assert exact["image_error_rms_px"] <= 1.0
    assert half["image_error_rms_px"] <= 2 * 1.344
    assert frozen["diverged"] or frozen["image_error_rms_px"] >= 10 * half["image_error_rms_px"]
    assert exact["joint_limit_excess_rad"] == {} and half["joint_limit_excess_rad"] == {}
