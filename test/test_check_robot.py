"""`vtrack check-robot`: exit codes and verdicts on a good arm, a warned arm and a refused
description; the report names every joint; the picture shows the arm; `vtrack simulate` prints
the warnings at start.

The warned arm is a generated one (test/arm_factory.py) whose camera is turned about its optical
axis after the fact, so its image is not upright at q0; the fix check-robot names is applied and
must make it upright again.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
import yaml
from arm_factory import write_arm
from matplotlib.image import imread

from vtrack_ros import check_robot, simulate
from vtrack_ros.core.description import load_description


def _rz(deg: float) -> np.ndarray:
    a = np.radians(deg)
    T = np.eye(4)
    T[:2, :2] = [[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]]
    return T


def _turned(tmp_path: Path, seed: int, deg: float) -> tuple[Path, np.ndarray]:
    """A generated arm's description with its hand_eye turned ``deg`` about the optical z."""
    path = write_arm(seed, tmp_path)
    data = yaml.safe_load(path.read_text())
    T = np.array(data["hand_eye"]).reshape(4, 4) @ _rz(deg)
    data["hand_eye"] = T.reshape(-1).tolist()
    path.write_text(yaml.safe_dump(data))
    return path, T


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
    path, T = _turned(tmp_path, 3, 70.0)
    assert check_robot.main([str(path), "--no-picture"]) == 1
    out = capsys.readouterr().out
    assert "warning: the image is turned 70° from upright" in out
    assert out.strip().splitlines()[-1].startswith("verdict: warnings (1): turn hand_eye")
    turn = float(re.search(r"Rz\((-?\d+)°\)", out).group(1))
    data = yaml.safe_load(path.read_text())
    data["hand_eye"] = (T @ _rz(turn)).reshape(-1).tolist()
    path.write_text(yaml.safe_dump(data))
    assert check_robot.main([str(path), "--no-picture"]) == 0
    assert "image upright" in capsys.readouterr().out


def test_q0_at_a_limit_is_warned_with_the_joint(tmp_path, capsys):
    path = write_arm(4, tmp_path)
    data = yaml.safe_load(path.read_text())
    robot = load_description(path)
    upper = robot.robot_model().model.upperPositionLimit
    data["q0"][1] = float(upper[1]) - 0.03
    path.write_text(yaml.safe_dump(data))
    assert check_robot.main([str(path), "--no-picture"]) == 1
    out = capsys.readouterr().out
    assert f"warning: q0: {robot.joints[1]} = " in out
    assert f"move q0's {robot.joints[1]} at least" in out


@pytest.mark.parametrize(
    ("change", "named"),
    [({"q0": [0.0, 0.1]}, "q0 needs 6 numbers"), ({"camera_link": "nose"}, "camera_link 'nose'")],
)
def test_unusable_description_is_refused(tmp_path, capsys, change, named):
    data = {
        "urdf": "package://example-robot-data/robots/ur_description/urdf/ur5_robot.urdf",
        "camera_link": "tool0",
        "q0": [-0.03, -1.8, 1.77, 0.03, 1.54, 0.0],
        **change,
    }
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data))
    assert check_robot.main([str(path), "--no-picture"]) == 2
    last = capsys.readouterr().out.strip().splitlines()[-1]
    assert last.startswith("verdict: refused") and named in last and str(path) in last
    assert check_robot.start_warnings(path) == []  # the tools give their own error


def test_simulate_prints_the_warnings_at_start(tmp_path, capsys):
    path, _ = _turned(tmp_path, 3, 180.0)
    simulate.main(["--robot", str(path), "--duration", "0.05"])
    err = capsys.readouterr().err
    assert "vtrack simulate: check-robot warning: the image is turned 180° from upright" in err
