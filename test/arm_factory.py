"""Plausible serial arms for the tests, generated from a seed.

:func:`generate_arm` gives a URDF (XML text) and a robot description (the keys of
``config/robots/*.yaml``); :func:`write_arm` writes both so ``vtrack simulate --robot
PATH.yaml`` loads the arm. The same seed gives the same arm (numpy ``Generator``).

An arm is one of the axis patterns real arms have, built in its "candle" pose (q = 0: links
stacked along the base's +z, every link frame aligned with the base):

- ``hobby3`` / ``hobby4`` / ``hobby5``: pan, then 2-3 pitch joints (a desk arm), ``hobby5``
  with a wrist roll about the tool axis (SO-101-like); reach 0.3-0.55 m.
- ``ur``: pan, three parallel pitch joints, a wrist yaw and a wrist pitch with the sideways
  wrist offsets of a UR (the tool axis points sideways at q = 0).
- ``puma``: pan, two pitch joints, a spherical wrist roll-pitch-roll.
- ``iiwa``: seven joints alternating roll and pitch along one line (KUKA iiwa).
- ``franka``: iiwa's pattern with the elbow offsets and the downward flange of a Panda.

Industrial patterns reach 0.5-1.3 m. Link masses fall geometrically from the first link to
0.1-0.3 kg at the wrist; each link is a solid cylinder along its segment (a short segment: a
motor housing along the joint axis), so its inertia is physically valid by construction.
Vendor-style extras, each on some arms only: viscous damping 0-10 N m s/rad
(``<dynamics damping>``), Coulomb friction (``<dynamics friction>``), armature through a
``<transmission>`` (rotorInertia J_r, mechanicalReduction N: J_r N²). Effort limits are a
multiple of each joint's worst static gravity load (never below a wrist motor's), velocity
limits those of such drives.

The start pose q0 is the best of a seeded sample of poses by where the camera looks: the
camera sits at the tool tip looking along the tool axis, and at q0 it looks outward from the
base, level to 50° down, from above the floor, with the default target (0.45 m along the
optical axis) above the floor, clear of every link, at joint-limit margins ≥ 0.2 rad and
away from singular poses of the image Jacobian. ``hand_eye`` turns the optical frame about
the tool axis so the image is upright at q0 (image x horizontal, image y down).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

FAMILIES = ("hobby3", "hobby4", "hobby5", "ur", "puma", "iiwa", "franka")
G = 9.81  # m/s²
DEPTH = 0.45  # m, the description's default target distance along the optical axis
E = np.eye(3)
X, Y, Z = E


@dataclass(frozen=True)
class GeneratedArm:
    """One generated arm: its URDF, its description and what it was built from."""

    seed: int
    family: str
    name: str
    urdf: str  # URDF XML
    description: dict[str, Any]  # urdf (file name), camera_link, q0, optional joints/hand_eye
    joints: tuple[str, ...]  # controlled joints, root to tip
    masses: tuple[float, ...]  # [kg] of the moving links, root to tip


# --------------------------------------------------------------------------- the axis patterns
def _pattern(family: str, rng: np.random.Generator) -> tuple[list, np.ndarray, np.ndarray]:
    """(joints [(axis, origin offset in the parent frame [m])], tip offset, tool axis) at
    q = 0, lengths drawn around the proportions of the family's real arms."""

    def j(base: float) -> float:
        return base * rng.uniform(0.8, 1.25)

    if family.startswith("hobby"):
        s = rng.uniform(0.3, 0.55) / 0.42  # reach of the 0.42 m nominal
        joints = [(Z, j(0.05) * s * Z), (Y, j(0.04) * s * Z), (Y, j(0.15) * s * Z)]
        if family != "hobby3":
            joints.append((Y, j(0.14) * s * Z))
        if family == "hobby5":
            joints.append((Z, j(0.05) * s * Z))
        return joints, j(0.05) * s * Z, Z
    s = rng.uniform(0.5, 1.3) / 0.85
    if family == "ur":
        joints = [
            (Z, j(0.09) * s * Z),
            (Y, j(0.13) * s * Y),
            (Y, j(0.42) * s * Z - j(0.12) * s * Y),
            (Y, j(0.39) * s * Z),
            (Z, j(0.11) * s * Y),
            (Y, j(0.09) * s * Z),
        ]
        return joints, j(0.08) * s * Y, Y
    if family == "puma":
        joints = [
            (Z, j(0.3) * s * Z),
            (Y, j(0.15) * s * Y),
            (Y, j(0.43) * s * Z - j(0.1) * s * Y),
            (Z, j(0.15) * s * Z),
            (Y, j(0.28) * s * Z),
            (Z, j(0.06) * s * Z),
        ]
        return joints, j(0.05) * s * Z, Z
    if family == "iiwa":
        lengths = (0.16, 0.2, 0.2, 0.22, 0.18, 0.22, 0.08)
        axes = (Z, Y, Z, Y, Z, Y, Z)
        return [(a, j(d) * s * Z) for a, d in zip(axes, lengths, strict=True)], j(0.05) * s * Z, Z
    if family == "franka":
        a = j(0.08) * s
        joints = [
            (Z, j(0.33) * s * Z),
            (Y, 0.0 * Z),
            (Z, j(0.32) * s * Z),
            (Y, a * X),
            (Z, -a * X + j(0.38) * s * Z),
            (Y, 0.0 * Z),
            (Z, j(0.09) * s * X),
        ]
        return joints, -j(0.1) * s * Z, -Z
    raise ValueError(f"unknown family {family!r}; families: {FAMILIES}")


# ------------------------------------------------------------------------------ kinematics
def _rot(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation (3, 3) by ``angle`` about the unit ``axis`` (Rodrigues)."""
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * k @ k


def _frames(joints: list, q: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """(R, p) of each moving link's frame in the base frame at q (rpy-free origins)."""
    R, p, out = np.eye(3), np.zeros(3), []
    for (axis, offset), qi in zip(joints, q, strict=True):
        p = p + R @ offset
        R = R @ _rot(axis, qi)
        out.append((R, p))
    return out


def _camera(joints: list, tip: np.ndarray, tool: np.ndarray, mount: np.ndarray, q: np.ndarray):
    """Camera position (3,) and optical axis (3,) in the base frame, and the link frames."""
    frames = _frames(joints, q)
    R, p = frames[-1]
    return p + R @ (tip + mount), R @ tool, frames


def _segment_distance(x: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    t = np.clip((x - a) @ ab / max(ab @ ab, 1e-12), 0.0, 1.0)
    return float(np.linalg.norm(x - a - t * ab))


def _image_jacobian(joints, tip, tool, mount, q, target) -> np.ndarray:
    """(2, n) normalised image-point velocity of the fixed ``target`` per joint rate
    (finite differences of the camera pose; the image axes are irrelevant to its σ)."""

    def project(qq: np.ndarray) -> np.ndarray:
        c, d, _ = _camera(joints, tip, tool, mount, qq)
        u = np.cross(d, Z) if abs(d[2]) < 0.99 else X
        u = u / np.linalg.norm(u)
        v = np.cross(d, u)
        r = target - c
        return np.array([r @ u, r @ v]) / (r @ d)

    h, y0 = 1e-6, project(q)
    return np.column_stack([(project(q + h * e) - y0) / h for e in np.eye(len(q))])


def _pose_score(joints, tip, tool, mount, q, lower, upper, best: float) -> float | None:
    """How well the camera at q sees the space in front of the arm (higher is better), or
    None when it does not (inside the arm, below the floor, looking back or up, singular) or
    cannot beat ``best``."""
    margin = min(np.min(q - lower), np.min(upper - q))
    if margin < 0.2:
        return None
    c, d, frames = _camera(joints, tip, tool, mount, q)
    target = c + DEPTH * d
    down = -d[2]  # sine of the angle below the horizon
    radial = c[:2] / max(np.linalg.norm(c[:2]), 1e-9)
    if not 0.0 <= down <= math.sin(math.radians(50)) or d[:2] @ radial < 0.5 * math.hypot(*d[:2]):
        return None
    if c[2] < 0.1 or target[2] < 0.1 or np.linalg.norm(target[:2]) < np.linalg.norm(c[:2]) + 0.2:
        return None
    points = [np.zeros(3)] + [p for _, p in frames]
    clear = min(
        _segment_distance(x, a, b)
        for x in (target, c + 0.5 * DEPTH * d)
        for a, b in itertools.pairwise(points)
    )
    score = min(margin, 1.0) + min(clear, 0.3) - abs(down - 0.4)
    if clear < 0.1 or score + 1.0 <= best:  # σ ratio ≤ 1 cannot make up for it
        return None
    sigma = np.linalg.svd(_image_jacobian(joints, tip, tool, mount, q, target), compute_uv=False)
    if sigma[-1] < 0.25 * sigma[0] or sigma[-1] < 0.2:  # [1/rad] of the normalised image
        return None
    return score + sigma[-1] / sigma[0]


# ------------------------------------------------------------------------------ the URDF
def _cylinder_inertia(m: float, r: float, length: float, u: np.ndarray) -> np.ndarray:
    """(3, 3) inertia about the centre of a solid cylinder of axis u."""
    axial, perp = m * r * r / 2, m * (3 * r * r + length * length) / 12
    uu = np.outer(u, u)
    return perp * (np.eye(3) - uu) + axial * uu


def _rpy_z_to(u: np.ndarray) -> tuple[float, float, float]:
    """Roll-pitch-yaw of a rotation that takes +z to the unit vector u."""
    return 0.0, math.acos(np.clip(u[2], -1.0, 1.0)), math.atan2(u[1], u[0])


def _xyz(v) -> str:
    return " ".join(f"{float(x):.6g}" for x in v)


def _link_xml(name: str, m: float, com: np.ndarray, inertia: np.ndarray, r: float, length: float,
              u: np.ndarray) -> str:  # fmt: skip
    I = inertia  # noqa: E741
    return (
        f'  <link name="{name}">\n    <inertial>\n      <origin xyz="{_xyz(com)}"/>\n'
        f'      <mass value="{m:.6g}"/>\n'
        f'      <inertia ixx="{I[0, 0]:.6g}" ixy="{I[0, 1]:.6g}" ixz="{I[0, 2]:.6g}" '
        f'iyy="{I[1, 1]:.6g}" iyz="{I[1, 2]:.6g}" izz="{I[2, 2]:.6g}"/>\n    </inertial>\n'
        f'    <visual>\n      <origin xyz="{_xyz(com)}" rpy="{_xyz(_rpy_z_to(u))}"/>\n'
        f'      <geometry><cylinder radius="{r:.6g}" length="{length:.6g}"/></geometry>\n'
        "    </visual>\n  </link>\n"
    )


def generate_arm(seed: int) -> GeneratedArm:
    """The arm of ``seed``: a URDF and a description whose q0 looks at the space in front."""
    rng = np.random.default_rng([seed, 22])
    family = FAMILIES[seed % len(FAMILIES)]  # every pattern as often in a run of seeds
    for _ in range(50):  # redraw the arm until some pose of it sees the space in front
        arm = _draw(seed, family, rng)
        if arm is not None:
            return arm
    raise RuntimeError(f"seed {seed}: no {family} arm with a usable start pose")  # pragma: no cover


def _draw(seed: int, family: str, rng: np.random.Generator) -> GeneratedArm | None:
    joints, tip, tool = _pattern(family, rng)
    n = len(joints)
    hobby = family.startswith("hobby")
    # limits: pan and roll joints nearly a full turn each way, pitch joints less
    half = np.array(
        [rng.uniform(2.6, 3.1) if np.allclose(a, Z) else rng.uniform(1.8, 2.6) for a, _ in joints]
    )
    lower, upper = -half, half.copy()
    mount = rng.uniform(0.005, 0.03) * tool  # lens a little out of the tool tip
    # the start pose: the best of a seeded sample (pan near the base's +x)
    best, q0 = -math.inf, None
    for _ in range(400):
        q = rng.uniform(lower + 0.2, upper - 0.2)
        score = _pose_score(joints, tip, tool, mount, q, lower, upper, best)
        if score is not None:
            best, q0 = score, q
    if q0 is None:
        return None
    # pan so that the camera looks near the base's +x (the pan turns the whole arm about z)
    _, d, _ = _camera(joints, tip, tool, mount, q0)
    q0[0] = np.clip(
        q0[0] - math.atan2(d[1], d[0]) + rng.uniform(-0.3, 0.3), 0.2 - half[0], half[0] - 0.2
    )
    q0 = np.round(q0, 4)
    # masses falling geometrically to the wrist, cylinders along the segments
    m_tip = rng.uniform(0.1, 0.3)
    reach = sum(np.linalg.norm(o) for _, o in joints) + np.linalg.norm(tip)
    m_first = max(m_tip, rng.uniform(0.3, 0.7) if hobby else rng.uniform(6.0, 14.0) * reach**2)
    masses = m_first * (m_tip / m_first) ** (np.arange(n) / max(n - 1, 1))
    masses *= rng.uniform(0.9, 1.1, n)
    masses[-1] = m_tip
    r0 = rng.uniform(0.02, 0.03) if hobby else rng.uniform(0.045, 0.07) * reach**0.5
    radii = r0 * np.linspace(1.0, 0.6, n)
    segments = [o for _, o in joints[1:]] + [tip + mount]
    name = f"gen{seed:03d}"
    parts = [f'<?xml version="1.0"?>\n<robot name="{name}">\n']
    parts.append(
        '  <link name="base_link">\n    <inertial>\n      <origin xyz="0 0 0.02"/>\n'
        '      <mass value="2"/>\n      <inertia ixx="0.004" ixy="0" ixz="0" iyy="0.004" '
        'iyz="0" izz="0.006"/>\n    </inertial>\n  </link>\n'
    )
    coms, links = [], []
    for i, ((axis, _), seg) in enumerate(zip(joints, segments, strict=True)):
        length = float(np.linalg.norm(seg))
        if length < 2 * radii[i]:  # a motor housing along the joint axis
            u, length, com = axis, 2 * radii[i], np.zeros(3)
        else:
            u, com = seg / length, seg / 2
        inertia = _cylinder_inertia(masses[i], radii[i], length, u)
        links.append(_link_xml(f"link{i + 1}", masses[i], com, inertia, radii[i], length, u))
        coms.append(com)
    # effort: a multiple of the worst static gravity load (every outer COM at its full
    # distance along the chain), never below a wrist drive's
    dist = np.cumsum([np.linalg.norm(o) for _, o in joints] + [0.0])
    effort = np.empty(n)
    for i in range(n):
        lever = [dist[k] + np.linalg.norm(coms[k]) - dist[i] for k in range(i, n)]
        effort[i] = rng.uniform(1.5, 3.0) * G * float(np.dot(masses[i:], lever))
    effort = np.maximum(effort, rng.uniform(0.5, 2.5) if hobby else rng.uniform(8.0, 30.0))
    velocity = rng.uniform(4.0, 8.0, n) if hobby else np.linspace(2.0, 3.2, n) * rng.uniform(1, 1.3)
    damping_kind = rng.choice(["none", "same", "falling"], p=[0.25, 0.35, 0.4])
    if damping_kind == "none":
        damping = np.zeros(n)
    elif damping_kind == "same":  # one value on every joint, as many vendor files have
        damping = np.full(n, rng.uniform(0.05, 2.0))
    else:  # scaled with the drive's size
        damping = (rng.uniform(0.1, 1.5) if hobby else rng.uniform(1.0, 10.0)) * effort / effort[0]
    friction = np.zeros(n)
    if rng.random() < 0.4:
        friction = rng.uniform(0.01, 0.05) * effort
    rotor = np.zeros(n)
    reduction = np.ones(n)
    if rng.random() < 0.5:
        with_motor = rng.random(n) < 0.7
        reduction = rng.uniform(150, 350, n) if hobby else rng.uniform(50, 160, n)
        rotor = (rng.uniform(1e-7, 5e-7, n) if hobby else rng.uniform(2e-6, 1e-4, n)) * with_motor
    names = [f"joint{i + 1}" for i in range(n)]
    for i, (axis, offset) in enumerate(joints):
        parent = "base_link" if i == 0 else f"link{i}"
        parts.append(links[i - 1] if i else "")
        parts.append(
            f'  <joint name="{names[i]}" type="revolute">\n    <parent link="{parent}"/>\n'
            f'    <child link="link{i + 1}"/>\n    <origin xyz="{_xyz(offset)}" rpy="0 0 0"/>\n'
            f'    <axis xyz="{_xyz(axis)}"/>\n'
            f'    <limit lower="{lower[i]:.4f}" upper="{upper[i]:.4f}" effort="{effort[i]:.4g}" '
            f'velocity="{velocity[i]:.3g}"/>\n'
            f'    <dynamics damping="{damping[i]:.4g}" friction="{friction[i]:.4g}"/>\n'
            "  </joint>\n"
        )
    parts.append(links[-1])
    tool_link = rng.random() < 0.5  # a fixed flange link, as most vendor files have
    if tool_link:
        parts.append(
            f'  <joint name="flange" type="fixed">\n    <parent link="link{n}"/>\n'
            f'    <child link="tool0"/>\n    <origin xyz="{_xyz(tip)}" rpy="0 0 0"/>\n'
            '  </joint>\n  <link name="tool0"/>\n'
        )
    for i in np.flatnonzero(rotor):
        parts.append(
            f'  <transmission name="trans{i + 1}">\n'
            "    <type>transmission_interface/SimpleTransmission</type>\n"
            f'    <joint name="{names[i]}"><hardwareInterface>EffortJointInterface'
            "</hardwareInterface></joint>\n"
            f'    <actuator name="motor{i + 1}">\n'
            f"      <mechanicalReduction>{reduction[i]:.4g}</mechanicalReduction>\n"
            f"      <rotorInertia>{rotor[i]:.4g}</rotorInertia>\n    </actuator>\n"
            "  </transmission>\n"
        )
    parts.append("</robot>\n")
    # the optical frame: at the lens, +z along the tool axis, image x horizontal, y down
    c, d, frames = _camera(joints, tip, tool, mount, q0)
    R_n, p_n = frames[-1]
    x_opt = np.cross(d, Z)
    x_opt /= np.linalg.norm(x_opt)
    R_opt = np.column_stack([x_opt, np.cross(d, x_opt), d])
    origin = p_n + (R_n @ tip if tool_link else 0.0)
    T = np.eye(4)
    T[:3, :3] = R_n.T @ R_opt
    T[:3, 3] = R_n.T @ (c - origin)
    description: dict[str, Any] = {
        "urdf": f"{name}.urdf",
        "camera_link": "tool0" if tool_link else f"link{n}",
        "hand_eye": [round(float(v), 9) + 0.0 for v in T.reshape(-1)],
        "q0": [float(v) for v in q0],
    }
    if rng.random() < 0.5:
        description = {"urdf": description["urdf"], "joints": names, **description}
    return GeneratedArm(
        seed=seed, family=family, name=name, urdf="".join(parts), description=description,
        joints=tuple(names), masses=tuple(float(m) for m in masses),
    )  # fmt: skip


def write_arm(seed: int, directory: str | Path) -> Path:
    """Write the arm of ``seed`` as ``directory/genNNN.urdf`` and ``.yaml``; the YAML's path."""
    arm = generate_arm(seed)
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    (directory / f"{arm.name}.urdf").write_text(arm.urdf)
    path = directory / f"{arm.name}.yaml"
    header = f"# generated arm, seed {seed}: {arm.family}, {len(arm.joints)} revolute joints\n"
    path.write_text(header + yaml.safe_dump(arm.description, sort_keys=False))
    return path
