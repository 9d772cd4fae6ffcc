"""Robot model from a URDF (pinocchio): kinematics, dynamics, parameters φ, regressor F (9)-(11).

Joint vectors are in the model's joint order (``RobotModel.joint_names``); nodes map by name.
The dynamic parameters φ are, in this order:
  10 per body (pinocchio's ``Inertia.toDynamicParameters``: m, m·c (3), inertia about the body
  origin Ixx Ixy Iyy Ixz Iyz Izz), then the motor armature (reflected rotor inertia) per joint,
  then the viscous friction per joint. Armature comes from a URDF ``<transmission>`` whose
  actuator gives ``mechanicalReduction`` N and ``rotorInertia`` J_r (armature = J_r N²), or
  from ``armature=``; friction from ``<dynamics damping>``.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

INERTIA_NAMES = ("m", "mcx", "mcy", "mcz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")


class ModelError(ValueError):
    """A URDF or model option that cannot be used; the message names the problem."""


def _urdf_text(urdf: str | Path) -> str:
    text = str(urdf)
    if text.lstrip().startswith("<"):
        return text
    path = Path(text)
    if not path.is_file():
        raise ModelError(f"URDF file {path} not found")
    return path.read_text()


def _transmission_armature(xml: str, joint_names: list[str]) -> np.ndarray:
    """Armature J_r N² per joint from ``<transmission>`` elements (0 where none is given)."""
    armature = np.zeros(len(joint_names))
    root = ET.fromstring(xml)
    for trans in root.iter("transmission"):
        joint = trans.find("joint")
        actuator = trans.find("actuator")
        if joint is None or actuator is None or joint.get("name") not in joint_names:
            continue
        ratio = actuator.findtext("mechanicalReduction")
        rotor = actuator.findtext("rotorInertia")
        if rotor is not None:
            armature[joint_names.index(joint.get("name"))] = float(rotor) * float(ratio or 1.0) ** 2
    return armature


@dataclass
class RobotModel:
    """A pinocchio model with the frame the camera is mounted on.

    ``model.armature`` holds the motor armature, ``friction`` (n,) the viscous friction.
    """

    model: pin.Model
    frame: str
    friction: np.ndarray

    def __post_init__(self) -> None:
        if not self.model.existFrame(self.frame):
            frames = [f.name for f in self.model.frames]
            raise ModelError(f"frame {self.frame!r} is not in the URDF; frames: {frames}")
        self.frame_id = self.model.getFrameId(self.frame)
        self.data = self.model.createData()
        self.n = self.model.nv
        if self.model.nq != self.model.nv:
            raise ModelError("only revolute and prismatic joints are supported")

    @classmethod
    def from_urdf(
        cls,
        urdf: str | Path,
        frame: str,
        joints: list[str] | None = None,
        armature: np.ndarray | None = None,
        friction: np.ndarray | None = None,
    ) -> RobotModel:
        """Build from a URDF path or XML string; ``joints`` (a subset) locks the others at 0."""
        xml = _urdf_text(urdf)
        try:
            model = pin.buildModelFromXML(xml)
        except (RuntimeError, ValueError) as exc:
            raise ModelError(f"cannot parse URDF: {exc}") from None
        if joints is not None:
            names = list(model.names)[1:]
            unknown = [j for j in joints if j not in names]
            if unknown:
                raise ModelError(f"joint {unknown[0]!r} is not in the URDF; joints: {names}")
            lock = [model.getJointId(j) for j in names if j not in joints]
            if lock:
                model = pin.buildReducedModel(model, lock, pin.neutral(model))
        names = list(model.names)[1:]
        model.armature = (
            _transmission_armature(xml, names) if armature is None else np.asarray(armature, float)
        )
        fric = model.damping.copy() if friction is None else np.asarray(friction, dtype=float)
        return cls(model, frame, fric)

    @property
    def joint_names(self) -> list[str]:
        return list(self.model.names)[1:]

    @property
    def effort_limit(self) -> np.ndarray:
        """(n,) [N m] from the URDF (inf where it gives none)."""
        lim = np.array(self.model.effortLimit, dtype=float)
        return np.where(lim > 0, lim, np.inf)

    @property
    def n_phi(self) -> int:
        return 10 * self.n + 2 * self.n

    @property
    def phi_names(self) -> list[str]:
        names = [f"{j}.{p}" for j in self.joint_names for p in INERTIA_NAMES]
        names += [f"{j}.armature" for j in self.joint_names]
        names += [f"{j}.friction" for j in self.joint_names]
        return names

    @property
    def phi(self) -> np.ndarray:
        """The URDF's dynamic parameters φ (n_phi,)."""
        inertias = [self.model.inertias[i].toDynamicParameters() for i in range(1, self.n + 1)]
        return np.concatenate([*inertias, self.model.armature, self.friction])

    def kinematics(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """T_e(q) (4, 4) in the base frame and the frame Jacobian J (6, n), LOCAL frame."""
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacement(self.model, self.data, self.frame_id)
        T = self.data.oMf[self.frame_id].homogeneous
        J = pin.getFrameJacobian(self.model, self.data, self.frame_id, pin.LOCAL)
        return T.copy(), J.copy()

    def frame_pose(self, q: np.ndarray, frame: str) -> np.ndarray:
        """Pose (4, 4) of any frame of the model at q."""
        if not self.model.existFrame(frame):
            raise ModelError(f"frame {frame!r} is not in the URDF")
        pin.framesForwardKinematics(self.model, self.data, q)
        return self.data.oMf[self.model.getFrameId(frame)].homogeneous.copy()

    def _Y0(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """RNEA regressor (n, 10 n) without armature: Y0 φ_I = RNEA(q, v, a)."""
        return pin.computeJointTorqueRegressor(self.model, self.data, q, v, a).copy()

    def regressor(
        self, q: np.ndarray, qd: np.ndarray, qd_r: np.ndarray, qdd_r: np.ndarray
    ) -> np.ndarray:
        """Slotine–Li regressor F (n, n_phi) with F φ = H q̈_r + C(q, q̇) q̇_r + g + b q̇_r (11).

        C is the Christoffel Coriolis matrix, obtained by polarising the bilinear velocity term:
        F = Y0(q, 0, q̈_r) + ¼ [Y0(q, q̇ + q̇_r, 0) − Y0(q, q̇ − q̇_r, 0)], plus the armature
        columns diag(q̈_r) and the friction columns diag(q̇_r).
        """
        zero = np.zeros(self.n)
        Yi = self._Y0(q, zero, qdd_r) + 0.25 * (
            self._Y0(q, qd + qd_r, zero) - self._Y0(q, qd - qd_r, zero)
        )
        return np.hstack([Yi, np.diag(qdd_r), np.diag(qd_r)])

    def gravity_regressor(self, q: np.ndarray) -> np.ndarray:
        """F(q, 0, 0, 0) (n, n_phi): F φ = g(q)."""
        zero = np.zeros(self.n)
        return np.hstack([self._Y0(q, zero, zero), np.zeros((self.n, 2 * self.n))])

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """H(q) (n, n) including armature."""
        H = pin.crba(self.model, self.data, q)
        return np.triu(H) + np.triu(H, 1).T

    def coriolis(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Christoffel Coriolis matrix C(q, q̇) (n, n)."""
        return pin.computeCoriolisMatrix(self.model, self.data, q, qd).copy()

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """g(q) (n,)."""
        return pin.computeGeneralizedGravity(self.model, self.data, q).copy()

    def forward_dynamics(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """q̈ (n,) of H q̈ + C q̇ + g + b q̇ = τ (armature in H, viscous friction b)."""
        return pin.aba(self.model, self.data, q, qd, tau - self.friction * qd).copy()
