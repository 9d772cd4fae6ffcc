"""Stalls of a whole process: the controller or the bridge descheduled for 0.3 s (SIGSTOP,
0.3 s wall, SIGCONT of its process group) while the arm tracks the circle, at a real-time
factor of 1 (0.3 s of sim time stalled).

Time mode: the bridge in ``realtime`` (sim time paced to the wall clock, /clock), the controller
on its own timer (``sync_inputs: false``, as with a hardware driver). In lockstep a stalled
controller only pauses the simulation (the bridge waits for its command), so nothing would be
tested. A stalled controller in realtime leaves the arm on its last command, then on the
bridge's hold (``command_timeout``); on resume the controller steps over the true
elapsed time. A stalled bridge stops sim time for everyone (no /clock); on resume sim time
goes on where it stopped (it must not jump).

Asserted from the bag: tracking had converged before the stall (image error RMS over the
last second < 2 px; measured 0.22-0.35 px); in the first second after resume every command
|τ| ≤ (1 + ``TORQUE_MARGIN``) |τ_hold(q)|, the hold torque at the recorded q (gravity
compensation with the recorded φ̂; in lockstep tracking of this circle |τ|/|τ_hold| stays in
0.992–1.008; measured after a controller stall 1.033-1.215, the arm 5-18 px off the target on
resume as the circle's phase at the stall has it, after a bridge stall 1.009-1.012); the
image error back below 2 px within 0.35 s of resume (measured 0.06-0.27 s after a controller
stall, never above it after a bridge stall) and staying there.

The bridge can stall along with the controller: with Fast DDS's shared-memory transport a
process stopped while it holds the mutex of its own port blocks every writer that pushes to
it (the bridge's publish of camera_info waits in ``SharedMemManager::Port::try_push``). Sim
time then goes on less than half the stall and nothing of the controller's stall is tested,
so the controller test stalls the controller once more, printing so.
"""

from __future__ import annotations

import os
import signal
import time
from collections.abc import Iterator

import numpy as np
import pytest
from system import PERIOD, System, hold_torque

from vtrack_ros.analysis.bag import Recording
from vtrack_ros.analysis.metrics import error_norm
from vtrack_ros.demo_params import realtime_parameters

pytestmark = [pytest.mark.ros, pytest.mark.slow]
STALL = 0.3  # wall s
TRACKED = 2.0  # sim s of tracking before the stall (converged: the transient is over in 0.5 s)
DURATION = 12.0  # sim s; the realtime bridge holds the arm until the first command (1.2-2.3 s)
CONVERGED_PX = 2.0
BACK_WITHIN = 0.35  # sim s: the error under CONVERGED_PX again (measured 0.06-0.27 s)
AFTER = 1.0  # sim s after resume whose torques are checked
TORQUE_MARGIN = 0.3  # |τ| ≤ (1 + this) |τ_hold(q)| after resume (measured 0.033-0.215)
# what `vtrack demo --realtime --timer` sets (not its nice -10: these processes are the
# test harness's)
REALTIME_TIMER = realtime_parameters(timer=True)
REALTIME_TIMER["controller"]["sync_inputs"] = False


@pytest.fixture
def system(processes, tmp_path) -> Iterator[System]:
    run = System(processes, tmp_path)
    yield run
    run.close()


def stall(system: System, name: str) -> tuple[float, float]:
    """SIGSTOP ``name``'s process group once the controller has tracked TRACKED sim s (its
    start-up takes 1.2-2.3 s of sim time and more on a loaded machine: a stall at a fixed time
    once came before its first command), SIGCONT after STALL wall s; returns the sim time seen
    just before and just after (the watcher's /clock)."""
    system.spin_until(
        lambda: system.status.get("vtrack/controller", {}).get("state") == "tracking",
        60.0,
        "the controller to track",
    )
    system.until(system.sim_time + TRACKED)
    assert system.sim_time + 2 * AFTER < DURATION, "started too late to see the resume"
    pgid = os.getpgid(system.procs[name].pid)
    before = system.sim_time
    os.killpg(pgid, signal.SIGSTOP)
    try:
        time.sleep(STALL)
    finally:
        os.killpg(pgid, signal.SIGCONT)
    system.spin_for(0.05)
    return before, system.sim_time


def series(rec: Recording, name: str) -> tuple[np.ndarray, np.ndarray]:
    s = rec.get(name)
    return rec.t0 + s.t, s.v


def peak(x: np.ndarray) -> float:
    return float(np.max(x)) if len(x) else float("nan")


def check_after_resume(rec: Recording, resume: float, before: float) -> dict[str, float]:
    """The assertions of the module docstring; returns the measured figures."""
    t_cmd, tau = series(rec, "effort_command")
    t_q, q = series(rec, "joint_position")
    t_phi, phi = series(rec, "phi_hat")
    assert np.all(np.isfinite(tau))
    iq = np.minimum(np.searchsorted(t_q, t_cmd - 1e-9), len(t_q) - 1)
    # φ̂ has no stamp (log time mapped onto sim time): the newest one before each command
    ip = np.clip(np.searchsorted(t_phi, t_cmd) - 1, 0, len(t_phi) - 1)
    hold = np.array(
        [hold_torque(q[[i]], np.zeros((1, 3)), phi[j], 0.0)[0] for i, j in zip(iq, ip, strict=True)]
    )
    tracking = (t_cmd > before - 1.0) & (t_cmd < before)
    after = (t_cmd >= resume - 1e-9) & (t_cmd < resume + AFTER)
    assert after.any(), "no command after resume"
    ratio = np.linalg.norm(tau, axis=1) / np.linalg.norm(hold, axis=1)  # |τ| / |τ_hold(q)|
    t_e, dy = series(rec, "image_error")
    e = error_norm(dy)
    level = float(np.sqrt(np.mean(e[(t_e > before - 1.0) & (t_e < before)] ** 2)))
    t_l, e_l = t_e[t_e >= resume - 1e-9], e[t_e >= resume - 1e-9]
    above = np.flatnonzero(~(e_l < CONVERGED_PX))  # NaN counts as above
    settled = not len(above) or above[-1] < len(e_l) - 1
    back = 0.0 if not len(above) or not settled else float(t_l[above[-1] + 1] - resume)
    figures = {
        "torque_over_hold_before": peak(ratio[tracking]),
        "torque_over_hold_after": peak(ratio[after]),
        "error_before_rms_px": level,
        "error_peak_after_px": peak(e_l[t_l < resume + AFTER]),
        "tracking_steps_after": int(np.sum(t_l < resume + AFTER)),
        "back_within_s": back,
    }
    print(figures)
    assert level < CONVERGED_PX, ("not tracking before the stall", figures)
    assert ratio[after].max() <= 1.0 + TORQUE_MARGIN, figures
    assert settled, ("not converged at the end", figures)
    assert back <= BACK_WITHIN, figures
    return figures


@pytest.mark.timeout(150)
def test_a_stalled_controller_comes_back_without_a_torque_spike(system):
    system.start(DURATION, **REALTIME_TIMER)
    before, after = stall(system, "controller")
    if after - before < 0.5 * STALL:  # the bridge stalled along (module docstring): again
        print(f"sim time went on {after - before:.3f} s over the stall: the bridge stalled too")
        before, after = stall(system, "controller")
    rec = system.finish()

    t_cmd, _ = series(rec, "effort_command")
    gaps = np.flatnonzero(np.diff(t_cmd) > 10 * PERIOD)  # the stall in the commands' stamps
    print("command gaps [s]:", [(round(t_cmd[i], 3), round(t_cmd[i + 1] - t_cmd[i], 3))
                                for i in gaps])  # fmt: skip
    gaps = gaps[t_cmd[gaps] >= before - 0.1]  # the stall's (a stall the bridge shared has none)
    assert len(gaps) >= 1
    stalled = gaps[np.argmax(np.diff(t_cmd)[gaps])]
    resume = t_cmd[stalled + 1]
    check_after_resume(rec, resume, before)


@pytest.mark.timeout(150)
def test_a_stalled_bridge_neither_jumps_nor_kicks_the_arm(system):
    system.start(DURATION, **REALTIME_TIMER)
    before, after = stall(system, "sim_bridge")
    rec = system.finish()

    t_q, _ = series(rec, "joint_position")
    steps = np.diff(t_q)
    print(f"stall at sim {before:.3f} s, sim time after it {after:.3f} s, largest joint-state "
          f"spacing {steps.max():.3f} s")  # fmt: skip
    assert steps.max() < 1.5 * PERIOD  # sim time went on where it stopped: no jump
    check_after_resume(rec, before, before)
