"""Deterministic closed-loop runs of the ROS-free simulator (pinocchio plant, 100 Hz control)."""

from __future__ import annotations

import json
from functools import cache

import numpy as np
import pytest

from vtrack_ros import simulate
from vtrack_ros.core.trajectories import TrajectorySpec
from vtrack_ros.simulate import SimSettings, load_config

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
    assert series["dy"].shape == (301, 2) and series["phi_hat"].shape == (301, 36)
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
