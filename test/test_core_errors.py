"""Bad models and bad gains raise errors that name the problem."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from vtrack_ros.core.baselines import LAWS, KinematicIBVS, NoAdaptation, NoObserver, make_controller
from vtrack_ros.core.camera import Camera
from vtrack_ros.core.controller import TrackingController
from vtrack_ros.core.gains import CONTROLLER_TYPES, ControllerOptions, GainError, Gains
from vtrack_ros.core.robot import ModelError, RobotModel
from vtrack_ros.paths import config_path

URDF = config_path("arm3dof.urdf")


def robot() -> RobotModel:
    return RobotModel.from_urdf(URDF, "camera_optical_frame")


def test_malformed_urdf_is_refused():
    with pytest.raises(ModelError, match="cannot parse URDF"):
        RobotModel.from_urdf("<robot name='x'><link name='a'><joint></robot>", "a")


def test_missing_urdf_file_is_named(tmp_path):
    with pytest.raises(ModelError, match="not found"):
        RobotModel.from_urdf(tmp_path / "nope.urdf", "tool0")


def test_missing_frame_is_named():
    with pytest.raises(ModelError, match="'camera_link_typo' is not in the URDF"):
        RobotModel.from_urdf(URDF, "camera_link_typo")


def test_unknown_joint_is_named():
    with pytest.raises(ModelError, match="'joint9' is not in the URDF"):
        RobotModel.from_urdf(URDF, "camera_optical_frame", joints=["joint1", "joint9"])


@pytest.mark.parametrize(
    ("gains", "message"),
    [
        (Gains(K1=(0.1, 0.2)), "K1: expected 1 or 3 values, got 2"),
        (Gains(lam=(1.0, 2.0, 3.0)), "lam: expected 1 or 2 values, got 3"),
        (Gains(lam=0.0), "lam: must be > 0"),
        (Gains(K1=-0.1), "K1: must be > 0"),
        (Gains(K2=-1e-8), "K2: must be ≥ 0"),
        (Gains(K4=(1.0, 0.0)), "K4: must be > 0"),
        (Gains(adapt_gain=float("nan")), "adapt_gain: must be finite"),
        (Gains(accel_weight=2.0), "accel_weight: must be in"),
    ],
)
def test_bad_gains_are_named(gains, message):
    with pytest.raises(GainError, match=message):
        TrackingController(robot(), Camera.paper(), gains)


def test_unknown_controller_type_is_named():
    with pytest.raises(GainError, match="controller_type 'pid'"):
        ControllerOptions("pid")


def test_wrong_length_phi0_is_named():
    # 13 per joint on the 3-DOF arm: 10 inertial, armature, viscous and Coulomb friction
    with pytest.raises(ValueError, match="phi0: expected 39 values, got 3"):
        TrackingController(robot(), Camera.paper(), Gains(), phi0=np.ones(3))


def test_bad_intrinsics_and_hand_eye_are_refused():
    with pytest.raises(ValueError, match="fx, fy > 0"):
        Camera.from_intrinsics(0.0, 100.0, 10.0, 10.0)
    with pytest.raises(ValueError, match="4x4 homogeneous"):
        Camera.paper(np.eye(3))
    bad = np.eye(4)
    bad[0, 0] = 2.0
    with pytest.raises(ValueError, match="not a rotation"):
        Camera.paper(bad)


def test_torque_stays_within_limits_and_finite():
    r = robot()
    ctrl = TrackingController(
        r, Camera.paper(), Gains(K1=50.0), ControllerOptions(torque_limit=r.effort_limit)
    )
    res = ctrl.step(
        np.zeros(3), np.array([5.0, -5.0, 5.0]), np.array([600.0, 10.0]), np.zeros(2), 0.01
    )
    assert np.all(np.abs(res.tau) <= r.effort_limit) and res.saturated


def test_each_controller_type_is_its_own_law_class():
    """make_controller(..., ControllerOptions(kind)) gives the class of that law; the
    ablations switch one part off, the paper's law runs both."""
    TC = TrackingController
    r = robot()
    made = {k: make_controller(r, Camera.paper(), Gains(), ControllerOptions(k))
            for k in CONTROLLER_TYPES}  # fmt: skip
    assert type(made["paper"]) is TC and made["paper"].adapts and made["paper"].observes
    assert type(made["no_adaptation"]) is NoAdaptation and not made["no_adaptation"].adapts
    assert type(made["no_observer"]) is NoObserver and not made["no_observer"].observes
    assert type(made["kinematic_ibvs"]) is KinematicIBVS
    assert type(make_controller(r, Camera.paper(), Gains())) is TC  # default: the paper's
    assert all(made[k].options.controller_type == k for k in CONTROLLER_TYPES)


def test_a_law_class_refuses_the_options_of_another_law():
    """A law class built directly with another law's controller_type would run the wrong law
    under that name: refused, naming the factory."""
    with pytest.raises(ValueError, match=r"'kinematic_ibvs' given to the 'paper' law.*make_con"):
        TrackingController(robot(), Camera.paper(), Gains(), ControllerOptions("kinematic_ibvs"))
    with pytest.raises(ValueError, match="'paper' given to the 'no_observer' law"):
        NoObserver(robot(), Camera.paper(), Gains(), ControllerOptions("paper"))
    assert NoAdaptation(robot(), Camera.paper(), Gains()).options.controller_type == (
        "no_adaptation"
    )


def test_the_laws_are_every_controller_type_and_the_core_does_not_import_them():
    """One law per controller_type; core.controller stands alone (no import circle with the
    baselines that subclass it)."""
    assert sorted(LAWS) == sorted(CONTROLLER_TYPES)
    code = (
        "import sys, vtrack_ros.core.controller\nprint('vtrack_ros.core.baselines' in sys.modules)"
    )
    root = Path(__file__).resolve().parent.parent
    out = subprocess.run([sys.executable, "-c", code], cwd=root, capture_output=True, text=True)
    assert out.stdout.strip() == "False"
