"""The controller node's first command over rclpy against torques computed here, independently
of ``TrackingController`` (the other node tests compare with the core they run).

The expected torques are the paper's formulas written out: (16) q̇_r = −D̂⁺(ẑ λ Δy − Ḃ x̂),
(18) s_q = q̇ − q̇_r, s_y = ẏ + λ Δy, (23) τ = F φ̂ − K1 s_q − D̂ᵀ K2 ẑ s_y − K3 sgn(s_q), with
D̂, ẑ from :mod:`vtrack_ros.core.jacobians` (checked by their own identity tests) on pinocchio's
kinematics, and F φ̂ = H q̈_r + C q̇_r + g + b q̇_r from pinocchio's crba, Coriolis matrix and
RNEA (the model's Coulomb term f_c sat(q̇_r/ε) is 0: the URDF has no dry friction). In the
first period there is one feature sample and x̂(0) is the true (static) point, so
ẏ = D̂ q̇ / ẑ exactly, ξ = 0, x̂̇ = 0, and q̈_r is the derivative of q̇_r along (q̇, ẏ) alone
(at rest: ẏ = 0, Ḃ = 0, q̈_r = 0, F φ̂ = ĝ(q) + b̂ q̇_r).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from ros_probe import spin_until
from test_controller_node import LOCKSTEP, Lockstep, start

from vtrack_ros.core import jacobians as jac
from vtrack_ros.core.camera import Camera
from vtrack_ros.core.robot import RobotModel
from vtrack_ros.paths import config_path

pytestmark = pytest.mark.ros
ROBOT = RobotModel.from_urdf(str(config_path("arm3dof.urdf")), "camera_optical_frame")
CAMERA = Camera.paper()
TARGET = np.array([0.72, 0.0, 0.15])  # 0.45 m in front of the camera at q = 0
Q = np.array([0.05, 0.03, -0.04])  # the feature ~110 px left of and 60 px below y_d
SCALE = 0.5  # φ̂(0) = 0.5 φ (phi0_scale)
LAM, K1, K2, K3, BOUNDARY, DAMPING = 20.0, 0.4, np.array([4e-8, 2e-8]), 0.03, 5.0, 0.3
NULL_GAIN, PINV_DAMPING = 2.0, 1.0
ORDER = [ROBOT.joint_names.index(j) for j in LOCKSTEP["joints"]]  # model -> published


def gravity(q: np.ndarray) -> np.ndarray:
    """g(q) (n,) of the URDF by RNEA at rest."""
    model = ROBOT.model
    zero = np.zeros(model.nv)
    return pin.rnea(model, model.createData(), q, zero, zero).copy()


def camera_kinematics(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """T_e (4, 4) and the LOCAL frame Jacobian (6, n) of the camera frame, by pinocchio."""
    model = ROBOT.model
    data = model.createData()
    fid = model.getFrameId("camera_optical_frame")
    J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL)
    pin.framesForwardKinematics(model, data, q)
    return data.oMf[fid].homogeneous.copy(), J.copy()


def project(q: np.ndarray, x: np.ndarray) -> np.ndarray:
    T_e, _ = camera_kinematics(q)
    p = np.linalg.solve(T_e, np.append(x, 1.0))[:3]
    return (CAMERA.K @ p)[:2] / p[2]


def nominal_velocity(q, y, qd, yd, damping: float) -> np.ndarray:
    """q̇_r (n,) of (16), x̂ = TARGET, plus the posture term −k (I − D̂⁺D̂)(q − Q) (the
    controller's addition; Q is the first measured q, the posture)."""
    T_e, J = camera_kinematics(q)
    D = jac.D_matrix(CAMERA, T_e, J, y, TARGET)
    z = jac.depth(CAMERA, T_e, TARGET)
    Bd = jac.B_dot(CAMERA, T_e, J, y, qd, yd)
    D_pinv = D.T @ np.linalg.inv(D @ D.T + damping**2 * np.eye(2))  # damped D̂⁺
    rhs = z * LAM * (y - CAMERA.principal_point) - Bd @ np.append(TARGET, 1.0)
    return -D_pinv @ rhs - NULL_GAIN * (np.eye(3) - D_pinv @ D) @ (q - Q)


def first_tracking_torque(
    qd: np.ndarray, y: np.ndarray, damping: float, k1: np.ndarray | float = K1,
    k3: np.ndarray | float = K3,
) -> np.ndarray:  # fmt: skip
    """τ (n,) of (23) at q = Q in the first period: x̂ = TARGET (static, so ẏ = D̂ q̇ / ẑ
    exactly, what the ego-motion estimate gives from one sample, and x̂̇ = 0), no q̈, ÿ
    estimates yet (the acceleration part of q̈_r is 0), φ̂ = SCALE φ; gains k1, k3 per joint
    (model order) or scalars. Model order."""
    T_e, J = camera_kinematics(Q)
    D = jac.D_matrix(CAMERA, T_e, J, y, TARGET)
    z = jac.depth(CAMERA, T_e, TARGET)
    yd = D @ qd / z
    qd_r = nominal_velocity(Q, y, qd, yd, damping)
    h = 1e-6  # q̈_r: the derivative of q̇_r along (q̇, ẏ) with the rates held fixed (19)
    qdd_r = (
        nominal_velocity(Q + h * qd, y + h * yd, qd, yd, damping)
        - nominal_velocity(Q - h * qd, y - h * yd, qd, yd, damping)
    ) / (2 * h)
    s_q = qd - qd_r
    s_y = yd + LAM * (y - CAMERA.principal_point)
    model = ROBOT.model
    data = model.createData()
    H = pin.crba(model, data, Q)
    H = np.triu(H) + np.triu(H, 1).T  # with the armature
    C = pin.computeCoriolisMatrix(model, data, Q, qd)
    F_phi = SCALE * (H @ qdd_r + C @ qd_r + gravity(Q) + ROBOT.friction * qd_r)
    sgn = np.clip(s_q / BOUNDARY, -1.0, 1.0)
    return F_phi - k1 * s_q - D.T @ (K2 * (z * s_y)) - k3 * sgn


@pytest.mark.parametrize(
    ("qd", "atol"),
    [
        # measured 1.1e-16 N m: rounding (the same formulas in another order)
        pytest.param(np.zeros(3), 1e-15, id="at-rest"),
        # measured 5.9e-9 N m: q̈_r here is the central difference of q̇_r (h = 1e-6), the
        # controller's the one-sided one (truncation h q⃛_r / 2); the H q̈_r term alone is up to
        # 0.066 N m
        pytest.param(np.array([0.3, -0.4, 0.5]), 1.2e-8, id="moving"),
    ],
)
@pytest.mark.timeout(60)
def test_first_command_in_hold_and_in_tracking_is_the_papers_torque(context, qd, atol) -> None:
    """A joint state without a feature: hold, ĝ(q) − d q̇. Then the first tracking period
    (one feature): the torque (23) written out above, at rest and with the arm moving
    (then Ḃ, q̈_r, the Coriolis and the posture terms enter)."""
    node, peer, executor = start(
        context, **{**LOCKSTEP, "sync_wait": 0.05}, phi0_scale=SCALE, x_hat0=TARGET.tolist(),
        lam=LAM, K1=K1, K2=K2.tolist(), K3=K3, boundary=BOUNDARY, hold_damping=DAMPING,
        null_gain=NULL_GAIN, pinv_damping=PINV_DAMPING,
    )  # fmt: skip
    drive = Lockstep(node, peer, executor)
    t0 = 1.0
    drive.clock(t0 - 0.01)
    peer.send_info()
    assert spin_until(executor, lambda: node.camera_ready, 5.0)

    qd_hold = np.array([0.1, -0.2, 0.3])
    hold = drive.step(t0 - 0.01, Q, qd_hold, None, feature=False)
    expected_hold = SCALE * gravity(Q) - DAMPING * qd_hold
    assert node.supervisor.state.value == "waiting"
    np.testing.assert_allclose(hold.effort, expected_hold[ORDER], rtol=0, atol=1e-15)  # measured 0

    y = project(Q, TARGET)
    command = drive.step(t0, Q, qd, y)
    assert node.supervisor.state.value == "tracking"
    expected = first_tracking_torque(qd, y, PINV_DAMPING)
    assert np.all(np.abs(expected) < ROBOT.effort_limit)  # not clipped
    assert np.abs(expected - SCALE * gravity(Q)).min() > 0.0045  # measured 0.0093 N m at rest
    np.testing.assert_allclose(command.effort, expected[ORDER], rtol=0, atol=atol)


@pytest.mark.timeout(60)
def test_per_joint_gains_are_in_the_joints_order(context) -> None:
    """K1 and K3 given per joint follow the ``joints`` parameter's order, as torque_limit,
    q_posture and the published efforts do (taken in the model's order, the efforts of this
    arm would be off by up to 0.098 N m)."""
    k1 = {"joint1": 0.3, "joint2": 0.5, "joint3": 0.2}
    k3 = {"joint1": 0.01, "joint2": 0.04, "joint3": 0.02}
    joints = LOCKSTEP["joints"]
    node, peer, executor = start(
        context, **{**LOCKSTEP, "sync_wait": 0.05}, phi0_scale=SCALE, x_hat0=TARGET.tolist(),
        lam=LAM, K1=[k1[j] for j in joints], K2=K2.tolist(), K3=[k3[j] for j in joints],
        boundary=BOUNDARY, null_gain=NULL_GAIN, pinv_damping=PINV_DAMPING,
    )  # fmt: skip
    drive = Lockstep(node, peer, executor)
    drive.clock(0.99)
    peer.send_info()
    assert spin_until(executor, lambda: node.camera_ready, 5.0)
    y = project(Q, TARGET)
    command = drive.step(1.0, Q, np.zeros(3), y)
    names = ROBOT.joint_names
    expected = first_tracking_torque(
        np.zeros(3), y, PINV_DAMPING,
        np.array([k1[j] for j in names]), np.array([k3[j] for j in names]),
    )  # fmt: skip
    np.testing.assert_allclose(command.effort, expected[ORDER], rtol=0, atol=1e-15)
