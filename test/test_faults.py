"""Faults injected into the running system (recorder, vision, controller, lockstep bridge as
processes); every assertion is on the recorded bag.

Covered elsewhere, not repeated here: the controller's hold on a feature outside the image,
the fault state and its retry, and timer-mode hold on stale inputs with exact torques
(test_controller_node.py); the bridge's pause keeping /clock (test_sim_bridge_node.py); the
recorder's bag after SIGINT / SIGTERM / SIGKILL (test_recorder.py) and Ctrl-C of the demo
(test_demo.py).
"""

from __future__ import annotations

import signal
import time
from collections.abc import Iterator

import numpy as np
import pytest
import yaml
from system import PERIOD, ROBOT, System, hold_torque, offsets_csv

from vtrack_ros import topics
from vtrack_ros.analysis.bag import Recording
from vtrack_ros.analysis.metrics import error_norm
from vtrack_ros.paths import config_path

pytestmark = [pytest.mark.ros, pytest.mark.slow]
CONTROLLER = yaml.safe_load(config_path("controller.yaml").read_text())["controller"][
    "ros__parameters"
]
FEATURE_TIMEOUT = CONTROLLER["feature_timeout"]  # s
JOINT_STATE_TIMEOUT = CONTROLLER["joint_state_timeout"]  # s
HOLD_DAMPING = CONTROLLER["hold_damping"]  # N m s/rad
HOLD_STIFFNESS = CONTROLLER["hold_stiffness"]  # N m/rad
# s, config/sim.yaml: the bridge's stop (command_timeout_action) once commands stop
COMMAND_TIMEOUT = yaml.safe_load(config_path("sim.yaml").read_text())["sim_bridge"][
    "ros__parameters"
]["command_timeout"]
CONVERGED_PX = 2.0  # |Δy| below which the arm is back on the target
STIFFNESS = 10.0  # N m/rad, hold_stiffness where a test sets it
OUT = 0.5  # m sideways: far outside the image (about 2400 px)


@pytest.fixture
def system(processes, tmp_path) -> Iterator[System]:
    run = System(processes, tmp_path)
    yield run
    run.close()


def events(rec: Recording) -> list[tuple[float, str]]:
    """(time since t0, "a -> b: reason") of the controller's events, in order: from the
    reports that repeat the last one, so an event message lost to discovery still counts."""
    seen = {
        (round(float(d.values["last_event_stamp"]) - rec.t0, 9), d.values["last_event"])
        for d in rec.diagnostics
        if d.name == "vtrack/controller" and "last_event" in d.values
    }
    return sorted(seen)


def sim(rec: Recording, name: str) -> tuple[np.ndarray, np.ndarray]:
    """Series ``name`` on the sim clock [s] (not relative to the first image error)."""
    s = rec.get(name)
    return rec.t0 + s.t, s.v


def check_efforts(rec: Recording) -> np.ndarray:
    """Every recorded command finite and within the URDF limit; returns |τ| peak per joint."""
    _, tau = sim(rec, "effort_command")
    assert np.all(np.isfinite(tau))
    peak = np.max(np.abs(tau), axis=0)
    assert np.all(peak <= ROBOT.effort_limit + 1e-12), (peak, ROBOT.effort_limit)
    return peak


def check_hold_torques(
    rec: Recording, start: float, end: float, stiffness: float = HOLD_STIFFNESS
) -> int:
    """Commands stamped in [start, end) are the hold torque of the recorded q, q̇ and the
    frozen φ̂ (φ̂ has no stamp: its log time lines up with the periods to a few ms)."""
    t_cmd, tau = sim(rec, "effort_command")
    t_q, q = sim(rec, "joint_position")
    _, qd = sim(rec, "joint_velocity")
    t_phi, phi = sim(rec, "phi_hat")
    margin = min(0.05, (end - start) / 4)
    frozen = phi[(t_phi > start + margin) & (t_phi < end - margin)]
    assert len(frozen) and np.all(frozen == frozen[0])  # adaptation frozen
    rows = np.flatnonzero((t_cmd >= start - 1e-9) & (t_cmd < end - 1e-9))
    assert len(rows) > 0
    iq = np.searchsorted(t_q, t_cmd[rows] - 1e-9)
    assert np.allclose(t_q[iq], t_cmd[rows], atol=1e-9)  # the joint state of that period
    expected = hold_torque(q[iq], qd[iq], frozen[0], HOLD_DAMPING, stiffness, q[iq[0]])
    np.testing.assert_allclose(tau[rows], expected, atol=1e-9)
    return len(rows)


def reconverged(rec: Recording, after: float, before: float = np.inf) -> float:
    """Sim s after ``after`` until |Δy| stays below CONVERGED_PX up to ``before``."""
    t, dy = sim(rec, "image_error")
    later = (t >= after) & (t < before)
    e, t = error_norm(dy[later]), t[later]
    above = np.flatnonzero(~(e < CONVERGED_PX))
    assert len(e) and (not len(above) or above[-1] < len(e) - 1), "not converged at the end"
    return float(t[above[-1] + 1] - after) if len(above) else 0.0


@pytest.mark.timeout(150)
def test_occlusions_hold_within_a_period_and_reconverge(system, tmp_path):
    """The target vanishes for 0.5 s, then for 5 s, and comes back 2 cm (about 100 px) away."""
    a, b = (1.5, 2.0), (3.5, 8.5)
    rows = [(0.0, 0, 0, 0), (a[0], 0, 0, 0), (a[0] + 1e-3, 0, OUT, 0), (a[1] - 1e-3, 0, OUT, 0)]
    rows += [(a[1], 0, 0.02, 0), (b[0], 0, 0.02, 0), (b[0] + 1e-3, 0, OUT, 0)]
    rows += [(b[1] - 1e-3, 0, OUT, 0), (b[1], 0, -0.02, 0.01)]
    csv = offsets_csv(tmp_path / "occlusions.csv", rows)
    system.start(
        10.0,
        sim_bridge={"trajectory.kind": "csv", "trajectory.csv": str(csv),
                    "trajectory.relative": True},
        controller={"sync_wait": 0.02},
    )  # fmt: skip
    rec = system.finish()

    assert rec.counts[topics.JOINT_STATES] == rec.counts[topics.EFFORT_COMMAND] == 1001  # all
    peak = check_efforts(rec)
    found = events(rec)
    holds = [(t, e) for t, e in found if e.startswith("tracking -> hold")]
    resumes = [(t, e) for t, e in found if e.startswith("hold -> tracking")]
    assert len(holds) == 2 and len(resumes) == 2, found
    t_feat, _ = sim(rec, "feature")
    report = []
    for (start, end), (t_hold, why), (t_back, _) in zip((a, b), holds, resumes, strict=True):
        t_hold, t_back = rec.t0 + t_hold, rec.t0 + t_back
        last_seen = t_feat[t_feat < start + 1e-6].max()
        assert "target lost" in why
        late = t_hold - (last_seen + FEATURE_TIMEOUT)  # hold within one period of the timeout
        assert -1e-9 < late <= PERIOD + 1e-9, (t_hold, last_seen)
        assert end - 1e-9 <= t_back <= end + 0.05  # tracking as soon as the target is back
        n = check_hold_torques(rec, t_hold, t_back)
        back = reconverged(rec, end, before=b[0] if end == a[1] else np.inf)
        assert back < 2.0
        report.append((end - start, t_hold - last_seen, n, back))
    print("occlusion s, hold after last feature s, hold periods, re-convergence s:", report)
    print("torque peak per joint N m:", peak.round(4).tolist())


@pytest.mark.timeout(120)
def test_target_outrunning_the_arm_holds_and_resumes_when_it_is_back(system, tmp_path):
    """4 m/s to the right (about 20000 px/s; the arm follows 0.5 m/s) leaves the image within
    0.05 s; the target comes back at 0.4 m/s. With ``hold_stiffness`` the arm stops where it
    lost the target (without it, it coasts 0.76 rad and then sags: see the report)."""
    rows = [(0.0, 0, 0, 0), (1.5, 0, 0, 0), (1.7, 0, 0.8, 0), (2.5, 0, 0.8, 0), (4.5, 0, 0, 0)]
    csv = offsets_csv(tmp_path / "outrun.csv", rows)
    system.start(
        6.0,
        sim_bridge={"trajectory.kind": "csv", "trajectory.csv": str(csv),
                    "trajectory.relative": True},
        controller={"sync_wait": 0.02, "hold_stiffness": STIFFNESS},
    )  # fmt: skip
    rec = system.finish()

    peak = check_efforts(rec)
    found = events(rec)
    holds = [rec.t0 + t for t, e in found if e.startswith("tracking -> hold")]
    resumes = [rec.t0 + t for t, e in found if e.startswith("hold -> tracking")]
    assert len(holds) == 1 and len(resumes) == 1, found
    why = next(e for _, e in found if e.startswith("tracking -> hold"))
    t_feat, _ = sim(rec, "feature")
    gone = t_feat[t_feat < holds[0] + 1e-9].max()  # the last frame that showed the target
    assert 1.5 < gone < 1.6
    if "outside the image" in why:  # a blob cut by the image border: at once
        assert -1e-9 < holds[0] - gone <= PERIOD + 1e-9
    else:
        assert "target lost" in why
        assert -1e-9 < holds[0] - (gone + FEATURE_TIMEOUT) <= PERIOD + 1e-9
    back = t_feat[t_feat > holds[0]].min()
    assert 2.5 < back < 4.5 and resumes[0] - back <= 0.05  # the first frames may be cut
    n = check_hold_torques(rec, holds[0], resumes[0], STIFFNESS)
    t_q, q = sim(rec, "joint_position")
    during = q[(t_q >= holds[0]) & (t_q < resumes[0])]
    drift = np.abs(during - during[0]).max(axis=0)
    # the arm stops where it lost the target: the yaw joint runs on a little (its speed at the
    # loss against STIFFNESS and the damping), the others stay. Measured [0.0157 <1e-5 <1e-5] rad.
    assert np.all(drift < [0.03, 1e-4, 1e-4]), drift
    settle = reconverged(rec, 4.5)  # once the target stands still again
    assert settle < 1.0
    print(f"target gone {gone:.2f} s, hold {holds[0]:.2f} s ({why}), seen again {back:.2f} s, "
          f"{n} hold periods, max joint drift in hold {drift.round(5)} rad, settled "
          f"{settle:.2f} s after it stopped, peak {peak.round(4)}")  # fmt: skip


@pytest.mark.timeout(120)
def test_joint_states_paused_hold_at_the_last_position_and_recover(system, tmp_path):
    """The bridge withholds /joint_states for 0.2 s and 2 s (``paused``, set at run time)."""
    circle = {
        "trajectory.kind": "circle",
        "trajectory.frequency": 0.1,
        "trajectory.amplitude": 0.02,
    }
    system.start(6.0, sim_bridge=circle)  # slow: the arm coasts during the pause (q̇ unknown)
    pauses = []
    for start, length in ((1.5, 0.2), (3.0, 2.0)):
        system.until(start)
        system.set_paused(True)
        system.until(system.sim_time + length)
        system.set_paused(False)
        pauses.append(length)
    rec = system.finish()

    peak = check_efforts(rec)
    found = events(rec)
    holds = [(rec.t0 + t, e) for t, e in found if e.startswith("tracking -> hold")]
    resumes = [rec.t0 + t for t, e in found if e.startswith("hold -> tracking")]
    assert len(holds) == 2 and len(resumes) == 2, found
    t_q, q = sim(rec, "joint_position")
    t_cmd, tau = sim(rec, "effort_command")
    t_phi, phi = sim(rec, "phi_hat")
    gaps = np.flatnonzero(np.diff(t_q) > 1.5 * PERIOD)
    assert len(gaps) == 2, t_q[gaps]
    report = []
    for gap, (t_hold, why), t_back in zip(gaps, holds, resumes, strict=True):
        last, first = t_q[gap], t_q[gap + 1]  # the joint states around the pause
        assert "joint states stale" in why
        # paused, the bridge runs on the wall clock: the watchdog's hold comes on sim-time
        # ticks that may lag under load; it must come before the bridge's command_timeout
        assert last + JOINT_STATE_TIMEOUT - 1e-9 < t_hold < last + COMMAND_TIMEOUT
        assert first - 1e-9 <= t_back <= first + PERIOD + 1e-9  # tracking at the first one
        # the watchdog's commands: gravity compensation at the last position, no damping
        rows = np.flatnonzero((t_cmd > t_hold - 1e-9) & (t_cmd < first - 1e-9))
        margin = min(0.05, (first - t_hold) / 4)
        frozen = phi[(t_phi > t_hold + margin) & (t_phi < first - margin)]
        assert len(frozen) and np.all(frozen == frozen[0])
        expected = hold_torque(q[[gap]], np.zeros((1, 3)), frozen[0], HOLD_DAMPING)[0]
        np.testing.assert_allclose(tau[rows], np.tile(expected, (len(rows), 1)), atol=1e-9)
        # commands all through the pause, closer than the bridge's command_timeout (sim.yaml)
        spacing = np.diff(t_cmd[rows]).max()
        assert spacing < COMMAND_TIMEOUT - PERIOD and t_cmd[rows[-1]] > first - 0.05
        report.append((round(first - last, 2), round(t_hold - last, 2), len(rows), spacing,
                       reconverged(rec, first, before=first + 1.0)))  # fmt: skip
    print(
        "pause s, hold after last joint state s, hold commands, their largest spacing s, "
        "re-convergence s:",
        report,
    )
    print("torque peak per joint N m:", peak.round(4).tolist())


@pytest.mark.timeout(120)
def test_controller_killed_and_restarted_converges_again(system):
    system.start(7.0, sim_bridge={"trajectory.kind": "circle"})
    system.until(2.0)
    system.processes.stop(system.procs["controller"], signal.SIGKILL)
    killed = system.sim_time
    system.start_node("controller")
    rec = system.finish()

    peak = check_efforts(rec)
    found = events(rec)
    starts = [rec.t0 + t for t, e in found if e.startswith("waiting -> tracking")]
    assert len(starts) == 2, found
    t_cmd, _ = sim(rec, "effort_command")
    gap = np.flatnonzero(np.diff(t_cmd) > 1.5 * PERIOD)
    # the periods without a controller (bridge: its hold after lockstep_timeout): one
    # outage, after which every period has its command. Inside it the restarted controller
    # may answer a joint state the bridge had already given up on (commands 1.99, 2.02, 2.04:
    # the bridge ignores the late 2.02 and says so), never more than a few.
    assert len(gap) >= 1
    outage = (t_cmd[gap[0]], t_cmd[gap[-1] + 1])
    late = gap[-1] - gap[0]  # commands inside the outage
    # measured: 0 or 1 late commands; the outage lasts as long as the restart (0.05 and
    # 0.27 s of sim time in two CI runs), not bounded here
    assert late <= 3, t_cmd[gap[0] : gap[-1] + 2]
    missing = round((outage[1] - outage[0]) / PERIOD) - 1 - late
    t_err, dy = sim(rec, "image_error")
    first_error = float(np.linalg.norm(dy[t_err >= starts[1]][0]))
    settle = reconverged(rec, starts[1])
    assert settle < 2.0
    print(f"killed at {killed:.2f} s, {missing} periods without a command ({late} late), "
          f"tracking again at "
          f"{starts[1]:.2f} s with |dy| {first_error:.1f} px, converged {settle:.2f} s later, "
          f"peak {peak.round(4)}")  # fmt: skip


@pytest.mark.timeout(120)
def test_bridge_killed_the_controller_holds_reports_and_lives(system):
    """SIGKILL of the bridge: sim time stands still, so the controller's wall-clock stall
    check (stall_timeout, 1 s) moves it to hold, sends the hold torque and says why."""
    system.start(5.0, sim_bridge={"trajectory.kind": "circle"}, controller={"stall_timeout": 1.0})
    system.until(2.0)
    system.processes.stop(system.procs.pop("sim_bridge"), signal.SIGKILL)
    killed = time.monotonic()
    status = system.status
    system.spin_until(
        lambda: "wall time" in status.get("vtrack/controller", {}).get("reason", ""),
        10.0,
        "the controller to report the stall",
    )
    reported = time.monotonic() - killed
    # it goes on reporting (steady-clock diagnostics), alive, in hold. A joint state still
    # queued when the stall was declared can resume tracking for one more stall_timeout
    # (CI: "hold -> tracking: inputs fresh" 2 ms after the stall's hold, hold again 1 s later)
    system.spin_until(
        lambda: status["vtrack/controller"]["state"] == "hold", 3.0, "the controller in hold"
    )
    system.spin_for(1.0)
    assert system.procs["controller"].poll() is None
    assert status["vtrack/controller"]["state"] == "hold"
    rec = system.finish()

    peak = check_efforts(rec)
    found = events(rec)
    assert any(e.startswith("tracking -> hold: no joint state for") for _, e in found), found
    _, tau = sim(rec, "effort_command")
    t_q, q = sim(rec, "joint_position")
    _, phi = sim(rec, "phi_hat")
    expected = hold_torque(q[-1:], np.zeros((1, 3)), phi[-1], HOLD_DAMPING)[0]
    np.testing.assert_allclose(tau[-1], expected, atol=1e-9)  # the last command: hold
    assert "Traceback" not in system.log("controller")
    print(f"bridge killed at {t_q[-1]:.2f} s sim, controller in hold and reporting "
          f"{reported:.2f} s (wall) later, peak {peak.round(4)}")  # fmt: skip


OUTRUN = [(0.0, 0, 0, 0), (1.5, 0, 0, 0), (1.7, 0, 0.8, 0), (2.5, 0, 0.8, 0), (4.5, 0, 0, 0)]


@pytest.mark.timeout(180)
@pytest.mark.parametrize("comes_back", [True, False], ids=["returns", "gone"])
def test_demo_reports_a_lost_target_as_a_span_and_fails_only_if_it_stays_lost(
    processes, tmp_path, comes_back: bool
) -> None:
    """``vtrack demo`` on the outrun case (the target leaves the image at 1.5 s, back from
    2.5 s): the loss is one span in the summary with the controller's cause, the run tracks
    again and exits 0. The same target that never comes back: diverged, exit 1."""
    from test_demo import demo, finish

    from vtrack_ros.demo import EXIT_DIVERGED, EXIT_OK

    rows = OUTRUN if comes_back else OUTRUN[:3]
    csv = offsets_csv(tmp_path / "outrun.csv", rows)
    out = tmp_path / "run"
    args = ("--duration", "7", "--settle", "5", "--trajectory", str(csv), "--trajectory-relative")
    proc = demo(processes, out, *args)
    code = finish(processes, proc, 150)
    s = yaml.safe_load((out / "summary.json").read_text())
    print(f"exit {code}, lost {s['lost']}, RMS {s['image_error_rms_px']} px")
    lost = s["lost"]
    assert len(lost) == 1, lost
    assert 1.5 < lost[0]["start_s"] < 1.7, lost  # measured 1.51 s
    assert "outside the image" in lost[0]["cause"] or "target lost" in lost[0]["cause"], lost
    if comes_back:
        assert code == EXIT_OK, processes.log(proc)
        assert not s["diverged"]
        assert 2.5 < lost[0]["start_s"] + lost[0]["length_s"] < 4.5, lost  # measured 4.26 s
        assert s["image_error_rms_px"] < 0.5  # t ≥ 5 s; measured 0.041 px
    else:
        assert code == EXIT_DIVERGED, processes.log(proc)
        assert s["diverged"]
        assert lost[0]["start_s"] + lost[0]["length_s"] == pytest.approx(7.0, abs=0.02), lost
