"""The controller node's parameters: their declarations (name, default, description, range;
``vtrack params controller``, the README's table and ``vtrack simulate --config``'s checks are
made from ``PARAMS``) and their translation into the core's robot model, gains and camera
mount. No ROS import: the specs load without it."""

from __future__ import annotations

from dataclasses import fields
from typing import Any

import numpy as np

from vtrack_ros.core.camera import Camera, intrinsic_matrix
from vtrack_ros.core.estimators import RATE_ESTIMATORS
from vtrack_ros.core.gains import CONTROLLER_TYPES, GainError, Gains
from vtrack_ros.core.robot import ModelError, RobotModel
from vtrack_ros.nodes.params import EXECUTOR, THREAD_PRIORITY, Param, ParameterError
from vtrack_ros.paths import config_path

G = Gains()  # defaults of the gains
GAIN_NAMES = tuple(f.name for f in fields(Gains))
STRUCTURE = dict(read_only=True)  # fixed at start: changing them needs a new node
LIMITS = ("feature_timeout", "joint_state_timeout", "stamp_tolerance", "fault_retry")

PARAMS = (
    Param("controller_type", "paper", "the paper's controller or a baseline",
          choices=CONTROLLER_TYPES, **STRUCTURE),
    Param("rate_hz", 100.0, "control rate (timer mode) [Hz]", min=1.0, max=10000.0, **STRUCTURE),
    Param("joints", ["joint1", "joint2", "joint3"],
          "controlled joints, the order of the published efforts; [] = all of the URDF",
          **STRUCTURE),
    Param("robot_description", "", "URDF XML (takes precedence over urdf_path)", **STRUCTURE),
    Param("urdf_path", "", "URDF file; empty: the package's config/arm3dof.urdf", **STRUCTURE),
    Param("camera_frame", "camera_optical_frame", "URDF frame the camera is mounted on",
          **STRUCTURE),
    Param("hand_eye", [], "camera pose in camera_frame, 4x4 row-major (16); [] = identity",
          lengths=(0, 16), **STRUCTURE),
    Param("base_frame", "", "frame_id of object_estimate; empty: the URDF's root link",
          **STRUCTURE),
    Param("use_camera_info", True, "take intrinsics and image size from camera_info",
          **STRUCTURE),
    Param("intrinsics", [], "fx, fy, cx, cy [px] overriding camera_info; [] = camera_info",
          lengths=(0, 4), **STRUCTURE),
    Param("image_size", [], "width, height [px] overriding camera_info; [] = camera_info",
          lengths=(0, 2), min=1.0, **STRUCTURE),
    Param("y_d", [], "desired image position u, v [px]; [] = the principal point",
          lengths=(0, 2)),
    Param("phi0", [], "initial φ̂ in the model's order (10 per body, then per joint: "
          "armature, viscous friction, Coulomb friction); [] = the URDF's", **STRUCTURE),
    Param("phi0_scale", 1.0, "factor on the initial φ̂", min=0.0, exclusive_min=True,
          **STRUCTURE),
    Param("x_hat0", [], "initial x̂ in the base frame [m]; [] = on the first measured ray at "
          "nominal_depth", lengths=(0, 3), **STRUCTURE),
    Param("torque_limit", [], "|τ| limit per joint in joints order [N m]; [] = the URDF's",
          min=0.0, exclusive_min=True, **STRUCTURE),
    Param("lam", G.lam, "λ of s_y = ẏ + λ Δy [1/s], per image axis", min=0.0,
          exclusive_min=True, per_axis=2),
    Param("K1", G.K1, "joint gain on s_q [N m s/rad], per joint in joints order; [] = "
          "bandwidth · H(q_posture) from the model", min=0.0, exclusive_min=True, per_axis=0),
    Param("K2", G.K2, "image gain on D̂ᵀ ẑ s_y, per image axis; [] = image_bandwidth · "
          "(D̂ H⁻¹ D̂ᵀ)⁻¹ from the model", min=0.0, per_axis=2),
    Param("bandwidth", G.bandwidth, "K1 from the model: rate of the s_q loop [rad/s]",
          min=0.0, exclusive_min=True),
    Param("image_bandwidth", G.image_bandwidth, "K2 from the model: added rate of ẑ s_y "
          "[rad/s]", min=0.0, exclusive_min=True),
    Param("inertia_floor", G.inertia_floor, "model gains: modes of H lighter than this are "
          "raised toward it as far as the sampled loop allows (h·ω₁·m̃/m ≤ 0.5) [kg m²]",
          min=0.0, exclusive_min=True),
    Param("null_gain", G.null_gain, "posture gain in the null space of D̂ [1/s]; 0 = none",
          min=0.0),
    Param("q_posture", [], "posture of the null-space term and of the model gains, joints "
          "order [rad]; [] = the first measured joint state", **STRUCTURE),
    Param("limit_gain", G.limit_gain, "joint limits: speed toward a limit ≤ limit_gain · "
          "distance [1/s]", min=0.0, exclusive_min=True),
    Param("prediction", G.prediction, "compute the command for the state this far ahead, the "
          "time it takes to act (actuation delay) [s]; 0 = none", min=0.0, max=1.0),
    Param("prediction_measured", False, "add the joint state's age at each step (wall s since "
          "it arrived: the wait for its feature, the timer's phase, a late step; or the clock's "
          "time since its stamp if larger; at most max_prediction in all) to `prediction`, "
          "which is then the fixed part (transport, compute): for a bridge or driver that "
          "applies a command when it arrives; the delay seen in the joint states' effort echo "
          "of the commands instead where that is longer", **STRUCTURE),
    Param("max_prediction", 0.05, "bound on the measured prediction [s]", min=0.0, max=1.0),
    Param("limit_margin", G.limit_margin, "joint limits: closest approach [rad]; a joint within "
          "twice this is held there and reported (WARN)", min=0.0),
    Param("K3", G.K3, "gain of sgn(s_q) [N m], per joint in joints order", min=0.0,
          per_axis=0),
    Param("boundary", G.boundary, "boundary layer of sgn(s_q) [rad/s]; 0 = sgn", min=0.0),
    Param("K4", G.K4, "observer gain [1/s], per image axis", min=0.0, exclusive_min=True,
          per_axis=2),
    Param("adapt_gain", G.adapt_gain, "adaptation gain γ: K5⁻¹ = γ diag(scale²) / h, h the "
          "inertia each parameter acts through at q_posture (README, Gains), each step bounded "
          "for the sampled loop; 0 = none",
          min=0.0),
    Param("coulomb_scale", G.coulomb_scale, "adaptation scale floor of φ̂'s Coulomb friction "
          "parameters [N m] (K5⁻¹ grows with its square); 0 = not adapted, as in the paper's φ",
          min=0.0),
    Param("anti_windup", G.anti_windup, "no adaptation in a period whose torque saturates"),
    Param("physical_projection", G.physical_projection, "project φ̂ onto physically "
          "consistent parameters after each adaptation step (m > 0, inertia about the centre "
          "of mass positive definite, triangle inequality)"),
    Param("accel_weight", G.accel_weight, "weight of the estimated-acceleration part of q̈_r",
          min=0.0, max=1.0),
    Param("pinv_damping", G.pinv_damping, "damping μ of the pseudo-inverse of D̂ [px m/rad]",
          min=0.0, exclusive_min=True),
    Param("phi_bound", G.phi_bound, "|φ̂ − φ̂(0)| ≤ phi_bound · scale; 0 = unbounded", min=0.0),
    Param("ibvs_kv", G.ibvs_kv, "kinematic_ibvs: velocity loop gain [1/s]", min=0.0,
          exclusive_min=True),
    Param("nominal_depth", G.nominal_depth, "depth of the initial x̂ on the first ray [m]",
          min=0.0, exclusive_min=True),
    Param("rate_estimator", "ego_motion", "how ẏ, ÿ are estimated", choices=RATE_ESTIMATORS,
          **STRUCTURE),
    Param("rate_window", 0.1, "window of the rate fit [s]", min=0.0, exclusive_min=True,
          max=10.0, **STRUCTURE),
    Param("rate_degree", 2, "degree of the rate fit", min=1, max=2, **STRUCTURE),
    Param("max_image_accel", 5000.0, "bound on |ÿ| of the rate fit [px/s²]; 0 = none",
          min=0.0, **STRUCTURE),
    Param("feature_timeout", 0.2, "hold when the newest feature is older [s]", min=0.0,
          exclusive_min=True),
    Param("joint_state_timeout", 0.1, "hold when the newest joint state is older [s]",
          min=0.0, exclusive_min=True),
    Param("stamp_tolerance", 0.05, "how far a feature stamp may be ahead of the clock [s]",
          min=0.0),
    Param("fault_retry", 1.0, "s in fault before tracking is tried again; 0 = stay", min=0.0),
    Param("hold_damping", 0.2, "joint damping of the hold torque [N m s/rad]", min=0.0),
    Param("hold_stiffness", 0.0, "hold: stiffness toward the joint position at which hold began "
          "[N m/rad]; 0 = gravity compensation and damping only", min=0.0),
    Param("publish_ros2_control", False, "also publish /effort_controller/commands",
          **STRUCTURE),
    Param("state_decimation", 1, "publish the state topics (image_error, s_y, xi, z_hat, "
          "object_estimate, phi_hat, timing, markers) every Nth period only; the effort "
          "command goes out every period", min=1, max=1000, **STRUCTURE),
    Param("publish_markers", True, "publish /vtrack/markers (x̂, the true target when "
          "/vtrack/ground_truth/object has it, the line of sight) for RViz/Foxglove",
          **STRUCTURE),
    Param("markers_decimation", 4, "publish /vtrack/markers with every Nth publication of the "
          "state topics only (4: 25 Hz of a 100 Hz loop, about the rate RViz draws at; a "
          "MarkerArray each period is a large part of the controller's CPU: docs/results.md, "
          "section 'Speed')",
          min=1, max=1000, **STRUCTURE),
    Param("sync_inputs", False, "step on each joint state (bridge lockstep) instead of a timer",
          **STRUCTURE),
    Param("sync_wait", 0.05, "sync: wall s to wait for the feature of a joint state's stamp; "
          "0: step at once on the newest feature (realtime, where waiting for a frame that "
          "comes 1-3 periods late is actuation delay)", min=0.0, max=10.0, **STRUCTURE),
    Param("stall_timeout", 1.0, "sync: wall s without a joint state before hold and a report "
          "(the sim clock stands still when the bridge is gone)", min=0.0, exclusive_min=True,
          **STRUCTURE),
    Param("diagnostics_period", 1.0, "period of /diagnostics [s]", min=0.01, max=3600.0,
          **STRUCTURE),
    EXECUTOR,
    THREAD_PRIORITY,
)  # fmt: skip


def load_robot(p: dict[str, Any]) -> RobotModel:
    """The controller's robot model; raises ParameterError naming the parameter at fault."""
    source = "robot_description" if p["robot_description"] else "urdf_path"
    try:
        urdf = p["robot_description"] or p["urdf_path"] or str(config_path("arm3dof.urdf"))
        joints = p["joints"] or None
        if joints and len(set(joints)) != len(joints):
            raise ParameterError(f"parameter 'joints': a joint is named twice in {joints}")
        return RobotModel.from_urdf(urdf, p["camera_frame"], joints)
    except (ModelError, FileNotFoundError) as exc:
        text = str(exc)
        name = {"frame": "camera_frame", "joint": "joints"}.get(text.split(" ")[0], source)
        raise ParameterError(f"parameter '{name}': {text}") from None


PER_JOINT = ("K1", "K3")  # per-joint gains, given in the `joints` order


def gains_from(p: dict[str, Any], n: int, base: Gains = G, order: list[int] | None = None) -> Gains:
    """Gains from parameter values (only those named in ``p`` change ``base``).

    ``order`` (n,): the model index of each entry of the `joints` order, so per-joint lists
    (K1, K3), given in that order like the published efforts, go to the model's order."""
    changes = {k: v for k, v in p.items() if k in GAIN_NAMES}
    for name in PER_JOINT:
        value = changes.get(name)
        if order is not None and isinstance(value, list) and len(value) == n:
            model = [0.0] * n
            for k, i in enumerate(order):
                model[i] = value[k]
            changes[name] = model
    for name, value in changes.items():
        try:
            base.with_values(**{name: value}).validated(n)
        except GainError as exc:
            raise ParameterError(f"parameter '{name}': {exc}") from None
    try:
        return base.with_values(**changes).validated(n)
    except GainError as exc:
        raise ParameterError(f"parameters {sorted(changes)}: {exc}") from None


def hand_eye(p: dict[str, Any]) -> np.ndarray:
    """T_ec (4, 4) from the row-major parameter (identity when empty), checked."""
    T = np.asarray(p["hand_eye"], dtype=float).reshape(4, 4) if p["hand_eye"] else np.eye(4)
    try:
        return Camera.from_intrinsics(1.0, 1.0, 0.0, 0.0, T_ec=T).T_ec
    except ValueError as exc:
        raise ParameterError(f"parameter 'hand_eye': {exc}") from None


def _per_joint(name: str, given: list[float], robot: RobotModel, joints: list[str]) -> np.ndarray:
    """A per-joint list given in the ``joints`` order, in the model's order (n,)."""
    if len(given) != robot.n:
        raise ParameterError(
            f"parameter '{name}': {len(given)} values for {robot.n} joints {joints}"
        )
    values = np.empty(robot.n)
    values[[robot.joint_names.index(j) for j in joints]] = given
    return values


def torque_limit(p: dict[str, Any], robot: RobotModel, joints: list[str]) -> np.ndarray:
    """|τ| limit (n,), model order: the parameter's (``joints`` order) or the URDF's."""
    if not p["torque_limit"]:
        return robot.effort_limit
    return _per_joint("torque_limit", p["torque_limit"], robot, joints)


def posture(p: dict[str, Any], robot: RobotModel, joints: list[str]) -> np.ndarray | None:
    """q_posture (n,) in the model's order, or None (the core takes the first measured q)."""
    return _per_joint("q_posture", p["q_posture"], robot, joints) if p["q_posture"] else None


def initial_phi(p: dict[str, Any], robot: RobotModel) -> np.ndarray:
    """φ̂(0) (p,): ``phi0`` or the model's, times ``phi0_scale``."""
    phi = np.asarray(p["phi0"], dtype=float) if p["phi0"] else robot.phi
    if phi.shape != (robot.n_phi,):
        raise ParameterError(
            f"parameter 'phi0': {phi.size} values, the model has {robot.n_phi}: "
            + ", ".join(robot.phi_names)
        )
    return phi * p["phi0_scale"]


def camera_from_params(
    p: dict[str, Any],
    T_ec: np.ndarray,
    k: np.ndarray | None = None,
    size: tuple[int, int] | None = None,
) -> Camera | None:
    """The camera from parameters, completed by camera_info's ``k`` (3, 3) and size; None
    while something is missing. Raises ValueError for a bad ``k``."""
    if not p["use_camera_info"]:
        for name in ("intrinsics", "image_size"):
            if not p[name]:
                raise ParameterError(f"parameter '{name}': needed with use_camera_info false")
    if p["intrinsics"]:
        try:
            intrinsic_matrix(*p["intrinsics"])
        except ValueError as exc:
            raise ParameterError(f"parameter 'intrinsics': {exc}") from None
    fx_fy_cx_cy = p["intrinsics"] or (None if k is None else [k[0, 0], k[1, 1], k[0, 2], k[1, 2]])
    wh = [round(v) for v in p["image_size"]] or (None if size is None else list(size))
    if fx_fy_cx_cy is None or wh is None:
        return None
    return Camera.from_intrinsics(*fx_fy_cx_cy, *wh, T_ec=T_ec)
