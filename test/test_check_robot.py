"""`vtrack check-robot`: exit codes and verdicts on a good arm, a warned arm and a refused
description; the report names every joint; the picture shows the arm; `vtrack simulate` prints
the warnings at start.

The warned arms are the shipped UR5 with its camera turned about its optical axis (the image is
not upright at q0; the fix check-robot names is applied and must make it ready again) or its
elbow started 0.03 rad from its limit; the refused ones lack a joint of q0 or name no link.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
import yaml
from matplotlib.image import imread

from vtrack_ros.commands import check_robot, simulate
from vtrack_ros.core.description import load_description


def _rz(deg: float) -> np.ndarray:
    a = np.radians(deg)
    T = np.eye(4)
    T[:2, :2] = [[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]]
    return T


UR5 = load_description("ur5")


def _ur5(tmp_path: Path, **changes: object) -> Path:
    """The shipped UR5's description with some keys changed, as tmp_path/ur5_changed.yaml."""
    data = {
        "urdf": str(UR5.urdf_path),
        "camera_link": UR5.camera_link,
        "hand_eye": UR5.hand_eye_list,
        "q0": UR5.q0.tolist(),
        **changes,
    }
    path = tmp_path / "ur5_changed.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _turned(tmp_path: Path, deg: float) -> tuple[Path, np.ndarray]:
    """The UR5 with its hand_eye turned ``deg`` about the optical z axis."""
    T = UR5.hand_eye @ _rz(deg)
    return _ur5(tmp_path, hand_eye=T.reshape(-1).tolist()), T


def test_ur5_is_ready_and_every_joint_is_named(tmp_path, capsys):
    png = tmp_path / "ur5.png"
    assert check_robot.main(["ur5", "--picture", str(png)]) == 0
    out = capsys.readouterr().out
    lines = out.strip().splitlines()
    assert lines[-1] == "verdict: ready"
    for joint in load_description("ur5").joints:
        assert re.search(rf"^  {joint}\s+-?\d", out, re.M), joint  # its row of the table
    assert "shoulder_pan_joint -> shoulder_lift_joint -> elbow_joint" in out  # chain order
    assert "image upright" in out
    assert "(340.0, 199.0) px" in out  # the default target lands on the principal point


def test_picture_shows_the_arm_the_view_cone_and_the_path(tmp_path):
    png = tmp_path / "arm.png"
    assert check_robot.main(["ur5", "--picture", str(png)]) == 0
    rgb = imread(png)[..., :3]
    assert rgb.shape[:2] == (600, 700)
    grey = np.all(np.abs(rgb - 0.35) < 0.05, axis=-1)  # the links (color 0.35)
    blue = (rgb[..., 2] > 0.6) & (rgb[..., 0] < 0.3)  # the view cone (tab:blue)
    red = (rgb[..., 0] > 0.7) & (rgb[..., 1] < 0.3)  # the target's path (tab:red)
    # measured: 1832 grey, 492 blue, 244 red pixels; empty 3-D axes: 302, 0, 0
    assert grey.sum() > 900 and blue.sum() > 250 and red.sum() > 120


def test_turned_image_is_warned_and_the_fix_makes_it_upright(tmp_path, capsys):
    path, T = _turned(tmp_path, 70.0)
    assert check_robot.main([str(path), "--no-picture"]) == 1
    out = capsys.readouterr().out
    assert "warning: hand_eye: the image is turned 70° from upright" in out
    assert "turn hand_eye" in out.strip().splitlines()[-1]
    turn = float(re.search(r"Rz\((-?\d+)°\)", out).group(1))
    path = _ur5(tmp_path, hand_eye=(T @ _rz(turn)).reshape(-1).tolist())
    assert check_robot.main([str(path), "--no-picture"]) == 0
    assert "image upright" in capsys.readouterr().out


def test_q0_at_a_limit_is_warned_with_the_joint(tmp_path, capsys):
    upper = UR5.robot_model().model.upperPositionLimit
    q0 = UR5.q0.copy()
    q0[2] = upper[2] - 0.03  # the elbow
    assert check_robot.main([str(_ur5(tmp_path, q0=q0.tolist())), "--no-picture"]) == 1
    out = capsys.readouterr().out
    assert "warning: elbow_joint: q0 = " in out
    assert "move q0's elbow_joint at least" in out


@pytest.mark.parametrize(
    ("change", "named"),
    [({"q0": [0.0, 0.1]}, "q0 needs 6 numbers"), ({"camera_link": "nose"}, "camera_link 'nose'")],
)
def test_unusable_description_is_refused(tmp_path, capsys, change, named):
    path = _ur5(tmp_path, **change)
    assert check_robot.main([str(path), "--no-picture"]) == 2
    *_, problem, verdict = capsys.readouterr().out.strip().splitlines()
    assert problem.startswith(f"refused: description: {path}: ") and named in problem
    assert verdict.startswith("verdict: refused (1); fix: correct what the message names")
    assert check_robot.start_warnings(path) == []  # the tools give their own error


def test_simulate_prints_the_warnings_at_start(tmp_path, capsys):
    path, _ = _turned(tmp_path, 180.0)
    simulate.main(["--robot", str(path), "--duration", "0.05"])
    err = capsys.readouterr().err
    assert "vtrack simulate: check-robot warning: hand_eye: the image is turned 180°" in err


def test_a_gain_the_arm_cannot_take_is_refused_naming_the_config(tmp_path, capsys):
    config = tmp_path / "controller.yaml"
    config.write_text("K1: [1.0, 2.0]\n")  # 2 values for the UR5's 6 joints
    assert check_robot.main(["ur5", "--config", str(config), "--no-picture"]) == 2
    *_, problem, verdict = capsys.readouterr().out.strip().splitlines()
    assert problem.startswith("refused: config: gain K1: expected 1 or 6 values, got 2")
    assert verdict.startswith("verdict: refused (1); fix: give that gain one value or one per")
