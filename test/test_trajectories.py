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
