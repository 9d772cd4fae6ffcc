"""Target motions shared by the simulator and the bridge."""

from __future__ import annotations

import numpy as np
import pytest

from vtrack_ros.core.trajectories import KINDS, TrajectorySpec, load_csv, make_trajectory
from vtrack_ros.paths import config_path


@pytest.mark.parametrize("kind", KINDS)
def test_every_kind_stays_near_its_center_and_is_continuous_or_steps(kind):
    traj = make_trajectory(TrajectorySpec(kind=kind, amplitude=0.04, seed=3))
    ts = np.linspace(0.0, 20.0, 2001)
    p = np.array([traj.position(t) for t in ts])
    assert np.all(np.linalg.norm(p - np.array(traj.spec.center), axis=1) <= 0.04 * 1.5 + 1e-12)
    jumps = np.linalg.norm(np.diff(p, axis=0), axis=1)
    assert (jumps.max() < 0.01) != (kind == "steps")


def test_circle_has_its_radius_and_frequency():
    traj = make_trajectory(TrajectorySpec(kind="circle", amplitude=0.04, frequency=0.3))
    c = np.array(traj.spec.center)
    for t in (0.0, 0.7, 2.1):
        assert np.linalg.norm(traj.position(t) - c) == pytest.approx(0.04)
    np.testing.assert_allclose(traj.position(1 / 0.3), traj.position(0.0), atol=1e-12)
    assert np.linalg.norm(traj.velocity(1.0)) == pytest.approx(2 * np.pi * 0.3 * 0.04, rel=1e-6)


def test_random_is_seeded():
    a = make_trajectory(TrajectorySpec(kind="random", seed=5))
    b = make_trajectory(TrajectorySpec(kind="random", seed=5))
    c = make_trajectory(TrajectorySpec(kind="random", seed=6))
    np.testing.assert_array_equal(a.position(3.3), b.position(3.3))
    assert not np.allclose(a.position(3.3), c.position(3.3))


def test_csv_absolute_and_relative(tmp_path):
    f = tmp_path / "m.csv"
    f.write_text("t,x,y,z\n0,0.5,0,0.1\n2,0.7,0.2,0.1\n")
    absolute = make_trajectory(TrajectorySpec(kind=str(f)))
    np.testing.assert_allclose(absolute.position(1.0), [0.6, 0.1, 0.1])
    np.testing.assert_allclose(absolute.position(9.0), [0.7, 0.2, 0.1])  # held at the end
    relative = make_trajectory(TrajectorySpec(kind=str(f), relative=True, center=(1.0, 0.0, 0.0)))
    np.testing.assert_allclose(relative.position(1.0), [1.6, 0.1, 0.1])


def test_shipped_csv_loads():
    data = load_csv(config_path("trajectories/wave.csv"))
    assert data.shape[1] == 4 and len(data) > 100


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("t,x,y,z\n0,1,2\n1,1,2,3\n", "expected 4 finite numbers"),
        ("0,1,2,3\n0,1,2,3\n", "times must increase"),
        ("0,1,2,3\n", "at least 2 samples"),
        ("0,1,2,3\n1,a,2,3\n", "line 2: expected t,x,y,z numbers"),
    ],
)
def test_bad_csv_is_refused_with_the_reason(tmp_path, text, message):
    f = tmp_path / "bad.csv"
    f.write_text(text)
    with pytest.raises(ValueError, match=message):
        make_trajectory(TrajectorySpec(kind=str(f)))


def test_unknown_kind_and_missing_file():
    with pytest.raises(ValueError, match="unknown trajectory 'spiral'"):
        make_trajectory(TrajectorySpec(kind="spiral"))
    with pytest.raises(ValueError, match="not found"):
        make_trajectory(TrajectorySpec(kind="/nonexistent/file.csv"))


def _elementary(axis: int, angle: float) -> np.ndarray:
    """The rotation (3, 3) by ``angle`` about base axis 0, 1 or 2, written out (the other two
    axes in cyclic order, so that y turns toward z about x, z toward x about y)."""
    c, s = np.cos(angle), np.sin(angle)
    i, j = (axis + 1) % 3, (axis + 2) % 3
    R = np.eye(3)
    R[i, i], R[i, j], R[j, i], R[j, j] = c, -s, s, c
    return R


def test_approach_moves_along_the_normal_and_rolls_about_it():
    """The approach kind: the circle in the plane, ± depth_amplitude along n = e1 × e2 at
    depth_frequency, a roll about n of ± roll_amplitude at the same rate, all 0 at t = 0."""
    spec = TrajectorySpec(kind="approach", amplitude=0.04, frequency=0.3)
    traj, circle = make_trajectory(spec), make_trajectory(TrajectorySpec(kind="circle"))
    n = np.cross(*(np.array(a) for a in spec.plane))
    ts = np.linspace(0.0, 5.0, 501)  # one period of 0.2 Hz
    along = np.array([(traj.position(t) - circle.position(t)) @ n for t in ts])
    np.testing.assert_allclose(along, 0.1 * np.sin(2 * np.pi * 0.2 * ts), atol=1e-15)
    for t in (0.0, 0.7, 1.25, 3.1):
        R = traj.rotation(t)
        angle = np.radians(15.0) * np.sin(2 * np.pi * 0.2 * t)
        np.testing.assert_allclose(R @ n, n, atol=1e-15)  # a turn about the normal
        np.testing.assert_allclose(R, _elementary(0, angle), atol=1e-15)  # n = x here
    np.testing.assert_array_equal(traj.rotation(0.0), np.eye(3))
    np.testing.assert_array_equal(circle.rotation(2.0), np.eye(3))  # translation only


def test_rpy_matrix_is_yaw_pitch_roll_about_the_base_axes():
    from vtrack_ros.core.trajectories import rpy_matrix

    r, p, y = 0.3, -0.7, 1.9
    expected = _elementary(2, y) @ _elementary(1, p) @ _elementary(0, r)
    np.testing.assert_allclose(rpy_matrix(r, p, y), expected, atol=1e-15)


def test_csv_with_and_without_orientation_columns(tmp_path):
    """t,x,y,z,roll,pitch,yaw: the angles interpolated and turned into R_z R_y R_x; without
    them the rotation is the identity; a file that gives them on some rows only is refused."""
    f = tmp_path / "pose.csv"
    f.write_text("t,x,y,z,roll,pitch,yaw\n0,0.5,0,0.1,0,0,0\n2,0.7,0.2,0.1,0.2,-0.4,0.6\n")
    traj = make_trajectory(TrajectorySpec(kind=str(f)))
    np.testing.assert_allclose(traj.position(1.0), [0.6, 0.1, 0.1])
    expected = _elementary(2, 0.3) @ _elementary(1, -0.2) @ _elementary(0, 0.1)
    np.testing.assert_allclose(traj.rotation(1.0), expected, atol=1e-15)
    np.testing.assert_allclose(traj.rotation(5.0), traj.rotation(2.0))  # held at the end
    plain = tmp_path / "plain.csv"
    plain.write_text("t,x,y,z\n0,0.5,0,0.1\n2,0.7,0.2,0.1\n")
    np.testing.assert_array_equal(make_trajectory(TrajectorySpec(kind=str(plain))).rotation(1.0),
                                  np.eye(3))  # fmt: skip
    mixed = tmp_path / "mixed.csv"
    mixed.write_text("0,0.5,0,0.1,0,0,0\n2,0.7,0.2,0.1\n")
    with pytest.raises(ValueError, match="line 2: 4 columns where the first row has 7"):
        make_trajectory(TrajectorySpec(kind=str(mixed)))


def test_unknown_kind_names_the_pose_kinds():
    with pytest.raises(ValueError, match="approach"):
        make_trajectory(TrajectorySpec(kind="spiral"))


def test_approach_refuses_a_plane_of_parallel_axes():
    with pytest.raises(ValueError, match="parallel"):
        make_trajectory(TrajectorySpec(kind="approach", plane=((0, 1, 0), (0, 2, 0))))
