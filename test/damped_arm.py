"""A small generated arm with vendor-style viscous friction and a light wrist, as a URDF.

Three revolute joints: a vertical base joint, a shoulder pitch 0.1 m up, and a wrist that rolls
about the forearm's own axis carrying a thin rod and a camera. The roll wrist's inertia about its
axis is only ½ m r² (2e-5 kg m² for the defaults), so h·b/I at a 1 ms step is 100 for b = 2
N m s/rad: far beyond the explicit limit 2, as on the arms published with such damping.
"""

from __future__ import annotations

from pathlib import Path

JOINTS = ["base_yaw", "shoulder_pitch", "wrist_roll"]
CAMERA = "camera"


def _link(name: str, mass: float, com: tuple[float, float, float], moments: tuple) -> str:
    ixx, iyy, izz = moments
    x, y, z = com
    return (
        f'<link name="{name}"><inertial><origin xyz="{x} {y} {z}"/><mass value="{mass}"/>'
        f'<inertia ixx="{ixx}" ixy="0" ixz="0" iyy="{iyy}" iyz="0" izz="{izz}"/></inertial></link>'
    )


def _joint(name: str, parent: str, child: str, xyz: str, axis: str, damping: float) -> str:
    return (
        f'<joint name="{name}" type="revolute"><parent link="{parent}"/><child link="{child}"/>'
        f'<origin xyz="{xyz}"/><axis xyz="{axis}"/>'
        f'<limit lower="-2.5" upper="2.5" effort="5" velocity="4"/>'
        f'<dynamics damping="{damping}" friction="0"/></joint>'
    )


def damped_arm_urdf(
    damping: float | tuple[float, float, float],
    wrist_mass: float = 0.1,
    wrist_radius: float = 0.02,
    armature: tuple[float, float, float] = (0.0, 0.0, 0.0),
    camera_mass: float = 0.01,
) -> str:
    """The URDF text; ``damping`` [N m s/rad] per joint (or one for all), the wrist rod's mass
    [kg] and radius [m] (its axial inertia ½ m r²), ``armature`` [kg m²] per joint (as a
    ``<transmission>``: rotor inertia × 1²), the camera's mass [kg] (a 1 cm cube's inertia per
    kg: 1e-5 m²)."""
    b = damping if isinstance(damping, tuple) else (damping,) * 3
    L = 0.12  # wrist rod length [m]
    rod = (0.5 * wrist_mass * wrist_radius**2, wrist_mass * L**2 / 12, wrist_mass * L**2 / 12)
    parts = [
        _link("base", 1.0, (0, 0, 0.05), (2e-3, 2e-3, 2e-3)),
        _joint(JOINTS[0], "base", "turret", "0 0 0.1", "0 0 1", b[0]),
        _link("turret", 0.4, (0, 0, 0.03), (1e-3, 1e-3, 1e-3)),
        _joint(JOINTS[1], "turret", "upper_arm", "0 0 0.06", "0 1 0", b[1]),
        _link("upper_arm", 0.3, (0.1, 0, 0), (2e-4, 1e-3, 1e-3)),
        _joint(JOINTS[2], "upper_arm", "wrist", "0.2 0 0", "1 0 0", b[2]),
        _link("wrist", wrist_mass, (L / 2, 0, 0), rod),
        '<joint name="camera_joint" type="fixed"><parent link="wrist"/>'
        f'<child link="{CAMERA}"/><origin xyz="{L} 0 0" rpy="-1.5707963 0 -1.5707963"/></joint>',
        _link(CAMERA, camera_mass, (0, 0, 0), (1e-5 * camera_mass,) * 3),
    ]
    for name, a in zip(JOINTS, armature, strict=True):
        if a > 0:
            parts.append(
                f'<transmission name="{name}_trans"><joint name="{name}"/>'
                f'<actuator name="{name}_motor"><mechanicalReduction>1</mechanicalReduction>'
                f"<rotorInertia>{a}</rotorInertia></actuator></transmission>"
            )
    return '<?xml version="1.0"?><robot name="damped_arm">' + "".join(parts) + "</robot>"


def write_damped_arm(directory: Path, **options) -> Path:
    """:func:`damped_arm_urdf` written to ``directory``/damped_arm.urdf; its path."""
    path = Path(directory) / "damped_arm.urdf"
    path.write_text(damped_arm_urdf(**options))
    return path
