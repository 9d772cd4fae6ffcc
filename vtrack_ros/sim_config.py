"""The settings of a ROS-free run: :class:`SimSettings` and the YAML files that set them.

:func:`load_config` reads the same parameter files the controller node reads, checked by the
node's own parameter spec, so `vtrack simulate`, `vtrack check-robot` and the node agree on
what a file means.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import yaml

from vtrack_ros.core.gains import Gains
from vtrack_ros.core.trajectories import TrajectorySpec
from vtrack_ros.nodes.controller_params import GAIN_NAMES, PARAMS
from vtrack_ros.paths import config_path


@dataclass(frozen=True)
class SimSettings:
    """Everything about a run except the gains."""

    duration: float = 20.0
    control_period: float = 0.01
    physics_period: float = 0.001
    robot: str = "arm3dof"  # a robot description: name under config/robots/ or a YAML file
    q0: tuple[float, ...] | None = None  # start pose; None: the description's
    trajectory: TrajectorySpec = field(default_factory=TrajectorySpec)  # centre and plane:
    # the description's target_center and target_plane replace the spec's
    controller_type: str = "paper"
    param_scale: float = 1.0  # every dynamic parameter of the controller's model × this
    depth_scale: float | None = None  # initial x̂ on the first ray at this × the true depth
    payload_kg: float = 0.0  # unknown mass at the camera (plant only)
    noise_px: float = 0.0
    quantization_px: float = 0.0
    latency_steps: int = 0
    rate_estimator: str = "ego_motion"  # or "polyfit"
    rate_window: float = 0.1
    rate_degree: int = 2
    max_image_accel: float = 5000.0
    seed: int = 0
    settle: float = 10.0
    # a plant that is not the controller's model
    plant_urdf: str = ""  # the plant's own URDF (same joints); default: the controller's
    param_error: float = 0.0  # each plant parameter × (1 ± up to this), seeded (core/perturb)
    coulomb: float = 0.0  # [N m] dry friction of every plant joint while it slides
    stiction: float = 0.0  # [N m] break-away torque of a stuck joint (at least coulomb)
    encoder_bits: int = 0  # counts per revolution 2^bits of the measured q; 0 = exact
    velocity_source: str = "exact"  # or "differentiated" from the (quantised) positions
    velocity_filter_hz: float = 0.0  # first-order low-pass of a differentiated q̇; 0 = none
    torque_noise: float = 0.0  # [N m] σ of the torque error per joint, drawn each period
    x_hat_offset: float = 0.0  # [m] x̂(0) moved this far perpendicular to the first ray
    # the controller's calibration against the world's (core/camera.py miscalibrated)
    intrinsics_error: float = 0.0  # the controller's fx, fy × (1 + this)
    principal_point_offset: float = 0.0  # [px] added to the controller's cx, cy
    hand_eye_error_deg: float = 0.0  # [°] the controller's hand-eye turned about a fixed axis
    hand_eye_error_mm: float = 0.0  # [mm] and shifted along it
    # timing: actuation delay, timer jitter, prediction
    actuation_delay: float = 0.0  # [s] from the sample to its command acting on the plant
    timer_jitter: float = 0.0  # [s] each tick's extra delay, uniform in [0, this]
    # [s] the controller's prediction; None: the gains', or, when they give none, the delay
    # this run models (see known_delay_prediction)
    prediction: float | None = None


def load_config(path: str | Path | None) -> tuple[Gains, dict[str, Any]]:
    """Gains and sim settings from a YAML file: a ROS parameter file (``controller:`` /
    ``ros__parameters:``, plus an optional ``simulate:`` section) or a flat mapping.

    A key is a controller-node parameter, checked by the node's own spec
    (:data:`vtrack_ros.nodes.controller_params.PARAMS`), or a :class:`SimSettings` field. The
    node's parameters this simulation does not use are accepted; for a file given (not the
    default) they are named in one line on stderr. Raises ValueError naming the file and the
    key for an unknown key or a value its spec refuses."""
    source = Path(path or config_path("controller.yaml"))
    data = yaml.safe_load(source.read_text()) or {}
    if not isinstance(data, dict):
        raise ValueError(f"{source}: expected a mapping of settings")
    flat: dict[str, Any] = {}
    for section in ("controller", "simulate"):
        block = data.pop(section, None)
        if isinstance(block, dict):
            flat.update(block.get("ros__parameters", block))
    flat.update(data)
    specs = {spec.name: spec for spec in PARAMS}
    sim_names = {f.name for f in fields(SimSettings)} - set(GAIN_NAMES)  # prediction: a gain
    unknown = sorted(set(flat) - set(specs) - sim_names)
    if unknown:
        raise ValueError(f"unknown setting {unknown[0]!r} in {source}")
    try:
        checked = {k: specs[k].check(v) if k in specs else v for k, v in flat.items()}
        gains = Gains().with_values(**{k: v for k, v in checked.items() if k in GAIN_NAMES})
    except ValueError as exc:  # ParameterError and GainError name the parameter
        raise ValueError(f"{source}: {exc}") from None
    unused = [k for k in checked if k not in GAIN_NAMES and k not in sim_names]
    if path is not None and unused:
        print(
            f"vtrack simulate: {source}: ignoring {', '.join(unused)} (the controller node's; "
            "the simulation takes the robot, camera and timing from its robot description "
            "and options)",
            file=sys.stderr,
        )
    return gains, {k: v for k, v in checked.items() if k in sim_names}
