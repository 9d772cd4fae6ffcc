"""The controller node over rclpy: the core's torque in lockstep, rate, hold and recovery,
fault, runtime gains, malformed messages, parameter files."""

from __future__ import annotations

import time

import numpy as np
import pytest
import rclpy
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, Vector3Stamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from ros_probe import spin_until
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, JointState
from std_msgs.msg import Float64MultiArray
from visualization_msgs.msg import MarkerArray

from vtrack_ros import topics
from vtrack_ros.core.camera import Camera
from vtrack_ros.core.controller import TrackingController
from vtrack_ros.core.estimators import FeatureRates
from vtrack_ros.core.gains import ControllerOptions, Gains
from vtrack_ros.core.robot import RobotModel
from vtrack_ros.nodes import markers
from vtrack_ros.nodes.controller_node import ControllerNode
from vtrack_ros.nodes.params import ParameterError
from vtrack_ros.nodes.runtime import WARN, stamp
from vtrack_ros.paths import config_path

pytestmark = pytest.mark.ros
ROBOT = RobotModel.from_urdf(str(config_path("arm3dof.urdf")), "camera_optical_frame")
CAMERA = Camera.paper()
TARGET = np.array([0.72, 0.0, 0.15])  # 0.45 m in front of the camera at q = 0
Q0 = np.array([0.05, 0.0, 0.0])


def ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def motion(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Joint positions, rates (3,) and the target's image position (2,) at time t."""
    w = 2 * np.pi * 0.5
    q = Q0 + np.array([0.02, 0.03, -0.02]) * np.sin(w * t)
    qd = np.array([0.02, 0.03, -0.02]) * w * np.cos(w * t)
    x = TARGET + np.array([0.0, 0.02 * np.sin(w * t), 0.02 * np.cos(w * t)])
    y, _ = CAMERA.project(ROBOT.kinematics(q)[0], x)
    return q, qd, y


class Peer:
    """The rest of the system: clock, joint states, features, camera info; collects outputs."""

    def __init__(self, context) -> None:
        self.node = Node("peer", context=context)
        pub = self.node.create_publisher
        self.clock = pub(Clock, topics.CLOCK, 10)
        self.joints = pub(JointState, topics.JOINT_STATES, 50)
        self.feature = pub(PointStamped, topics.FEATURE, 50)
        self.info = pub(CameraInfo, topics.CAMERA_INFO, 10)
        self.efforts: list[JointState] = []
        self.arrays: list[Float64MultiArray] = []
        self.errors: list[Vector3Stamped] = []
        self.objects: list[PointStamped] = []
        self.phi: list[Float64MultiArray] = []
        self.diagnostics: list[DiagnosticArray] = []
        self.markers: list[MarkerArray] = []
        sub = self.node.create_subscription
        sub(JointState, topics.EFFORT_COMMAND, self.efforts.append, 100)
        sub(Float64MultiArray, topics.EFFORT_CONTROLLER, self.arrays.append, 100)
        sub(Vector3Stamped, topics.IMAGE_ERROR, self.errors.append, 100)
        sub(PointStamped, topics.OBJECT_ESTIMATE, self.objects.append, 100)
        sub(Float64MultiArray, topics.PHI_HAT, self.phi.append, 100)
        sub(DiagnosticArray, topics.DIAGNOSTICS, self.diagnostics.append, 100)
        sub(MarkerArray, markers.TOPIC, self.markers.append, 100)

    def send_joints(
        self, t: float, q, qd, names=("extra", "joint2", "joint3", "joint1"), effort=None
    ) -> None:
        """A joint state in a scrambled order with an extra joint (matched by name);
        ``effort`` (joint1..3 order): the torque in force, as the bridge reports it."""
        tau = np.zeros(3) if effort is None else effort
        values = {"extra": (7.0, 0.0, 0.0)}
        values |= {f"joint{i + 1}": (q[i], qd[i], tau[i]) for i in range(3)}
        msg = JointState(name=list(names))
        msg.position = [float(values[n][0]) for n in names]
        msg.velocity = [float(values[n][1]) for n in names]
        if effort is not None:
            msg.effort = [float(values[n][2]) for n in names]
        msg.header.stamp = stamp(t)
        self.joints.publish(msg)

    def send_feature(self, t: float, y) -> None:
        msg = PointStamped()
        msg.header.stamp = stamp(t)
        msg.point.x, msg.point.y = float(y[0]), float(y[1])
        self.feature.publish(msg)

    def send_info(self) -> None:
        info = CameraInfo(width=CAMERA.width, height=CAMERA.height)
        info.k = CAMERA.K.ravel().tolist()
        self.info.publish(info)

    def statuses(self) -> list:
        return [s for d in self.diagnostics for s in d.status if s.name == "vtrack/controller"]

    def events(self) -> list[str]:
        return [kv.value for s in self.statuses() for kv in s.values if kv.key == "event"]


def start(context, **params) -> tuple[ControllerNode, Peer, SingleThreadedExecutor]:
    overrides = [Parameter(k, value=v) for k, v in params.items()]
    node = ControllerNode(context=context, parameter_overrides=overrides)
    peer = Peer(context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    executor.add_node(peer.node)
    assert spin_until(
        executor,
        lambda: (
            peer.joints.get_subscription_count() > 0
            and peer.feature.get_subscription_count() > 0
            and node.count_subscribers(topics.EFFORT_COMMAND) > 0
            and node.count_subscribers(topics.DIAGNOSTICS) > 0
        ),
        10.0,
    )
    return node, peer, executor


class Lockstep:
    """Drives the node like the lockstep bridge: /clock t, joint state t, feature t, wait."""

    def __init__(self, node: ControllerNode, peer: Peer, executor) -> None:
        self.node, self.peer, self.executor = node, peer, executor

    def clock(self, t: float) -> None:
        self.peer.clock.publish(Clock(clock=stamp(t)))
        t_ns = round(t * 1e9)
        assert spin_until(
            self.executor, lambda: self.node.get_clock().now().nanoseconds >= t_ns, 5.0
        )

    def step(self, t: float, q, qd, y, feature: bool = True) -> JointState:
        self.clock(t)
        self.peer.send_joints(t, q, qd)
        if feature:
            self.peer.send_feature(t, y)
        t_ns = round(t * 1e9)
        assert spin_until(
            self.executor, lambda: any(ns(e) == t_ns for e in self.peer.efforts), 5.0
        ), f"no effort command stamped {t}"
        return next(e for e in self.peer.efforts if ns(e) == t_ns)


def started_with_camera(
    context, t: float, **params
) -> tuple[ControllerNode, Peer, SingleThreadedExecutor, Lockstep]:
    """A node in lockstep at clock ``t`` that has its camera model (camera_info sent)."""
    node, peer, executor = start(context, **params)
    drive = Lockstep(node, peer, executor)
    drive.clock(t)
    peer.send_info()
    assert spin_until(executor, lambda: node.camera_ready, 5.0)
    return node, peer, executor, drive


def reference_core() -> tuple[TrackingController, FeatureRates]:
    """The core and rate estimator a default node runs, to compare its torques with."""
    core = TrackingController(
        ROBOT, CAMERA, Gains(), ControllerOptions("paper", ROBOT.effort_limit)
    )
    return core, FeatureRates("ego_motion", 0.1, 2, 5000.0)


LOCKSTEP = dict(
    use_sim_time=True,
    sync_inputs=True,
    sync_wait=0.3,
    diagnostics_period=0.1,
    publish_ros2_control=True,
    joints=["joint3", "joint1", "joint2"],
)


@pytest.mark.timeout(60)
def test_lockstep_torque_equals_the_core_with_a_gain_change_and_bad_messages(context) -> None:
    t0 = 2.0
    node, peer, executor, drive = started_with_camera(context, t0 - 0.01, **LOCKSTEP)
    core, rates = reference_core()
    order = [ROBOT.joint_names.index(j) for j in LOCKSTEP["joints"]]
    expected, got = [], []
    for k in range(40):
        t = t0 + 0.01 * k
        q, qd, y = motion(t)
        if k == 20:  # ros2 param set, applied from this step on
            results = node.set_parameters([Parameter("K1", value=[2.0, 1.5, 3.0])])
            assert results[0].successful, results[0].reason
            # given in the joints order [joint3, joint1, joint2]: joint1 1.5, joint2 3, joint3 2
            core.set_gains(core.gains.with_values(K1=[1.5, 3.0, 2.0]))
        if k == 10:  # malformed messages: dropped, no effect on the result
            bad = JointState(name=["joint1", "joint2", "joint3"], position=[0.0, np.nan, 0.0])
            bad.velocity = [0.0, 0.0, 0.0]
            peer.joints.publish(bad)
            peer.joints.publish(JointState(name=["joint1", "joint3"], position=[0.0, 0.0],
                                           velocity=[0.0, 0.0]))  # fmt: skip
            peer.joints.publish(JointState(name=["joint1", "joint2", "joint3"],
                                           position=[0.0, 0.0, 0.0], velocity=[0.0]))  # fmt: skip
            peer.send_feature(t - 0.005, [np.nan, 200.0])
            peer.send_feature(t + 1.0, [300.0, 200.0])
        command = drive.step(t, q, qd, y)
        rates.add_feature(t, y)
        yy, yd, ydd, qdd = rates.at(t, qd, lambda y, q=q: core.image_jacobian(q, y))
        result = core.step(q, qd, yy, yd, 0.01, qdd=qdd, ydd=ydd)
        expected.append(result.tau[order])
        got.append(np.array(command.effort))
        assert command.name == LOCKSTEP["joints"]

    np.testing.assert_allclose(np.array(got), np.array(expected), rtol=1e-9, atol=1e-12)
    assert np.max(np.abs(np.array(expected)[21:] - np.array(expected)[19:-2])) > 0  # moving
    assert node.supervisor.state.value == "tracking"
    assert node.counts["dropped_joint_states"] == 3
    assert node.counts["dropped_features"] == 2
    assert node.counts["steps"] == 40 and node.counts["hold_steps"] == 0
    # the state topics carry the same numbers, stamped like the command
    outputs = (peer.errors, peer.arrays, peer.objects, peer.phi)
    assert spin_until(executor, lambda: all(len(o) >= 40 for o in outputs), 5.0)
    last = round((t0 + 0.39) * 1e9)
    error = next(e for e in peer.errors if ns(e) == last)
    np.testing.assert_allclose([error.vector.x, error.vector.y], result.dy, atol=1e-9)
    x = next(e for e in peer.objects if ns(e) == last)
    assert x.header.frame_id == "base_link"
    np.testing.assert_allclose([x.point.x, x.point.y, x.point.z], result.x_hat, atol=1e-12)
    np.testing.assert_allclose(peer.arrays[-1].data, got[-1], atol=0)
    # the node's computation is the core's up to rounding (its times come from ns stamps):
    # measured 4e-13 on the largest entries (0.03), 1.22e-15 on the smallest (1.6e-8)
    np.testing.assert_allclose(peer.phi[-1].data, result.phi_hat, rtol=1e-9, atol=2.5e-15)
    assert "waiting -> tracking: inputs fresh" in peer.events()
    last = {kv.key: kv.value for kv in peer.statuses()[-1].values}
    assert last["state"] == "tracking" and int(last["steps"]) > 0

    # the periodic reports repeat it, for a subscriber that matched after the event message
    def repeated() -> bool:
        values = [{kv.key: kv.value for kv in s.values} for s in peer.statuses()]
        return any("event" not in v and v.get("last_event") == "waiting -> tracking: inputs fresh"
                   for v in values)  # fmt: skip

    assert spin_until(executor, repeated, 3.0)


@pytest.mark.timeout(60)
def test_lockstep_camera_at_half_rate_answers_after_sync_wait_like_the_core(context) -> None:
    """Every other period has no frame: the node waits sync_wait, then steps on the older
    feature (extrapolated by the rate estimator), exactly as the core does."""
    node, _, _, drive = started_with_camera(context, 0.99, **{**LOCKSTEP, "sync_wait": 0.05})
    core, rates = reference_core()
    order = [ROBOT.joint_names.index(j) for j in LOCKSTEP["joints"]]
    for k in range(16):
        t = 1.0 + 0.01 * k
        q, qd, y = motion(t)
        frame = k % 2 == 0
        command = drive.step(t, q, qd, y, feature=frame)
        if frame:
            rates.add_feature(t, y)
        yy, yd, ydd, qdd = rates.at(t, qd, lambda y, q=q: core.image_jacobian(q, y))
        tau = core.step(q, qd, yy, yd, 0.01, qdd=qdd, ydd=ydd).tau
        np.testing.assert_allclose(command.effort, tau[order], rtol=1e-9, atol=1e-12)
    assert node.supervisor.state.value == "tracking" and node.counts["steps"] == 16


@pytest.mark.timeout(60)
def test_lockstep_outside_the_image_holds_and_a_core_fault_recovers(context, monkeypatch) -> None:
    node, peer, executor = start(context, **LOCKSTEP, fault_retry=0.05, hold_damping=0.3)
    drive = Lockstep(node, peer, executor)
    drive.clock(0.99)
    peer.info.publish(CameraInfo(width=640, height=400))  # uncalibrated: K all zero
    assert spin_until(executor, lambda: node.counts["dropped_camera_info"] == 1, 5.0)
    assert not node.camera_ready
    peer.send_info()
    assert spin_until(executor, lambda: node.camera_ready, 5.0)
    t = 1.0
    order = [ROBOT.joint_names.index(j) for j in LOCKSTEP["joints"]]

    def hold_torque(q, qd, damping=0.3):
        """Gravity of φ̂ with each mass at least 10 % of its initial one (centre of mass
        kept), minus damping, clipped; gravity depends on m and m c only."""
        phi = node.controller.phi_hat.copy()
        for i in range(3):
            m, m0 = phi[10 * i], ROBOT.phi[10 * i]
            if m < 0.1 * m0:
                phi[10 * i : 10 * i + 4] *= 0.1 * m0 / m
        tau = ROBOT.gravity_regressor(q) @ phi - damping * qd
        return np.clip(tau, -ROBOT.effort_limit, ROBOT.effort_limit)[order]

    for _ in range(5):
        drive.step(t, *motion(t))
        t += 0.01
    assert node.supervisor.state.value == "tracking"
    # the feature leaves the image: hold at once, gravity compensation plus damping
    q, qd, _ = motion(t)
    command = drive.step(t, q, qd, [700.0, 200.0])
    assert node.supervisor.state.value == "hold"
    np.testing.assert_allclose(command.effort, hold_torque(q, qd), atol=1e-12)
    phi = node.controller.phi_hat.copy()
    x_hat = node.controller.x_hat.copy()
    for _ in range(3):
        t += 0.01
        q, qd, _ = motion(t)
        command = drive.step(t, q, qd, [700.0, 200.0])
        np.testing.assert_allclose(command.effort, hold_torque(q, qd), atol=1e-12)
    np.testing.assert_array_equal(node.controller.phi_hat, phi)  # adaptation frozen
    np.testing.assert_array_equal(node.controller.x_hat, x_hat)  # observer frozen
    t += 0.01
    drive.step(t, *motion(t))
    assert node.supervisor.state.value == "tracking"
    assert "hold -> tracking: inputs fresh" in peer.events() or spin_until(
        executor, lambda: "hold -> tracking: inputs fresh" in peer.events(), 2.0
    )

    # a non-finite core result: fault, hold torque (never NaN), tracking again after 0.05 s
    def broken(*args, **kwargs):
        raise FloatingPointError("controller produced a non-finite torque")

    monkeypatch.setattr(node.controller, "step", broken)
    t += 0.01
    q, qd, y = motion(t)
    command = drive.step(t, q, qd, y)
    assert node.supervisor.state.value == "fault"
    assert np.all(np.isfinite(command.effort))
    np.testing.assert_allclose(command.effort, hold_torque(q, qd), atol=1e-12)
    monkeypatch.undo()
    states = []
    for _ in range(8):
        t += 0.01
        drive.step(t, *motion(t))
        states.append(node.supervisor.state.value)
    assert states[:3] == ["fault"] * 3 and states[-1] == "tracking"
    assert node.counts["faults"] == 1
    assert spin_until(
        executor, lambda: any(e.startswith("tracking -> fault") for e in peer.events()), 2.0
    )
    assert any(s.level == bytes([2]) for s in peer.statuses())  # ERROR while in fault


@pytest.mark.timeout(60)
def test_lockstep_update_after_the_command_failing_faults_from_the_next_period(
    context, monkeypatch
) -> None:
    """x̂ and φ̂ are integrated after the command went out: a failure there leaves
    that period's command the law's, counts a fault, resets x̂ and holds from the next period."""
    t0 = 2.0
    node, peer, executor, drive = started_with_camera(
        context, t0 - 0.01, **LOCKSTEP, fault_retry=10.0
    )
    core, rates = reference_core()
    order = [ROBOT.joint_names.index(j) for j in LOCKSTEP["joints"]]
    for k in range(6):
        t = t0 + 0.01 * k
        q, qd, y = motion(t)
        if k == 5:

            def broken(result):
                raise np.linalg.LinAlgError("projection did not converge")

            monkeypatch.setattr(node.controller, "finish", broken)
        command = drive.step(t, q, qd, y)
        rates.add_feature(t, y)
        yy, yd, ydd, qdd = rates.at(t, qd, lambda y, q=q: core.image_jacobian(q, y))
        tau = core.step(q, qd, yy, yd, 0.01, qdd=qdd, ydd=ydd).tau[order]
        np.testing.assert_allclose(command.effort, tau, rtol=1e-9, atol=1e-12)
    assert node.supervisor.state.value == "fault"
    assert node.counts["faults"] == 1 and node.counts["steps"] == 6
    monkeypatch.undo()
    t += 0.01
    q, qd, y = motion(t)
    command = drive.step(t, q, qd, y)
    assert node.counts["hold_steps"] == 1 and node.supervisor.state.value == "fault"
    assert np.all(np.isfinite(command.effort))
    assert spin_until(
        executor,
        lambda: any("controller update failed: projection" in e for e in peer.events()),
        2.0,
    ), peer.events()


def holds(peer: Peer, executor: SingleThreadedExecutor, count: int) -> list[str]:
    """The node's first ``count`` "tracking -> hold: why" events (waits for them)."""

    def found() -> list[str]:
        return [e for e in peer.events() if e.startswith("tracking -> hold")]

    assert spin_until(executor, lambda: len(found()) >= count, 2.0), peer.events()
    return found()


@pytest.mark.timeout(60)
def test_timer_mode_rate_hold_on_lost_target_and_stale_joints_and_recovery(context) -> None:
    """Wall time, 50 Hz timer: the inputs come and go; the states follow. Timeouts 0.25 s:
    with 0.1 s a pause of the test process on a slow, loaded machine can leave the node in
    hold after a second of fresh inputs."""
    rate = 50.0
    node, peer, executor = start(
        context,
        rate_hz=rate,
        feature_timeout=0.25,
        joint_state_timeout=0.25,
        intrinsics=[2182.0, 2186.0, 340.0, 199.0],
        image_size=[640.0, 400.0],
        use_camera_info=False,
        diagnostics_period=0.2,
        hold_damping=0.0,
    )
    q, qd = Q0, np.zeros(3)
    y = CAMERA.principal_point + np.array([3.0, -2.0])

    def feed(seconds: float, joints: bool, features: bool) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            now = node.get_clock().now().nanoseconds * 1e-9
            if joints:
                peer.send_joints(now, q, qd)
            if features:
                peer.send_feature(now, y)
            spin_until(executor, lambda: False, 0.01)

    feed(1.0, True, True)
    assert node.supervisor.state.value == "tracking"
    stamps = np.array([ns(e) for e in peer.efforts]) * 1e-9
    assert len(stamps) >= 0.5 * rate * 1.0  # at the rate (generously: 2 busy cores)
    assert np.median(np.diff(stamps)) == pytest.approx(1 / rate, rel=0.2)

    feed(0.6, True, False)  # the target is lost
    assert node.supervisor.state.value == "hold"
    # why it went to hold (the reason now may since be a late joint state on a busy machine:
    # a 0.1 s spin pause made it "joint states stale" in one CI run)
    assert "target lost" in holds(peer, executor, 1)[0]
    n = len(peer.efforts)
    feed(0.1, True, False)
    assert len(peer.efforts) > n  # still commanding while holding
    gravity = ROBOT.gravity_regressor(q) @ node.controller.phi_hat
    np.testing.assert_allclose(peer.efforts[-1].effort, gravity, atol=1e-12)

    feed(0.5, True, True)
    assert node.supervisor.state.value == "tracking"
    feed(0.6, False, True)  # joint states stop
    assert node.supervisor.state.value == "hold"
    assert "joint states stale" in holds(peer, executor, 2)[1]
    n = len(peer.efforts)
    feed(0.1, False, True)
    assert len(peer.efforts) > n
    feed(0.5, True, True)
    assert node.supervisor.state.value == "tracking"
    assert spin_until(executor, lambda: len(peer.events()) >= 5, 2.0)
    events = [e.split(":")[0] for e in peer.events()]
    assert events == [
        "waiting -> tracking",
        "tracking -> hold",
        "hold -> tracking",
        "tracking -> hold",
        "hold -> tracking",
    ]
    assert all(np.all(np.isfinite(e.effort)) for e in peer.efforts)


def test_runtime_parameter_changes_are_validated(context) -> None:
    node = ControllerNode(context=context)
    try:
        for name, value, words in (
            ("K1", -1.0, "'K1'"),
            ("K1", [1.0, 2.0], "'K1'"),
            ("lam", [1.0, 2.0, 3.0], "'lam'"),
            ("accel_weight", 2.0, "accel_weight"),
            ("controller_type", "no_observer", "read-only"),
            ("joints", ["joint1"], "read-only"),
        ):
            result = node.set_parameters([Parameter(name, value=value)])[0]
            assert not result.successful and words in result.reason, (name, result.reason)
        assert node.controller.gains == Gains()
        assert node.set_parameters([Parameter("K2", value=[1e-7, 2e-7])])[0].successful
        assert node.controller.gains.K2 == (1e-7, 2e-7)
        assert node.set_parameters([Parameter("y_d", value=[300.0, 210.0])])[0].successful
        np.testing.assert_array_equal(node.controller.y_d, [300.0, 210.0])
        assert node.set_parameters([Parameter("feature_timeout", value=0.5)])[0].successful
        assert node.supervisor.limits.feature_timeout == 0.5
    finally:
        node.destroy_node()


@pytest.mark.parametrize(
    ("params", "name"),
    [
        (dict(K1=-1.0), "K1"),
        (dict(K3=[0.1, 0.2]), "K3"),
        (dict(joints=["joint1", "wrist"]), "joints"),
        (dict(joints=["joint1", "joint1"]), "joints"),
        (dict(camera_frame="tool0"), "camera_frame"),
        (dict(urdf_path="/nonexistent/arm.urdf"), "urdf_path"),
        (dict(robot_description="<robot name='x'><link"), "robot_description"),
        (dict(phi0=[1.0, 2.0]), "phi0"),
        (dict(torque_limit=[1.0, 1.0]), "torque_limit"),
        (dict(hand_eye=[2.0] * 16), "hand_eye"),
        (dict(use_camera_info=False), "intrinsics"),
        (dict(intrinsics=[0.0, 2186.0, 340.0, 199.0]), "intrinsics"),
        (dict(image_size=[640.0]), "image_size"),
        (dict(controller_type="pid"), "controller_type"),
        (dict(rate_degree=3), "rate_degree"),
        (dict(gain_typo=1.0), "gain_typo"),
    ],
)
def test_bad_parameters_are_refused_naming_them(context, params: dict, name: str) -> None:
    overrides = [Parameter(k, value=v) for k, v in params.items()]
    with pytest.raises(ParameterError, match=f"'{name}'"):
        ControllerNode(context=context, parameter_overrides=overrides)


@pytest.mark.parametrize("config", ["controller.yaml", "paper.yaml", "paper_as_printed.yaml"])
def test_shipped_parameter_files_load(config: str) -> None:
    """The node starts on each shipped file and holds every value the file gives."""
    path = config_path(config)
    given = yaml.safe_load(path.read_text())["controller"]["ros__parameters"]
    ctx = rclpy.Context()
    rclpy.init(args=["--ros-args", "--params-file", str(path)], context=ctx)
    try:
        node = ControllerNode(context=ctx)
        held = {name: node.get_parameter(name).value for name in given}
        node.destroy_node()
        for name, value in given.items():
            got = [] if held[name] is None else held[name]  # rclpy: an empty list is NOT_SET
            got = list(got) if isinstance(got, list | tuple) or hasattr(got, "tolist") else got
            assert got == value, (config, name, got, value)
    finally:
        rclpy.try_shutdown(context=ctx)


@pytest.mark.timeout(60)
def test_the_node_process_refuses_a_bad_parameter_file(processes, tmp_path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("controller:\n  ros__parameters:\n    lam: 20.0\n    K4: -5.0\n")
    proc = processes.node("controller", "--params-file", str(bad))
    assert proc.wait(30) == 2
    lines = [line for line in processes.log(proc).splitlines() if line.startswith("error:")]
    assert len(lines) == 1 and "parameter 'K4'" in lines[0], processes.log(proc)


def test_timer_mode_steps_at_the_joint_states_time(context) -> None:
    """The step is for the time q and q̇ were measured (the image is extrapolated to it), not
    the clock's; a stamp from another clock (beyond joint_state_timeout) falls back to it."""
    node, peer, executor = start(context, rate_hz=50.0, joint_state_timeout=0.1)
    now = node.get_clock().now().nanoseconds * 1e-9
    peer.send_joints(now - 0.008, Q0, np.zeros(3))
    assert spin_until(executor, lambda: node._joint is not None, 5.0)
    # a double holds an epoch time to ~0.2 µs: 1 µs tells the stamp from the clock (8 ms apart)
    assert node._sample_time(now) == pytest.approx(now - 0.008, abs=1e-6)
    peer.send_joints(now - 50.0, Q0, np.zeros(3))
    assert spin_until(executor, lambda: node._joint_stamp < now - 1.0, 5.0)
    assert node._sample_time(now) == now


@pytest.mark.timeout(60)
def test_lockstep_first_period_at_t_0_tracks_and_publishes_its_state(context) -> None:
    """The bridge's first period is stamped 0 and its camera_info may be taken after that
    period's joint state and feature: the step waits for it (up to sync_wait) and tracks like
    every other, with the state topics and the gains derived from its q."""
    node, peer, executor = start(context, **LOCKSTEP, markers_decimation=1)
    drive = Lockstep(node, peer, executor)
    q, qd, y = motion(0.0)
    drive.clock(0.0)
    peer.send_joints(0.0, q, qd)
    peer.send_feature(0.0, y)
    assert spin_until(executor, lambda: node._seen >= 0.0 and node._joint is not None, 5.0)
    assert not peer.efforts  # waiting for the camera model, not stepping without it
    peer.send_info()
    assert spin_until(executor, lambda: len(peer.efforts) >= 1, 5.0)
    for k in range(1, 3):
        t = 0.01 * k
        drive.step(t, *motion(t))
    assert spin_until(executor, lambda: len(peer.errors) >= 3, 5.0)
    assert [ns(e) for e in peer.errors[:3]] == [0, 10_000_000, 20_000_000]
    assert node.counts["steps"] == 3 and node.counts["hold_steps"] == 0
    np.testing.assert_allclose(node.controller.q_posture, q)
    # RViz markers of each tracking step: x̂ where /vtrack/object_estimate says
    assert spin_until(executor, lambda: len(peer.markers) >= 3 and len(peer.objects) >= 3, 5.0)
    first = peer.markers[0].markers
    assert all(m.header.frame_id == "base_link" for m in first)
    o = peer.objects[0].point
    assert any(
        np.allclose([m.pose.position.x, m.pose.position.y, m.pose.position.z], [o.x, o.y, o.z])
        for m in first
    )


@pytest.mark.timeout(60)
def test_lockstep_joint_at_its_limit_is_reported_warn_while_tracking(context) -> None:
    """Joint 3 within 2 limit_margin of its URDF limit (2.4 rad): /diagnostics WARN naming it
    while the node keeps tracking; OK again once it is away."""
    node, peer, executor = start(context, **LOCKSTEP)
    drive = Lockstep(node, peer, executor)
    peer.send_info()
    assert spin_until(executor, lambda: node.camera_ready, 5.0)
    for k, q3 in enumerate([2.39, 2.39, 2.39, 2.35, 2.34]):
        t = 1.0 + 0.01 * k
        q = np.array([0.05, 0.0, q3])
        T_c = ROBOT.kinematics(q)[0] @ CAMERA.T_ec
        y, _ = CAMERA.project(ROBOT.kinematics(q)[0], (T_c @ [0.0, 0.0, 0.45, 1.0])[:3])
        drive.step(t, q, np.zeros(3), y)
        if k == 2:

            def warned() -> bool:
                return any(s.level == WARN and "joint3" in s.message for s in peer.statuses())

            ok = spin_until(executor, warned, 5.0)
            assert ok, [(s.level, s.message) for s in peer.statuses()][-3:]
    assert spin_until(executor, lambda: "[]" in peer.events()[-1], 5.0), peer.events()
    assert node.supervisor.state.value == "tracking" and node.counts["hold_steps"] == 0
    last = {kv.key: kv.value for kv in peer.statuses()[-1].values}
    assert last["at_position_limit"] == ""


@pytest.mark.timeout(60)
def test_lockstep_state_decimation_publishes_the_state_every_nth_period(context) -> None:
    """State topics every 3rd period, markers with every 2nd of those; the markers' true
    target is the newest ground truth, taken when markers go out (no callback of its own)."""
    node, peer, executor, drive = started_with_camera(
        context, 0.99, **LOCKSTEP, state_decimation=3, markers_decimation=2
    )
    truth = peer.node.create_publisher(PointStamped, topics.GROUND_TRUTH, 10)
    assert spin_until(executor, lambda: truth.get_subscription_count() > 0, 5.0)
    for k in range(7):
        t = 1.0 + 0.01 * k
        point = PointStamped()
        point.point.x, point.point.y, point.point.z = 0.1 * k, 0.2, 0.3
        truth.publish(point)
        spin_until(executor, lambda: False, 0.02)
        drive.step(t, *motion(t))
    outputs = (peer.errors, peer.phi, peer.markers)
    assert spin_until(executor, lambda: all(len(o) >= 2 for o in outputs), 5.0)
    spin_until(executor, lambda: False, 0.2)  # nothing more comes
    assert len(peer.efforts) == 7 and node.counts["steps"] == 7  # every period commanded
    assert [ns(e) for e in peer.errors] == [1_000_000_000, 1_030_000_000, 1_060_000_000]
    assert len(peer.phi) == 3
    assert [ns(m.markers[0]) for m in peer.markers] == [1_000_000_000, 1_060_000_000]
    targets = [
        [(m.pose.position.x, m.pose.position.y) for m in a.markers if m.ns == markers.TARGET]
        for a in peer.markers
    ]
    assert targets == [[(0.0, 0.2)], [(pytest.approx(0.6), 0.2)]]


@pytest.mark.timeout(60)
def test_lockstep_first_step_waits_longer_for_the_first_feature(context) -> None:
    """The vision node's first frame comes late: the first step waits up to 10 sync_wait for
    it (here 4 sync_wait late) instead of holding; later steps wait sync_wait as before."""
    node, peer, executor = start(context, **{**LOCKSTEP, "sync_wait": 0.05})
    drive = Lockstep(node, peer, executor)
    peer.send_info()
    assert spin_until(executor, lambda: node.camera_ready, 5.0)
    q, qd, y = motion(0.0)
    drive.clock(0.0)
    peer.send_joints(0.0, q, qd)
    spin_until(executor, lambda: False, 0.2)
    assert not peer.efforts
    peer.send_feature(0.0, y)
    assert spin_until(executor, lambda: len(peer.efforts) == 1, 5.0)
    drive.step(0.01, *motion(0.01), feature=False)  # later: sync_wait, then the older feature
    assert node.counts["steps"] == 2 and node.counts["hold_steps"] == 0


@pytest.mark.timeout(60)
def test_sync_a_newer_joint_state_is_answered_with_its_own_data_and_stamp(context) -> None:
    """Realtime: the next joint state comes before the feature of the pending one. The node
    answers the newer joint state at once, with its stamp and its q, q̇, never the older
    stamp with the newer q, q̇ (a command stamped with a sample it was not computed from;
    the bridge's actuation delay counts from that stamp). Here in the waiting
    state (no camera yet), where each command is the hold torque g(q) − damping q̇."""
    node, peer, executor = start(context, use_sim_time=True, sync_inputs=True, sync_wait=0.3)
    drive = Lockstep(node, peer, executor)
    drive.clock(1.0)
    q_a, q_b = Q0, Q0 + np.array([0.1, -0.2, 0.3])
    peer.send_joints(1.00, q_a, np.zeros(3))
    assert spin_until(executor, lambda: node._pending is not None, 5.0)  # waits for its feature
    peer.send_joints(1.01, q_b, np.zeros(3))
    sent = time.monotonic()
    assert spin_until(executor, lambda: len(peer.efforts) >= 1, 5.0)
    assert time.monotonic() - sent < 1.0  # at once, not after 10 sync_wait (3 s)
    spin_until(executor, lambda: False, 0.1)
    first = peer.efforts[0]
    assert ns(first) == 1_010_000_000, [ns(e) for e in peer.efforts]
    hold_b = ROBOT.gravity_regressor(q_b) @ ROBOT.phi
    np.testing.assert_allclose(first.effort, hold_b, atol=1e-12)


@pytest.mark.timeout(60)
def test_a_step_takes_every_queued_feature_first(context) -> None:
    """Five features queued behind a joint state (a node that fell behind): the step uses the
    newest, stamped with the joint state's time, so the image error is that feature's (no
    extrapolation). An executor that ran the joint state's step first would step on none of
    them (in a realtime demo, on a feature 0.1 s old)."""
    node, peer, executor = start(context, use_sim_time=True, sync_inputs=True, sync_wait=0.0)
    drive = Lockstep(node, peer, executor)
    drive.clock(1.0)
    peer.send_info()
    assert spin_until(executor, lambda: node.camera_ready, 5.0)
    drive.clock(1.05)
    for k in range(5):
        t = 1.01 + 0.01 * k
        peer.send_feature(t, motion(t)[2])
    q, qd, y = motion(1.05)
    peer.send_joints(1.05, q, qd)
    time.sleep(0.2)  # every message in the node's queues before it runs
    assert spin_until(executor, lambda: len(peer.errors) >= 1, 5.0)
    error = peer.errors[0]
    assert ns(error) == 1_050_000_000
    np.testing.assert_allclose([error.vector.x, error.vector.y], y - CAMERA.principal_point,
                               atol=1e-9)  # fmt: skip


@pytest.mark.timeout(60)
def test_measured_prediction_covers_the_wait_for_the_feature(context) -> None:
    """prediction_measured: the step that waited 40 ms (wall) for its feature predicts
    `prediction` + that wait ahead (the command acts that much later than its sample), with
    the core's own prediction over that horizon; max_prediction bounds it."""
    params = dict(use_sim_time=True, sync_inputs=True, sync_wait=0.3, prediction=0.003,
                  prediction_measured=True, max_prediction=0.05)  # fmt: skip
    node, peer, executor, drive = started_with_camera(context, 0.99, **params)
    core, rates = reference_core()
    for k in range(6):
        t = 1.0 + 0.01 * k
        q, qd, y = motion(t)
        drive.clock(t)
        peer.send_joints(t, q, qd)
        spin_until(executor, lambda: False, 0.04)  # the feature comes 40 ms later
        peer.send_feature(t, y)
        t_ns = round(t * 1e9)
        answered = lambda t_ns=t_ns: any(ns(e) == t_ns for e in peer.efforts)  # noqa: E731
        assert spin_until(executor, answered, 5.0)
        h = node._horizons[-1] if k else 0.0  # the first step has nothing in flight
        assert k == 0 or 0.043 <= h <= 0.05, h  # measured 0.043-0.046
        rates.add_feature(t, y)
        yy, yd, ydd, qdd = rates.at(t, qd, lambda y, q=q: core.image_jacobian(q, y))
        qq, qqd = q, qd
        if core.sent:
            qq, qqd, yy, yd = core.predict(q, qd, yy, yd, qdd, ydd, h, 0.01)
        tau = core.step(qq, qqd, yy, yd, 0.01, qdd=qdd, ydd=ydd).tau
        command = next(e for e in peer.efforts if ns(e) == t_ns)
        # atol 1e-9: the node's dt from the stamps is 0.01 to the last bits only (4e-12 seen)
        np.testing.assert_allclose(command.effort, tau, rtol=1e-9, atol=1e-9)
    # a runtime change keeps the fixed part of the horizon (gains rebuilt from the core's,
    # whose prediction is the whole horizon, would zero it)
    same = [float(v) for v in CAMERA.principal_point]
    assert node.set_parameters([Parameter("y_d", value=same)])[0].successful
    assert node.controller.gains.prediction == 0.003


@pytest.mark.timeout(60)
def test_measured_prediction_follows_the_delay_echoed_in_the_efforts(context) -> None:
    """The joint states report as effort the command of the sample three periods earlier
    (it came into force 20-30 ms after its sample: a driver on its own clock, a slow machine).
    The measured prediction becomes that delay, 25 ms ± half a period, where `prediction`
    + the joint state's age alone give 3-10 ms (a realtime demo that predicts too little of
    such a delay diverges)."""
    params = dict(use_sim_time=True, sync_inputs=True, sync_wait=0.3, prediction=0.003,
                  prediction_measured=True, max_prediction=0.05)  # fmt: skip
    node, peer, executor, drive = started_with_camera(context, 0.99, **params)
    commands: dict[int, np.ndarray] = {}
    for k in range(15):
        t = 1.0 + 0.01 * k
        q, qd, y = motion(t)
        drive.clock(t)
        in_force = commands.get(round((t - 0.03) * 1e9), np.zeros(3))
        peer.send_joints(t, q, qd, effort=in_force)
        peer.send_feature(t, y)
        t_ns = round(t * 1e9)
        answered = lambda t_ns=t_ns: any(ns(e) == t_ns for e in peer.efforts)  # noqa: E731
        assert spin_until(executor, answered, 5.0)
        command = next(e for e in peer.efforts if ns(e) == t_ns)
        commands[t_ns] = np.array([command.effort[command.name.index(f"joint{i + 1}")]
                                   for i in range(3)])  # fmt: skip
    assert node._horizons[-1] == pytest.approx(0.025, abs=1e-9), node._horizons
    assert max(node._horizons[:5]) < 0.02  # before any delay was seen: prediction + age


@pytest.mark.timeout(60)
def test_a_lagging_clock_does_not_drop_fresh_features(context) -> None:
    """The node's /clock 0.3 s behind the joint states and features (rclpy's best-effort
    /clock fell up to 1.2 s behind on a loaded machine): the joint state's stamp is the
    time, the feature of that stamp is no "feature from the future", the step tracks."""
    node, peer, executor, _ = started_with_camera(
        context, 1.0, use_sim_time=True, sync_inputs=True, sync_wait=0.3
    )
    for k in range(3):
        t = 1.3 + 0.01 * k
        q, qd, y = motion(t)
        peer.send_joints(t, q, qd)
        peer.send_feature(t, y)
        t_ns = round(t * 1e9)
        answered = lambda t_ns=t_ns: any(ns(e) == t_ns for e in peer.errors)  # noqa: E731
        assert spin_until(executor, answered, 5.0), node.counts
    assert node.counts["dropped_features"] == 0 and node.counts["steps"] == 3


@pytest.mark.timeout(60)
def test_timer_mode_steps_once_per_joint_state(context) -> None:
    """Sim time, 100 Hz timer: the clock runs three periods on with one joint state. One
    step on it, not three (each repeat integrated x̂ and φ̂ over a period on the same sample,
    as when the timer ticked twice between two joint states in a realtime demo); the next
    joint state is stepped on when it comes (the clock stands still meanwhile)."""
    node, peer, executor = start(context, use_sim_time=True, rate_hz=100.0)
    drive = Lockstep(node, peer, executor)
    drive.clock(1.0)
    peer.send_info()
    assert spin_until(executor, lambda: node.camera_ready, 5.0)
    q, qd, y = motion(1.0)
    peer.send_feature(1.0, y)
    peer.send_joints(1.0, q, qd)
    assert spin_until(executor, lambda: node._joint_stamp == 1.0, 5.0)
    for k in range(1, 4):
        drive.clock(1.0 + 0.01 * k)
        spin_until(executor, lambda: False, 0.05)
    stamps = [ns(e) for e in peer.efforts]
    assert node.counts["steps"] == 1, (node.counts, stamps)
    # the next joint state, after the timer's tick: stepped on at once, not a period later
    q, qd, y = motion(1.04)
    peer.send_feature(1.04, y)
    peer.send_joints(1.04, q, qd)
    assert spin_until(executor, lambda: node.counts["steps"] == 2, 0.5), node.counts


@pytest.mark.timeout(60)
def test_an_event_before_the_first_clock_carries_the_joint_states_time(context) -> None:
    """A restarted controller meets a running bridge: its first transition can come before its
    first /clock, when its clock still reads 0. The event's stamp is the node's time as its
    supervisor sees it (the joint state's), not 0: with 0, two controllers' starts in one bag
    would have one stamp and count as one (test_faults' restart test)."""
    node, peer, executor = start(context, **LOCKSTEP)  # no /clock sent
    peer.send_info()
    assert spin_until(executor, lambda: node.camera_ready, 5.0)
    q, qd, y = motion(2.0)
    peer.send_joints(2.0, q, qd)
    peer.send_feature(2.0, y)

    def stamped() -> list[str]:
        values = [{kv.key: kv.value for kv in s.values} for s in peer.statuses()]
        return [v["last_event_stamp"] for v in values if "last_event" in v]

    assert spin_until(executor, lambda: bool(stamped()), 5.0)
    assert node.get_clock().now().nanoseconds == 0  # the node's clock had not started
    assert stamped()[0] == "2.000000000"
