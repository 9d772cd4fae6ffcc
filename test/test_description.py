"""Robot descriptions: URDF/URI resolution, checks, the shipped robots."""

from __future__ import annotations

import shutil
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yaml

from vtrack_ros.core.description import (
    DescriptionError,
    load_description,
    resolve_uri,
    shipped_robots,
)
from vtrack_ros.core.robot import RobotModel
from vtrack_ros.paths import config_path

ARM = config_path("arm3dof.urdf")
UR5_URI = "package://example-robot-data/robots/ur_description/urdf/ur5_robot.urdf"


def write_yaml(tmp_path: Path, data: dict, name: str = "robot.yaml") -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return path


def arm_yaml(**changes) -> dict:
    return {"urdf": str(ARM), "camera_link": "camera_optical_frame", "q0": [0.0, 0.1, 0.2]} | (
        changes
    )


# --------------------------------------------------------------------------- URI resolution
def make_package(root: Path, name: str = "my_pkg") -> Path:
    """A package directory ``root/name`` holding urdf/arm.urdf; returns that file."""
    urdf = root / name / "urdf" / "arm.urdf"
    urdf.parent.mkdir(parents=True)
    shutil.copy(ARM, urdf)
    return urdf


def test_package_uri_through_ament_prefix_path(tmp_path, monkeypatch):
    urdf = make_package(tmp_path / "install" / "share")
    monkeypatch.setenv("AMENT_PREFIX_PATH", f"/nonexistent:{tmp_path / 'install'}")
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    assert resolve_uri("package://my_pkg/urdf/arm.urdf") == urdf.resolve()


@pytest.mark.parametrize("entry", ["parent", "package"])
def test_package_uri_through_ros_package_path(tmp_path, monkeypatch, entry):
    urdf = make_package(tmp_path / "src")
    path = tmp_path / "src" if entry == "parent" else tmp_path / "src" / "my_pkg"
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(path))
    monkeypatch.delenv("AMENT_PREFIX_PATH", raising=False)
    assert resolve_uri("package://my_pkg/urdf/arm.urdf") == urdf.resolve()


def test_package_uri_of_the_installed_example_robot_data(monkeypatch):
    monkeypatch.delenv("AMENT_PREFIX_PATH", raising=False)
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    path = resolve_uri(UR5_URI)
    assert path is not None and path.name == "ur5_robot.urdf"
    assert path.parts[-5:-1] == ("example-robot-data", "robots", "ur_description", "urdf")


def test_package_uri_relative_to_the_referring_file(tmp_path, monkeypatch):
    """A package checked out beside its URDF: package://my_pkg/... from my_pkg/urdf/."""
    monkeypatch.delenv("AMENT_PREFIX_PATH", raising=False)
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    urdf = make_package(tmp_path)
    mesh = tmp_path / "my_pkg" / "meshes" / "link.stl"
    mesh.parent.mkdir()
    mesh.write_text("solid x\nendsolid x\n")
    assert resolve_uri("package://my_pkg/meshes/link.stl", urdf.parent) == mesh.resolve()
    assert resolve_uri("package://my_pkg/meshes/link.stl") is None


def test_file_absolute_and_relative_uris(tmp_path):
    urdf = make_package(tmp_path)
    assert resolve_uri(f"file://{urdf}") == urdf.resolve()
    assert resolve_uri(str(urdf)) == urdf.resolve()
    assert resolve_uri("urdf/arm.urdf", tmp_path / "my_pkg") == urdf.resolve()
    assert resolve_uri("package://no_such_pkg/x.urdf") is None
    assert resolve_uri(str(tmp_path / "missing.urdf")) is None


def test_yaml_urdf_relative_file_uri_and_package(tmp_path):
    make_package(tmp_path)
    relative = write_yaml(tmp_path, arm_yaml(urdf="my_pkg/urdf/arm.urdf"), "a.yaml")
    file_uri = write_yaml(tmp_path, arm_yaml(urdf=f"file://{ARM}"), "b.yaml")
    for path in (relative, file_uri):
        d = load_description(path)
        assert d.joints == ("joint1", "joint2", "joint3")
        assert d.name == path.stem
    assert load_description(write_yaml(tmp_path, arm_yaml(urdf=str(ARM)))).urdf_path == ARM


# ----------------------------------------------------------------------------------- errors
@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"joints": ["joint1", "elbow"]}, "joints: 'elbow' is not a movable joint"),
        ({"joints": ["joint1", "joint1"]}, "named twice"),
        ({"camera_link": "camera"}, "camera_link 'camera' is not a link"),
        ({"q0": [0.0, 0.1]}, "q0 needs 3 numbers"),
        ({"q0": [0.0, 2.0, 0.0]}, "q0: joint2 = 2 is outside its limits"),
        ({"q0": [0.0, float("nan"), 0.0]}, "q0 must be finite"),
        ({"hand_eye": [1, 0, 0, 0]}, "hand_eye needs 16 numbers"),
        ({"hand_eye": [2, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]}, "rotation"),
        ({"target_center": [-1.0, 0.0, 0.15]}, "behind the camera"),
        ({"target_center": [1.0, 0.0]}, "target_center needs 3"),
        ({"target_plane": [0, 2, 0, 0, 0, 1]}, "not a unit vector"),
        ({"urdf": "missing.urdf"}, "urdf 'missing.urdf' not found"),
        ({"urdf": "package://no_pkg/a.urdf"}, "not found (looked in"),
        ({"gains": 1}, "unknown key 'gains'"),
    ],
)
def test_errors_say_why_in_one_line(tmp_path, changes, message):
    with pytest.raises(DescriptionError) as err:
        load_description(write_yaml(tmp_path, arm_yaml(**changes)))
    text = str(err.value)
    assert message in text and "\n" not in text and str(tmp_path) in text


def test_unreadable_files(tmp_path):
    bad_urdf = tmp_path / "bad.urdf"
    bad_urdf.write_text("<robot name='x'><link name='a'>")
    with pytest.raises(DescriptionError, match="cannot read"):
        load_description(write_yaml(tmp_path, arm_yaml(urdf=str(bad_urdf))))
    bad_yaml = tmp_path / "bad.yaml"
    bad_yaml.write_text("urdf: [unclosed\n")
    with pytest.raises(DescriptionError, match="cannot read"):
        load_description(bad_yaml)
    missing_key = write_yaml(tmp_path, {"urdf": str(ARM), "q0": [0, 0, 0]})
    with pytest.raises(DescriptionError, match="missing key 'camera_link'"):
        load_description(missing_key)
    with pytest.raises(DescriptionError, match=r"unknown robot 'nao'.*arm3dof"):
        load_description("nao")
    with pytest.raises(DescriptionError, match="not found"):
        load_description(tmp_path / "none.yaml")


# --------------------------------------------------------------------------- shipped robots
def full_model(d, q0) -> tuple[pin.Model, pin.Data]:
    """pinocchio's own model of the whole URDF (locked joints at 0; a continuous joint as its
    (cos, sin)) with its frames placed at the controlled joints' q0."""
    model = pin.buildModelFromUrdf(str(d.urdf_path))
    q = pin.neutral(model)
    for name, value in zip(d.joints, q0, strict=True):
        joint = model.joints[model.getJointId(name)]
        q[joint.idx_q : joint.idx_q + joint.nq] = (
            [np.cos(value), np.sin(value)] if joint.nq == 2 else [value]
        )
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    return model, data


def independent_camera_pose(robot: str) -> tuple[np.ndarray, dict]:
    """Optical-frame pose at q0 from the YAML and the full URDF model (locked joints at 0)."""
    data = yaml.safe_load(config_path(f"robots/{robot}.yaml").read_text())
    model, frames = full_model(load_description(robot), data["q0"])
    T_e = frames.oMf[model.getFrameId(data["camera_link"], pin.BODY)].homogeneous
    hand_eye = np.array(data.get("hand_eye", np.eye(4).reshape(-1)), float).reshape(4, 4)
    return T_e @ hand_eye, data


def test_the_shipped_robots():
    assert set(shipped_robots()) == {"arm3dof", *EXAMPLE_ROBOT_DATA_ARMS}
    ur5, panda, arm = (load_description(r) for r in ("ur5", "panda", "arm3dof"))
    assert ur5.joints == (
        "shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint",
        "wrist_1_joint", "wrist_2_joint", "wrist_3_joint",
    )  # fmt: skip
    assert ur5.locked == {}
    assert panda.joints == tuple(f"panda_joint{i}" for i in range(1, 8))
    assert panda.locked == {"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0}
    assert panda.robot_model().n == 7 and ur5.robot_model().n == 6
    # links without inertia (world, tool0, ee_link) load, with zero mass in the model
    assert "world" in [f.name for f in ur5.robot_model().model.frames]
    np.testing.assert_allclose(arm.target_center, [0.72, 0.0, 0.15])
    np.testing.assert_allclose(arm.q0, [0.05, 0.0, 0.0])
    np.testing.assert_allclose(arm.hand_eye, np.eye(4))


EXAMPLE_ROBOT_DATA_ARMS = [  # the serial arms of example-robot-data, as config/robots/ has them
    "ur3", "ur5", "ur10", "panda", "kinova", "xarm7", "z1", "so100", "so101", "tiago_arm",
    "baxter_left", "baxter_right",
]  # fmt: skip


@pytest.mark.parametrize("robot", EXAMPLE_ROBOT_DATA_ARMS)
def test_camera_at_q0_looks_forward_at_the_target_centre(robot):
    """The camera at q0 (the full URDF model's, locked joints at 0) looks at the default
    target 0.45 m ahead, in front of the arm (farther from the base axis than the camera, no
    frame of the robot within 0.3 m of it: measured 0.33 m on Baxter, 0.39-0.53 m on the
    others), above the base plane (z = 0: a table, TIAGo's floor, Baxter's pedestal top), the
    image upright."""
    T_c, data = independent_camera_pose(robot)
    d = load_description(robot)
    assert "target_center" not in data  # the default: on the optical axis at 0.45 m
    p = np.linalg.solve(T_c, np.append(d.target_center, 1.0))[:3]
    np.testing.assert_allclose(p, [0.0, 0.0, 0.45], atol=1e-9)
    np.testing.assert_allclose(d.camera_pose(), T_c, atol=1e-9)
    # the default motion plane is the image plane: across the view
    np.testing.assert_allclose(d.target_plane, np.concatenate([T_c[:3, 0], T_c[:3, 1]]))
    # measured: 0.34 m (panda) to 0.45 m farther out
    assert np.linalg.norm(d.target_center[:2]) > np.linalg.norm(T_c[:2, 3]) + 0.3
    _, frames = full_model(d, d.q0)
    nearest = min(np.linalg.norm(f.translation - d.target_center) for f in frames.oMf)
    assert nearest > 0.3
    assert d.target_center[2] > 0.03  # measured: 0.042 m (Baxter's left arm) and up
    # upright image: the camera's y (image down) points down in the world
    assert T_c[2, 1] < -0.7  # measured: -0.76 (panda) to -1


@pytest.mark.parametrize("robot", ["arm3dof", *EXAMPLE_ROBOT_DATA_ARMS])
def test_start_pose_well_inside_the_limits_and_not_singular(robot):
    d = load_description(robot)
    m = d.robot_model()
    margin = np.minimum(d.q0 - m.model.lowerPositionLimit, m.model.upperPositionLimit - d.q0)
    assert margin.min() > 0.25  # measured: kinova 0.29, panda 0.77, arm3dof 1.6 rad
    _, J = m.kinematics(d.q0)
    # the camera frame's Jacobian (6, n) has full rank min(6, n)
    sigma = np.linalg.svd(J, compute_uv=False)[: min(6, m.n)]
    assert sigma.min() > 0.05  # measured: so100 0.064, so101 0.080, ur5 0.195, arm3dof 0.101


def test_so101_lists_its_joints_tip_first_and_they_are_read_root_to_tip():
    d = load_description("so101")
    chain = ("shoulder_pan", "shoulder_lift", "elbow_flex", "wrist_flex", "wrist_roll")
    in_file = [j.get("name") for j in ET.fromstring(d.urdf_xml).findall("joint")]
    assert [j for j in in_file if j in chain] == list(chain[::-1])
    assert d.joints == chain == tuple(d.robot_model().joint_names)
    assert d.locked == {"gripper": 0.0}


def test_a_joint_named_as_a_link_is_read():
    """SO-100's gripper joint and gripper link share a name: the link is the camera's frame,
    the joint is locked (pinocchio alone cannot lock it) or controlled under its own name."""
    d = load_description("so100")
    model = d.robot_model()
    assert model.model.frames[model.frame_id].type == pin.BODY
    assert d.locked == {"gripper": 0.0}
    every = RobotModel.from_urdf(d.urdf_path, "gripper")
    assert every.joint_names == [*d.joints, "gripper"]
    np.testing.assert_allclose(
        every.kinematics(np.append(d.q0, 0.0))[0], model.kinematics(d.q0)[0], atol=1e-12
    )


def test_the_old_arm_image_of_the_target_centre_near_the_principal_point():
    d = load_description("arm3dof")
    camera = d.camera()
    T_e, _ = d.robot_model().kinematics(d.q0)
    y, z = camera.project(T_e, d.target_center)
    assert z == pytest.approx(0.45, abs=0.01)
    # q0 turns joint 1 by 0.05 rad: 0.05 * fx = 109 px to the side, as the paper's start
    assert camera.in_image(y, margin=50)


def test_default_joints_are_the_chain_and_others_are_locked(tmp_path):
    """Panda with joint 7 left out: it is locked at 0, the chain model agrees with the URDF."""
    data = yaml.safe_load(config_path("robots/panda.yaml").read_text())
    urdf = str(load_description("panda").urdf_path)
    joints = [f"panda_joint{i}" for i in range(1, 7)]
    path = write_yaml(
        tmp_path, {**data, "urdf": urdf, "joints": joints, "q0": data["q0"][:6]}, "p6.yaml"
    )
    d = load_description(path)
    assert d.joints == tuple(joints)
    assert d.locked == {"panda_joint7": 0.0, "panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0}
    full = pin.buildModelFromUrdf(urdf)
    q = pin.neutral(full)
    q[:6] = data["q0"][:6]
    fd = full.createData()
    pin.framesForwardKinematics(full, fd, q)
    T_full = fd.oMf[full.getFrameId("panda_hand")].homogeneous
    T_e, _ = d.robot_model().kinematics(d.q0)
    np.testing.assert_allclose(T_e, T_full, atol=1e-12)


def test_locked_joint_whose_limits_exclude_zero_is_clipped(tmp_path):
    """Panda joint 4 has limits [-3.07, -0.07]: locked, it sits at -0.0698, not at 0."""
    data = yaml.safe_load(config_path("robots/panda.yaml").read_text())
    urdf = str(load_description("panda").urdf_path)
    joints = ["panda_joint1", "panda_joint2", "panda_joint3"]
    yaml_path = write_yaml(
        tmp_path, {"urdf": urdf, "joints": joints, "camera_link": "panda_hand", "q0": [0, 0, 0]}
    )
    d = load_description(yaml_path)
    assert d.locked["panda_joint4"] == pytest.approx(-0.0698)
    full = pin.buildModelFromUrdf(urdf)
    q = pin.neutral(full)
    q[3] = -0.0698
    fd = full.createData()
    pin.framesForwardKinematics(full, fd, q)
    T_e, _ = d.robot_model().kinematics(d.q0)
    np.testing.assert_allclose(T_e, fd.oMf[full.getFrameId("panda_hand")].homogeneous, atol=1e-12)
    assert data["camera_link"] == "panda_hand"


def test_limit_excess_names_the_joints_that_left_their_range():
    d = load_description("panda")
    q = np.tile(d.q0, (3, 1))
    assert d.limit_excess(q) == {}
    q[1, 3] = -3.0718 - 0.2  # joint 4 below its lower limit
    q[2, 5] = 3.7525 + 0.05  # joint 6 above its upper limit
    excess = d.limit_excess(q)
    assert excess.keys() == {"panda_joint4", "panda_joint6"}
    assert excess["panda_joint4"] == pytest.approx(0.2)
    assert excess["panda_joint6"] == pytest.approx(0.05)


# ---------------------------------------------------------------- URDFs as people have them
def edit_urdf(xml: str, *, tip_first: bool = False, add: str = "", **types: str) -> str:
    """arm3dof's URDF changed as published URDFs are: joints listed tip first (as SO-101's),
    joint types changed (``joint1="continuous"``: position limits dropped), elements added."""
    root = ET.fromstring(xml)
    joints = root.findall("joint")
    for joint in joints:
        if joint.get("name") in types:
            joint.set("type", types[joint.get("name")])
            if types[joint.get("name")] == "continuous":
                for key in ("lower", "upper"):
                    joint.find("limit").attrib.pop(key)
    if tip_first:
        for joint in joints:
            root.remove(joint)
        for joint in reversed(joints):
            root.append(joint)
    for element in ET.fromstring(f"<robot>{add}</robot>"):
        root.append(element)
    return ET.tostring(root, encoding="unicode")


def inertial(ixx: float, iyy: float, izz: float, ixy: float = 0.0, ixz: float = 0.0,
             iyz: float = 0.0, mass: float = 0.1) -> str:  # fmt: skip
    return (
        f'<inertial><mass value="{mass}"/><inertia ixx="{ixx}" iyy="{iyy}" izz="{izz}" '
        f'ixy="{ixy}" ixz="{ixz}" iyz="{iyz}"/></inertial>'
    )


def joint(name: str, kind: str, parent: str, child: str, extra: str = "") -> str:
    limit = '<limit lower="0" upper="0.04" effort="10" velocity="1"/>' if kind != "fixed" else ""
    return (
        f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
        f'<origin xyz="0 0.05 0" rpy="0 0 0"/><axis xyz="0 1 0"/>{limit}{extra}</joint>'
    )


# TIAGo's base_antenna_left_link: not positive definite (principal moments -3.5e-8, 3.4e-8,
# 9.1e-8 kg m²); Bullet zeroes it
BAD_INERTIA = inertial(2.371e-8, 2.833e-8, 3.849e-8, 6.119e-8, 1.179e-8, 7.74e-9, mass=1e-6)
STILL_LINK = f'<link name="antenna">{BAD_INERTIA}</link>' + joint(
    "antenna_joint", "fixed", "base_link", "antenna"
)
LOCKED_BRANCH = f'<link name="head">{BAD_INERTIA}</link>' + joint(
    "head_joint", "revolute", "base_link", "head"
)
MIMIC_FINGERS = (
    f'<link name="finger1">{inertial(1e-5, 1e-5, 1e-5)}</link>'
    f'<link name="finger2">{inertial(1e-5, 1e-5, 1e-5)}</link>'
    + joint("finger1_joint", "prismatic", "link3", "finger1")
    + joint("finger2_joint", "prismatic", "link3", "finger2", '<mimic joint="finger1_joint"/>')
)
CHAIN = ["joint1", "joint2", "joint3"]
# URDFs as published, each a variant of arm3dof's that the tools must accept alike:
# (edit_urdf arguments, joints of the YAML or None)
USABLE = {
    "tip first": ({"tip_first": True}, None),
    "tip first, joints given": ({"tip_first": True}, CHAIN),
    "continuous joints": ({"joint1": "continuous", "joint3": "continuous"}, None),
    "link fixed to the base": ({"add": STILL_LINK}, None),
    "locked branch": ({"add": LOCKED_BRANCH}, CHAIN),
    "mimic fingers locked": ({"add": MIMIC_FINGERS, "tip_first": True}, CHAIN),
}
# ... and those they must refuse alike, with what the one line names
REFUSED = {
    "joints out of order": ({"tip_first": True}, ["joint3", "joint1", "joint2"], "root to tip"),
    "mimic joint controlled": (
        {"add": MIMIC_FINGERS},
        [*CHAIN, "finger2_joint"],
        "'finger2_joint' mimics 'finger1_joint'",
    ),
    "floating joint controlled": ({"joint2": "floating"}, CHAIN, "joint 'joint2' (JointModelFr"),
}


def variant_yaml(tmp_path: Path, name: str, edits: dict, joints: list | None, **changes) -> Path:
    """A robot YAML of arm3dof's URDF changed by ``edits`` (written beside it)."""
    urdf = tmp_path / f"{name.replace(' ', '_').replace(',', '')}.urdf"
    urdf.write_text(edit_urdf(ARM.read_text(), **edits))
    return write_yaml(
        tmp_path, arm_yaml(urdf=str(urdf), joints=joints, **changes), f"{urdf.stem}.yaml"
    )


def test_joints_q0_and_model_follow_the_chain_whatever_the_file_order(tmp_path):
    """SO-101's URDF lists its joints tip first: joints, q0 and the model's vectors are root to
    tip all the same, and the camera pose at q0 is the file-ordered arm's."""
    reference = load_description(write_yaml(tmp_path, arm_yaml(), "reference.yaml"))
    for joints in (None, CHAIN):
        d = load_description(variant_yaml(tmp_path, "tip", {"tip_first": True}, joints))
        assert d.joints == tuple(CHAIN) == tuple(d.robot_model().joint_names)
        np.testing.assert_allclose(d.camera_pose(), reference.camera_pose(), atol=1e-12)


def test_errors_and_limit_excess_name_the_joint_of_the_number(tmp_path):
    """Tip first, joint3's limits [-2.4, 2.4], joint1's [-2.8, 2.8]: a number is blamed on its
    own joint."""
    edits = {"tip_first": True}
    with pytest.raises(DescriptionError, match=r"q0: joint3 = 2.5 is outside its limits \[-2.4"):
        load_description(variant_yaml(tmp_path, "tip", edits, CHAIN, q0=[0.0, 0.0, 2.5]))
    d = load_description(variant_yaml(tmp_path, "tip", edits, CHAIN))
    q = np.tile(d.q0, (2, 1))
    q[1, 0] = 2.9  # joint1, 0.1 rad beyond its upper limit
    assert d.limit_excess(q) == {"joint1": pytest.approx(0.1)}


def test_continuous_joints_are_angles_without_limits(tmp_path):
    """A continuous joint is one angle (nq = nv = 1) with no position limit: q0 = 4 rad loads,
    the model is arm3dof's (kinematics, mass matrix) at that angle."""
    path = variant_yaml(tmp_path, "cont", {"joint1": "continuous"}, None, q0=[4.0, 0.1, 0.2])
    d = load_description(path)
    model = d.robot_model()
    assert model.n == model.model.nq == 3
    assert model.model.lowerPositionLimit[0] == -np.inf
    assert d.limit_excess(np.array([[40.0, 0.1, 0.2]])) == {}
    revolute = RobotModel.from_urdf(ARM, "camera_optical_frame")
    q = np.array([4.0, 0.1, 0.2])
    np.testing.assert_allclose(model.kinematics(q)[0], revolute.kinematics(q)[0], atol=1e-12)
    np.testing.assert_allclose(model.mass_matrix(q), revolute.mass_matrix(q), atol=1e-12)
    assert model.effort_limit[0] == 1.0  # the continuous joint's <limit effort> is kept


@pytest.mark.parametrize("name", USABLE)
def test_published_urdf_variants_load(tmp_path, name):
    edits, joints = USABLE[name]
    d = load_description(variant_yaml(tmp_path, name, edits, joints))
    assert d.joints == tuple(CHAIN)


@pytest.mark.parametrize("name", REFUSED)
def test_unusable_urdf_variants_are_refused_in_one_line(tmp_path, name):
    edits, joints, named = REFUSED[name]
    path = variant_yaml(tmp_path, name, edits, joints, q0=[0.0] * len(joints))
    with pytest.raises(DescriptionError) as err:
        load_description(path)
    text = str(err.value)
    assert named in text and str(path) in text and "\n" not in text, text
