"""ROS-free PyBullet world: the URDF's arm with geared motors, the eye-in-hand camera, a target.

The URDF is any robot's (URIs resolved, missing meshes replaced by primitives with one
warning: :mod:`sim_bridge.urdf`); the movable joints not in ``joints`` are locked.

Physics (one :class:`Arm` per Bullet client, DIRECT mode, fixed base, gravity −9.81 z):

- Bullet's default joint motors are disabled (VELOCITY_CONTROL, force 0), link linear and
  angular damping and Bullet's joint damping are set to 0; the bridge applies the torques and
  the friction itself, every physics step (TORQUE_CONTROL lasts one step).
- Bullet has no rotor inertia and takes a friction torque −b q̇ explicitly (unstable once
  h b / I > 2). So the motors' reflected inertia I_a = J_r N² (armature, the URDF's
  ``<transmission>``) and the viscous friction b (``<dynamics damping>``) are the bridge's:
  each step the acceleration
  q̈ = (H + diag(I_a + h b))⁻¹ (τ − c − b q̇) comes from pinocchio's ABA of the same URDF
  (:func:`vtrack_ros.core.plant.damped_model`), and Bullet is given τ_pb = τ − b q̇ −
  (I_a + h b) q̈. Bullet then computes H_pb⁻¹ (τ_pb − c_pb), which is that same q̈ where its
  H_pb, c_pb are the URDF's H, c, and integrates it: (H + I_a)(q̇⁺ − q̇) / h = τ − c − b q̇⁺,
  the friction taken at the new velocity (linearly implicit Euler), stable for any damping.
  Only a joint-limit contact, which Bullet resolves without knowing I_a, departs from this,
  and a link whose inertia had to be repaired (below) (test_sim_world compares with
  pinocchio). A state not finite after a step raises :class:`~vtrack_ros.core.plant.PlantError`.
- Torques τ are clipped to the URDF's effort limits (the "applied effort" reported).
- A URDF inertia that is not physically possible (Bullet zeroes it) is raised to the nearest
  valid one (:mod:`sim_bridge.urdf`), with a warning when the link moves.
- Joint vectors are in the controlled joints' order, the chain's root to tip
  (:func:`~vtrack_ros.core.robot.urdf_joints`); ``joints`` must list them so.

Camera poses: the URDF's forward kinematics (pinocchio) at the camera link times ``hand_eye``,
the optical frame (+z forward, +x right, +y down), as the controller mounts it.
"""

from __future__ import annotations

import math
import tempfile
import warnings
import xml.etree.ElementTree as ET
from collections import deque
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import pybullet
from pybullet_utils.bullet_client import BulletClient

from sim_bridge.render import DiscRenderer, ImageEffects, TinyRenderer, View
from sim_bridge.scene import build_scene
from sim_bridge.urdf import bullet_urdf
from vtrack_ros.core.camera import PAPER_INTRINSICS, PAPER_RESOLUTION, Camera, hand_eye_pose
from vtrack_ros.core.description import (
    RobotDescription,
    chain_order,
    locked_positions,
    read_urdf,
)
from vtrack_ros.core.plant import PlantError, culprit, damped_model
from vtrack_ros.core.robot import ModelError, RobotModel, urdf_joints
from vtrack_ros.core.trajectories import TrajectorySpec, make_trajectory
from vtrack_ros.paths import config_path

RENDERERS = ("fast", "tiny")
BLUR_SAMPLES = 5  # views averaged over the exposure when motion blur is on


@dataclass(frozen=True)
class ImageOptions:
    """Camera non-idealities; all random draws come from ``seed``."""

    noise_sigma: float = 0.0  # grey levels
    motion_blur: bool = False
    exposure: float = 0.004  # s, with motion blur (5 views 1 ms apart at 1 kHz)
    drop_probability: float = 0.0
    latency_frames: int = 0
    seed: int = 0


@dataclass(frozen=True)
class WorldConfig:
    urdf: str = field(default_factory=lambda: str(config_path("arm3dof.urdf")))  # or a URI
    camera_frame: str = "camera_optical_frame"  # the link the camera is mounted on
    hand_eye: tuple[float, ...] = ()  # optical frame in camera_frame, 16 row-major; () = I
    joints: tuple[str, ...] = ()  # controlled joints, root to tip; () = every movable joint
    # initial positions: of the controlled joints, or of every movable joint (the others are
    # locked there), root to tip (urdf_joints); the others default to 0 clipped to limits
    q0: tuple[float, ...] = (0.05, 0.0, 0.0)
    physics_rate: float = 1000.0  # Hz
    intrinsics: tuple[float, float, float, float] = PAPER_INTRINSICS  # fx, fy, cx, cy [px]
    resolution: tuple[int, int] = PAPER_RESOLUTION  # width, height [px]
    renderer: str = "fast"
    target_radius: float = 0.01  # m
    target_rgb: tuple[int, int, int] = (220, 30, 30)
    trajectory: TrajectorySpec = field(default_factory=TrajectorySpec)
    image: ImageOptions = field(default_factory=ImageOptions)

    @classmethod
    def of(cls, robot: RobotDescription, **changes: Any) -> WorldConfig:
        """The world of a robot description: its URDF, joints, camera mount, start pose and
        the target placed by it (``changes``: other fields; a trajectory is placed too)."""
        spec = robot.place(changes.pop("trajectory", TrajectorySpec()))
        return cls(
            urdf=str(robot.urdf_path),
            camera_frame=robot.camera_link,
            hand_eye=tuple(robot.hand_eye_list),
            joints=robot.joints,
            q0=tuple(robot.q0.tolist()),
            trajectory=spec,
            **changes,
        )


class Arm:
    """The URDF's arm in a Bullet client, with motor armature and viscous friction (see top)."""

    def __init__(self, client: BulletClient, model: RobotModel, body: int) -> None:
        self.client = client
        self.body = body
        infos = [client.getJointInfo(self.body, j) for j in range(client.getNumJoints(self.body))]
        moving = [i for i in infos if i[2] != pybullet.JOINT_FIXED]
        self.joints = [i[0] for i in moving]
        self.joint_names = [i[1].decode() for i in moving]
        order = [model.joint_names.index(name) for name in self.joint_names]
        self.armature = np.asarray(model.model.armature)[order]
        self.friction = np.asarray(model.friction)[order]
        self.effort_limit = np.array([i[10] if i[10] > 0 else np.inf for i in moving])
        # separate calls: with activationState in the same call, jointDamping is ignored
        client.changeDynamics(
            self.body, -1, activationState=pybullet.ACTIVATION_STATE_DISABLE_SLEEPING
        )
        for link in range(-1, len(infos)):
            client.changeDynamics(
                self.body, link, linearDamping=0.0, angularDamping=0.0, jointDamping=0.0
            )
        n = len(self.joints)
        client.setJointMotorControlArray(
            self.body, self.joints, pybullet.VELOCITY_CONTROL, forces=[0.0] * n
        )
        self.dt = client.getPhysicsEngineParameters()["fixedTimeStep"]
        self.steps = 0
        # I_a + h b: what Bullet is not told, taken off its torques (see top); without it
        # Bullet's own dynamics are the arm's
        self._reflected = self.armature + self.dt * self.friction
        self._bridged = bool(np.any(self._reflected))
        # the arm's q̈ of (H + I_a + h b) q̈ = τ − c − b q̇ (pinocchio's ABA) in the model's
        # joint order (None: Bullet's order is the model's)
        self._damped = RobotModel(damped_model(model, self.dt), model.frame, model.friction)
        self._dynamics = self._damped.forward_dynamics
        identity = order == list(range(n))
        self._to_model = None if identity else np.argsort(order)
        self._from_model = None if identity else np.array(order)
        # the per-step calls, bound once (BulletClient builds a partial on every access)
        cid = client._client
        self._torque = partial(
            pybullet.setJointMotorControlArray,
            self.body,
            self.joints,
            pybullet.TORQUE_CONTROL,
            physicsClientId=cid,
        )
        self._states = partial(pybullet.getJointStates, self.body, self.joints, physicsClientId=cid)
        self._step = partial(pybullet.stepSimulation, physicsClientId=cid)

    def reset(self, q: np.ndarray) -> None:
        for j, qj in zip(self.joints, q, strict=True):
            self.client.resetJointState(self.body, j, float(qj), 0.0)

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """Joint positions and velocities (n,), (n,)."""
        return self._read()[:2]

    def _read(self) -> tuple[np.ndarray, np.ndarray, bool]:
        """q, q̇ (n,) and whether their sum is finite (Python floats: a numpy call a step
        would cost more)."""
        states = self._states()
        q, dq = [s[0] for s in states], [s[1] for s in states]
        finite = math.isfinite(sum(q) + sum(dq))
        q, dq = np.array([q, dq])  # one array, 2 rows
        return q, dq, finite

    def step(self, q: np.ndarray, dq: np.ndarray, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One physics step from state (q, dq) with joint torques ``tau`` (n,) (clipped).

        Returns the new state (q, dq); raises PlantError if it is not finite.
        """
        applied = tau - self.friction * dq
        if self._bridged:
            if self._to_model is None:
                acc = self._dynamics(q, dq, tau)
            else:
                i = self._to_model
                acc = self._dynamics(q[i], dq[i], tau[i])[self._from_model]
            applied = applied - self._reflected * acc
        self._torque(forces=applied.tolist())
        self._step()
        self.steps += 1
        q_new, dq_new, finite = self._read()
        if not finite and not (np.isfinite(q_new).all() and np.isfinite(dq_new).all()):
            i = slice(None) if self._to_model is None else self._to_model  # the model's order
            d = self._damped
            why = culprit(d.model, d.data, d.joint_names, q[i], dq[i], tau[i])
            raise PlantError(
                f"Bullet: state not finite at t = {self.steps * self.dt:.3f} s ({why})"
            )
        return q_new, dq_new


class World:
    """Arm, camera and target, advanced in physics steps; all state is in this object.

    ``step(tau, duration)`` holds ``tau`` (n,) over ``duration`` (zero-order hold), ``state()``
    gives q, q̇ and the applied (clipped) torque, ``capture()`` the camera image at the current
    time (None when the frame is dropped or still in the latency pipeline).
    """

    def __init__(self, config: WorldConfig | None = None) -> None:
        self.config = cfg = config or WorldConfig()
        if cfg.renderer not in RENDERERS:
            raise ValueError(f"renderer {cfg.renderer!r}: use one of {', '.join(RENDERERS)}")
        self.dt = 1.0 / cfg.physics_rate
        path, xml, root = read_urdf(cfg.urdf)
        movable = urdf_joints(xml)
        joints = chain_order(list(cfg.joints) or movable, movable)
        q_init, locked = _initial_positions(root, movable, joints, cfg.q0)
        self.model = RobotModel.from_urdf(xml, cfg.camera_frame, joints, locked=locked)
        self.hand_eye = hand_eye_pose(np.reshape(cfg.hand_eye, (4, 4)) if cfg.hand_eye else None)
        self.camera = Camera.from_intrinsics(*cfg.intrinsics, *cfg.resolution)
        self.trajectory = make_trajectory(cfg.trajectory)
        self.client = BulletClient(connection_mode=pybullet.DIRECT)
        c = self.client
        c.setGravity(0.0, 0.0, -9.81)
        c.setTimeStep(self.dt)
        c.setPhysicsEngineParameter(numSubSteps=0, deterministicOverlappingPairs=1)
        self.arm = Arm(c, self.model, _load(c, xml, path.parent, locked))
        self._joint_names = joints
        # orders: world (joints), arm (Bullet's), pinocchio (the model's)
        self._w_from_a = [self.arm.joint_names.index(n) for n in joints]
        self._a_from_w = [joints.index(n) for n in self.arm.joint_names]
        self._pin_order = [self.arm.joint_names.index(n) for n in self.model.joint_names]
        self.arm.reset(np.array([q_init[n] for n in self.arm.joint_names]))
        self._target = build_scene(c, cfg.target_radius, cfg.target_rgb)
        self._steps = 0
        self._tau = np.zeros(len(self.arm.joints))
        self._q, self._dq = self.arm.state()
        self._history: deque[np.ndarray] = deque(
            maxlen=max(1, math.ceil(cfg.image.exposure / self.dt)) + 1
        )
        self._history.append(self._q)
        tiny = TinyRenderer(c, self.camera, self._target)
        if cfg.renderer == "tiny":
            self.renderer: TinyRenderer | DiscRenderer = tiny
        else:
            hidden = np.array([0.0, 0.0, -100.0])
            background = tiny.render([(self.camera_pose(), hidden)])
            self.renderer = DiscRenderer(self.camera, background, cfg.target_radius, cfg.target_rgb)
        im = cfg.image
        self.effects = ImageEffects(
            (self.camera.height, self.camera.width),
            im.noise_sigma,
            im.drop_probability,
            im.latency_frames,
            im.seed,
        )

    @property
    def joint_names(self) -> list[str]:
        """The controlled joints: the order of every joint vector of this class."""
        return list(self._joint_names)

    @property
    def base_frame(self) -> str:
        """Name of the URDF's root link: the frame of camera poses and target positions."""
        return self.client.getBodyInfo(self.arm.body)[0].decode()

    @property
    def t(self) -> float:
        """Simulated time [s] since the start."""
        return self._steps * self.dt

    @property
    def steps(self) -> int:
        """Physics steps taken."""
        return self._steps

    def step(self, tau: np.ndarray, duration: float) -> np.ndarray:
        """Advance ``duration`` [s] (rounded to physics steps) holding ``tau`` (n,) clipped.

        Returns the clipped torque; raises ValueError for a wrong shape or non-finite value.
        """
        tau = np.asarray(tau, dtype=float)
        if tau.shape != self._tau.shape or not np.all(np.isfinite(tau)):
            raise ValueError(f"torque must be {len(self._tau)} finite numbers, got {tau}")
        self._tau = np.clip(tau[self._a_from_w], -self.arm.effort_limit, self.arm.effort_limit)
        for _ in range(max(1, round(duration / self.dt))):
            self._q, self._dq = self.arm.step(self._q, self._dq, self._tau)
            self._steps += 1
            self._history.append(self._q)
        return self._tau[self._w_from_a]

    def advance(self, tau: np.ndarray, duration: float) -> None:
        """:meth:`step` without its result: the plant interface that
        :class:`vtrack_ros.core.plant.Actuator` drives (commands in flight)."""
        self.step(tau, duration)

    def state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q, q̇ (n,) now, and the torque (n,) applied over the last step (joints order)."""
        w = self._w_from_a
        return self._q[w], self._dq[w], self._tau[w]

    def target(self, t: float | None = None) -> np.ndarray:
        """Target centre (3,) in the base frame at ``t`` (default: now)."""
        return self.trajectory.position(self.t if t is None else t)

    def camera_pose(self, q: np.ndarray | None = None) -> np.ndarray:
        """Camera (optical frame) pose T_wc (4, 4) in the base frame at q (default: now).

        ``q`` (n,) in Bullet's joint order (the history's), not the joints order."""
        q = self._q if q is None else np.asarray(q, dtype=float)
        return self.model.frame_pose(q[self._pin_order], self.config.camera_frame) @ self.hand_eye

    def views(self) -> list[View]:
        """The views of the frame taken now: one, or BLUR_SAMPLES across the exposure."""
        if not self.config.image.motion_blur:
            return [(self.camera_pose(), self.target())]
        back = len(self._history) - 1
        offsets = np.linspace(min(back, self.config.image.exposure / self.dt), 0, BLUR_SAMPLES)
        views = []
        for k in np.rint(offsets).astype(int):
            q = self._history[len(self._history) - 1 - k]
            views.append((self.camera_pose(q), self.target((self._steps - k) * self.dt)))
        return views

    def render(self) -> np.ndarray:
        """The ideal image (H, W, 3) uint8 now: no noise, latency or drops."""
        return self.renderer.render(self.views())

    def capture(self) -> np.ndarray | None:
        """The camera's frame delivered now (H, W, 3) uint8, or None (dropped or delayed)."""
        return self.effects.apply(self.render())

    def close(self) -> None:
        if self.client is not None and self.client.isConnected():
            self.client.disconnect()

    def __enter__(self) -> World:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _initial_positions(
    root: ET.Element, movable: list[str], joints: list[str], q0: tuple[float, ...]
) -> tuple[dict[str, float], dict[str, float]]:
    """Initial position of every movable joint, and those of the locked (not controlled) ones.

    ``q0``: the controlled joints' or every movable joint's (``movable``), root to tip.
    """
    if len(q0) == len(joints):
        given = dict(zip(joints, q0, strict=True))
        locked = locked_positions(root, joints)
    elif len(q0) == len(movable):
        given = dict(zip(movable, q0, strict=True))
        locked = {j: float(v) for j, v in given.items() if j not in joints}
    else:
        raise ModelError(
            f"q0 needs {len(joints)} joint angles ({', '.join(joints)}) or {len(movable)} "
            f"(every movable joint: {', '.join(movable)}), got {len(q0)}",
            key="q0",
        )
    if not all(math.isfinite(v) for v in q0):
        raise ModelError(f"q0 must be finite, got {list(q0)}", key="q0")
    return {**locked, **{j: float(v) for j, v in given.items()}}, locked


def _load(client: BulletClient, xml: str, base_dir: Path, locked: dict[str, float]) -> int:
    """Load the URDF into Bullet (see :mod:`sim_bridge.urdf`) and return the body; one warning
    names the meshes replaced by primitives, one each moving link whose inertia was repaired."""
    text, replaced, repaired = bullet_urdf(xml, base_dir, locked)
    if replaced:
        warnings.warn(
            f"URDF meshes not found or not loadable, replaced by primitives: {', '.join(replaced)}",
            stacklevel=3,
        )
    for link, moments in repaired.items():
        warnings.warn(
            f"link {link}: URDF inertia is not physically possible (Bullet zeroes it); using "
            f"principal moments {moments.tolist()} kg m² about its principal axes",
            stacklevel=3,
        )
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "robot.urdf"
        path.write_text(text)
        try:
            return client.loadURDF(
                str(path), useFixedBase=True, flags=pybullet.URDF_USE_INERTIA_FROM_FILE
            )
        except pybullet.error as exc:
            raise ModelError(f"PyBullet cannot load the URDF: {exc}", key="urdf") from None
