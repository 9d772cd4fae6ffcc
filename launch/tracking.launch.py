"""Launch the tracking nodes with the package's parameter files (full ROS 2 installs).

    ros2 launch vtrack_ros tracking.launch.py                       # simulated arm, lockstep
    ros2 launch vtrack_ros tracking.launch.py trajectory:=figure8 controller:=no_adaptation
    ros2 launch vtrack_ros tracking.launch.py trajectory:=trajectories/wave.csv \
        trajectory_relative:=true
    ros2 launch vtrack_ros tracking.launch.py robot:=ur5                    # or panda, FILE.yaml
    ros2 launch vtrack_ros tracking.launch.py sim:=false controller_config:=/path/my_arm.yaml

``sim:=true`` (default) starts the PyBullet bridge (config/sim.yaml) in lockstep on sim time
with the vision node (config/vision.yaml), the controller (config/controller.yaml, stepping on
each joint state) and the recorder (bag in ``bag``; empty: a timestamped directory).
``sim:=false`` starts no bridge: vision and controller on the wall clock (timer at rate_hz)
against a real arm's /joint_states and camera; ``record:=false`` leaves the recorder out.
``robot:=NAME|FILE.yaml`` gives a robot description (config/robots/) to the controller and,
with sim, to the bridge, as ``vtrack demo --robot`` does. The same nodes and files as
``vtrack demo``, which also runs them without ``ros2 launch``.
"""

import os
from pathlib import Path

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from launch import LaunchDescription
from vtrack_ros.core.description import load_description
from vtrack_ros.core.trajectories import KINDS
from vtrack_ros.demo_params import robot_parameters

PACKAGE = "vtrack_ros"
# FASTRTPS_DEFAULT_PROFILES_FILE: 768 kB frames at 100 Hz need the larger shm segment
PROFILE_ENV = "FASTRTPS_DEFAULT_PROFILES_FILE"

ARGUMENTS = (
    ("sim", "true", "true: PyBullet bridge in lockstep sim time; false: a real arm, no bridge"),
    ("robot", "", "robot description NAME (config/robots/) or FILE.yaml for the controller and "
     "the bridge; empty: the config files' arm"),
    ("trajectory", "", f"sim: {'|'.join(KINDS)} or a CSV (absolute or under config/); "
     "empty: sim.yaml's"),
    ("trajectory_relative", "false", "sim, CSV: offsets from the centre"),
    ("controller", "", "controller_type (paper, no_adaptation, no_observer, kinematic_ibvs); "
     "empty: controller.yaml's"),
    ("param_scale", "1.0", "controller's initial dynamic parameters x this"),
    ("duration", "0.0", "sim: sim seconds until the bridge stops (0: until Ctrl-C)"),
    ("renderer", "", "sim: fast or tiny; empty: sim.yaml's"),
    ("use_sim_time", "", "override; empty: true with sim, false without"),
    ("record", "true", "start the recorder"),
    ("bag", "", "recorder output directory; empty: rosbag2_<timestamp>"),
    ("sim_config", "", "extra parameter file for the bridge (after config/sim.yaml)"),
    ("vision_config", "", "extra parameter file for vision (after config/vision.yaml)"),
    ("controller_config", "", "extra parameter file for the controller (after controller.yaml)"),
)  # fmt: skip


def _truthy(text: str) -> bool:
    return text.strip().lower() in ("1", "true", "yes", "on")


def _nodes(context, *_, **__) -> list[Node]:
    def arg(name: str) -> str:
        return LaunchConfiguration(name).perform(context)

    share = Path(get_package_share_directory(PACKAGE))
    config = share / "config"
    sim = _truthy(arg("sim"))
    sim_time = _truthy(arg("use_sim_time")) if arg("use_sim_time") else sim
    common = {"use_sim_time": sim_time}

    def files(default: str, extra: str) -> list[str]:
        return [str(config / default)] + ([extra] if extra else [])

    bridge: dict = {**common, "time_mode": "lockstep", "duration": float(arg("duration"))}
    trajectory = arg("trajectory")
    if trajectory in KINDS:
        bridge["trajectory.kind"] = trajectory
    elif trajectory:
        bridge.update({"trajectory.kind": "csv", "trajectory.csv": trajectory})
    bridge["trajectory.relative"] = _truthy(arg("trajectory_relative"))
    if arg("renderer"):
        bridge["renderer"] = arg("renderer")

    controller: dict = {**common, "sync_inputs": sim, "phi0_scale": float(arg("param_scale"))}
    if arg("controller"):
        controller["controller_type"] = arg("controller")
    if arg("robot"):
        robot = robot_parameters(load_description(arg("robot")))
        bridge.update(robot["sim_bridge"])
        controller.update(robot["controller"])
    recorder: dict = {**common}
    if arg("bag"):
        recorder["output"] = arg("bag")

    env = {PROFILE_ENV: os.environ.get(PROFILE_ENV) or str(config / "fastdds.xml")}
    nodes = [
        Node(
            package=PACKAGE,
            executable="vision",
            name="vision",
            parameters=[*files("vision.yaml", arg("vision_config")), common],
            additional_env=env,
            output="screen",
        ),
        Node(
            package=PACKAGE,
            executable="controller",
            name="controller",
            parameters=[*files("controller.yaml", arg("controller_config")), controller],
            additional_env=env,
            output="screen",
        ),
    ]
    if _truthy(arg("record")):
        nodes.append(
            Node(
                package=PACKAGE,
                executable="recorder",
                name="recorder",
                parameters=[recorder],
                additional_env=env,
                output="screen",
            )
        )
    if sim:
        nodes.append(
            Node(
                package=PACKAGE,
                executable="sim_bridge",
                name="sim_bridge",
                parameters=[*files("sim.yaml", arg("sim_config")), bridge],
                additional_env=env,
                output="screen",
            )
        )
    return nodes


def generate_launch_description() -> LaunchDescription:
    declared = [DeclareLaunchArgument(n, default_value=d, description=t) for n, d, t in ARGUMENTS]
    return LaunchDescription([*declared, OpaqueFunction(function=_nodes)])
