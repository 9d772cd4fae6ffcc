"""After a violent target loss the hold keeps the arm up without ``hold_stiffness``.

An adaptation that drives φ̂ to its bound makes the hold's gravity compensation, with a
non-physical φ̂, let the arm sag; ``hold_stiffness`` would only cover the symptom. The hold
takes gravity from masses kept physical and the adaptation stops while the torque
saturates. Run as the fault tests do: the four nodes in lockstep, asserted on the bag.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest
import yaml
from system import ROBOT, System, offsets_csv

from vtrack_ros.paths import config_path

pytestmark = [pytest.mark.ros, pytest.mark.slow]
SAG = 2e-3  # rad: measured 0.9 mrad (joints 2, 3 after the loss; joint 1 once at rest)
HOLD_DAMPING = yaml.safe_load(config_path("controller.yaml").read_text())["controller"][
    "ros__parameters"
]["hold_damping"]  # N m s/rad


@pytest.fixture
def system(processes, tmp_path) -> Iterator[System]:
    run = System(processes, tmp_path)
    yield run
    run.close()


@pytest.mark.timeout(120)
def test_violent_target_loss_holds_the_arm_without_stiffness(system, tmp_path):
    """4 m/s sideways (about 20000 px/s) leaves the image within 0.05 s and stays away 2 s;
    hold with ``hold_stiffness: 0`` (gravity compensation and damping only)."""
    rows = [(0.0, 0, 0, 0), (1.5, 0, 0, 0), (1.7, 0, 0.8, 0), (3.7, 0, 0.8, 0)]
    system.start(
        4.0,
        sim_bridge={"trajectory.kind": "csv",
                    "trajectory.csv": str(offsets_csv(tmp_path / "outrun.csv", rows)),
                    "trajectory.relative": True},
        controller={"sync_wait": 0.02, "hold_stiffness": 0.0},
    )  # fmt: skip
    rec = system.finish()

    holds = [
        d.t
        for d in rec.diagnostics
        if d.name == "vtrack/controller"
        and d.values.get("event", "").startswith("tracking -> hold")
    ]
    assert holds, "the controller never held"
    q, qd = rec.get("joint_position"), rec.get("joint_velocity")
    start = min(holds)
    during, qd_during = q.v[q.t >= start], qd.v[qd.t >= start]
    assert len(during) > 150  # ~2 s of hold in the bag
    # the yaw joint (1, no gravity) coasts on the speed it had when the hold began, braked by
    # the hold's damping alone: H₁₁ q̈₁ = −d q̇₁ (as much as gravity is compensated) runs
    # H₁₁ |q̇₁(0)| / d before it stops. Measured: q̇₁(0) 0.449 rad/s, coast 0.043 rad against
    # 0.0498 rad of that estimate. Gravity does not pull the arm: joints 2 and 3 moved 0.9 mrad.
    coast = np.abs(during - during[0]).max(axis=0)
    damped = ROBOT.mass_matrix(during[0])[0, 0] * abs(qd_during[0, 0]) / HOLD_DAMPING
    rest = int(np.argmax(np.abs(qd_during).max(axis=1) < 0.01))  # first sample at rest
    assert rest > 0 or np.abs(qd_during[0]).max() < 0.01, "the arm never came to rest"
    sag = np.abs(during[rest:] - during[rest]).max(axis=0)
    print(
        f"hold from {start:.2f} s, q̇ then {qd_during[0].round(3)} rad/s, coast "
        f"{coast.round(4)} rad (damped coast {damped:.4f} rad), at rest after {rest * 0.01:.2f} "
        f"s, then moved {sag.round(4)} rad"
    )
    assert np.all(coast[1:] < SAG), coast  # the joints that carry the arm's weight
    assert np.all(sag < SAG), sag  # once stopped, no joint sags
    assert coast[0] < 1.5 * damped, (coast, damped, qd_during[0])  # no push beyond the brake
