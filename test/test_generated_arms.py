"""Arms nobody tuned for: generated serial arms (test/arm_factory.py) track in `vtrack simulate`.

One arm of each axis pattern (seeds 1-7) is checked for what the generator promises (a
description every tool loads, 3-7 joints, physically valid inertias, masses falling to the wrist,
a camera at q0 that looks at the space in front of the arm); four (a light hobby arm with a wrist
roll, a UR-like, an iiwa-like and a Franka-like arm) run 4 s of the closed loop with the shipped
config/controller.yaml and the exact model, RMS image error over t ≥ 2 s. bench/any_arm.py runs
100 of them for 20 s, also with 0.5× parameters.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import replace

import numpy as np
import pytest
from arm_factory import FAMILIES, generate_arm, write_arm

from vtrack_ros.closed_loop import run
from vtrack_ros.core.description import load_description
from vtrack_ros.sim_config import SimSettings, load_config

# RMS [px] over t ≥ 2 s of 4 s, exact model, as measured (seed: family, RMS)
TRACKED = {2: 0.491, 3: 0.609, 5: 0.262, 6: 0.224}  # hobby5, ur, iiwa, franka


def test_the_same_seed_gives_the_same_arm_and_another_seed_another():
    assert generate_arm(4) == generate_arm(4)
    assert generate_arm(4).urdf != generate_arm(11).urdf  # the same pattern, redrawn


@pytest.mark.parametrize("seed", range(1, 8))
def test_generated_arm_is_what_the_generator_promises(tmp_path, seed):
    arm = generate_arm(seed)
    assert arm.family == FAMILIES[seed % len(FAMILIES)]
    robot = load_description(write_arm(seed, tmp_path))
    model = robot.robot_model()
    assert 3 <= model.n <= 7 and robot.joints == arm.joints
    for link in ET.fromstring(arm.urdf).iter("inertial"):
        moments = np.linalg.eigvalsh(_tensor(link.find("inertia").attrib))
        assert moments[0] > 0 and 2 * moments.max() <= moments.sum() + 1e-12  # a real body
    assert 0.1 <= arm.masses[-1] <= 0.3 and arm.masses[-1] <= arm.masses[0]
    T_c = robot.camera_pose()
    camera, axis, target = T_c[:3, 3], T_c[:3, 2], robot.target_center
    assert np.linalg.norm(target - camera - 0.45 * axis) < 1e-9  # the default target
    assert 0.0 <= -axis[2] <= np.sin(np.radians(50))  # level to 50° down
    assert target[2] > 0.1 and np.linalg.norm(target[:2]) > np.linalg.norm(camera[:2])  # out
    assert T_c[2, 1] < 0 and abs(T_c[2, 0]) < 1e-6  # image y down, image x level: upright


def _tensor(a: dict[str, str]) -> np.ndarray:
    """The (3, 3) inertia tensor of a URDF <inertia> element's attributes."""
    v = {k: float(x) for k, x in a.items()}
    return np.array([[v["ixx"], v["ixy"], v["ixz"]], [v["ixy"], v["iyy"], v["iyz"]],
                     [v["ixz"], v["iyz"], v["izz"]]])  # fmt: skip


@pytest.mark.parametrize("seed", sorted(TRACKED))
def test_generated_arm_tracks(tmp_path, seed):
    gains, sim = load_config(None)
    settings = replace(
        SimSettings(**sim), robot=str(write_arm(seed, tmp_path)), duration=4.0, settle=2.0
    )
    s = run(settings, gains).summary
    assert not s["diverged"]
    assert s["image_error_rms_px"] <= 2 * TRACKED[seed]


@pytest.mark.slow
def test_a_heavy_arm_with_a_light_wrist_learns_its_weight_from_half_the_parameters(tmp_path):
    # gen004, Puma pattern: 9.2 kg m² at the shoulder, 1.4e-4 at the wrist, every dynamic
    # parameter of the model × 0.5. Measured RMS over t ≥ 5 s of 10 s: 1.20 px (with K5⁻¹
    # normalised by the arm's mean inertia alone, ~29 px: the wrist's weight was learnt on
    # the shoulder's time scale)
    gains, sim = load_config(None)
    settings = replace(
        SimSettings(**sim), robot=str(write_arm(4, tmp_path)), duration=10.0, settle=5.0,
        param_scale=0.5,
    )  # fmt: skip
    s = run(settings, gains).summary
    assert not s["diverged"]
    assert s["image_error_rms_px"] <= 2.0
