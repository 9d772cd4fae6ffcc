"""Malformed input on every input topic of the controller and vision nodes (hypothesis), and
bad parameter files for every node process.

Messages: each generated message is published, then a good period (controller: a lockstep
joint state and feature; vision: a good image) must still be answered: efforts finite and
within the URDF limit, the feature found; a callback that raised would fail the spin.
Hand-picked malformed messages are in test_controller_node.py and test_vision_node.py; these
search the space around them.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from geometry_msgs.msg import PointStamped
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from ros_probe import spin_until
from sensor_msgs.msg import CameraInfo, JointState
from test_controller_node import LOCKSTEP, ROBOT, Lockstep, motion, start
from test_vision_node import Peer as CameraPeer
from test_vision_node import image_msg

from vtrack_ros.nodes.runtime import stamp
from vtrack_ros.nodes.vision_node import VisionNode
from vtrack_ros.paths import config_path
from vtrack_ros.vision import synthetic

pytestmark = pytest.mark.ros
SETTINGS = settings(
    max_examples=40,
    deadline=None,
    derandomize=True,  # the same examples every run
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
ANY_FLOAT = st.floats(allow_nan=True, allow_infinity=True, width=64)
BAD_FLOAT = st.sampled_from([math.nan, math.inf, -math.inf, 1e300, -1e300])
VALUE = st.one_of(BAD_FLOAT, ANY_FLOAT, st.floats(-3.0, 3.0))
NAMES = st.lists(st.sampled_from(["joint1", "joint2", "joint3", "wrist", "", "JOINT1"]), max_size=5)
# stamp offsets from the period's time [s]: far past, past, now, beyond stamp_tolerance, future
OFFSET = st.one_of(st.sampled_from([-1e6, -10.0, -0.5, 0.0, 0.06, 1.0, 1e6]), st.floats(-5, 5))


def bounded(effort) -> bool:
    tau = np.asarray(effort, dtype=float)
    return bool(np.all(np.isfinite(tau)) and np.all(np.abs(tau) <= LIMIT + 1e-12))


LIMIT = ROBOT.effort_limit[[ROBOT.joint_names.index(j) for j in LOCKSTEP["joints"]]]


def stamp_at(t: float):
    return stamp(min(max(t, 0.0), 2.0**31 - 1))


@pytest.mark.timeout(120)
def test_controller_survives_generated_malformed_messages(context) -> None:
    node, peer, executor = start(context, **{**LOCKSTEP, "sync_wait": 0.05})
    drive = Lockstep(node, peer, executor)
    clock = [1.0]
    drive.clock(clock[0] - 0.01)

    # camera_info before the camera is known: each bad one dropped, the node still waiting
    @SETTINGS
    @given(
        width=st.sampled_from([0, 1, 640, 100000]),
        height=st.sampled_from([0, 1, 400]),
        k=st.lists(VALUE, min_size=9, max_size=9),
    )
    def bad_info(width: int, height: int, k: list[float]) -> None:
        fx, fy = k[0], k[4]
        if width > 1 and height > 1 and all(map(math.isfinite, k)) and fx > 0 and fy > 0:
            k[0] = math.nan  # keep it invalid
        drops = node.counts["dropped_camera_info"]
        peer.info.publish(CameraInfo(width=width, height=height, k=k))
        assert spin_until(executor, lambda: node.counts["dropped_camera_info"] > drops, 5.0)
        assert not node.camera_ready

    bad_info()
    peer.send_info()
    assert spin_until(executor, lambda: node.camera_ready, 5.0)

    def good_step() -> None:
        t = clock[0] = round(clock[0] + 0.01, 6)
        command = drive.step(t, *motion(t))
        assert bounded(command.effort), command.effort

    for _ in range(5):
        good_step()
    assert node.supervisor.state.value == "tracking"

    @SETTINGS
    @given(names=NAMES, position=st.lists(VALUE, max_size=5), velocity=st.lists(VALUE, max_size=5),
           offset=OFFSET)  # fmt: skip
    def bad_joint_state(names, position, velocity, offset) -> None:
        msg = JointState(name=names, position=position, velocity=velocity)
        msg.header.stamp = stamp_at(clock[0] + offset)
        peer.joints.publish(msg)
        good_step()

    @SETTINGS
    @given(u=VALUE, v=VALUE, offset=OFFSET)
    def bad_feature(u: float, v: float, offset: float) -> None:
        msg = PointStamped()
        msg.header.stamp = stamp_at(clock[0] + offset)
        msg.point.x, msg.point.y = u, v
        peer.feature.publish(msg)
        good_step()

    bad_joint_state()
    bad_feature()
    for _ in range(30):  # whatever got through has been washed out: tracking again
        good_step()
    assert node.supervisor.state.value == "tracking", node.supervisor.reason
    assert node.counts["dropped_joint_states"] > 20 and node.counts["dropped_features"] > 20
    assert all(bounded(e.effort) for e in peer.efforts)


@pytest.mark.timeout(120)
def test_vision_survives_generated_malformed_images(context) -> None:
    overrides = [
        Parameter("image_reliability", value="reliable"),
        Parameter("queue_depth", value=10),
    ]
    vision = VisionNode(context=context, parameter_overrides=overrides)
    peer = CameraPeer(context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(vision)
    executor.add_node(peer.node)
    good = synthetic.red_frame(400, 640, 300.0, 200.0, 8.0, seed=1)
    t_ns = [5_000_000_000]
    try:
        assert spin_until(executor, lambda: peer.pub.get_subscription_count() > 0, 10.0)

        def good_frame() -> None:
            t_ns[0] += 10_000_000
            n = len(peer.features)
            peer.pub.publish(image_msg(good, "rgb8", t_ns[0]))
            assert spin_until(executor, lambda: len(peer.features) > n, 5.0)
            found = peer.features[-1]
            assert abs(found.point.x - 300.0) < 0.5 and abs(found.point.y - 200.0) < 0.5

        good_frame()

        @SETTINGS
        @given(
            height=st.sampled_from([0, 1, 2, 400, 70000]),
            width=st.sampled_from([0, 1, 3, 640, 70000]),
            encoding=st.sampled_from(["rgb8", "bgr8", "mono8", "rgba8", "mono16", "16UC1",
                                      "32FC1", "yuv422", "bayer_rggb8", "", "jpeg"]),
            step=st.integers(0, 4000),
            size=st.integers(0, 3000),
            bigendian=st.sampled_from([0, 1, 255]),
            offset_ns=st.sampled_from([-10**18, -1, 0, 10**15]),
        )  # fmt: skip
        def bad_image(height, width, encoding, step, size, bigendian, offset_ns) -> None:
            msg = image_msg(np.zeros((1, 1, 3), np.uint8), "rgb8", 0)
            msg.height, msg.width, msg.encoding, msg.step = height, width, encoding, step
            msg.is_bigendian = bigendian
            msg.data = bytes(size)
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(
                min(max(t_ns[0] + offset_ns, 0), 2**31 * 10**9 - 1), 1_000_000_000
            )
            peer.pub.publish(msg)
            good_frame()

        bad_image()
    finally:
        executor.shutdown()
        vision.destroy_node()
        peer.node.destroy_node()


# --- bad parameter files: exit 2 at start, one line naming the problem --------------------

CASES = [  # node, parameters (YAML), what the error line must name
    ("controller", "K1: fast", "'K1'"),
    ("controller", "K1: -0.5", "'K1'"),
    ("controller", "lam: 0.0", "'lam'"),
    ("controller", "K4: [5.0, 5.0, 5.0]", "'K4'"),
    ("controller", "joints: [joint1, wrist, joint3]", "'joints'"),
    ("controller", "urdf_path: {urdf}", "'camera_frame'"),
    ("controller", "urdf_path: /nonexistent/arm.urdf", "'urdf_path'"),
    ("controller", "feature_timeout: -1.0", "'feature_timeout'"),
    ("vision", "hsv_low: [1.0, 2.0]", "'hsv_low'"),
    ("vision", "min_area: 0.0", "'min_area'"),
    ("vision", "method: sonar", "'method'"),
    ("sim_bridge", "initial_positions: [0.0, 0.0]", "'initial_positions'"),
    ("sim_bridge", "joints: [joint3, joint1, joint2]", "'joints'"),  # not root to tip
    ("sim_bridge", "urdf: /nonexistent/arm.urdf", "'urdf'"),
    ("sim_bridge", "urdf: {urdf}", "'camera_frame'"),
    ("sim_bridge", "control_period: fast", "'control_period'"),
    (
        "sim_bridge",
        "trajectory.csv: /nonexistent.csv\n    trajectory.kind: csv",
        "'trajectory.csv'",
    ),
    ("recorder", "storage: tape", "'storage'"),
]


@pytest.mark.timeout(120)
def test_bad_parameter_files_exit_2_with_one_line(processes, tmp_path) -> None:
    urdf = tmp_path / "no_camera.urdf"  # the arm, its camera frame renamed
    urdf.write_text(config_path("arm3dof.urdf").read_text().replace("camera_optical_frame", "lens"))
    procs = []
    for i, (node, text, named) in enumerate(CASES):
        path = tmp_path / f"bad{i}.yaml"
        body = text.format(urdf=urdf)
        path.write_text(f"{node}:\n  ros__parameters:\n    {body}\n")
        procs.append((processes.node(node, "--params-file", str(path)), node, body, named))
    broken = tmp_path / "broken.yaml"
    broken.write_text("controller:\n  ros__parameters:\n    K1: [0.5, \n")
    unreadable = [
        processes.node("controller", "--params-file", str(tmp_path / "missing.yaml")),
        processes.node("vision", "--params-file", str(broken)),
    ]
    failures = []
    for proc, node, body, named in procs:
        code = proc.wait(60)
        log = processes.log(proc)
        errors = [line for line in log.splitlines() if line.startswith("error:")]
        if code != 2 or len(errors) != 1 or named not in errors[0] or "Traceback" in log:
            failures.append(f"{node} with {body!r}: exit {code}\n{log}")
    assert not failures, "\n\n".join(failures)
    for proc, name in zip(unreadable, ("missing.yaml", "broken.yaml"), strict=True):
        log = processes.log(proc) if proc.wait(60) is not None else ""
        errors = [line for line in log.splitlines() if line.startswith("error:")]
        assert proc.returncode == 2 and len(errors) == 1 and "Traceback" not in log, log
        assert name in errors[0] or "YAML" in errors[0], errors
