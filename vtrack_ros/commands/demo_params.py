"""``vtrack demo``'s options as the nodes' parameters, and the parameter files of each node.

:func:`node_parameters` is what the options set per node (written to ``OUT/params.yaml``,
given last); :func:`parameter_files` the package's config file of each node, then the
``--config`` overrides that apply. Also used without the demo: :func:`robot_parameters` by
the launch file and the bridge bench, :func:`realtime_parameters` by the stall tests.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import yaml

from vtrack_ros import topics
from vtrack_ros.core.description import RobotDescription, load_description
from vtrack_ros.core.trajectories import KINDS
from vtrack_ros.nodes import recorder_node
from vtrack_ros.paths import config_path

CONFIG_FILES = {"sim_bridge": "sim.yaml", "vision": "vision.yaml", "controller": "controller.yaml"}


def nested(flat: dict[str, Any]) -> dict[str, Any]:
    """``{"a.b": 1}`` -> ``{"a": {"b": 1}}``, the layout of ROS parameter files."""
    out: dict[str, Any] = {}
    for key, value in flat.items():
        *parents, leaf = key.split(".")
        node = out
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
    return out


def trajectory_parameters(name: str, relative: bool) -> dict[str, Any]:
    """Bridge parameters for ``--trajectory NAME|FILE.csv``; raises ValueError if unknown.

    A file is looked for as given, then under the package's config/ and config/trajectories/.
    """
    if name in KINDS:
        return {"trajectory.kind": name, "trajectory.relative": relative}
    path = Path(name)
    if not path.is_file():
        for candidate in (name.removeprefix("config/"), f"trajectories/{name}"):
            try:
                path = config_path(candidate)
                break
            except FileNotFoundError:
                continue
        else:
            raise ValueError(f"trajectory {name!r}: not one of {', '.join(KINDS)} nor a file")
    return {
        "trajectory.kind": "csv",
        "trajectory.csv": str(path.resolve()),
        "trajectory.relative": relative,
    }


def robot_parameters(robot: RobotDescription) -> dict[str, dict[str, Any]]:
    """A robot description as the bridge's and the controller's own parameters:
    the same URDF, controlled joints and camera mount for both; the start pose and where the
    target moves for the bridge (the controller's posture is the first joint state)."""

    def mount() -> dict[str, Any]:  # fresh lists per node: YAML anchors break ROS's parser
        return {"joints": list(robot.joints), "hand_eye": robot.hand_eye_list}

    return {
        "sim_bridge": {
            "urdf": str(robot.urdf_path),
            "camera_link": robot.camera_link,
            "initial_positions": robot.q0.tolist(),
            "trajectory.center": robot.target_center.tolist(),
            "trajectory.plane": robot.target_plane.tolist(),
            **mount(),
        },
        "controller": {
            "urdf_path": str(robot.urdf_path),
            "camera_frame": robot.camera_link,
            **mount(),
        },
    }


# s: the fixed part of the controller's prediction in realtime (prediction_measured adds the
# joint state's age at each step): a command acts from the physics step it reaches the bridge,
# the joint state's and the command's transport plus the compute after the joint state came.
REALTIME_PREDICTION = 0.003
# In realtime the nodes of the control loop run at a higher priority (nice -10 where
# permitted), as a robot's control stack does: on a machine loaded by other work (another
# demo, a test suite) their 1 core was shared evenly with it, the controller then stalled
# 30-50 ms, holding a corrective torque that long, and the loop diverged.
REALTIME_LOOP = ("vision", "controller")
REALTIME_NICE = -10
# The simulator runs SIM_YIELD nice levels below the loop (nice 0 beside a loop at -10, 10
# when the loop could not be raised: lowering needs no privilege). Where the machine cannot
# run the loop and the simulation at 1x, the bridge falls behind the wall clock and slows
# down (its pacing), instead of taking the CPU from the vision node, which a bridge at the
# loop's priority starves on two cores.
SIM_YIELD = 10


def realtime_nice(name: str, loop_nice: int) -> int:
    """The nice value node ``name`` asks for in realtime, ``loop_nice`` being what the loop
    nodes got (0 without CAP_SYS_NICE)."""
    if name in REALTIME_LOOP:
        return REALTIME_NICE
    return loop_nice + SIM_YIELD if name == "sim_bridge" else 0


def realtime_parameters(timer: bool) -> dict[str, dict[str, Any]]:
    """What realtime sets per node, beyond the bridge's ``time_mode`` (``--realtime``, and
    test_stalls): the bridge starts physics at the vision's first feature (its first frames
    take longest); the controller
    predicts its measured delay (a command acts when it reaches the bridge, not at its
    sample's time) and, stepping on joint states, steps at once (sync_wait 0: waiting for a
    frame 5-30 ms late on a loaded machine left every other joint state unanswered)."""
    controller: dict[str, Any] = {
        "prediction": REALTIME_PREDICTION,
        "prediction_measured": True,
        **({} if timer else {"sync_wait": 0.0}),
    }
    return {
        "sim_bridge": {"time_mode": "realtime", "startup_feature": True},
        "controller": controller,
    }


def paced(args: argparse.Namespace) -> bool:
    """Whether the bridge follows the wall clock (``--realtime`` or ``--wallclock``)."""
    return bool(args.realtime or args.wallclock)


def time_mode(args: argparse.Namespace) -> str:
    return "wallclock" if args.wallclock else "realtime" if args.realtime else "lockstep"


def node_parameters(args: argparse.Namespace, bag: Path) -> dict[str, dict[str, Any]]:
    """What the options set, per node (``OUT/params.yaml``); unset options leave the config's."""
    sim_time = not args.wallclock  # the bridge's /clock, also in realtime (paced at <= 1x)
    timer = bool(args.timer or args.wallclock)
    bridge: dict[str, Any] = {
        "use_sim_time": sim_time,
        "time_mode": time_mode(args),
        "duration": args.duration,
        # period 0 once the controller, vision and the recorder are matched (see sim_bridge)
        "startup_subscribers": {
            "joint_states": 2,
            "image": 2 if args.record_images else 1,
            "camera_info": 3,
            "ground_truth": 1,
        },
    }
    if args.trajectory:
        bridge.update(trajectory_parameters(args.trajectory, args.trajectory_relative))
    elif args.trajectory_relative:
        bridge["trajectory.relative"] = True
    if args.renderer:
        bridge["renderer"] = args.renderer
    if args.seed is not None:
        bridge.update({"trajectory.seed": args.seed, "image.seed": args.seed})
    controller: dict[str, Any] = {"use_sim_time": sim_time, "sync_inputs": not timer}
    vision: dict[str, Any] = {"use_sim_time": sim_time}
    if paced(args):
        realtime = realtime_parameters(timer)
        bridge.update({**realtime["sim_bridge"], "time_mode": time_mode(args)})
        controller.update(realtime["controller"])
        if args.real_time_factor is not None:
            bridge["real_time_factor"] = args.real_time_factor
    if args.controller:
        controller["controller_type"] = args.controller
    if args.param_scale is not None:
        controller["phi0_scale"] = args.param_scale
    if args.robot:
        robot = robot_parameters(load_description(args.robot))
        bridge.update(robot["sim_bridge"])
        controller.update(robot["controller"])
    if args.thread_priority is not None:
        controller["thread_priority"] = vision["thread_priority"] = args.thread_priority
    recorder: dict[str, Any] = {
        "use_sim_time": sim_time,
        "output": str(bag),
        "poll_period": 0.1,
        "diagnostics_period": 0.25,  # its matched-publisher counts tell when to start the bridge
    }
    if args.record_images:
        recorder["topics"] = [*recorder_node.RECORDED, topics.IMAGE]
    return {
        "sim_bridge": bridge,
        "vision": vision,
        "controller": controller,
        "recorder": recorder,
    }


def parameter_files(overrides: list[str]) -> dict[str, list[Path]]:
    """Per node: the package's config file, then the ``--config`` overrides that apply."""
    files = {name: [config_path(f)] for name, f in CONFIG_FILES.items()}
    files["recorder"] = []
    for item in overrides:
        path = Path(item)
        if path.is_dir():
            for name, f in CONFIG_FILES.items():
                if (path / f).is_file():
                    files[name].append((path / f).resolve())
            if (path / "recorder.yaml").is_file():
                files["recorder"].append((path / "recorder.yaml").resolve())
        elif path.is_file():
            data = yaml.safe_load(path.read_text())
            if not isinstance(data, dict):
                raise ValueError(
                    f"--config {path}: not a ROS parameter file (node: ros__parameters)"
                )
            for name in files:
                if name in data or "/**" in data:
                    files[name].append(path.resolve())
            unknown = set(data) - set(files) - {"/**"}
            if unknown:
                print(f"vtrack demo: {path}: no node named {sorted(unknown)}", file=sys.stderr)
        else:
            raise ValueError(f"--config {item}: no such file or directory")
    return files
