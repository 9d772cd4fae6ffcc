"""Parameters of the bridge node (declared with description and range) and the world they make.

The robot: ``urdf`` (a path, ``file://`` or ``package://`` URI), ``joints`` (controlled; the
URDF's other movable joints are locked at ``initial_positions``), the camera's mount
``camera_link`` + ``hand_eye`` as the controller takes it, or ``camera_frame`` alone, an
optical frame of the URDF.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sim_bridge.brake import ACTIONS
from sim_bridge.render import ENCODINGS
from sim_bridge.world import RENDERERS, ImageOptions, World, WorldConfig
from vtrack_ros import topics
from vtrack_ros.core.camera import hand_eye_pose
from vtrack_ros.core.robot import ModelError
from vtrack_ros.core.trajectories import KINDS, TrajectorySpec, make_trajectory
from vtrack_ros.nodes.params import EXECUTOR, Param, ParameterError
from vtrack_ros.paths import config_path

PARAMS = (
    Param(
        "urdf",
        "",
        "URDF of the arm: a path, file:// or package:// URI; empty: the package's "
        "config/arm3dof.urdf",
    ),
    Param(
        "joints",
        ["joint1", "joint2", "joint3"],
        "controlled joints, listed root to tip (the order of joint states and effort arrays); "
        "[] = every movable joint of the URDF; the others are locked at initial_positions",
    ),
    Param(
        "camera_link",
        "",
        "link the camera is mounted on, at hand_eye; empty: camera_frame",
    ),
    Param(
        "camera_frame",
        "camera_optical_frame",
        "URDF frame of the camera when camera_link is empty (with hand_eye)",
    ),
    Param(
        "hand_eye",
        [],
        "optical frame (+z forward, +x right, +y down) in the camera link, 4x4 row-major; "
        "[] = identity",
        lengths=(0, 16),
    ),
    Param(
        "initial_positions",
        [0.05, 0.0, 0.0],
        "joint angles at t = 0 [rad]: of the joints, or of every movable joint of the URDF, "
        "root to tip (each chain's order, whatever the order of the URDF file)",
    ),
    Param("physics_rate", 1000.0, "physics steps per second [Hz]", min=100.0, max=100000.0),
    Param("control_period", 0.01, "period of joint states and commands [s]", 0.0005, 1.0),
    Param("camera_rate", 100.0, "frames per second; a divisor of 1/control_period", 0.1, 1000.0),
    Param(
        "time_mode",
        "lockstep",
        "lockstep (sim time, waits for each command), realtime (sim time paced to the wall "
        "clock at <= 1x) or wallclock (wall-clock stamps, drops physics that falls behind)",
        choices=("lockstep", "realtime", "wallclock"),
    ),
    Param(
        "real_time_factor",
        1.0,
        "realtime: sim seconds per wall second the physics is paced to; below 1 on a machine "
        "that cannot run the loop at 1x (as Gazebo's real_time_factor)",
        min=0.01,
        max=1.0,
        read_only=True,
    ),
    Param(
        "actuation_delay",
        0.0,
        "a command acts this long after the sample it was computed from [s] (physics steps)",
        0.0,
        10.0,
    ),
    Param("diagnostics_period", 1.0, "period of /diagnostics [wall s]", 0.01, 3600.0),
    Param(
        "lockstep_timeout",
        1.0,
        "lockstep: wall s to wait for a command, then the command_timeout_action",
        0.01,
        60.0,
    ),
    Param(
        "startup_timeout",
        30.0,
        "wall s to wait for a controller before t = 0 (0: none); realtime: for its first "
        "command and a camera subscriber, holding the arm still",
        0.0,
        3600.0,
    ),
    Param(
        "startup_feature",
        False,
        f"realtime: physics also waits for a first {topics.FEATURE} (the vision node sees "
        "the target: the loop is complete, so the target does not move away meanwhile)",
    ),
    *(
        Param(
            f"startup_subscribers.{name}",
            least,
            f"lockstep: {topic} subscriptions to match before t = 0 (with a recorder: +1)",
            least,
            100,
        )
        for name, topic, least in (
            ("joint_states", topics.JOINT_STATES, 1),
            ("image", topics.IMAGE, 0),
            ("camera_info", topics.CAMERA_INFO, 0),
            ("ground_truth", topics.GROUND_TRUTH, 0),
        )
    ),
    Param(
        "command_timeout",
        0.5,
        "realtime/wallclock/paused: the command_timeout_action once the latest command is "
        "older [s]",
        0.001,
        10.0,
    ),
    Param(
        "command_timeout_action",
        "hold",
        "once commands stop (command_timeout, lockstep_timeout), as a driver's safety stop: "
        "hold (the position where they stopped: PD plus the model's gravity) or zero (torque: "
        "the arm falls)",
        choices=ACTIONS,
    ),
    Param("duration", 0.0, "sim seconds after which the node exits 0 (0: run until stopped)", 0.0),
    Param("paused", False, "withhold /joint_states (fault injection); settable at run time"),
    Param("trajectory.kind", "circle", "target motion", choices=(*KINDS, "csv")),
    Param("trajectory.csv", "", "t,x,y,z file for kind csv (absolute, or relative to config/)"),
    Param(
        "trajectory.center", [0.72, 0.0, 0.15], "centre of the motion, base frame [m]", lengths=(3,)
    ),
    Param("trajectory.amplitude", 0.04, "radius / half-width / step size [m]", 0.0, 2.0),
    Param(
        "trajectory.frequency",
        0.3,
        "rate of circle and figure8, bandwidth of random [Hz]",
        0.0,
        20.0,
    ),
    Param(
        "trajectory.plane",
        [0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        "two base-frame axes of the motion plane",
        lengths=(6,),
    ),
    Param(
        "trajectory.step_period", 4.0, "time between steps [s]", 0.01, 1000.0, exclusive_min=True
    ),
    Param("trajectory.seed", 0, "seed of the random trajectory", 0),
    Param("trajectory.relative", False, "csv: offsets from the centre instead of positions"),
    Param("target.radius", 0.01, "radius of the target sphere [m]", 0.001, 0.5),
    Param(
        "target.rgb", [220.0, 30.0, 30.0], "colour of the target sphere", 0.0, 255.0, lengths=(3,)
    ),
    Param("camera.fx", 2182.0, "focal length alpha [px]", 1.0, 1e5),
    Param("camera.fy", 2186.0, "focal length gamma [px]", 1.0, 1e5),
    Param("camera.cx", 340.0, "principal point u0 [px]", -1e4, 1e4),
    Param("camera.cy", 199.0, "principal point v0 [px]", -1e4, 1e4),
    Param("camera.width", 640, "image width [px]", 16, 4096),
    Param("camera.height", 400, "image height [px]", 16, 4096),
    Param(
        "renderer",
        "fast",
        "fast (analytic sphere) or tiny (PyBullet TinyRenderer)",
        choices=RENDERERS,
    ),
    Param("image.noise_sigma", 0.0, "Gaussian image noise [grey levels]", 0.0, 100.0),
    Param("image.motion_blur", False, "average views across the exposure"),
    Param("image.exposure", 0.004, "exposure time with motion blur [s]", 0.0, 1.0),
    Param("image.drop_probability", 0.0, "probability that a frame is lost", 0.0, 1.0),
    Param(
        "image.latency_frames",
        0,
        "frames of camera latency (a frame is published that many frames late, stamped with "
        "its capture time)",
        0,
        100,
    ),
    Param("image.seed", 0, "seed of noise and dropped frames", 0),
    Param(
        "image.encoding",
        "rgb8",
        "rgb8, or bayer_rggb8 (a raw camera's mosaic: a third of the bytes)",
        choices=ENCODINGS,
    ),
    EXECUTOR,
)


def multiple(x: float, unit: float) -> int | None:
    """x / unit when it is (nearly) a whole number >= 1, else None."""
    n = round(x / unit)
    return n if n >= 1 and abs(n * unit - x) <= 1e-9 * max(1.0, x) else None


def camera_link(p: dict[str, Any]) -> str:
    """The link the camera is mounted on: ``camera_link``, or ``camera_frame`` when it is empty."""
    return p["camera_link"] or p["camera_frame"]


PARAMETER_OF = {"urdf": "urdf", "joints": "joints", "q0": "initial_positions"}  # ModelError.key


def make_world(p: dict[str, Any], config: WorldConfig) -> World:
    """The world of ``config`` (made from ``p``); raises ParameterError naming the parameter at
    fault (a URDF that cannot be used: 'urdf')."""
    try:
        return World(config)
    except ModelError as exc:
        name = camera_parameter(p) if exc.key == "camera_link" else PARAMETER_OF.get(exc.key)
        raise ParameterError(f"parameter '{name or 'urdf'}': {exc}") from None
    except ValueError as exc:  # the rest was checked in world_config
        raise ParameterError(f"parameter 'urdf': {exc}") from None


def camera_parameter(p: dict[str, Any]) -> str:
    """The parameter that names the camera's link: ``camera_link``, else ``camera_frame``."""
    return "camera_link" if p["camera_link"] else "camera_frame"


def world_config(p: dict[str, Any]) -> WorldConfig:
    """WorldConfig from the checked parameters; raises ParameterError naming a bad one."""
    kind = p["trajectory.kind"]
    if kind == "csv":
        name = p["trajectory.csv"]
        if not name:
            raise ParameterError("parameter 'trajectory.csv': needed for trajectory.kind csv")
        try:
            kind = name if name.startswith("/") else str(config_path(name))
        except FileNotFoundError as exc:
            raise ParameterError(f"parameter 'trajectory.csv': {exc}") from None
    plane = p["trajectory.plane"]
    spec = TrajectorySpec(
        kind=kind,
        center=tuple(p["trajectory.center"]),
        amplitude=p["trajectory.amplitude"],
        frequency=p["trajectory.frequency"],
        plane=(tuple(plane[:3]), tuple(plane[3:])),
        step_period=p["trajectory.step_period"],
        seed=p["trajectory.seed"],
        relative=p["trajectory.relative"],
    )
    try:
        make_trajectory(spec)
    except ValueError as exc:
        raise ParameterError(f"parameter 'trajectory.csv': {exc}") from None
    try:
        urdf = p["urdf"] or str(config_path("arm3dof.urdf"))
    except FileNotFoundError as exc:
        raise ParameterError(f"parameter 'urdf': {exc}") from None
    try:
        hand_eye = hand_eye_pose(np.reshape(p["hand_eye"], (4, 4)) if p["hand_eye"] else None)
    except ValueError as exc:
        raise ParameterError(f"parameter 'hand_eye': {exc}") from None
    if len(set(p["joints"])) != len(p["joints"]):
        raise ParameterError(f"parameter 'joints': a joint is named twice in {p['joints']}")
    return WorldConfig(
        urdf=urdf,
        camera_frame=camera_link(p),
        hand_eye=tuple(hand_eye.reshape(-1)),
        joints=tuple(p["joints"]),
        q0=tuple(p["initial_positions"]),
        physics_rate=p["physics_rate"],
        intrinsics=(p["camera.fx"], p["camera.fy"], p["camera.cx"], p["camera.cy"]),
        resolution=(p["camera.width"], p["camera.height"]),
        renderer=p["renderer"],
        target_radius=p["target.radius"],
        target_rgb=tuple(round(v) for v in p["target.rgb"]),
        trajectory=spec,
        image=ImageOptions(
            noise_sigma=p["image.noise_sigma"],
            motion_blur=p["image.motion_blur"],
            exposure=p["image.exposure"],
            drop_probability=p["image.drop_probability"],
            latency_frames=p["image.latency_frames"],
            seed=p["image.seed"],
        ),
    )
