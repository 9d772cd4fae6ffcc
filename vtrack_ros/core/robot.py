"""Robot model from a URDF (pinocchio): kinematics, dynamics, parameters φ, regressor F (9)-(11).

Joint vectors are in the model's joint order (``RobotModel.joint_names``, :func:`urdf_joints`:
each chain root to tip, whatever the order of the URDF file); nodes map by name. A
``continuous`` joint is a revolute joint without position limits (q its angle).
The dynamic parameters φ are, in this order:
  10 per body (pinocchio's ``Inertia.toDynamicParameters``: m, m·c (3), inertia about the body
  origin Ixx Ixy Iyy Ixz Iyz Izz), then the motor armature (reflected rotor inertia) per joint,
  then the viscous friction per joint, then the Coulomb friction per joint. Armature comes
  from a URDF ``<transmission>`` whose actuator gives ``mechanicalReduction`` N and
  ``rotorInertia`` J_r (armature = J_r N²), or from ``armature=``; viscous friction from
  ``<dynamics damping>``, Coulomb friction from ``coulomb=`` (0 by default).

The Coulomb parameters depart from the paper, whose φ holds no dry friction: the regressor
column of joint i is sat(q̇_r,i / ε) (the standard Slotine–Li extension with a smooth sign,
ε = :data:`COULOMB_EPS`), so the adaptation (33) can learn the dry friction a real joint has
and F φ̂ feeds it forward. The sign is of q̇_r, not of q̇: F stays a function of the reference
only in that column, and near q̇_r = 0 the linear ramp keeps τ continuous (a pure sgn would
chatter at 100 Hz). This is the model's friction only; a plant's dry friction is its own
stick–slip model (:mod:`vtrack_ros.core.plant`), and :meth:`RobotModel.forward_dynamics`
leaves Coulomb friction out.

The URDF's ``<dynamics friction>`` (pinocchio's ``model.friction``) is not read: published
descriptions carry placeholders there (the Unitree Z1: 1–2 N m per joint), and with such a
φ_c(0) on joints of 0.00076 kg m² the ramp c/ε = 50–100 N m s/rad is a velocity gain no 100 Hz
loop holds (the Z1 loses the target within two seconds; with φ_c(0) = 0 it tracks).
Give ``coulomb=`` (or the node's ``phi0``) for an arm whose dry friction is known.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

INERTIA_NAMES = ("m", "mcx", "mcy", "mcz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")
# [rad/s] width of the smooth sign sat(q̇_r / ε) of the Coulomb columns: on the 4 cm, 0.3 Hz
# circle the arm3dof's joints move at up to about 0.1 rad/s, so the full Coulomb torque acts
# over most of a cycle, and the ramp is twice the 0.0096 rad/s step of a velocity
# differentiated from a 16-bit encoder at 100 Hz (2π / 2^16 / 0.01 s)
COULOMB_EPS = 0.02


class ModelError(ValueError):
    """A URDF or model option that cannot be used; the message names the problem, ``key`` the
    input it is about (``urdf``, ``joints``, ``camera_link``, ``q0``; "" when none is)."""

    def __init__(self, message: str, key: str = "") -> None:
        super().__init__(message)
        self.key = key


def _urdf_text(urdf: str | Path) -> str:
    text = str(urdf)
    if text.lstrip().startswith("<"):
        return text
    path = Path(text)
    if not path.is_file():
        raise ModelError(f"URDF file {path} not found", key="urdf")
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


ALIAS = "#joint"  # appended to a joint's name that is also a link's, inside pinocchio only


def _pinocchio_model(xml: str) -> tuple[pin.Model, dict[str, str], dict[str, str]]:
    """pinocchio's model of a URDF, its mimic joints {joint: the joint it mimics} and the
    joints renamed inside the model {model name: URDF name}.

    A ``continuous`` joint is read as a revolute joint without position limits (±inf), so q is
    its angle as for Bullet and in joint states (pinocchio's own continuous joint has
    q = (cos, sin), nq = 2 ≠ nv = 1). Mimic joints are built as independent joints. A joint
    named as a link (SO-100's ``gripper``) is renamed with :data:`ALIAS`: pinocchio cannot
    lock joints of a model where two frames share a name.
    """
    try:
        root = ET.fromstring(xml)
    except ET.ParseError as exc:
        raise ModelError(f"cannot parse URDF: {exc}", key="urdf") from None
    links = {link.get("name") for link in root.findall("link")}
    joints = root.findall("joint")
    alias = {j.get("name") + ALIAS: j.get("name") for j in joints if j.get("name") in links}
    continuous, mimic = [], {}
    for joint in joints:
        name = joint.get("name")
        if name in links:
            joint.set("name", name + ALIAS)
        follows = joint.find("mimic")
        if follows is not None:
            mimic[name] = leader = follows.get("joint")
            if leader in links:
                follows.set("joint", leader + ALIAS)
        if joint.get("type") == "continuous":
            joint.set("type", "revolute")
            limit = joint.find("limit")
            if limit is None:
                limit = ET.SubElement(joint, "limit", effort="0", velocity="0")
            limit.set("lower", "0")
            limit.set("upper", "0")
            continuous.append(joint.get("name"))
    try:
        edited = continuous or alias
        model = pin.buildModelFromXML(ET.tostring(root, encoding="unicode") if edited else xml)
    except (RuntimeError, ValueError) as exc:
        raise ModelError(f"cannot parse URDF: {exc}", key="urdf") from None
    lower, upper = model.lowerPositionLimit.copy(), model.upperPositionLimit.copy()
    for name in continuous:
        index = model.joints[model.getJointId(name)].idx_q
        lower[index], upper[index] = -np.inf, np.inf
    model.lowerPositionLimit, model.upperPositionLimit = lower, upper
    return model, mimic, alias


def urdf_joints(urdf: str | Path) -> list[str]:
    """The URDF's movable joints in pinocchio's order, the order of every joint vector:
    depth first from the root link, so each chain root to tip (whatever the file's order)."""
    model, _, alias = _pinocchio_model(_urdf_text(urdf))
    return [alias.get(name, name) for name in list(model.names)[1:]]


@dataclass
class RobotModel:
    """A pinocchio model with the frame the camera is mounted on.

    ``model.armature`` holds the motor armature, ``friction`` (n,) the viscous friction,
    ``coulomb`` (n,) the Coulomb friction [N m] (default 0, module docstring).
    """

    model: pin.Model
    frame: str
    friction: np.ndarray
    coulomb: np.ndarray | None = None

    def __post_init__(self) -> None:
        if not self.model.existFrame(self.frame):
            frames = [f.name for f in self.model.frames]
            raise ModelError(
                f"frame {self.frame!r} is not in the URDF; frames: {frames}", key="camera_link"
            )
        self.frame_id = self.model.getFrameId(self.frame)
        self.data = self.model.createData()
        self._kinematics: tuple[bytes, np.ndarray, np.ndarray] | None = None  # q, T_e, J
        self._joint_names = tuple(self.model.names)[1:]
        self.n = self.model.nv
        odd = [j for j in self.model.joints[1:] if j.nq != j.nv]
        if odd:
            raise ModelError(
                f"joint {self.model.names[odd[0].id]!r} ({odd[0].shortname()}): only revolute, "
                "continuous and prismatic joints can be controlled; leave it out of the joints, "
                "it is then locked",
                key="joints",
            )
        src = np.zeros(self.n) if self.coulomb is None else self.coulomb
        self.coulomb = np.asarray(src, dtype=float).copy()
        if self.coulomb.shape != (self.n,):
            raise ModelError(
                f"coulomb: expected {self.n} values, got {self.coulomb.size}", key="coulomb"
            )

    @classmethod
    def from_urdf(
        cls,
        urdf: str | Path,
        frame: str,
        joints: list[str] | None = None,
        armature: np.ndarray | None = None,
        friction: np.ndarray | None = None,
        locked: dict[str, float] | None = None,
        coulomb: np.ndarray | None = None,
    ) -> RobotModel:
        """Build from a URDF path or XML string; ``joints`` (a subset) locks the others.

        Locked joints stay at ``locked[name]``, by default at 0 clipped into their URDF limits
        (a Panda's fingers: closed).
        """
        xml = _urdf_text(urdf)
        model, mimic, alias = _pinocchio_model(xml)
        inside = {name: key for key, name in alias.items()}  # URDF name -> the model's
        names = [alias.get(name, name) for name in list(model.names)[1:]]
        if joints is not None:
            unknown = [j for j in joints if j not in names]
            if unknown:
                raise ModelError(
                    f"joint {unknown[0]!r} is not in the URDF; joints: {names}", key="joints"
                )
        controlled = names if joints is None else joints
        for follower, leader in mimic.items():
            if follower in controlled or leader in controlled:
                raise ModelError(
                    f"joint {follower!r} mimics {leader!r} (URDF <mimic>), which a controlled "
                    "joint cannot: leave both out of the joints, they are then locked",
                    key="joints",
                )
        if joints is not None:
            lock = [model.getJointId(inside.get(j, j)) for j in names if j not in joints]
            if lock:
                q_lock = np.clip(
                    pin.neutral(model), model.lowerPositionLimit, model.upperPositionLimit
                )
                for name, value in (locked or {}).items():
                    if name not in names or name in joints:
                        raise ModelError(
                            f"locked joint {name!r} is not a locked joint of the URDF", key="q0"
                        )
                    q_lock[model.joints[model.getJointId(inside.get(name, name))].idx_q] = value
                model = pin.buildReducedModel(model, lock, q_lock)
        for index, name in enumerate(model.names):
            if name in alias:  # the joint frame keeps the alias, so link names stay unique
                model.names[index] = alias[name]
        names = list(model.names)[1:]
        model.armature = (
            _transmission_armature(xml, names) if armature is None else np.asarray(armature, float)
        )
        fric = model.damping.copy() if friction is None else np.asarray(friction, dtype=float)
        return cls(model, frame, fric, coulomb)

    @property
    def joint_names(self) -> list[str]:
        """The model's joint names (a new list each call; read from pinocchio once: the
        controller node asks for them with each joint state)."""
        return list(self._joint_names)

    @property
    def effort_limit(self) -> np.ndarray:
        """(n,) [N m] from the URDF (inf where it gives none)."""
        lim = np.array(self.model.effortLimit, dtype=float)
        return np.where(lim > 0, lim, np.inf)

    @property
    def n_phi(self) -> int:
        return 10 * self.n + 3 * self.n

    @property
    def phi_names(self) -> list[str]:
        names = [f"{j}.{p}" for j in self.joint_names for p in INERTIA_NAMES]
        names += [f"{j}.armature" for j in self.joint_names]
        names += [f"{j}.friction" for j in self.joint_names]
        names += [f"{j}.coulomb" for j in self.joint_names]
        return names

    @property
    def phi(self) -> np.ndarray:
        """The URDF's dynamic parameters φ (n_phi,)."""
        inertias = [self.model.inertias[i].toDynamicParameters() for i in range(1, self.n + 1)]
        return np.concatenate([*inertias, self.model.armature, self.friction, self.coulomb])

    def kinematics(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """T_e(q) (4, 4) in the base frame and the frame Jacobian J (6, n), LOCAL frame.

        T_e is read-only (a pose, not a buffer): :func:`jacobians.inverse_pose` keeps the
        inverse of such a pose for the step's other matrices. J is read-only too: the result
        for the last q is kept and handed out again for the same q (a simulated control period
        asks for the measured pose, the rates' image Jacobian and the law's at one q).
        """
        key = np.asarray(q, dtype=float).tobytes()
        if self._kinematics is not None and self._kinematics[0] == key:
            return self._kinematics[1], self._kinematics[2]
        model, data, fid = self.model, self.data, self.frame_id
        pin.computeJointJacobians(model, data, q)
        T = pin.updateFramePlacement(model, data, fid).homogeneous  # a new array
        J = pin.getFrameJacobian(model, data, fid, pin.LOCAL)  # a new array
        T.flags.writeable = J.flags.writeable = False
        self._kinematics = (key, T, J)
        return T, J

    def frame_pose(self, q: np.ndarray, frame: str) -> np.ndarray:
        """Pose (4, 4) of any frame of the model at q."""
        if not self.model.existFrame(frame):
            raise ModelError(f"frame {frame!r} is not in the URDF")
        pin.framesForwardKinematics(self.model, self.data, q)
        return self.data.oMf[self.model.getFrameId(frame)].homogeneous.copy()

    def _Y0(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """RNEA regressor (n, 10 n) without armature: Y0 φ_I = RNEA(q, v, a) (a new array)."""
        return pin.computeJointTorqueRegressor(self.model, self.data, q, v, a)

    def regressor(
        self, q: np.ndarray, qd: np.ndarray, qd_r: np.ndarray, qdd_r: np.ndarray
    ) -> np.ndarray:
        """Slotine–Li regressor F (n, n_phi) with
        F φ = H q̈_r + C(q, q̇) q̇_r + g + b q̇_r + f_c sat(q̇_r / ε) (11), the last term an
        addition to the paper (module docstring).

        C is the Christoffel Coriolis matrix, obtained by polarising the bilinear velocity term:
        F = Y0(q, 0, q̈_r) + ¼ [Y0(q, q̇ + q̇_r, 0) − Y0(q, q̇ − q̇_r, 0)], plus the armature
        columns diag(q̈_r), the viscous friction columns diag(q̇_r) and the Coulomb columns
        diag(sat(q̇_r / ε)), sat(x) = clip(x, −1, 1).
        """
        n = self.n
        zero = np.zeros(n)
        F = np.zeros((n, self.n_phi))
        F[:, : 10 * n] = self._Y0(q, zero, qdd_r) + 0.25 * (
            self._Y0(q, qd + qd_r, zero) - self._Y0(q, qd - qd_r, zero)
        )
        sign = np.minimum(np.maximum(qd_r / COULOMB_EPS, -1.0), 1.0)
        flat, step = F.reshape(-1), self.n_phi + 1  # the diagonals as strided slices
        flat[10 * n :: step], flat[11 * n :: step], flat[12 * n :: step] = qdd_r, qd_r, sign
        return F

    def gravity_regressor(self, q: np.ndarray) -> np.ndarray:
        """F(q, 0, 0, 0) (n, n_phi): F φ = g(q)."""
        zero = np.zeros(self.n)
        return np.hstack([self._Y0(q, zero, zero), np.zeros((self.n, 3 * self.n))])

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
        """q̈ (n,) of H q̈ + C q̇ + g + b q̇ = τ with the URDF's parameters (armature in H,
        viscous friction b).

        Coulomb friction is left out, also the model's own: a plant's dry friction is
        :class:`~vtrack_ros.core.plant.Plant`'s stick–slip model, which calls this; the
        controller's prediction over the actuation delay integrates this too: a prediction
        that also integrates φ̂'s Coulomb term tracks a plant with dry friction but diverges
        under 20 ms of actuation delay, so it is not used."""
        return pin.aba(self.model, self.data, q, qd, tau - self.friction * qd)  # a new array
