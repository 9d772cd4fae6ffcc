"""A calibration the controller is told wrong while the world keeps the true one
(`vtrack simulate --intrinsics-error --principal-point-offset --hand-eye-error`)."""

from __future__ import annotations

import json

import numpy as np

from vtrack_ros.core.description import load_description
from vtrack_ros.simulate import main


def _turn_deg(R: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0))))


def test_the_controller_gets_the_error_asked_and_the_world_the_true_camera(tmp_path):
    argv = ["--duration", "1", "--intrinsics-error", "0.1", "--principal-point-offset", "7",
            "--hand-eye-error", "3", "10", "--out", str(tmp_path)]  # fmt: skip
    assert main(argv) == 0
    s = json.loads((tmp_path / "summary.json").read_text())
    true = load_description("arm3dof").camera()
    world, told = (
        {k: np.array(v) for k, v in s[key].items()} for key in ("camera_world", "camera_controller")
    )
    np.testing.assert_array_equal(world["K"], true.K)
    np.testing.assert_array_equal(world["T_ec"], true.T_ec)
    f, c = true.K[[0, 1], [0, 1]], true.K[[0, 1], [2, 2]]
    np.testing.assert_allclose(told["K"][[0, 1], [0, 1]], 1.1 * f, rtol=1e-12)
    np.testing.assert_allclose(told["K"][[0, 1], [2, 2]], c + 7.0, rtol=1e-12)
    delta = np.linalg.inv(true.T_ec) @ told["T_ec"]  # the error in the optical frame
    assert abs(_turn_deg(delta[:3, :3]) - 3.0) < 1e-9
    assert abs(np.linalg.norm(delta[:3, 3]) - 0.010) < 1e-12
    axis = np.ones(3) / np.sqrt(3.0)  # the documented direction, in the optical frame
    W = delta[:3, :3] - delta[:3, :3].T  # 2 sin θ [axis]×
    w = np.array([W[2, 1], W[0, 2], W[1, 0]])
    np.testing.assert_allclose(w / np.linalg.norm(w), axis, atol=1e-12)
    np.testing.assert_allclose(delta[:3, 3], 0.010 * axis, atol=1e-12)
    # the measurement is the true camera's: the logged Δy + y_d is its projection of x
    ts = np.load(tmp_path / "timeseries.npz")
    robot = load_description("arm3dof").robot_model()
    for k in (0, len(ts["t"]) - 1):
        T_e, _ = robot.kinematics(ts["q"][k])
        y, _ = true.project(T_e, ts["x_true"][k])
        np.testing.assert_allclose(ts["dy"][k] + true.principal_point, y, atol=1e-9)


def test_ten_percent_intrinsics_and_3_deg_1_cm_hand_eye_still_track(tmp_path):
    argv = ["--intrinsics-error", "0.1", "--hand-eye-error", "3", "10", "--out", str(tmp_path)]
    assert main(argv) == 0
    s = json.loads((tmp_path / "summary.json").read_text())
    assert not s["diverged"]
    assert s["image_error_rms_px"] < 0.33  # measured 0.162 px (t ≥ 10 s of 20 s; exact: 0.146)


def test_an_intrinsics_error_that_leaves_no_focal_length_is_refused(capsys):
    assert main(["--duration", "0.1", "--intrinsics-error", "-1"]) == 2
    out = capsys.readouterr().out
    assert "intrinsics error -1.0 leaves no positive focal length" in out


def test_the_marker_loop_refuses_a_calibration_error_it_would_ignore(capsys):
    assert main(["--target", "marker", "--duration", "0.1", "--hand-eye-error", "3", "10"]) == 2
    assert "--target marker takes no --intrinsics-error" in capsys.readouterr().out
