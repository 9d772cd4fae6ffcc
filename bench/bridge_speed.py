"""Speed of the PyBullet bridge: renderers, physics, and the bridge alone in lockstep.

    .venv/bin/python bench/bridge_speed.py [--robot NAME|FILE.yaml] [--seconds 5] [--no-ros]

Prints one table: the world's load time (URDF, meshes, scene, background), frames/s of each
renderer at 640x400 (a moving target), physics steps/s (1 kHz steps with the armature
emulation), the world's real-time factor without ROS (10 physics steps with gravity
compensation and one frame per 10 ms period), and the real-time factor of the bridge node in
lockstep with a trivial in-process responder (zero effort stamped like the joint state),
without and with an extra image subscriber (what the vision node adds to the transport).
``--robot``: the robot description (default arm3dof).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import yaml  # noqa: E402

from sim_bridge.world import ImageOptions, World, WorldConfig  # noqa: E402
from vtrack_ros.core.description import load_description  # noqa: E402
from vtrack_ros.demo_params import robot_parameters  # noqa: E402
from vtrack_ros.nodes.runtime import use_default_dds_profile  # noqa: E402

warnings.filterwarnings("ignore", message="link .* URDF inertia")


def config(robot: str, **changes) -> WorldConfig:
    return WorldConfig.of(load_description(robot), **changes)


def load_time(robot: str, repeats: int = 3) -> float:
    """Median wall s to build the world (URDF with meshes, scene, background image)."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        World(config(robot)).close()
        times.append(time.perf_counter() - start)
    return float(np.median(times))


def renderer_fps(
    renderer: str, frames: int, image: ImageOptions | None = None, robot: str = "arm3dof"
) -> float:
    """Frames/s of rendering (and noise) a target moving on the default circle."""
    image = image or ImageOptions()
    samples = 5 if image.motion_blur else 1
    with World(config(robot, renderer=renderer, image=image)) as world:
        T = world.camera_pose()
        frames_views = [
            [(T, world.target(0.01 * k - 0.001 * i)) for i in range(samples)] for k in range(frames)
        ]
        start = time.perf_counter()
        for views in frames_views:
            world.effects.apply(world.renderer.render(views))
        return frames / (time.perf_counter() - start)


def physics_rate(steps: int, robot: str = "arm3dof") -> float:
    with World(config(robot)) as world:
        tau = np.zeros(len(world.joint_names))
        q, dq = world.arm.state()
        start = time.perf_counter()
        for _ in range(steps):
            q, dq = world.arm.step(q, dq, tau)
        return steps / (time.perf_counter() - start)


def world_rtf(seconds: float, robot: str = "arm3dof") -> float:
    with World(config(robot)) as world:
        start = time.perf_counter()
        while world.t < seconds - 1e-9:
            q = world.state()[0]
            world.step(world.model.gravity(q), 0.01)
            world.capture()
        return seconds / (time.perf_counter() - start)


def bridge_rtf(
    seconds: float, with_image_subscriber: bool, robot: str = "arm3dof"
) -> tuple[float, int]:
    """(real-time factor, lockstep timeouts) of the bridge process with a zero responder."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import Image

    from sim_bridge.responder import ZeroResponder
    from vtrack_ros import topics

    env = dict(os.environ, PYTHONPATH=str(ROOT), PYTHONUNBUFFERED="1")
    params = Path(f"/tmp/bridge_speed_{os.getpid()}.yaml")
    bridge = robot_parameters(load_description(robot))["sim_bridge"]
    params.write_text(yaml.safe_dump({"sim_bridge": {"ros__parameters": bridge}}))
    cmd = [sys.executable, "-m", "vtrack_ros.cli", "node", "sim_bridge", "--ros-args"]
    cmd += ["--params-file", str(params), "-p", f"duration:={seconds}", "-p", "renderer:=fast"]
    proc = subprocess.Popen(
        cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True
    )
    context = rclpy.Context()
    rclpy.init(context=context)
    responder = ZeroResponder(context=context)
    frames = []
    if with_image_subscriber:
        responder.create_subscription(Image, topics.IMAGE, frames.append, 10)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(responder)
    first = last = None  # wall times of the first and the last answered joint state
    answered = 0
    try:
        while proc.poll() is None:
            executor.spin_once(timeout_sec=0.05)
            if responder.answered > answered:
                answered = responder.answered
                last = time.perf_counter()
                first = first or last
        wall = (last - first) if first else 0.0
        seconds = (answered - 1) * 0.01  # sim time between the first and the last
    finally:
        executor.shutdown()
        responder.destroy_node()
        rclpy.shutdown(context=context)
        if proc.poll() is None:
            proc.kill()
        params.unlink(missing_ok=True)
    timeouts = proc.stderr.read().count("no effort command")
    return (seconds / wall if wall > 0 else float("nan")), timeouts


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=5.0, help="sim seconds per RTF run")
    parser.add_argument("--no-ros", action="store_true", help="skip the node runs")
    parser.add_argument("--robot", default="arm3dof", help="NAME (config/robots/) or FILE.yaml")
    args = parser.parse_args(argv)
    robot = args.robot
    n = len(load_description(robot).joints)
    os.environ.setdefault("ROS_DOMAIN_ID", str(200 + os.getpid() % 30))
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    use_default_dds_profile()

    rows: list[tuple[str, str]] = [
        ("world load time [s]", f"{load_time(robot):.2f}"),
        ("TinyRenderer, whole scene [frames/s]", f"{renderer_fps('tiny', 40, robot=robot):.0f}"),
        ("fast renderer [frames/s]", f"{renderer_fps('fast', 2000, robot=robot):.0f}"),
        (
            "fast renderer + noise sigma 3 [frames/s]",
            f"{renderer_fps('fast', 1000, ImageOptions(noise_sigma=3.0), robot):.0f}",
        ),
        (
            "fast renderer + motion blur [frames/s]",
            f"{renderer_fps('fast', 1000, ImageOptions(motion_blur=True), robot):.0f}",
        ),
        (f"physics steps/s ({n} joints, armature if any)", f"{physics_rate(5000, robot):.0f}"),
        (
            "world alone, 1 kHz + 100 frames/s [x real time]",
            f"{world_rtf(args.seconds, robot):.1f}",
        ),
    ]
    if not args.no_ros:
        for label, subscriber in (("", False), (" + image subscriber", True)):
            rtf, timeouts = bridge_rtf(args.seconds, subscriber, robot)
            rows.append(
                (f"bridge node lockstep{label} [x real time]", f"{rtf:.1f} ({timeouts} timeouts)")
            )
    width = max(len(r[0]) for r in rows)
    title = f"bridge speed, {robot} (640x400, 1 kHz physics, 10 ms period)"
    print(f"{title:<{width}}  value")
    print("-" * (width + 20))
    for label, value in rows:
        print(f"{label:<{width}}  {value}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
