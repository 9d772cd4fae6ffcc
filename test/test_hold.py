"""Issue 13: after a violent target loss the hold keeps the arm up without ``hold_stiffness``.

Commit 1d5d59e saw the arm sag 0.65 rad in hold after the adaptation had driven φ̂ to its
bound (gravity compensation with a non-physical φ̂); ``hold_stiffness`` covered the symptom.
The hold now takes gravity from masses kept physical and the adaptation stops while the torque
saturates. Run as the fault tests do: the four nodes in lockstep, asserted on the bag.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest
from system import System, offsets_csv

pytestmark = [pytest.mark.ros, pytest.mark.slow]
MAX_DRIFT = 0.05  # rad: issue 13's bound on the joints' motion in hold
SAG = 2e-3  # rad: measured 0.9 mrad (joints 2, 3 after the loss; joint 1 once at rest)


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
    # the yaw joint (1, no gravity) coasts on the speed it had when the target was lost (the
    # controller pursues the last seen motion until feature_timeout): measured 0.043 rad when
    # the hold began at the image border, 0.27 rad when it began on the timeout (q̇ 2.7 rad/s);
    # hold_damping sets it. Gravity does not pull the arm: joints 2 and 3 moved 0.9 mrad.
    coast = np.abs(during - during[0]).max(axis=0)
    rest = int(np.argmax(np.abs(qd_during).max(axis=1) < 0.01))  # first sample at rest
    assert rest > 0 or np.abs(qd_during[0]).max() < 0.01, "the arm never came to rest"
    sag = np.abs(during[rest:] - during[rest]).max(axis=0)
    print(
        f"hold from {start:.2f} s, q̇ then {qd_during[0].round(3)} rad/s, coast "
        f"{coast.round(4)} rad, at rest after {rest * 0.01:.2f} s, then moved {sag.round(4)} rad"
    )
    assert np.all(coast[1:] < SAG), coast  # the joints that carry the arm's weight
    assert np.all(sag < SAG), sag  # once stopped, no joint sags (issue 13: < MAX_DRIFT)
    assert coast[0] < MAX_DRIFT or np.abs(qd_during[0, 0]) > 1.0, (coast, qd_during[0])
