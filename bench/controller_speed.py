"""Speed of the controller: the core's step per controller type, and the node's period jitter.

    .venv/bin/python bench/controller_speed.py [--steps 2000] [--node SECONDS] [--data]

For the 3-DOF arm (config/arm3dof.urdf, camera_optical_frame), the 6-DOF UR5 (tool0) and the
7-DOF Panda (panda_hand, fingers locked) of example-robot-data, each controller type runs
``--steps`` periods on a moving target seen from a moving arm; per period it times
``TrackingController.step`` alone and the node's whole period work (``FeatureRates.at`` with
the image Jacobian, then ``step``), and prints median and p99 [ms] against the goal
(median ≤ 0.3 ms, p99 ≤ 1 ms for the step) and the Panda's paper step against its goal
(≤ 2× the 3-DOF step); ``--data`` writes docs/data/controller_speed.json. ``--node
S`` then starts the controller node as a process (wall time, 100 Hz timer) fed with joint
states and features at 100 Hz by this process for S seconds, and prints the period between its
effort commands (p50/p99/max), missed periods (> 1.5 periods) and its own compute time from
/vtrack/timing.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from vtrack_ros.core.baselines import make_controller  # noqa: E402
from vtrack_ros.core.camera import Camera  # noqa: E402
from vtrack_ros.core.estimators import FeatureRates  # noqa: E402
from vtrack_ros.core.gains import CONTROLLER_TYPES, ControllerOptions, Gains  # noqa: E402
from vtrack_ros.core.robot import RobotModel  # noqa: E402
from vtrack_ros.paths import config_path  # noqa: E402

GOAL_MEDIAN_MS, GOAL_P99_MS = 0.3, 1.0
DT = 0.01


def example_robot(relative: str) -> Path:
    """A URDF of example-robot-data, e.g. ``ur_description/urdf/ur5_robot.urdf``."""
    path = Path(np.__file__).resolve().parents[1] / "cmeel.prefix/share/example-robot-data"
    path = path / "robots" / relative
    if not path.is_file():
        raise FileNotFoundError(f"example-robot-data's {relative} not found")
    return path


PANDA_JOINTS = [f"panda_joint{i}" for i in range(1, 8)]
ROBOTS = {  # name: (urdf, camera frame, start pose, controlled joints (None: all))
    "arm3dof": (lambda: config_path("arm3dof.urdf"), "camera_optical_frame", [0.05, 0.0, 0.0],
                None),
    "ur5": (lambda: example_robot("ur_description/urdf/ur5_robot.urdf"), "tool0",
            [0.0, -1.57, 1.57, -1.57, -1.57, 0.0], None),
    "panda": (lambda: example_robot("panda_description/urdf/panda.urdf"), "panda_hand",
              [0.0, -0.19, 0.0, -2.3, 0.0, 2.98, 0.785], PANDA_JOINTS),
}  # fmt: skip


def bench_core(name: str, controller_type: str, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """Seconds per period (steps,): step alone, and rates + step."""
    urdf, frame, q0, joints = ROBOTS[name]
    robot = RobotModel.from_urdf(str(urdf()), frame, joints)
    camera = Camera.paper()
    q0 = np.array(q0)
    T0, _ = robot.kinematics(q0)
    centre = (T0 @ np.array([0.0, 0.0, 0.45, 1.0]))[:3]  # 0.45 m in front of the camera
    controller = make_controller(
        robot, camera, Gains(), ControllerOptions(controller_type, robot.effort_limit)
    )
    rates = FeatureRates()
    amp = 0.02 * np.ones(robot.n)
    step_s, period_s = np.empty(steps), np.empty(steps)
    for k in range(steps):
        t = k * DT
        w = 2 * np.pi * 0.3
        q, qd = q0 + amp * np.sin(w * t), amp * w * np.cos(w * t)
        x = centre + 0.03 * np.array([np.sin(w * t), np.cos(w * t), 0.0])
        y, _ = camera.project(robot.kinematics(q)[0], x)
        rates.add_feature(t, y)
        t0 = time.perf_counter()
        yy, yd, ydd, qdd = rates.at(t, qd, lambda y, q=q: controller.image_jacobian(q, y))
        t1 = time.perf_counter()
        controller.step(q, qd, yy, yd, DT, qdd=qdd, ydd=ydd)
        t2 = time.perf_counter()
        step_s[k], period_s[k] = t2 - t1, t2 - t0
    return step_s, period_s


def ms(seconds: np.ndarray) -> tuple[float, float]:
    return float(np.median(seconds) * 1e3), float(np.percentile(seconds, 99) * 1e3)


def core_rows(steps: int) -> list[dict]:
    """Step times of every robot and controller type [ms], printed as they come."""
    rows = []
    for name in ROBOTS:
        for controller_type in CONTROLLER_TYPES:
            step_s, period_s = bench_core(name, controller_type, steps)
            (s50, s99), (p50, p99) = ms(step_s[10:]), ms(period_s[10:])
            print(f"{name:<8} {controller_type:<15} step {s50:.3f} / {s99:.3f} ms, "
                  f"+rates {p50:.3f} / {p99:.3f} ms (p50 / p99)")  # fmt: skip
            rows.append({"robot": name, "controller": controller_type,
                         "step_p50_ms": s50, "step_p99_ms": s99,
                         "period_p50_ms": p50, "period_p99_ms": p99})  # fmt: skip
    return rows


def node_jitter(seconds: float) -> None:
    """The node process at 100 Hz (wall time), fed by this process; period statistics."""
    import rclpy
    from geometry_msgs.msg import PointStamped, Vector3Stamped
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    from vtrack_ros import topics

    env = dict(os.environ, ROS_DOMAIN_ID=str(150 + os.getpid() % 50), PYTHONUNBUFFERED="1")
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")])
    os.environ.update({k: env[k] for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE")})
    params = ("rate_hz:=100.0", "use_camera_info:=false",
              "intrinsics:=[2182.0,2186.0,340.0,199.0]", "image_size:=[640.0,400.0]")  # fmt: skip
    args = [a for p in params for a in ("-p", p)]
    cmd = [sys.executable, "-m", "vtrack_ros.cli", "node", "controller", "--ros-args", *args]
    proc = subprocess.Popen(cmd, env=env, start_new_session=True, stdout=subprocess.DEVNULL)
    rclpy.init()
    node = Node("controller_speed_feeder")
    efforts: list[float] = []
    compute: list[float] = []
    node.create_subscription(
        JointState,
        topics.EFFORT_COMMAND,
        lambda m: efforts.append(m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec),
        100,
    )
    node.create_subscription(
        Vector3Stamped, topics.TIMING, lambda m: compute.append(m.vector.x), 100
    )
    pub_j = node.create_publisher(JointState, topics.JOINT_STATES, 10)
    pub_f = node.create_publisher(PointStamped, topics.FEATURE, 10)

    def feed() -> None:
        now = node.get_clock().now()
        msg = JointState(name=["joint1", "joint2", "joint3"], position=[0.05, 0.0, 0.0])
        msg.velocity = [0.0, 0.0, 0.0]
        msg.header.stamp = now.to_msg()
        pub_j.publish(msg)
        feature = PointStamped()
        feature.header.stamp = now.to_msg()
        feature.point.x, feature.point.y = 343.0, 197.0
        pub_f.publish(feature)

    node.create_timer(DT, feed)
    try:
        end = time.monotonic() + 30.0
        while not efforts and time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)
        efforts.clear()
        compute.clear()
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)
    finally:
        os.killpg(proc.pid, signal.SIGINT)
        proc.wait(10)
        node.destroy_node()
        rclpy.shutdown()
    periods = np.diff(np.array(efforts)) * 1e3
    if len(periods) < 2:
        print("node: no effort commands received")
        return
    missed = int(np.sum(periods > 1.5 * DT * 1e3))
    c = np.array(compute) * 1e3
    print(f"\nnode at 100 Hz for {seconds:g} s (wall time, fed at 100 Hz): {len(efforts)} commands")
    print(f"period p50 {np.median(periods):.3f} ms, p99 {np.percentile(periods, 99):.3f} ms, "
          f"max {periods.max():.3f} ms, missed periods (> 15 ms) {missed}; compute p50 "
          f"{np.median(c):.3f} ms, p99 {np.percentile(c, 99):.3f} ms")  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--steps", type=int, default=2000)
    p.add_argument("--node", type=float, default=0.0, help="seconds of the node jitter run")
    p.add_argument("--data", action="store_true", help="write docs/data/controller_speed.json")
    args = p.parse_args(argv)
    if args.data:
        from results import Run

        run_ = Run("controller_speed")
        run_.write({"steps": args.steps, "goal_median_ms": GOAL_MEDIAN_MS,
                    "goal_p99_ms": GOAL_P99_MS, "rows": core_rows(args.steps)})  # fmt: skip
    else:
        core_rows(args.steps)
    if args.node > 0:
        node_jitter(args.node)
    return 0


if __name__ == "__main__":
    sys.exit(main())
