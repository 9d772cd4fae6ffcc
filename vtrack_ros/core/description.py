"""Robot descriptions: the one place that reads a robot's YAML file and finds its URDF.

A robot is a small YAML file (``config/robots/NAME.yaml``)::

    urdf: package://example-robot-data/robots/ur_description/urdf/ur5_robot.urdf
    joints: [...]          # optional: every non-fixed joint on the chain root -> camera_link
    camera_link: tool0     # the link the camera is mounted on
    hand_eye: [16 numbers] # optional, row-major: the optical frame in camera_link (identity)
    q0: [...]              # start pose, one angle per controlled joint, root to tip [rad]
    target_center: [x, y, z]         # optional: on the optical axis at nominal_depth at q0
    target_plane: [6 numbers]        # optional: the camera's x and y axes at q0

``urdf`` is an absolute path, a path relative to the YAML file, a ``file://`` URI or a
``package://PKG/...`` URI. One joint order holds for ``joints``, ``q0`` and every joint vector:
the chain's, root to tip (:func:`~vtrack_ros.core.robot.urdf_joints`), whatever the order of
the URDF file; ``joints`` must list them so. Joints of the URDF that are not controlled are
locked at 0 (clipped into their limits, as :meth:`RobotModel.from_urdf` does). The optical
frame follows the ROS convention (+z forward, +x right, +y down).

URIs (the URDF's own and its meshes') resolve as ROS users have them: ``package://PKG/rest``
through ``AMENT_PREFIX_PATH`` (``PREFIX/share/PKG``), ``ROS_PACKAGE_PATH`` (``DIR/PKG`` or
``DIR`` itself named PKG), the installed ``example-robot-data`` share directory (its cmeel
prefix, found through the installed distribution) and a directory named PKG above the URDF;
``file://`` URIs; plain paths relative to the URDF's directory.
"""

from __future__ import annotations

import importlib.metadata
import math
import os
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any
from urllib.parse import unquote, urlparse

import numpy as np
import yaml

from vtrack_ros.core.camera import PAPER_INTRINSICS, PAPER_RESOLUTION, Camera, hand_eye_pose
from vtrack_ros.core.robot import ModelError, RobotModel, urdf_joints
from vtrack_ros.core.trajectories import TrajectorySpec
from vtrack_ros.paths import share_dir

NOMINAL_DEPTH = 0.45  # m: default distance of the target along the optical axis at q0
KEYS = ("urdf", "joints", "camera_link", "hand_eye", "q0", "target_center", "target_plane")
MOVABLE = ("revolute", "continuous", "prismatic")


class DescriptionError(ModelError):
    """A robot description that cannot be used; the message says which key and why."""


# ----------------------------------------------------------------------------- URI resolution
def package_roots(package: str) -> list[Path]:
    """Candidate directories of ROS package ``package``, in search order (may not exist)."""
    roots = []
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if prefix:
            roots.append(Path(prefix) / "share" / package)
    for entry in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep):
        if entry:
            if Path(entry).name == package:
                roots.append(Path(entry))
            roots.append(Path(entry) / package)
    prefix = _cmeel_prefix()
    if prefix is not None:
        roots.append(prefix / "share" / package)
    return roots


def _cmeel_prefix() -> Path | None:
    """The cmeel prefix that holds ``share/example-robot-data`` (pip install), if installed."""
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        return None
    return Path(str(dist.locate_file("cmeel.prefix")))


def resolve_uri(uri: str, base_dir: Path | None = None) -> Path | None:
    """The file that ``uri`` (package://, file://, absolute or relative path) names, or None.

    A relative path is taken relative to ``base_dir`` (the referring file's directory); a
    ``package://PKG/rest`` that no search root holds is also looked for in a directory named
    PKG above ``base_dir`` (a package checked out next to its URDF).
    """
    if uri.startswith("package://"):
        package, _, rest = uri[len("package://") :].partition("/")
        roots = package_roots(package)
        if base_dir is not None:
            roots += [p for p in (base_dir, *base_dir.parents) if p.name == package]
        for root in roots:
            if (root / rest).is_file():
                return (root / rest).resolve()
        return None
    if uri.startswith("file://"):
        path = Path(unquote(urlparse(uri).path))
    else:
        path = Path(uri)
        if not path.is_absolute() and base_dir is not None:
            path = base_dir / path
    return path.resolve() if path.is_file() else None


# ------------------------------------------------------------------------------ the description
@dataclass(frozen=True)
class RobotDescription:
    """A robot as the controller, the plants and the bridge use it (shapes in brackets)."""

    name: str
    urdf_path: Path  # the resolved URDF file
    urdf_xml: str
    joints: tuple[str, ...]  # controlled joints, the chain's order root to tip (the model's)
    camera_link: str
    hand_eye: np.ndarray  # (4, 4) optical frame in camera_link
    q0: np.ndarray  # (n,) [rad] start pose of the controlled joints
    target_center: np.ndarray  # (3,) [m] base frame
    target_plane: np.ndarray  # (6,) two unit axes of the target's motion plane, base frame
    locked: dict[str, float] = field(default_factory=dict)  # other movable joints [rad]

    def robot_model(self) -> RobotModel:
        """The controlled joints' model, with the camera_link as the end-effector frame."""
        return RobotModel.from_urdf(self.urdf_xml, self.camera_link, list(self.joints))

    def camera(
        self,
        intrinsics: Sequence[float] = PAPER_INTRINSICS,
        resolution: Sequence[int] = PAPER_RESOLUTION,
    ) -> Camera:
        """A pinhole camera (fx, fy, cx, cy [px], width, height) mounted by ``hand_eye``."""
        return Camera.from_intrinsics(*intrinsics, *resolution, T_ec=self.hand_eye)

    def camera_pose(self, q: np.ndarray | None = None, model: RobotModel | None = None):
        """Optical-frame pose (4, 4) in the base frame, T_e(q)·hand_eye (default q = q0)."""
        model = model or self.robot_model()
        T_e, _ = model.kinematics(self.q0 if q is None else np.asarray(q, dtype=float))
        return T_e @ self.hand_eye

    def place(self, spec: TrajectorySpec) -> TrajectorySpec:
        """``spec`` (a target motion) moved to ``target_center`` in ``target_plane``."""
        plane = (tuple(self.target_plane[:3]), tuple(self.target_plane[3:]))
        return replace(spec, center=tuple(self.target_center), plane=plane)

    def limit_excess(self, q: np.ndarray) -> dict[str, float]:
        """How far [rad or m] positions q (N, n) (controlled joints) went beyond the URDF limits:
        the largest excess per joint that left its range (empty: none did)."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        model = self.robot_model().model
        lower, upper = model.lowerPositionLimit, model.upperPositionLimit
        excess = np.maximum(lower - q, q - upper).max(axis=0, initial=0.0)
        return {j: float(e) for j, e in zip(self.joints, excess, strict=True) if e > 0}

    @property
    def hand_eye_list(self) -> list[float]:
        """``hand_eye`` as 16 numbers row-major (the nodes' parameter)."""
        return [float(v) for v in self.hand_eye.reshape(-1)]


def robots_dir() -> Path:
    return share_dir() / "config" / "robots"


def shipped_robots() -> list[str]:
    """Names of the robots under config/robots/."""
    return sorted(p.stem for p in robots_dir().glob("*.yaml"))


def description_path(name_or_path: str | Path) -> Path:
    """The YAML file of a shipped robot's name, or the given file."""
    text = str(name_or_path)
    if text.endswith((".yaml", ".yml")) or os.sep in text:
        path = Path(text)
        if not path.is_file():
            raise DescriptionError(f"robot description {path} not found")
        return path
    path = robots_dir() / f"{text}.yaml"
    if not path.is_file():
        raise DescriptionError(
            f"unknown robot {text!r}: use one of {', '.join(shipped_robots())} or a FILE.yaml"
        )
    return path


def load_description(
    name_or_path: str | Path, nominal_depth: float = NOMINAL_DEPTH
) -> RobotDescription:
    """Read and check a robot description; raises DescriptionError with one line saying why."""
    path = description_path(name_or_path)
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise DescriptionError(f"{path}: cannot read: {_first_line(exc)}") from None
    if not isinstance(data, dict):
        raise DescriptionError(f"{path}: expected a mapping of {', '.join(KEYS)}")
    unknown = sorted(set(data) - set(KEYS))
    if unknown:
        raise DescriptionError(f"{path}: unknown key {unknown[0]!r}; keys: {', '.join(KEYS)}")
    try:
        return _build(path, data, nominal_depth)
    except DescriptionError as exc:
        raise DescriptionError(f"{path}: {exc}") from None
    except (ModelError, ValueError, TypeError) as exc:
        raise DescriptionError(f"{path}: {_first_line(exc)}") from None


def _first_line(exc: BaseException) -> str:
    return (str(exc).strip().splitlines() or [type(exc).__name__])[0]


def read_urdf(uri: str, base_dir: Path | None = None) -> tuple[Path, str, ET.Element]:
    """(path, XML text, parsed root) of the URDF that ``uri`` names (see :func:`resolve_uri`);
    raises DescriptionError with one line saying why it cannot be had."""
    urdf_path = resolve_uri(uri, base_dir)
    if urdf_path is None:
        raise DescriptionError(f"urdf {uri!r} not found{_searched(uri)}", key="urdf")
    try:
        xml = urdf_path.read_text()
        return urdf_path, xml, ET.fromstring(xml)
    except (OSError, ET.ParseError, UnicodeDecodeError) as exc:
        raise DescriptionError(
            f"urdf {urdf_path}: cannot read: {_first_line(exc)}", key="urdf"
        ) from None


def _build(path: Path, data: dict[str, Any], nominal_depth: float) -> RobotDescription:
    for key in ("urdf", "camera_link", "q0"):
        if key not in data:
            raise DescriptionError(f"missing key {key!r}")
    urdf_path, xml, root = read_urdf(str(data["urdf"]), path.parent)
    camera_link = str(data["camera_link"])
    links = [link.get("name") for link in root.findall("link")]
    if camera_link not in links:
        raise DescriptionError(
            f"camera_link {camera_link!r} is not a link of {urdf_path.name}; links: {links}"
        )
    if "joints" in data and data["joints"] is not None:
        joints = chain_order([str(j) for j in _list(data, "joints")], urdf_joints(xml))
    else:
        joints = chain_joints(root, camera_link)
        if not joints:
            raise DescriptionError(
                f"no movable joint between the root and {camera_link!r}", key="camera_link"
            )
    model = RobotModel.from_urdf(xml, camera_link, joints)
    joints = model.joint_names
    q0 = np.asarray(_list(data, "q0"), dtype=float)
    if q0.shape != (model.n,):
        raise DescriptionError(f"q0 needs {model.n} numbers (joints {joints}), got {q0.size}")
    if not np.all(np.isfinite(q0)):
        raise DescriptionError(f"q0 must be finite, got {q0.tolist()}")
    lower, upper = model.model.lowerPositionLimit, model.model.upperPositionLimit
    for j, qj, lo, hi in zip(joints, q0, lower, upper, strict=True):
        if not lo <= qj <= hi:
            raise DescriptionError(
                f"q0: {j} = {qj:g} is outside its limits [{lo:g}, {hi:g}]", key="q0"
            )
    hand_eye = np.eye(4)
    if data.get("hand_eye") is not None:
        values = np.asarray(_list(data, "hand_eye"), dtype=float)
        if values.size != 16:
            raise DescriptionError(f"hand_eye needs 16 numbers (row-major 4x4), got {values.size}")
        hand_eye = hand_eye_pose(values.reshape(4, 4))
    T_c, _ = model.kinematics(q0)
    T_c = T_c @ hand_eye
    if data.get("target_center") is not None:
        center = _vector(data, "target_center", 3)
        depth = float((np.linalg.inv(T_c) @ np.append(center, 1.0))[2])
        if depth <= 0:
            raise DescriptionError(f"target_center {center.tolist()} is behind the camera at q0")
    else:
        center = T_c[:3, 3] + nominal_depth * T_c[:3, 2]
    if data.get("target_plane") is not None:
        plane = _vector(data, "target_plane", 6)
        for axis in (plane[:3], plane[3:]):
            if abs(np.linalg.norm(axis) - 1.0) > 1e-6:
                raise DescriptionError(f"target_plane: axis {axis.tolist()} is not a unit vector")
    else:
        plane = np.concatenate([T_c[:3, 0], T_c[:3, 1]])
    locked = {j: float(v) for j, v in locked_positions(root, joints).items()}
    return RobotDescription(
        name=path.stem,
        urdf_path=urdf_path,
        urdf_xml=xml,
        joints=tuple(joints),
        camera_link=camera_link,
        hand_eye=hand_eye,
        q0=q0,
        target_center=center,
        target_plane=plane,
        locked=locked,
    )


def _searched(uri: str) -> str:
    if not uri.startswith("package://"):
        return ""
    package = uri[len("package://") :].partition("/")[0]
    return f" (looked in {', '.join(str(r) for r in package_roots(package)) or 'nothing'})"


def _list(data: dict[str, Any], key: str) -> list:
    value = data[key]
    if not isinstance(value, list):
        raise DescriptionError(f"{key} must be a list, got {value!r}")
    return value


def _vector(data: dict[str, Any], key: str, size: int) -> np.ndarray:
    values = np.asarray(_list(data, key), dtype=float)
    if values.shape != (size,) or not np.all(np.isfinite(values)):
        raise DescriptionError(f"{key} needs {size} finite numbers, got {data[key]!r}")
    return values


def chain_order(joints: list[str], movable: list[str]) -> list[str]:
    """``joints`` checked against the URDF's ``movable`` joints (:func:`urdf_joints`, root to
    tip): each a movable joint, named once, in that order (the order of q0 and of every joint
    vector); raises DescriptionError saying which joint and what to do."""
    for j in joints:
        if j not in movable:
            raise DescriptionError(
                f"joints: {j!r} is not a movable joint; joints: {movable}", key="joints"
            )
    if len(set(joints)) != len(joints):
        raise DescriptionError(f"joints: a joint is named twice in {joints}", key="joints")
    chain = [j for j in movable if j in joints]
    if joints != chain:
        raise DescriptionError(
            f"joints: list them in the chain's order, root to tip: {chain} (q0 and every joint "
            "vector follow that order)",
            key="joints",
        )
    return joints


def chain_joints(root: ET.Element, link: str) -> list[str]:
    """The movable joints on the URDF's chain from its root link to ``link``, root first."""
    parent_joint = {j.find("child").get("link"): j for j in root.findall("joint")}
    chain: list[str] = []
    seen = set()
    while link in parent_joint and link not in seen:
        seen.add(link)
        joint = parent_joint[link]
        if joint.get("type") in MOVABLE:
            chain.append(joint.get("name"))
        link = joint.find("parent").get("link")
    return chain[::-1]


def locked_positions(root: ET.Element, controlled: Sequence[str]) -> dict[str, float]:
    """Where the URDF's movable joints that are not controlled stay: 0 clipped to the limits."""
    out = {}
    for joint in root.findall("joint"):
        if joint.get("type") not in MOVABLE or joint.get("name") in controlled:
            continue
        limit = joint.find("limit")
        lo = float(limit.get("lower", -math.inf)) if limit is not None else -math.inf
        hi = float(limit.get("upper", math.inf)) if limit is not None else math.inf
        free = joint.get("type") == "continuous" or not lo <= hi
        out[joint.get("name")] = 0.0 if free else float(np.clip(0.0, lo, hi))
    return out
