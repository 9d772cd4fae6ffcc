"""`vtrack simulate`: the command line of the ROS-free closed loop
(:mod:`vtrack_ros.closed_loop`): its options, the one-line summary it prints, the files it
writes (``--out``: summary.json, timeseries.npz), and the marker target's loop
(``--target marker``, :mod:`vtrack_ros.core.marker_loop`).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

from vtrack_ros.check_robot import start_warnings
from vtrack_ros.closed_loop import X_HAT_CONVERGED_M, run
from vtrack_ros.core.gains import CONTROLLER_TYPES, Gains
from vtrack_ros.core.plant import JointSensor
from vtrack_ros.core.trajectories import TrajectorySpec, make_trajectory
from vtrack_ros.sim_config import SimSettings, load_config


def one_line(s: dict[str, Any], settle: float) -> str:
    """The summary as printed: errors (— where the run ended before ``settle`` or before any
    sample), flags, and why a run ended early."""

    def num(key: str) -> str:
        return "—" if s[key] is None else f"{s[key]:.3f}"

    excess = s["joint_limit_excess_rad"]
    return (
        f"{s['controller']} on {s['trajectory']} ({s['robot']}): RMS {num('image_error_rms_px')} "
        f"px, max {num('image_error_max_px')} px (t ≥ {settle:g} s), settle {s['settle_time_s']}, "
        f"torque peak {num('torque_peak_nm')} N m"
        + (", DIVERGED" if s["diverged"] else "")
        + (f" ({s['failure']})" if s.get("failure") else "")
        + (f", target lost {len(s['lost'])} times" if s["lost"] else "")
        + (f", joints beyond their limits [rad]: {excess}" if excess else "")
    )


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="vtrack simulate", description=__doc__)
    p.add_argument("--robot", default="arm3dof", help="NAME (config/robots/) or FILE.yaml")
    p.add_argument(
        "--controller",
        choices=CONTROLLER_TYPES,
        default=None,
        help="the law (default: the config's controller_type, else paper)",
    )
    p.add_argument(
        "--trajectory", default="circle",
        help="static|circle|figure8|random|steps|approach|FILE.csv",
    )  # fmt: skip
    p.add_argument(
        "--target", choices=("point", "marker"), default="point",
        help="point: one feature point; marker: the 4 corners of a square marker held by the "
        "N-point law (core/marker_loop.py; --controller paper or kinematic_ibvs)",
    )  # fmt: skip
    p.add_argument("--trajectory-relative", action="store_true", help="CSV gives offsets")
    p.add_argument("--amplitude", type=float, default=0.04, help="m")
    p.add_argument("--frequency", type=float, default=0.3, help="Hz")
    p.add_argument("--duration", type=float, default=20.0, help="s")
    p.add_argument("--param-scale", type=float, default=1.0)
    p.add_argument("--depth-scale", type=float, default=None)
    p.add_argument("--payload", type=float, default=0.0, help="kg at the camera, unknown")
    p.add_argument("--noise-px", type=float, default=0.0)
    p.add_argument("--quantization-px", type=float, default=0.0)
    p.add_argument("--latency-steps", type=int, default=0)
    plant = p.add_argument_group("a plant that is not the controller's model")
    plant.add_argument("--plant-urdf", default="", help="the plant's URDF (same joints)")
    plant.add_argument(
        "--param-error", type=float, default=0.0, help="F: each plant parameter × (1 ± ≤ F)"
    )
    plant.add_argument("--coulomb", type=float, default=0.0, help="N m, dry friction")
    plant.add_argument("--stiction", type=float, default=0.0, help="N m, break-away torque")
    plant.add_argument("--encoder-bits", type=int, default=0, help="per revolution; 0 = exact")
    plant.add_argument(
        "--velocity-source", choices=JointSensor.SOURCES, default="exact",
        help="q̇ the controller sees: exact, or differentiated from the measured positions",
    )  # fmt: skip
    plant.add_argument(
        "--velocity-filter", type=float, default=0.0, help="Hz, low-pass of a differentiated q̇"
    )
    plant.add_argument("--torque-noise", type=float, default=0.0, help="N m, σ per joint")
    plant.add_argument(
        "--x-hat-offset", type=float, default=0.0, help="m, x̂(0) off the first measured ray"
    )
    calib = p.add_argument_group("a calibration the controller is told wrong (the world's kept)")
    calib.add_argument(
        "--intrinsics-error", type=float, default=0.0, help="F: the controller's fx, fy × (1 + F)"
    )
    calib.add_argument(
        "--principal-point-offset", type=float, default=0.0, help="px added to its cx, cy"
    )
    calib.add_argument(
        "--hand-eye-error", type=float, nargs=2, default=(0.0, 0.0), metavar=("DEG", "MM"),
        help="its hand-eye turned DEG about and shifted MM along the optical frame's (1,1,1)/√3",
    )  # fmt: skip
    timing = p.add_argument_group("timing: when each command reaches the plant")
    timing.add_argument(
        "--actuation-delay", type=float, default=0.0, help="s from a sample to its command acting"
    )
    timing.add_argument(
        "--timer-jitter", type=float, default=0.0, help="s, random extra delay of each tick"
    )
    timing.add_argument(
        "--prediction", type=float, default=None,
        help="s, the controller's prediction (default: the config's, or when it gives none the "
        "actuation delay + half the jitter)",
    )  # fmt: skip
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--settle", type=float, default=None, help="s (default: half the run)")
    p.add_argument("--config", default=None, help="YAML (default: config/controller.yaml)")
    p.add_argument("--out", default=None, help="directory for summary.json, timeseries.npz")
    return p


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        gains, sim = load_config(args.config)
        spec = TrajectorySpec(
            kind=args.trajectory,
            amplitude=args.amplitude,
            frequency=args.frequency,
            seed=args.seed,
            relative=args.trajectory_relative,
        )
        make_trajectory(spec)
        if args.target == "marker":
            return marker_main(args, gains, spec, sim.get("controller_type", "paper"))
        settings = replace(
            SimSettings(**sim),
            robot=args.robot,
            duration=args.duration,
            trajectory=spec,
            controller_type=args.controller or sim.get("controller_type", "paper"),
            param_scale=args.param_scale,
            depth_scale=args.depth_scale,
            payload_kg=args.payload,
            noise_px=args.noise_px,
            quantization_px=args.quantization_px,
            latency_steps=args.latency_steps,
            plant_urdf=args.plant_urdf,
            param_error=args.param_error,
            coulomb=args.coulomb,
            stiction=args.stiction,
            encoder_bits=args.encoder_bits,
            velocity_source=args.velocity_source,
            velocity_filter_hz=args.velocity_filter,
            torque_noise=args.torque_noise,
            x_hat_offset=args.x_hat_offset,
            intrinsics_error=args.intrinsics_error,
            principal_point_offset=args.principal_point_offset,
            hand_eye_error_deg=args.hand_eye_error[0],
            hand_eye_error_mm=args.hand_eye_error[1],
            actuation_delay=args.actuation_delay,
            timer_jitter=args.timer_jitter,
            prediction=args.prediction,
            seed=args.seed,
            settle=args.duration / 2 if args.settle is None else args.settle,
        )
        for line in start_warnings(settings.robot, loaded=(gains, sim)):
            print(f"vtrack simulate: {line}", file=sys.stderr)
        result = run(settings, gains)
    except (ValueError, OSError) as exc:
        print(f"vtrack simulate: error: {exc}")
        return 2
    s = result.summary
    print(one_line(s, settings.settle))
    if s["x_hat_error_final_m"] is not None:
        conv = s["x_hat_converged_s"]
        limit = f"{X_HAT_CONVERGED_M * 1000:g} mm"
        print(
            f"|x̂ − x|: {s['x_hat_error_final_m'] * 1000:.2f} mm at the end, "
            + (f"below {limit} from t = {conv:.2f} s" if conv is not None else f"not below {limit}")
        )
    if args.out:
        result.save(Path(args.out))
        print(f"wrote {args.out}/summary.json and timeseries.npz")
    return 1 if s["diverged"] else 0


def marker_main(
    args: argparse.Namespace, gains: Gains, spec: TrajectorySpec, configured: str
) -> int:
    """`vtrack simulate --target marker`: one run of :func:`run_marker` (the ideal
    measurement of the marker loop: the options of the plant, the timing and the image do
    not apply to it; a calibration error is refused), its summary printed and with ``--out``
    written to summary.json.
    ``configured``: the config's controller_type, the law when --controller names none."""
    from vtrack_ros.core.marker_loop import MarkerSettings, run_marker

    if args.intrinsics_error or args.principal_point_offset or any(args.hand_eye_error):
        raise ValueError(
            "--target marker takes no --intrinsics-error, --principal-point-offset or "
            "--hand-eye-error: its controller is told the world's camera"
        )
    laws = {"paper": "paper", "kinematic_ibvs": "ibvs_constant"}
    law = args.controller or configured
    if law not in laws:
        raise ValueError(f"--target marker runs --controller {' or '.join(laws)}, not {law}")
    settle = args.duration / 2 if args.settle is None else args.settle
    settings = MarkerSettings(
        robot=args.robot, law=laws[law], trajectory=spec,
        param_scale=args.param_scale, duration=args.duration, settle=settle,
    )  # fmt: skip
    s = run_marker(settings, gains).summary
    print(
        f"{s['law']} on {s['trajectory']} ({s['robot']}, marker of {s['points']} points): "
        f"RMS {s['point_rms_px']:.3f} px over the points, distance {s['distance_rms_m'] * 1e3:.3f}"
        f" mm RMS, roll {math.degrees(s['roll_rms_rad']):.4f}° RMS (t ≥ {settle:g} s)"
        + (", DIVERGED" if s["diverged"] else "")
    )
    if args.out:
        Path(args.out).mkdir(parents=True, exist_ok=True)
        (Path(args.out) / "summary.json").write_text(json.dumps(s, indent=2) + "\n")
        print(f"wrote {args.out}/summary.json")
    return 1 if s["diverged"] else 0
