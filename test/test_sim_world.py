"""The ROS-free PyBullet world: projection, torque response, determinism, camera effects."""

from __future__ import annotations

import warnings
import xml.etree.ElementTree as ET
from dataclasses import replace
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yaml
from damped_arm import CAMERA, JOINTS, write_damped_arm
from test_description import BAD_INERTIA, REFUSED, USABLE, edit_urdf, variant_yaml

from sim_bridge.params import PARAMS as BRIDGE_PARAMS
from sim_bridge.params import make_world, world_config
from sim_bridge.render import DiscRenderer, encode, gl_projection, sphere_coverage
from sim_bridge.world import ImageOptions, World, WorldConfig
from vtrack_ros.core.camera import Camera
from vtrack_ros.core.description import load_description
from vtrack_ros.core.plant import PlantError
from vtrack_ros.core.robot import ModelError, RobotModel
from vtrack_ros.core.trajectories import TrajectorySpec, make_trajectory
from vtrack_ros.demo_params import robot_parameters
from vtrack_ros.nodes.controller_params import PARAMS as CONTROLLER_PARAMS
from vtrack_ros.nodes.controller_params import load_robot
from vtrack_ros.nodes.params import ParameterError
from vtrack_ros.paths import config_path

pytestmark = pytest.mark.filterwarnings("ignore:link link1. URDF inertia")

# target image positions (u, v) [px] and depths [m]: all four corners, near and far
TARGET_PIXELS = [
    (100, 80, 0.6),
    (540, 320, 0.6),
    (110, 330, 0.8),
    (530, 90, 0.5),
    (320, 200, 0.25),
    (300, 150, 0.35),
]
OFF_CENTRE = (2182.0, 2186.0, 250.3, 262.7)  # principal point far from the image centre


def red_mask(image: np.ndarray) -> np.ndarray:
    r, g, b = (image[:, :, i].astype(int) for i in range(3))
    return (r > 100) & (g < 70) & (b < 70)


def target_points(camera: Camera, T_wc: np.ndarray) -> list[np.ndarray]:
    """World points whose images are TARGET_PIXELS."""
    Kinv = np.linalg.inv(camera.K)
    return [(T_wc @ np.append(z * Kinv @ [u, v, 1.0], 1.0))[:3] for u, v, z in TARGET_PIXELS]


def centroid(weights: np.ndarray, r0: int = 0, c0: int = 0) -> np.ndarray:
    rows, cols = np.indices(weights.shape)
    w = weights / weights.sum()
    return np.array([(w * (cols + c0)).sum(), (w * (rows + r0)).sum()])


@pytest.fixture(scope="module", params=["paper", "off-centre"])
def tiny_world(request):
    intrinsics = OFF_CENTRE if request.param == "off-centre" else WorldConfig().intrinsics
    with World(WorldConfig(renderer="tiny", intrinsics=intrinsics)) as world:
        yield world


def test_gl_projection_maps_pixels_to_ndc():
    """P sends a camera point projecting to pixel (u, v) to the NDC of that pixel's sample."""
    cam = Camera.from_intrinsics(*OFF_CENTRE, *WorldConfig().resolution)
    P = gl_projection(cam, 0.05, 20.0, sample=(0.5, 0.5))
    X = np.array([0.03, -0.02, 0.5])
    (u, v), _ = cam.project(np.eye(4), X)
    clip = P @ np.array([X[0], -X[1], -X[2], 1.0])  # the point in OpenGL's eye frame
    ndc = clip[:3] / clip[3]
    assert ndc[0] == pytest.approx(2 * (u + 0.5) / cam.width - 1, abs=1e-12)
    assert ndc[1] == pytest.approx(1 - 2 * (v + 0.5) / cam.height, abs=1e-12)
    assert -1 < ndc[2] < 1


def test_tiny_renderer_centroid_matches_pinhole(tiny_world):
    """TinyRenderer draws the sphere where Camera.project puts its centre (< 0.5 px)."""
    world = tiny_world
    T = world.camera_pose()
    errors = []
    for x in target_points(world.camera, T):
        mask = red_mask(world.renderer.render([(T, x)]))
        assert mask.sum() > 500, f"target at {x} not seen"
        assert not (mask[0].any() or mask[-1].any() or mask[:, 0].any() or mask[:, -1].any())
        y, _ = world.camera.project(T, x)
        errors.append(np.linalg.norm(centroid(mask.astype(float)) - y))
    assert max(errors) < 0.5, errors


def test_fast_renderer_agrees_with_tiny_renderer(tiny_world):
    """The analytic outline has TinyRenderer's centroid (< 0.15 px) and area (< 1 %)."""
    world = tiny_world
    T = world.camera_pose()
    for x in target_points(world.camera, T):
        mask = red_mask(world.renderer.render([(T, x)]))
        (r0, _, c0, _), alpha = sphere_coverage(world.camera, T, x, world.config.target_radius)
        fast = centroid(alpha, r0, c0)
        assert np.linalg.norm(fast - centroid(mask.astype(float))) < 0.15
        assert alpha.sum() == pytest.approx(mask.sum(), rel=0.01)
        y, _ = world.camera.project(T, x)
        assert np.linalg.norm(fast - y) < 0.5


def test_background_is_textured_and_has_no_target_colour():
    with World() as world:
        background = world.renderer.background
        assert background.reshape(-1, 3).std(axis=0).min() > 10  # not a flat colour
        assert len(np.unique(background.reshape(-1, 3), axis=0)) > 5
        assert not red_mask(background).any()
        image = world.render()
        y, _ = world.camera.project(world.camera_pose(), world.target())
        u, v = np.rint(y).astype(int)
        assert tuple(image[v, u]) == (220, 30, 30)
        assert red_mask(image).sum() > 1000


def pinocchio_step_response(
    model: RobotModel, q0: np.ndarray, tau: np.ndarray, duration: float, h: float, rk4: bool
) -> np.ndarray:
    """q (N, n) every 1 ms of H q̈ + C q̇ + g + b q̇ = τ; RK4, or Euler with step h as the bridge
    integrates: q̇⁺ = q̇ + h q̈, (H + h B) q̈ = τ − C q̇ − g − b q̇ (the friction at q̇⁺), q⁺ =
    q + h q̇⁺."""
    x = np.concatenate([q0, np.zeros_like(q0)])
    n = len(q0)

    def f(x):
        return np.concatenate([x[n:], model.forward_dynamics(x[:n], x[n:], tau)])

    out, per_ms = [], round(1e-3 / h)
    for k in range(round(duration / h)):
        if rk4:
            k1 = f(x)
            k2 = f(x + h / 2 * k1)
            k3 = f(x + h / 2 * k2)
            k4 = f(x + h * k3)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        else:
            q, v = x[:n], x[n:]
            rhs = tau - pin.nonLinearEffects(model.model, model.data, q, v) - model.friction * v
            x[n:] += h * np.linalg.solve(model.mass_matrix(q) + h * np.diag(model.friction), rhs)
            x[:n] += h * x[n:]
        if k % per_ms == per_ms - 1:
            out.append(x[:n].copy())
    return np.array(out)


def test_torque_step_response_matches_pinocchio():
    """A torque step over 0.5 s: Bullet with armature and friction vs pinocchio.

    Same integrator (semi-implicit Euler with the friction at the new velocity, 1 ms): equal
    to 1e-9 rad (the armature and friction emulation is exact). Against RK4 at 0.1 ms (the
    continuous dynamics): within 2e-3 rad (Euler's error).
    """
    q0 = np.array([0.05, 0.2, -0.3])
    tau = np.array([0.03, -0.42, -0.1])  # joint 2 lifts against gravity (g2 = -0.37 N m)
    with World(WorldConfig(q0=tuple(q0))) as world:
        model = RobotModel.from_urdf(world.config.urdf, world.config.camera_frame)
        assert np.allclose(model.model.armature, 0.01) and np.allclose(model.friction, 0.02)
        qs = []
        for _ in range(500):
            world.step(tau, 0.001)
            qs.append(world.state()[0])
        qs = np.array(qs)
    euler = pinocchio_step_response(model, q0, tau, 0.5, 1e-3, rk4=False)
    exact = pinocchio_step_response(model, q0, tau, 0.5, 1e-4, rk4=True)
    assert np.abs(qs[-1] - q0).min() > 0.05  # every joint moved
    assert np.abs(qs - euler).max() < 1e-9  # measured 1.4e-15 rad
    assert np.abs(qs - exact).max() < 2e-3  # measured 3.8e-4 rad
    model.model.armature[:] = 0.0  # the test would notice a missing armature
    assert np.abs(qs - pinocchio_step_response(model, q0, tau, 0.5, 1e-3, False)).max() > 0.05


@pytest.mark.parametrize("damping", [2.0, 200.0])
def test_a_light_damped_wrist_moves_at_its_steady_velocity(tmp_path, damping):
    """A generated arm's roll wrist (2e-5 kg m², h b / I = 100 and 1e4 at 1 ms) driven by
    0.01 N m from rest at q = 0, the other joints held by gravity compensation: q̇ → τ/b and
    q = (τ/b) (t − (1 − e^(−λ t)) / λ), λ = b / I. With the friction torque given to Bullet
    explicitly the wrist ran at Bullet's velocity clamp, −100 rad/s, after 0.1 s."""
    path = write_damped_arm(tmp_path, damping=damping)
    with World(WorldConfig(urdf=str(path), camera_frame=CAMERA, q0=(0.0, 0.0, 0.0))) as world:
        assert world.joint_names == JOINTS
        lam = damping / world.model.mass_matrix(np.zeros(3))[2, 2]
        tau = world.model.gravity(np.zeros(3)) + np.array([0.0, 0.0, 0.01])
        world.step(tau, 0.1)
        q, dq, _ = world.state()
    v_ss, t = 0.01 / damping, 0.1
    assert dq[2] == pytest.approx(v_ss, rel=1e-12)  # measured 5e-15, 5e-13
    q_exact = v_ss * (t - (1 - np.exp(-lam * t)) / lam)
    assert abs(q[2] - q_exact) < 1e-15  # measured 1.6e-18, 2.6e-18 rad
    assert np.abs(q[:2]).max() < 1e-12 and np.abs(dq[:2]).max() < 1e-12


def test_a_state_that_is_not_finite_names_the_joint_and_time(tmp_path):
    """Bullet's state not finite: PlantError naming the time and the joint, not NaN joint
    states. From a torque that is not finite (World.step refuses one; Arm.step, the physics,
    does not check it), and from a wrist without inertia or damping on an arm whose armature
    (on the base joint) makes the bridge compute q̈."""
    with World() as world:
        arm = world.arm
        q, dq = arm.state()
        arm.step(q, dq, np.zeros(3))
        with pytest.raises(PlantError, match=r"^Bullet: .* t = 0\.002 s \(joint joint2: torque"):
            arm.step(q, dq, np.array([0.0, np.nan, 0.0]))
    path = write_damped_arm(
        tmp_path, damping=0.0, wrist_mass=0.0, camera_mass=0.0, armature=(0.01, 0.0, 0.0)
    )
    with World(WorldConfig(urdf=str(path), camera_frame=CAMERA, q0=(0.0, 0.0, 0.0))) as world:
        why = r"joint wrist_roll: no inertia, armature or damping in the URDF"
        with pytest.raises(PlantError, match=rf"^Bullet: .* t = 0\.001 s \({why}\)$"):
            world.step(world.model.gravity(np.zeros(3)), 0.01)


def test_torques_are_clipped_to_effort_limits():
    with World() as world:
        applied = world.step(np.array([5.0, -5.0, 0.5]), 0.01)
        assert applied.tolist() == [1.0, -2.0, 0.5]
        assert world.state()[2].tolist() == [1.0, -2.0, 0.5]
        assert world.t == pytest.approx(0.01)
        with pytest.raises(ValueError):
            world.step(np.array([0.0, np.nan, 0.0]), 0.01)
        with pytest.raises(ValueError):
            world.step(np.zeros(2), 0.01)


def run_closed_loop(config: WorldConfig, periods: int = 60) -> tuple[np.ndarray, list]:
    """PD control on the joints plus a term from the image, so rendering feeds back too."""
    with World(config) as world:
        qs, images = [], []
        for _ in range(periods):
            q, dq, _ = world.state()
            image = world.capture()
            images.append(image)
            brightness = 0.0 if image is None else image.mean() / 255.0
            tau = -2.0 * (q - [0.1, -0.1, 0.2]) - 0.1 * dq + 0.01 * brightness
            world.step(tau + world.model.gravity(q), 0.01)
            qs.append(world.state()[0])
        return np.array(qs), images


def test_two_runs_with_the_same_seed_are_identical():
    config = WorldConfig(
        trajectory=TrajectorySpec(kind="random", seed=3),
        image=ImageOptions(noise_sigma=4.0, drop_probability=0.2, motion_blur=True, seed=7),
    )
    qs1, images1 = run_closed_loop(config)
    qs2, images2 = run_closed_loop(config)
    assert np.array_equal(qs1, qs2)
    assert np.abs(qs1[-1] - qs1[0]).max() > 0.05  # the arm moved
    assert [i is None for i in images1] == [i is None for i in images2]
    assert all(a is None or np.array_equal(a, b) for a, b in zip(images1, images2, strict=True))
    other = replace(config, image=replace(config.image, seed=8))
    _, images3 = run_closed_loop(other, periods=20)
    assert [i is None for i in images1[:20]] != [i is None for i in images3]


def test_latency_delivers_the_frame_of_n_periods_ago():
    spec = TrajectorySpec(kind="circle", frequency=2.0)
    with (
        World(WorldConfig(trajectory=spec)) as ideal,
        World(WorldConfig(trajectory=spec, image=ImageOptions(latency_frames=3))) as late,
    ):
        rendered, delivered = [], []
        for _ in range(10):
            rendered.append(ideal.capture())
            delivered.append(late.capture())
            for w in (ideal, late):  # gravity compensation: the target stays in view
                w.step(w.model.gravity(w.state()[0]), 0.01)
    assert delivered[:3] == [None] * 3
    for k in range(3, 10):
        assert np.array_equal(delivered[k], rendered[k - 3])
    assert not np.array_equal(rendered[9], rendered[6])  # the target moved


def test_dropped_frames_and_noise_statistics():
    options = ImageOptions(noise_sigma=5.0, drop_probability=0.3, seed=1)
    with World(WorldConfig(image=options)) as world:
        clean = world.render().astype(float)
        frames = [world.capture() for _ in range(200)]
    delivered = [f for f in frames if f is not None]
    assert 0.2 < 1 - len(delivered) / len(frames) < 0.4
    diff = delivered[0].astype(float) - clean
    inner = (clean > 20) & (clean < 235)  # away from the clipping at 0 and 255
    assert diff[inner].std() == pytest.approx(5.0, rel=0.1)
    assert not np.array_equal(delivered[0], delivered[1])


def test_motion_blur_averages_the_views_across_the_exposure():
    """Blur draws the mean coverage of 5 views over the exposure: a smear along the motion."""
    spec = TrajectorySpec(kind="circle", amplitude=0.04, frequency=1.0)  # 0.25 m/s
    blur = ImageOptions(motion_blur=True, exposure=0.008)
    with World(WorldConfig(trajectory=spec, image=blur)) as world:
        world.step(np.zeros(3), 0.02)
        views = world.views()
        times = [world.t - 0.002 * k for k in (4, 3, 2, 1, 0)]  # whole physics steps
        assert [x.tolist() for _, x in views] == [world.target(t).tolist() for t in times]
        black = np.zeros((world.camera.height, world.camera.width, 3), dtype=np.uint8)
        renderer = DiscRenderer(world.camera, black, world.config.target_radius, (255, 0, 0))
        blurred = renderer.render(views)[:, :, 0] / 255.0
        sharp = renderer.render(views[-1:])[:, :, 0] / 255.0
        ys = np.array([world.camera.project(T, x)[0] for T, x in views])
    smear = np.linalg.norm(ys[-1] - ys[0])
    assert smear > 8.0  # px: the exposure matters
    assert np.linalg.norm(centroid(blurred) - ys.mean(axis=0)) < 0.5
    assert np.linalg.norm(centroid(sharp) - ys[-1]) < 0.5
    assert blurred.sum() == pytest.approx(sharp.sum(), rel=0.02)  # same area, spread out
    partial = lambda a: ((a > 0.05) & (a < 0.95)).sum()  # noqa: E731
    assert partial(blurred) > 5 * partial(sharp)


def test_target_follows_the_shared_trajectory():
    spec = TrajectorySpec(kind="figure8", amplitude=0.05, frequency=0.5)
    with World(WorldConfig(trajectory=spec)) as world:
        world.step(np.zeros(3), 0.37)
        assert np.allclose(world.target(), make_trajectory(spec).position(0.37))
        assert world.base_frame == "base_link"


def test_bad_configuration_is_refused():
    with pytest.raises(ValueError, match="renderer"):
        World(WorldConfig(renderer="opengl"))
    with pytest.raises(ValueError, match="joint angles"):
        World(WorldConfig(q0=(0.0, 0.0)))


# --- any robot description ------------------------------------------------------------------------
def description_world(robot: str, **changes) -> World:
    """The world of a shipped robot, some of its config fields changed."""
    return World(replace(WorldConfig.of(load_description(robot)), **changes))


@pytest.fixture(scope="module", params=["ur5", "panda", "kinova", "so101", "so100", "tiago_arm"])
def robot_world(request):
    with description_world(request.param) as world:
        yield request.param, world


def test_shipped_robots_load_with_their_joints_and_camera_mount(robot_world):
    """The camera pose is the controller's: RobotModel(URDF, camera_link, joints) T_e · hand_eye."""
    robot, world = robot_world
    d = load_description(robot)
    assert world.joint_names == list(d.joints)
    controller_model = RobotModel.from_urdf(str(d.urdf_path), d.camera_link, list(d.joints))
    T_e, _ = controller_model.kinematics(d.q0)
    np.testing.assert_allclose(world.camera_pose(), T_e @ d.hand_eye, atol=1e-12)
    np.testing.assert_allclose(world.state()[0], d.q0)
    # the description's target centre is on the optical axis, 0.45 m ahead
    y, depth = world.camera.project(world.camera_pose(), d.target_center)
    np.testing.assert_allclose(y, world.camera.principal_point, atol=1e-9)
    assert depth == pytest.approx(0.45, abs=1e-9)


def test_gravity_compensation_holds_the_shipped_robots_still(robot_world):
    """Bullet's dynamics (with locked fingers on the Panda, massless tool0/world links) agree
    with pinocchio's gravity: measured drift 6e-15 (ur5) / 3e-13 rad (panda) over 2 s
    (rounding only; 0.5 s here). TIAGo's arm_7 (h b / I = 250 at 1 ms): drift 0 over 0.5 s;
    with the friction given to Bullet explicitly it ran at Bullet's 100 rad/s clamp and the
    arm drifted 1.25 rad."""
    robot, world = robot_world
    d = load_description(robot)
    model = d.robot_model()
    q0, _, _ = world.state()
    for _ in range(50):
        q, _, _ = world.state()
        world.step(model.gravity(q), 0.01)
    q, _, _ = world.state()
    assert np.abs(q - q0).max() < 1e-9


def test_locked_joints_at_given_initial_positions():
    """Panda with joint 7 locked at 0.5 and the fingers at 0.02 (initial positions of every
    movable joint, URDF order): 6 joints move, the camera pose is the full model's."""
    d = load_description("panda")
    q_all = (*d.q0[:6], 0.5, 0.02, 0.02)
    joints = d.joints[:6]
    with description_world("panda", joints=joints, q0=q_all) as world:
        assert world.joint_names == list(joints)
        full = pin.buildModelFromUrdf(str(d.urdf_path))
        data = full.createData()
        pin.framesForwardKinematics(full, data, np.array(q_all))
        T_e = data.oMf[full.getFrameId("panda_hand")].homogeneous
        np.testing.assert_allclose(world.camera_pose(), T_e @ d.hand_eye, atol=1e-12)
        world.step(np.zeros(6), 0.05)
        assert world.state()[0].shape == (6,)


def test_joint_order_is_the_chains_whatever_the_file_order(tmp_path):
    """A URDF listing its joints tip first (as SO-101's): joint states, torques and q0 are root
    to tip; joints listed in another order are refused."""
    path = tmp_path / "tip_first.urdf"
    path.write_text(edit_urdf(config_path("arm3dof.urdf").read_text(), tip_first=True))
    with World(WorldConfig(urdf=str(path), q0=(0.05, 0.1, 0.2))) as world:
        assert world.joint_names == ["joint1", "joint2", "joint3"]
        q, _, _ = world.state()
        np.testing.assert_allclose(q, [0.05, 0.1, 0.2])
        model = RobotModel.from_urdf(config_path("arm3dof.urdf"), "camera_optical_frame")
        np.testing.assert_allclose(world.camera_pose(), model.kinematics(q)[0], atol=1e-12)
        tau = world.step(np.array([0.0, 5.0, 5.0]), 0.01)  # effort limits 1, 2, 1 N m
        np.testing.assert_allclose(tau, [0.0, 2.0, 1.0])
    with pytest.raises(ModelError, match=r"root to tip: \['joint1', 'joint2', 'joint3'\]"):
        World(WorldConfig(joints=("joint3", "joint1", "joint2"), q0=(0.2, 0.05, 0.1)))


BRIDGE = {p.name: p.default for p in BRIDGE_PARAMS}
CONTROLLER = {p.name: p.default for p in CONTROLLER_PARAMS}


@pytest.mark.parametrize("name", [*USABLE, "moving link with an impossible inertia"])
def test_simulate_and_demo_accept_the_same_descriptions(tmp_path, name):
    """What load_description accepts (vtrack simulate), the demo's bridge and controller take
    as their parameters (robot_parameters): the same joints, start pose and camera pose, a
    physics step that stays finite; a link that does not move never warns."""
    edits, joints = USABLE.get(name, ({"add": ""}, None))
    path = variant_yaml(tmp_path, name, edits, joints)
    if name not in USABLE:  # link3 (it moves): TIAGo's antenna inertia
        urdf = Path(yaml.safe_load(path.read_text())["urdf"])
        root = ET.fromstring(urdf.read_text())
        link3 = next(link for link in root.findall("link") if link.get("name") == "link3")
        link3.remove(link3.find("inertial"))
        link3.append(ET.fromstring(BAD_INERTIA))
        urdf.write_text(ET.tostring(root, encoding="unicode"))
    d = load_description(path)
    parameters = robot_parameters(d)
    controller = load_robot(CONTROLLER | parameters["controller"])
    p = BRIDGE | parameters["sim_bridge"]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        world = make_world(p, world_config(p))
    inertia = [str(w.message) for w in caught if "URDF inertia" in str(w.message)]
    with world:
        assert world.joint_names == list(d.joints) == controller.joint_names
        q, _, _ = world.state()
        np.testing.assert_allclose(q, d.q0)
        np.testing.assert_allclose(world.camera_pose(), d.camera_pose(), atol=1e-12)
        for _ in range(10):
            world.step(controller.gravity(world.state()[0]), 0.01)
        assert np.all(np.isfinite(world.state()[0]))
    if name in USABLE:
        assert inertia == []
    else:
        assert len(inertia) == 1 and inertia[0].startswith("link link3: URDF inertia")


@pytest.mark.parametrize("name", REFUSED)
def test_simulate_and_demo_refuse_the_same_descriptions(tmp_path, name):
    """The bridge given what a refused description says (its URDF, joints, q0) refuses too,
    naming the parameter and the joint."""
    edits, joints, named = REFUSED[name]
    data = yaml.safe_load(
        variant_yaml(tmp_path, name, edits, joints, q0=[0.0] * len(joints)).read_text()
    )
    p = BRIDGE | {
        "urdf": data["urdf"],
        "camera_link": data["camera_link"],
        "joints": data["joints"] or [],
        "initial_positions": data["q0"],
    }
    with pytest.raises(ParameterError) as err:
        make_world(p, world_config(p))
    assert str(err.value).startswith("parameter 'joints'") and named in str(err.value)


def test_a_missing_or_broken_mesh_gives_one_warning_and_still_loads(tmp_path):
    d = load_description("ur5")
    (tmp_path / "broken.stl").write_text("not a mesh")
    xml = d.urdf_xml.replace("ur5/visual/forearm.dae", "ur5/visual/gone.dae").replace(
        "package://example-robot-data/robots/ur_description/meshes/ur5/collision/wrist1.stl",
        "broken.stl",
    )
    (tmp_path / "ur5.urdf").write_text(xml)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        world = description_world("ur5", urdf=str(tmp_path / "ur5.urdf"))
    with world:
        messages = [str(w.message) for w in caught if "mesh" in str(w.message)]
        assert len(messages) == 1
        assert "ur5/visual/gone.dae" in messages[0] and "broken.stl" in messages[0]
        assert world.joint_names == list(d.joints)
        world.step(np.zeros(6), 0.01)


def test_urdf_given_as_package_uri_and_bad_robots_refused():
    uri = "package://example-robot-data/robots/ur_description/urdf/ur5_robot.urdf"
    with description_world("ur5", urdf=uri) as world:
        assert world.base_frame == "world"
    with pytest.raises(ModelError, match="not found"):
        description_world("ur5", urdf="package://no_pkg/robot.urdf")
    with pytest.raises(ModelError, match="'elbow' is not a movable joint"):
        description_world("ur5", joints=("elbow",), q0=(0.0,))
    with pytest.raises(ValueError, match="q0 needs 6 joint angles"):
        description_world("ur5", q0=(0.0, 0.0))


def test_bayer_encoding_keeps_one_colour_per_pixel():
    """RGGB mosaic: R at even rows/columns, B at odd/odd, G elsewhere; cv2 demosaics it back."""
    import cv2

    with World() as world:
        image = world.render()
    data, step = encode(image, "bayer_rggb8")
    mosaic = np.frombuffer(data, dtype=np.uint8).reshape(image.shape[:2])
    assert step == image.shape[1] and len(data) == image.size // 3
    assert np.array_equal(mosaic[0::2, 0::2], image[0::2, 0::2, 0])
    assert np.array_equal(mosaic[0::2, 1::2], image[0::2, 1::2, 1])
    assert np.array_equal(mosaic[1::2, 0::2], image[1::2, 0::2, 1])
    assert np.array_equal(mosaic[1::2, 1::2], image[1::2, 1::2, 2])
    # OpenCV's name for ROS's rggb8 is BayerBG (it names the 2x2 block from its second row)
    back = cv2.cvtColor(mosaic, cv2.COLOR_BayerBG2RGB)
    # measured: 1.45 grey levels mean error (the other three Bayer orders: 17-21)
    assert np.abs(back.astype(int) - image.astype(int)).mean() < 3
    data, step = encode(image, "rgb8")
    assert data == image.tobytes() and step == 3 * image.shape[1]


def test_armature_emulation_reorders_joints_for_pinocchio():
    """Arm.step maps Bullet's joint order to the model's for its ABA and back; with
    an explicit (identity) mapping the step is the one without."""
    with World() as world:
        arm = world.arm
        q, dq, tau = (
            np.array([0.1, -0.2, 0.3]),
            np.array([0.5, -0.4, 0.2]),
            np.array([0.2, 0.1, -0.1]),
        )
        arm.reset(q)
        plain = arm.step(q, dq, tau)
        arm.reset(q)
        arm._to_model, arm._from_model = np.array([0, 1, 2]), np.array([0, 1, 2])
        mapped = arm.step(q, dq, tau)
    for a, b in zip(plain, mapped, strict=True):
        np.testing.assert_array_equal(a, b)
