"""ROS-free PyBullet world: the URDF's arm with geared motors, the eye-in-hand camera, a target.

Physics (one :class:`Arm` per Bullet client, DIRECT mode, fixed base, gravity −9.81 z):

- Bullet's default joint motors are disabled (VELOCITY_CONTROL, force 0), link linear and
  angular damping and Bullet's joint damping are set to 0; the bridge applies the torques and
  the friction itself, every physics step (TORQUE_CONTROL lasts one step).
- Bullet has no rotor inertia. The motors' reflected inertia I_a = J_r N² (armature, from the
  URDF's ``<transmission>``, read by :class:`RobotModel`) and the viscous friction b
  (``<dynamics damping>``) are represented exactly: each step, with Bullet's own mass matrix
  H_pb(q) and bias c_pb(q, q̇) (Coriolis, centrifugal, gravity; ``calculateInverseDynamics``
  with zero acceleration), the acceleration of the arm with armature is
      q̈ = (H_pb + diag(I_a))⁻¹ (τ − c_pb − b q̇),
  and Bullet is given τ_pb = τ − b q̇ − I_a q̈. Bullet then computes H_pb⁻¹ (τ_pb − c_pb), which
  is that same q̈, and integrates it (semi-implicit Euler). Only a joint-limit contact, which
  Bullet resolves without knowing I_a, departs from this.
- Commanded torques τ are clipped to the URDF's effort limits; that clipped τ is the
  "applied effort" reported.
- A URDF inertia that is not physically possible (principal moments breaking the triangle
  inequality, which Bullet refuses and sets to zero) is raised to the nearest valid one,
  with a warning; the moments about an axis that can only turn about another are free.

Camera poses come from the URDF's forward kinematics (pinocchio, double precision) at the
camera frame, which must be an optical frame (+z forward, +x right, +y down).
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

import cv2
import numpy as np
import pybullet
from pybullet_utils.bullet_client import BulletClient

from sim_bridge.render import DiscRenderer, ImageEffects, TinyRenderer, View
from vtrack_ros.core.camera import PAPER_INTRINSICS, PAPER_RESOLUTION, Camera
from vtrack_ros.core.robot import RobotModel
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
    urdf: str = field(default_factory=lambda: str(config_path("arm3dof.urdf")))
    camera_frame: str = "camera_optical_frame"
    q0: tuple[float, ...] = (0.05, 0.0, 0.0)
    physics_rate: float = 1000.0  # Hz
    intrinsics: tuple[float, float, float, float] = PAPER_INTRINSICS  # fx, fy, cx, cy [px]
    resolution: tuple[int, int] = PAPER_RESOLUTION  # width, height [px]
    renderer: str = "fast"
    target_radius: float = 0.01  # m
    target_rgb: tuple[int, int, int] = (220, 30, 30)
    trajectory: TrajectorySpec = field(default_factory=TrajectorySpec)
    image: ImageOptions = field(default_factory=ImageOptions)


class Arm:
    """The URDF's arm in a Bullet client, with motor armature and viscous friction (see top)."""

    def __init__(self, client: BulletClient, model: RobotModel, urdf: str) -> None:
        self.client = client
        self.body = client.loadURDF(
            urdf, useFixedBase=True, flags=pybullet.URDF_USE_INERTIA_FROM_FILE
        )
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
        _repair_inertias(client, self.body, urdf, [i[12].decode() for i in infos])
        n = len(self.joints)
        client.setJointMotorControlArray(
            self.body, self.joints, pybullet.VELOCITY_CONTROL, forces=[0.0] * n
        )
        self._zero = [0.0] * n
        self._Ia = np.diag(self.armature)
        # the per-step calls, bound once (BulletClient builds a partial on every access)
        cid = client._client
        self._mass = partial(pybullet.calculateMassMatrix, self.body, physicsClientId=cid)
        self._bias = partial(pybullet.calculateInverseDynamics, self.body, physicsClientId=cid)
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
        states = self._states()
        return np.array([s[0] for s in states]), np.array([s[1] for s in states])

    def step(self, q: np.ndarray, dq: np.ndarray, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One physics step from state (q, dq) with joint torques ``tau`` (n,) (clipped).

        Returns the new state (q, dq).
        """
        ql, dql = q.tolist(), dq.tolist()
        H = np.array(self._mass(ql))
        bias = np.array(self._bias(ql, dql, self._zero))
        qdd = np.linalg.solve(H + self._Ia, tau - bias - self.friction * dq)
        self._torque(forces=(tau - self.friction * dq - self.armature * qdd).tolist())
        self._step()
        return self.state()


def _repair_inertias(client: BulletClient, body: int, urdf: str, links: list[str]) -> None:
    """Give links whose URDF inertia Bullet zeroed (not physically possible) a valid one.

    A principal moment larger than the sum of the other two is met by raising the other two
    equally; for a link that only turns about the axis of the large moment (the paper's
    link 1), the dynamics do not change. Only diagonal URDF inertia tensors are repaired.
    """
    tensors = {
        link.get("name"): link.find("inertial/inertia")
        for link in ET.parse(urdf).getroot().iter("link")
    }
    for index, link in enumerate(links):
        info = client.getDynamicsInfo(body, index)
        tensor = tensors.get(link)
        if info[0] <= 0 or any(info[2]) or tensor is None:
            continue
        values = {k: float(tensor.get(k, 0.0)) for k in ("ixx", "iyy", "izz", "ixy", "ixz", "iyz")}
        if any(values[k] for k in ("ixy", "ixz", "iyz")):
            raise ValueError(f"link {link}: URDF inertia is not physically possible")
        given = np.array([values["ixx"], values["iyy"], values["izz"]])
        moments = given.copy()
        for k in range(3):
            gap = moments[k] - (moments.sum() - moments[k])
            if gap > 0:
                moments[[i for i in range(3) if i != k]] += gap / 2.0
        if np.array_equal(moments, given):
            continue
        warnings.warn(
            f"link {link}: URDF inertia breaks the triangle inequality (Bullet zeroes it); "
            f"using principal moments {moments.tolist()}",
            stacklevel=3,
        )
        client.changeDynamics(body, index, localInertiaDiagonal=moments.tolist())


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
        self.model = RobotModel.from_urdf(cfg.urdf, cfg.camera_frame)
        self.camera = Camera.from_intrinsics(*cfg.intrinsics, *cfg.resolution)
        self.trajectory = make_trajectory(cfg.trajectory)
        q0 = np.asarray(cfg.q0, dtype=float)
        if q0.shape != (self.model.n,):
            raise ValueError(f"q0 needs {self.model.n} joint angles, got {len(q0)}")
        self.client = BulletClient(connection_mode=pybullet.DIRECT)
        c = self.client
        c.setGravity(0.0, 0.0, -9.81)
        c.setTimeStep(self.dt)
        c.setPhysicsEngineParameter(numSubSteps=0, deterministicOverlappingPairs=1)
        self.arm = Arm(c, self.model, cfg.urdf)
        self.arm.reset(q0)
        self._pin_order = [self.arm.joint_names.index(n) for n in self.model.joint_names]
        self._target = _build_scene(c, cfg.target_radius, cfg.target_rgb)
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
        return self.arm.joint_names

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
        self._tau = np.clip(tau, -self.arm.effort_limit, self.arm.effort_limit)
        for _ in range(max(1, round(duration / self.dt))):
            self._q, self._dq = self.arm.step(self._q, self._dq, self._tau)
            self._steps += 1
            self._history.append(self._q)
        return self._tau.copy()

    def state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q, q̇ (n,) now, and the torque (n,) applied over the last step."""
        return self._q.copy(), self._dq.copy(), self._tau.copy()

    def target(self, t: float | None = None) -> np.ndarray:
        """Target centre (3,) in the base frame at ``t`` (default: now)."""
        return self.trajectory.position(self.t if t is None else t)

    def camera_pose(self, q: np.ndarray | None = None) -> np.ndarray:
        """Camera (optical frame) pose T_wc (4, 4) in the base frame at q (default: now)."""
        q = self._q if q is None else np.asarray(q, dtype=float)
        return self.model.frame_pose(q[self._pin_order], self.config.camera_frame)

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


# A room around the arm: textured walls and floor, no red (the target's colour).
ROOM_HALF = 2.0  # m, half the side of the square room centred on the base
ROOM_HEIGHT = 2.5  # m
PALETTE = np.array(
    [(70, 110, 160), (90, 150, 90), (200, 190, 120), (130, 130, 140), (60, 80, 70),
     (170, 180, 200), (110, 95, 150), (215, 215, 205), (40, 60, 90)],
    dtype=np.uint8,
)  # fmt: skip


def wall_texture(size: int = 1536, tiles: int = 48, seed: int = 1) -> np.ndarray:
    """A fixed pattern of coloured tiles with dark seams and a soft gradient (size, size, 3)."""
    rng = np.random.default_rng(seed)
    grid = PALETTE[rng.integers(0, len(PALETTE), size=(tiles, tiles))]
    image = np.kron(grid, np.ones((size // tiles, size // tiles, 1), dtype=np.uint8))
    shade = np.linspace(0.8, 1.0, size)[:, None, None]
    image = (image * shade).astype(np.uint8)
    seam = np.arange(size) % (size // tiles) < 2
    image[seam] = 30
    image[:, seam] = 30
    return image


def floor_texture(size: int = 1024, squares: int = 32) -> np.ndarray:
    """A grey and beige checkerboard (size, size, 3)."""
    k = np.indices((squares, squares)).sum(axis=0) % 2
    colours = np.array([(150, 140, 120), (95, 95, 100)], dtype=np.uint8)
    return np.kron(colours[k], np.ones((size // squares, size // squares, 1), dtype=np.uint8))


def _build_scene(client: BulletClient, radius: float, rgb: tuple[int, int, int]) -> int:
    """Room (4 walls, floor) and the target sphere, visual only; returns the sphere's id."""
    c = client
    with tempfile.TemporaryDirectory() as tmp:
        textures = {}
        for name, image in (("wall", wall_texture()), ("floor", floor_texture())):
            path = str(Path(tmp) / f"{name}.png")
            cv2.imwrite(path, image[:, :, ::-1])
            textures[name] = c.loadTexture(path)
    h, z = ROOM_HALF, ROOM_HEIGHT
    quads = [  # corners counter-clockwise seen from inside the room
        ("floor", [(-h, -h, 0), (h, -h, 0), (h, h, 0), (-h, h, 0)]),
        ("wall", [(h, h, 0), (h, -h, 0), (h, -h, z), (h, h, z)]),
        ("wall", [(-h, h, 0), (h, h, 0), (h, h, z), (-h, h, z)]),
        ("wall", [(-h, -h, 0), (-h, h, 0), (-h, h, z), (-h, -h, z)]),
        ("wall", [(h, -h, 0), (-h, -h, 0), (-h, -h, z), (h, -h, z)]),
    ]
    for texture, corners in quads:
        p = np.array(corners, dtype=float)
        normal = np.cross(p[1] - p[0], p[3] - p[0])
        shape = c.createVisualShape(
            c.GEOM_MESH,
            vertices=p.tolist(),
            indices=[0, 1, 2, 0, 2, 3],
            uvs=[(0, 0), (1, 0), (1, 1), (0, 1)],
            normals=[(normal / np.linalg.norm(normal)).tolist()] * 4,
            rgbaColor=[1, 1, 1, 1],
        )
        body = c.createMultiBody(baseMass=0.0, baseVisualShapeIndex=shape)
        c.changeVisualShape(body, -1, textureUniqueId=textures[texture])
    vertices, indices = sphere_mesh(radius)
    sphere = c.createVisualShape(
        c.GEOM_MESH,
        vertices=vertices.tolist(),
        indices=indices.tolist(),
        normals=(vertices / radius).tolist(),
        rgbaColor=[v / 255.0 for v in rgb] + [1.0],
    )
    return c.createMultiBody(baseMass=0.0, baseVisualShapeIndex=sphere, basePosition=[0, 0, -100])


def sphere_mesh(
    radius: float, rings: int = 32, segments: int = 64
) -> tuple[np.ndarray, np.ndarray]:
    """A fine UV sphere: vertices (V, 3) and triangle indices (3 T,), counter-clockwise.

    PyBullet's own sphere is a coarse polygon; this one's outline is within 0.1 % of a circle.
    """
    theta = np.linspace(0.0, np.pi, rings + 1)[:, None]
    phi = np.linspace(0.0, 2.0 * np.pi, segments + 1)[None, :]
    xyz = np.stack(
        [np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta) + 0 * phi], -1
    )
    vertices = radius * xyz.reshape(-1, 3)
    i, j = np.meshgrid(np.arange(rings), np.arange(segments), indexing="ij")
    a = i * (segments + 1) + j
    b = a + segments + 1
    triangles = np.concatenate([np.stack([a, b, a + 1], -1), np.stack([a + 1, b, b + 1], -1)])
    return vertices, triangles.reshape(-1).astype(int)
