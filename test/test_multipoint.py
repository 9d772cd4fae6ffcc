"""The paper's law over N points (core/multipoint.py), the square marker (core/marker.py), the
N-point kinematic IBVS (core/multipoint_ibvs.py) and the marker loop (core/marker_loop.py).

Expected values are computed here: the projection z y = P T_e⁻¹ x with np.linalg.inv and its
derivatives by central differences, pseudo-inverses by np.linalg.pinv, the interaction matrix
of ViSP's classic law, rotations by elementary matrices.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from vtrack_ros.core import marker
from vtrack_ros.core.controller import TrackingController
from vtrack_ros.core.description import load_description
from vtrack_ros.core.gains import Gains
from vtrack_ros.core.marker_loop import MarkerSettings, run_marker
from vtrack_ros.core.multipoint import MultiPointController, stacked_D
from vtrack_ros.core.multipoint_ibvs import pixel_jacobian
from vtrack_ros.core.plant import Plant

UR5 = load_description("ur5")
MODEL = UR5.robot_model()
CAMERA = UR5.camera()
SIDE = 0.04  # m
CORNERS = marker.square_corners(SIDE)
Y_D = marker.desired_pixels(CAMERA, CORNERS, 0.45)
QD = np.array([0.1, -0.2, 0.15, 0.05, -0.1, 0.2])  # rad/s


def marker_points(q: np.ndarray, shift=(0.0, 0.0, 0.0), roll: float = 0.0) -> np.ndarray:
    """The marker's corners (4, 3) facing the camera at q, 0.45 m away, moved and rolled."""
    T_c = MODEL.kinematics(q)[0] @ CAMERA.T_ec
    T_cm = marker.facing_pose(0.45)
    c, s = math.cos(roll), math.sin(roll)
    T_cm[:3, :3] = T_cm[:3, :3] @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    T_cm[:3, 3] += shift
    T = T_c @ T_cm
    return CORNERS @ T[:3, :3].T + T[:3, 3]


def projection(q: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(y (N, 2), z (N,)) by z y = P T_e⁻¹ x with M = K [I 0] T_ec⁻¹ written out."""
    T_e = np.asarray(MODEL.kinematics(q)[0])
    M = CAMERA.K @ np.linalg.inv(T_e @ CAMERA.T_ec)[:3]
    p = np.hstack([x, np.ones((len(x), 1))]) @ M.T
    return p[:, :2] / p[:, 2:], p[:, 2]


def B_of(q: np.ndarray, y: np.ndarray) -> np.ndarray:
    """B (2, 4) = (P − y m3ᵀ) T_e⁻¹ for one pixel y (2,), written out."""
    T_e = np.asarray(MODEL.kinematics(q)[0])
    M = CAMERA.K @ np.linalg.inv(CAMERA.T_ec)[:3]
    return (M[:2] - np.outer(y, M[2])) @ np.linalg.inv(T_e)


def test_stacked_D_is_the_derivative_of_each_points_projection_and_B_annihilates_it():
    """D_i = (P − y_i m3ᵀ) ∂(T_e⁻¹ x_i)/∂q (4), by central differences in q with y_i held,
    for each corner; B_i [x_i; 1] = 0 (5); z_i the depth."""
    q = UR5.q0 + 0.05
    x = marker_points(q, shift=(0.01, -0.005, 0.03), roll=0.2)
    y, z = projection(q, x)
    T_e, J = MODEL.kinematics(q)
    D, z_rows = stacked_D(CAMERA, T_e, J, y.ravel(), x)
    h = 1e-6
    for i in range(4):
        B = B_of(q, y[i])
        assert np.abs(B @ np.append(x[i], 1.0)).max() < 5e-13  # measured 2.3e-13 px m
        fd = np.empty((2, 6))
        for j in range(6):
            e = np.zeros(6)
            e[j] = h
            fd[:, j] = (B_of(q + e, y[i]) - B_of(q - e, y[i])) @ np.append(x[i], 1.0) / (2 * h)
        # measured 2.0e-10 of the largest entry (the differences' truncation)
        np.testing.assert_allclose(D[2 * i : 2 * i + 2], fd, atol=4e-10 * np.abs(fd).max())
    np.testing.assert_allclose(z_rows, np.repeat(z, 2), rtol=2e-15)  # measured 6.9e-16


def test_property_2_holds_for_every_point_and_any_rho():
    """z(q, ρ_i) ẏ_i − D(q, y_i, ρ_i) q̇ = −Ḃ_i ρ_i for arbitrary ρ_i, Ḃ_i by central
    differences of B_i along q(t) = q + t q̇, y_i(t) of a moving marker."""
    rng = np.random.default_rng(4)
    q = UR5.q0.copy()
    rho = marker_points(q) + rng.normal(0.0, 0.05, (4, 3))

    def y_at(t):
        return projection(q + t * QD, marker_points(q, shift=(0.1 * t, -0.05 * t, 0.2 * t)))[0]

    h = 1e-5
    y, yd = y_at(0.0), (y_at(h) - y_at(-h)) / (2 * h)
    T_e, J = MODEL.kinematics(q)
    D, z = stacked_D(CAMERA, T_e, J, y.ravel(), rho)
    lhs = z * yd.ravel() - D @ QD
    for i in range(4):
        Bd = (B_of(q + h * QD, y_at(h)[i]) - B_of(q - h * QD, y_at(-h)[i])) / (2 * h)
        rhs = -Bd @ np.append(rho[i], 1.0)
        # measured 1.9e-10 of the largest entry
        np.testing.assert_allclose(lhs[2 * i : 2 * i + 2], rhs, atol=4e-10 * np.abs(rhs).max())


def test_the_n_point_law_for_one_point_is_the_one_point_law_bit_for_bit():
    """N = 1 (the marker's centre): τ, q̇_r, x̂ and φ̂ of 20 steps equal TrackingController's."""
    gains = Gains()
    one = TrackingController(MODEL, CAMERA, gains, phi0=0.5 * MODEL.phi)
    many = MultiPointController(MODEL, CAMERA, gains, phi0=0.5 * MODEL.phi,
                                y_d=CAMERA.principal_point[None])  # fmt: skip
    x = UR5.target_center + np.array([0.0, 0.01, -0.01])
    for k in range(20):
        q = UR5.q0 + 0.01 * k * QD
        y, _ = CAMERA.project(MODEL.kinematics(q)[0], x)
        yd, ydd = np.array([3.0, -2.0]), np.array([1.0, 2.0])
        a = one.step(q, QD, y, yd, 0.01, qdd=np.zeros(6), ydd=ydd)
        b = many.step(q, QD, y[None], yd[None], 0.01, qdd=np.zeros(6), ydd=ydd)
        assert np.array_equal(a.tau, b.tau) and np.array_equal(a.qd_r, b.qd_r)
        assert np.array_equal(a.x_hat, b.x_hat[0]) and np.array_equal(a.phi_hat, b.phi_hat)
    assert np.abs(a.tau).max() > 1.0  # a real torque


@pytest.mark.parametrize("n_points", [2, 4])
def test_D_s_q_is_the_projection_of_Z_s_y(n_points):
    """(36) stacked: D̂ s_q = Π Z s_y, Π = D̂ D̂⁺ (np.linalg.pinv): = Z s_y when D̂ has full row
    rank (2N = 4 ≤ n = 6), its least-squares part when 2N = 8 > n; undamped (μ → 0)."""
    gains = Gains(pinv_damping=1e-9, null_gain=0.0)
    y_d = Y_D[:n_points]
    ctrl = MultiPointController(MODEL, CAMERA, gains, y_d=y_d)
    q = UR5.q0 + 0.02
    x = marker_points(q, shift=(0.01, 0.0, 0.02), roll=0.1)[:n_points]
    y, _ = projection(q, x)
    yd = np.arange(2 * n_points, dtype=float).reshape(-1, 2) - 3.0
    ctrl.reset(x + 0.01)  # x̂ off the points
    r = ctrl.step(q, QD, y, yd, 0.01)
    T_e, J = MODEL.kinematics(q)
    D, z = stacked_D(CAMERA, T_e, J, y.ravel(), x + 0.01)
    Zs = z * (yd.ravel() + 20.0 * (y - y_d).ravel())
    Pi = D @ np.linalg.pinv(D)
    np.testing.assert_allclose(D @ r.s_q, Pi @ Zs, atol=1e-6 * np.abs(Zs).max())
    assert (np.abs(D @ r.s_q - Zs).max() < 1e-6 * np.abs(Zs).max()) == (n_points == 2)


@pytest.mark.parametrize("known", [None, CORNERS], ids=["per-point", "with-the-depth-term"])
def test_each_points_observer_error_decays_at_K4(known):
    """(30)-(32) per point: with camera and marker at rest, ξ_i = B_i [x̂_i; 1] after an Euler
    step of dt is (1 − K4 dt) ξ_i, each point on its own; the depth term along the rays does
    not change it."""
    ctrl = MultiPointController(MODEL, CAMERA, Gains(K4=(3.0, 7.0)), y_d=Y_D, model_points=known)
    q = UR5.q0
    x = marker_points(q)
    y, _ = projection(q, x)
    x0 = x + np.random.default_rng(1).normal(0.0, 0.01, (4, 3))
    ctrl.reset(x0)
    ctrl.step(q, np.zeros(6), y, np.zeros((4, 2)), 0.01)
    for i in range(4):
        B = B_of(q, y[i])
        xi0, xi1 = B @ np.append(x0[i], 1.0), B @ np.append(ctrl.x_hat[i], 1.0)
        assert np.abs(xi0).min() > 0.15  # measured ≥ 0.33 px m: every axis starts off
        np.testing.assert_allclose(xi1, (1 - np.array([3.0, 7.0]) * 0.01) * xi0, rtol=1e-9)


def test_the_depth_term_brings_the_estimates_to_the_points_along_their_rays():
    """With the marker's corners as model points, x̂ started on the rays at 1.4× the true
    depth: after 2 s (camera and marker at rest) each x̂_i is at its corner (the per-point
    observer alone leaves them where they started); the pose from the pixels is the one
    they were made from."""
    q = UR5.q0
    x = marker_points(q, shift=(0.01, -0.01, 0.05), roll=0.3)
    y, _ = projection(q, x)
    T_c = MODEL.kinematics(q)[0] @ CAMERA.T_ec
    T_cm = marker.pose_from_pixels(CAMERA, CORNERS, y)
    corner = T_c @ T_cm @ np.append(CORNERS[2], 1.0)
    np.testing.assert_allclose(corner[:3], x[2], atol=1e-14)  # measured 5.6e-16 m (rounding)
    far = T_c[:3, 3] + 1.4 * (x - T_c[:3, 3])
    errors = {}
    for known in (None, CORNERS):
        ctrl = MultiPointController(MODEL, CAMERA, Gains(), y_d=Y_D, model_points=known)
        ctrl.reset(far)
        for _ in range(200):
            ctrl.step(q, np.zeros(6), y, np.zeros((4, 2)), 0.01)
        errors[known is None] = np.linalg.norm(ctrl.x_hat - x, axis=1).max()
    assert errors[True] > 0.15  # measured 0.201 m: the per-point observer keeps the depth
    assert errors[False] < 1.4e-5  # measured 7.0e-6 m (Euler at the rate 5 /s over 2 s)


def test_the_stacked_image_gain_gives_the_image_bandwidth():
    """K2 from the model: for 2N ≤ n, H̃⁻¹ D̂ᵀ K2 D̂ has the eigenvalue image_bandwidth 2N
    times (the one-point design); for 2N > n (k I) its largest eigenvalue is image_bandwidth."""
    for n_points in (2, 4):
        ctrl = MultiPointController(MODEL, CAMERA, Gains(), y_d=Y_D[:n_points], q_posture=UR5.q0)
        T_e, J = MODEL.kinematics(UR5.q0)
        rays = ctrl.rays(T_e, Y_D[:n_points].ravel(), 0.45)
        D, _ = stacked_D(CAMERA, T_e, J, Y_D[:n_points].ravel(), rays)
        H = ctrl.K1 / 30.0  # K1 = bandwidth · H̃
        eig = np.sort(np.linalg.eigvals(np.linalg.solve(H, D.T @ ctrl.K2 @ D)).real)
        if n_points == 2:
            np.testing.assert_allclose(eig[-4:], 5.0, rtol=1e-6)
        else:
            assert eig[-1] == pytest.approx(5.0, rel=1e-9) and eig[0] > 0


def test_ibvs_interaction_matrix_is_D_over_z():
    """The classic interaction matrix of each point through the camera twist, in pixels
    (the IBVS baseline), equals D_i / z_i of the paper's Jacobian at the true points."""
    q = UR5.q0 + 0.03
    x = marker_points(q, shift=(0.0, 0.01, 0.05), roll=0.3)
    y, z = projection(q, x)
    T_e, J = MODEL.kinematics(q)
    D, z_rows = stacked_D(CAMERA, T_e, J, y.ravel(), x)
    L = pixel_jacobian(CAMERA, J, y.ravel(), z)
    # measured 2.1e-16 of the largest entry (rounding)
    np.testing.assert_allclose(L, D / z_rows[:, None], atol=1e-15 * np.abs(L).max())


def test_marker_corners_and_desired_pixels():
    """Side, order (top-left first, clockwise in the image) and the pinhole pixels
    u = u0 ± f_x a / (2d), v = v0 ± f_y a / (2d) of the facing marker."""
    assert np.allclose(np.linalg.norm(np.diff(CORNERS, axis=0, append=CORNERS[:1]), axis=1), SIDE)
    fx, fy, u0, v0 = CAMERA.K[0, 0], CAMERA.K[1, 1], CAMERA.K[0, 2], CAMERA.K[1, 2]
    du, dv = fx * SIDE / 2 / 0.45, fy * SIDE / 2 / 0.45
    expected = [[u0 - du, v0 - dv], [u0 + du, v0 - dv], [u0 + du, v0 + dv], [u0 - du, v0 + dv]]
    np.testing.assert_allclose(Y_D, expected, rtol=1e-12)
    with pytest.raises(ValueError, match="side"):
        marker.square_corners(-1.0)
    behind = marker.facing_pose(0.45)
    behind[2, 3] = -0.45
    with pytest.raises(ValueError, match="in front"):
        marker.pixels(CAMERA, behind, CORNERS)


def test_relative_errors_read_distance_roll_and_tilt():
    q = UR5.q0
    T_c = MODEL.kinematics(q)[0] @ CAMERA.T_ec
    x = marker_points(q, shift=(0.0, 0.0, 0.02), roll=0.25)
    p = x.mean(axis=0)
    R = marker.placed_rotation(T_c)
    c, s = math.cos(0.25), math.sin(0.25)
    R_rolled = T_c[:3, :3] @ marker.FACING @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    dist, roll, tilt = marker.relative_errors(T_c, R_rolled, p, 0.45)
    assert dist == pytest.approx(0.02, abs=1e-12) and roll == pytest.approx(0.25, abs=1e-12)
    assert tilt == pytest.approx(0.0, abs=1e-6)
    assert marker.relative_errors(T_c, R, p, 0.47)[:2] == pytest.approx((0.0, 0.0), abs=1e-12)


@pytest.mark.parametrize(
    ("n_points", "offset", "end_ratio", "dissipation_rel", "known"),
    [
        # measured: V 479 -> 2.13 in 1 s (×0.0045; ½Σξᵀξ dominates at first), the drop 2.5 %
        # above the integral of the dissipation (zero-order hold, Euler on ξ), ΔV ≤ −2.6e-3
        pytest.param(2, 0.01, 0.009, 0.05, None, id="2-points-x_hat-off"),
        # measured: V 955 -> 2.15 (×0.0022), drop 2.5 % above, ΔV ≤ −4.6e-3
        pytest.param(4, 0.01, 0.0045, 0.05, None, id="4-points-x_hat-off"),
        # measured, with the depth term and x̂ also 20 % too deep: V 1374 -> 2.17 (×0.0016),
        # drop 2.5 % above, ΔV ≤ −6.4e-3, x̂ 0.55 mm from the corners at the end
        pytest.param(4, 0.01, 0.0032, 0.05, CORNERS, id="4-points-x_hat-off-depth-term"),
        # measured: V 2.75 -> 2.11 (×0.77, the parameter error), drop 3.4 % above, ΔV ≤ −5.9e-4
        pytest.param(2, 0.0, 0.85, 0.07, None, id="2-points-x_hat-on"),
        # measured: V 2.78 -> 2.11 (×0.76), drop 4.3 % above, ΔV ≤ −5.6e-4
        pytest.param(4, 0.0, 0.85, 0.09, None, id="4-points-x_hat-on"),
    ],
)
def test_lyapunov_function_of_n_points_never_increases(n_points, offset, end_ratio,
                                                       dissipation_rel, known):  # fmt: skip
    """V = ½(s_qᵀ H s_q + Σ ξ_iᵀ ξ_i + Δφᵀ K5 Δφ) along the N-point law with adaptation
    (φ̂(0) = 0.5 φ, no parameter box, no projection), x̂ ``offset`` off the corners, the
    marker at rest, the UR5 plant (the model's own dynamics): V decreases at every period and
    by the integral of s_qᵀK1s_q + s_qᵀD̂ᵀK2 Z s_y + Σ ξ_iᵀK4ξ_i, for 2N < n and for 2N > n
    (least squares, isotropic K2: its image term s_qᵀD̂ᵀK2 Z s_y = k |Π Z s_y|² ≥ 0), and
    with the observer's depth term (it moves x̂ along the rays, where ξ does not change)."""
    gains = Gains(phi_bound=0.0, physical_projection=False, null_gain=0.0)
    ctrl = MultiPointController(MODEL, CAMERA, gains, phi0=0.5 * MODEL.phi,
                                y_d=Y_D[:n_points], model_points=known)  # fmt: skip
    q0 = UR5.q0
    x = marker_points(q0, shift=(0.005, -0.004, 0.01), roll=0.05)[:n_points]
    start = x + np.array([0.0, offset, 0.0])
    if known is not None:  # and 20 % beyond the points along the rays, for the depth term
        c = (MODEL.kinematics(q0)[0] @ CAMERA.T_ec)[:3, 3]
        start = c + 1.2 * (start - c)
    ctrl.reset(start)
    plant = Plant(MODEL, q0)
    V, V_dot, image = [], [], []
    for _ in range(100):
        q, qd = plant.q.copy(), plant.qd.copy()
        ys = [projection(q + h * qd, x)[0] for h in (1e-4, 0.0, -1e-4)]
        y, yd = ys[1], (ys[0] - ys[2]) / 2e-4
        ydd = (ys[0] - 2 * ys[1] + ys[2]) / 1e-8
        phi_hat, x_hat = ctrl.phi_hat.copy(), ctrl.x_hat.copy()
        r = ctrl.step(q, qd, y, yd, 0.01, qdd=np.zeros(6), ydd=ydd)
        xi = [B_of(q, y[i]) @ np.append(x_hat[i], 1.0) for i in range(n_points)]
        err = phi_hat - MODEL.phi
        T_e, J = MODEL.kinematics(q)
        D, z = stacked_D(CAMERA, T_e, J, y.ravel(), x_hat)
        Zs = z * (yd + 20.0 * (y - Y_D[:n_points])).ravel()
        image.append(r.s_q @ D.T @ ctrl.K2 @ Zs)
        V.append(0.5 * (r.s_q @ MODEL.mass_matrix(q) @ r.s_q + sum(e @ e for e in xi)
                        + err @ (err / ctrl.Gamma)))  # fmt: skip
        V_dot.append(-(r.s_q @ ctrl.K1 @ r.s_q + image[-1] + 5.0 * sum(e @ e for e in xi)))
        plant.advance(r.tau, 0.01)
    V = np.array(V)
    assert np.diff(V).max() <= 0.0
    assert min(image) >= 0.0
    assert V[-1] < end_ratio * V[0]
    dissipated = -np.trapezoid(V_dot, dx=0.01)
    assert V[0] - V[-1] == pytest.approx(dissipated, rel=dissipation_rel)
    if known is not None:
        assert np.linalg.norm(ctrl.x_hat - x, axis=1).max() < 1.1e-3


@pytest.mark.slow  # three closed-loop runs of 6 s
def test_closed_loop_holds_the_marker_and_beats_kinematic_ibvs():
    """UR5, 4 corners of a 4 cm marker on the approach motion (circle, ± 0.1 m along the line
    of sight, ± 15° roll), 6 s, errors from 3 s: the paper's law holds the corners, the
    distance and the roll, better with the observer's depth term than without; kinematic
    IBVS with a constant depth does far worse."""
    paper = run_marker(MarkerSettings(duration=6.0, settle=3.0)).summary
    alone = run_marker(MarkerSettings(duration=6.0, settle=3.0, depth_gain=0.0)).summary
    ibvs = run_marker(MarkerSettings(law="ibvs_constant", duration=6.0, settle=3.0)).summary
    assert not paper["diverged"] and not alone["diverged"]
    assert paper["point_rms_px"] < 0.42  # measured 0.204 px
    assert paper["distance_rms_m"] < 4.5e-5  # measured 0.022 mm
    assert paper["roll_rms_rad"] < 7e-5  # measured 3.56e-5 rad
    assert 2 * paper["point_rms_px"] < alone["point_rms_px"] < 1.9  # measured 0.963 px
    assert ibvs["point_rms_px"] > 10 * alone["point_rms_px"]  # measured 18.3 px


def test_vtrack_simulate_runs_the_marker_target(capsys, tmp_path):
    """`vtrack simulate --target marker` runs the marker loop and prints its errors; a law the
    marker loop does not have is refused in one line."""
    from vtrack_ros.commands.simulate import main

    argv = ["--robot", "ur5", "--target", "marker", "--trajectory", "approach"]
    assert main([*argv, "--duration", "1.5", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "paper on approach (ur5, marker of 4 points): RMS" in out
    assert (tmp_path / "summary.json").is_file()
    assert main([*argv, "--controller", "no_observer", "--duration", "0.1"]) == 2
    assert (
        "error: --target marker runs --controller paper or kinematic_ibvs"
        in capsys.readouterr().out
    )
