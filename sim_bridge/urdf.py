"""A URDF as PyBullet can load it: meshes resolved, locked joints fixed, missing meshes replaced.

PyBullet knows neither ``package://`` URIs nor locked joints. :func:`bullet_urdf` returns the
URDF's XML with

- every mesh ``filename`` resolved to an absolute path (``package://``, ``file://`` and
  relative paths, as :func:`vtrack_ros.core.description.resolve_uri` finds them);
- a mesh that cannot be found or loaded (:func:`mesh_loads`: a format Bullet reads, STL, OBJ
  or COLLADA, with content; Bullet itself skips a broken mesh silently, or crashes on one as
  a collision shape) replaced by a primitive: a visual by its link's collision geometry
  when that is usable, else (and a collision mesh always) by the box of uniform density with
  the link's mass and inertia, at its centre of mass (a 2 cm cube for a link without inertia);
- each joint of ``locked`` turned into a fixed joint at that position (revolute: the child
  frame turned by the angle about the axis; prismatic: moved along it), so that Bullet does
  not simulate it at all;
- an inertia tensor that is not physically possible (a negative principal moment, or one
  larger than the sum of the other two: Bullet sets such a link's inertia to zero) replaced
  by the nearest valid one with the same principal axes: negative moments raised to 0, then
  the two smaller moments raised equally until the triangle inequality holds. For a link that
  only turns about the axis of the large moment (the paper's link 1) the dynamics do not
  change; a link that does not move at all (fixed to the root through fixed and locked
  joints: TIAGo's antennas) is repaired without a word, its inertia takes no part.

``continuous`` joints stay as they are: Bullet loads them as revolute joints without limits.

Links without ``<inertial>`` (``world``, ``tool0``) stay as they are: Bullet, like pinocchio,
gives them zero mass.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from functools import cache
from pathlib import Path

import numpy as np
import pinocchio as pin

from vtrack_ros.core.description import resolve_uri

MIN_BOX = 0.01  # m: smallest side of a substitute box
NO_INERTIA_BOX = 0.02  # m: side of the substitute of a link without inertia


def bullet_urdf(
    xml: str, base_dir: Path | None, locked: Mapping[str, float] | None = None
) -> tuple[str, list[str], dict[str, np.ndarray]]:
    """The XML for PyBullet, the URIs of the meshes replaced by primitives and the principal
    moments (3,) [kg m²] given to the moving links whose inertia was repaired.

    ``base_dir``: the URDF's directory (relative mesh paths); ``locked``: joint positions.
    """
    root = ET.fromstring(xml)
    replaced: list[str] = []
    for link in root.findall("link"):
        collision = _usable_collision(link, base_dir)
        for kind in ("visual", "collision"):
            for element in link.findall(kind):
                mesh = element.find("geometry/mesh")
                if mesh is None:
                    continue
                uri = mesh.get("filename", "")
                path = _loadable(uri, base_dir)
                if path is not None:
                    mesh.set("filename", str(path))
                    continue
                if uri not in replaced:
                    replaced.append(uri)
                if kind == "visual" and collision is not None:
                    _substitute(element, collision.find("geometry"), collision.find("origin"))
                else:
                    _substitute(element, *_inertia_box(link))
    for joint in root.findall("joint"):
        if locked and joint.get("name") in locked:
            _freeze(joint, locked[joint.get("name")])
    still = _still_links(root)
    repaired = {}
    for link in root.findall("link"):
        moments = _repair_inertia(link)
        if moments is not None and link.get("name") not in still:
            repaired[link.get("name")] = moments
    return ET.tostring(root, encoding="unicode"), replaced, repaired


def _still_links(root: ET.Element) -> set[str]:
    """Links joined to the root link by fixed joints only: they never move."""
    children: dict[str, list[tuple[str, str]]] = {}
    for joint in root.findall("joint"):
        parent, child = joint.find("parent").get("link"), joint.find("child").get("link")
        children.setdefault(parent, []).append((child, joint.get("type")))
    parents = {child for pairs in children.values() for child, _ in pairs}
    still = [link.get("name") for link in root.findall("link") if link.get("name") not in parents]
    for link in still:  # grows while it is walked
        still += [child for child, kind in children.get(link, []) if kind == "fixed"]
    return set(still)


def _repair_inertia(link: ET.Element) -> np.ndarray | None:
    """Make the link's inertia tensor physically possible (module docstring); the principal
    moments (3,) given, or None when it was possible already (or the link has no mass)."""
    tensor = link.find("inertial/inertia")
    mass = link.find("inertial/mass")
    if tensor is None or mass is None or float(mass.get("value", 0.0)) <= 0:
        return None
    given, axes = np.linalg.eigh(_tensor(tensor))
    moments = np.maximum(given, 0.0)
    for k in range(3):
        gap = moments[k] - (moments.sum() - moments[k])
        if gap > 0:
            moments[[i for i in range(3) if i != k]] += gap / 2.0
    if np.array_equal(moments, given):
        return None
    fixed = axes @ np.diag(moments) @ axes.T
    for (i, j), key in zip(
        ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)),
        ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"),
        strict=True,
    ):
        tensor.set(key, f"{fixed[i, j]:.17g}")
    return moments


@cache
def mesh_loads(path: Path) -> bool:
    """Whether ``path`` is a mesh Bullet can load: STL (binary of the right size, or ASCII
    with facets), OBJ with vertices, or COLLADA with a mesh."""
    try:
        data = path.read_bytes()
    except OSError:
        return False
    suffix = path.suffix.lower()
    if suffix == ".stl":
        if data[:5] == b"solid" and b"facet" in data:
            return True
        return len(data) >= 84 and len(data) == 84 + 50 * int.from_bytes(data[80:84], "little")
    if suffix == ".obj":
        return data.startswith(b"v ") or b"\nv " in data
    if suffix == ".dae":
        return b"<COLLADA" in data[:4096] and b"<mesh" in data
    return False


def _loadable(uri: str, base_dir: Path | None) -> Path | None:
    path = resolve_uri(uri, base_dir) if uri else None
    return path if path is not None and mesh_loads(path) else None


def _usable_collision(link: ET.Element, base_dir: Path | None) -> ET.Element | None:
    """The link's first collision element whose geometry PyBullet can use, resolved."""
    for element in link.findall("collision"):
        geometry = element.find("geometry")
        if geometry is None or len(geometry) == 0:
            continue
        mesh = geometry.find("mesh")
        if mesh is None:
            return element
        path = _loadable(mesh.get("filename", ""), base_dir)
        if path is not None:
            copy = ET.fromstring(ET.tostring(element))
            copy.find("geometry/mesh").set("filename", str(path))
            return copy
    return None


def _substitute(element: ET.Element, geometry: ET.Element, origin: ET.Element | None) -> None:
    """Give a visual/collision element another geometry and origin."""
    for child in list(element):
        if child.tag in ("geometry", "origin"):
            element.remove(child)
    if origin is not None:
        element.insert(0, ET.fromstring(ET.tostring(origin)))
    element.append(ET.fromstring(ET.tostring(geometry)))


def _inertia_box(link: ET.Element) -> tuple[ET.Element, ET.Element | None]:
    """The box (geometry, origin) of uniform density with the link's mass and inertia."""
    inertial = link.find("inertial")
    size = [NO_INERTIA_BOX] * 3
    origin = None
    if inertial is not None:
        mass_el = inertial.find("mass")
        mass = float(mass_el.get("value", 0.0)) if mass_el is not None else 0.0
        tensor = inertial.find("inertia")
        if mass > 0 and tensor is not None:
            moments = np.linalg.eigvalsh(_tensor(tensor))
            total = moments.sum()
            # a box a x b x c: I_a = m (b² + c²) / 12, so a² = 6 (I_b + I_c − I_a) / m
            size = [math.sqrt(max(6.0 * (total - 2.0 * i) / mass, MIN_BOX**2)) for i in moments]
        origin = inertial.find("origin")
    geometry = ET.Element("geometry")
    ET.SubElement(geometry, "box", size=" ".join(f"{s:.4g}" for s in size))
    return geometry, origin


def _tensor(tensor: ET.Element) -> np.ndarray:
    v = {k: float(tensor.get(k, 0.0)) for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
    return np.array(
        [
            [v["ixx"], v["ixy"], v["ixz"]],
            [v["ixy"], v["iyy"], v["iyz"]],
            [v["ixz"], v["iyz"], v["izz"]],
        ]
    )


def _freeze(joint: ET.Element, position: float) -> None:
    """Make a movable joint fixed at ``position`` [rad or m]: T_origin ← T_origin · motion."""
    origin = joint.find("origin")
    xyz = np.fromstring(origin.get("xyz", "0 0 0"), sep=" ") if origin is not None else np.zeros(3)
    rpy = np.fromstring(origin.get("rpy", "0 0 0"), sep=" ") if origin is not None else np.zeros(3)
    axis_el = joint.find("axis")
    axis = np.fromstring(axis_el.get("xyz", "1 0 0"), sep=" ") if axis_el is not None else None
    axis = np.array([1.0, 0.0, 0.0]) if axis is None else axis / np.linalg.norm(axis)
    T = pin.SE3(pin.rpy.rpyToMatrix(*rpy), xyz)
    if joint.get("type") == "prismatic":
        motion = pin.SE3(np.eye(3), position * axis)
    else:
        motion = pin.SE3(pin.exp3(position * axis), np.zeros(3))
    T = T * motion
    for child in list(joint):
        if child.tag not in ("parent", "child"):
            joint.remove(child)
    rpy = pin.rpy.matrixToRpy(T.rotation)
    ET.SubElement(
        joint,
        "origin",
        xyz=" ".join(f"{v:.17g}" for v in T.translation),
        rpy=" ".join(f"{v:.17g}" for v in rpy),
    )
    joint.set("type", "fixed")
