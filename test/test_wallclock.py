"""``vtrack demo --wallclock``: the real arm's arrangement (every node on the wall clock, the
bridge as the arm's driver in time_mode wallclock, the controller on its own timer)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from vtrack_ros.demo import EXIT_OK, EXIT_USAGE, main, parser
from vtrack_ros.demo_params import node_parameters

NODES = ("sim_bridge", "vision", "controller", "recorder")


def test_wallclock_sets_the_real_arms_parameters(tmp_path: Path) -> None:
    args = parser().parse_args(["--wallclock", "--thread-priority", "20"])
    p = node_parameters(args, tmp_path / "bag")
    assert all(p[n]["use_sim_time"] is False for n in NODES)
    assert p["sim_bridge"]["time_mode"] == "wallclock"
    assert p["controller"]["sync_inputs"] is False  # its own timer
    assert p["controller"]["prediction_measured"] is True  # the delay it sees, as in realtime
    assert p["controller"]["thread_priority"] == p["vision"]["thread_priority"] == 20
    lockstep = node_parameters(parser().parse_args([]), tmp_path / "bag")
    assert all(lockstep[n]["use_sim_time"] is True for n in NODES)
    assert "thread_priority" not in lockstep["controller"]  # the config's


@pytest.mark.parametrize(
    "options",
    [
        ["--wallclock", "--realtime"],
        ["--thread-priority", "100"],
        ["--wallclock", "--real-time-factor", "0.5"],
    ],
    ids=["with-realtime", "priority-100", "rtf"],
)
def test_bad_wallclock_options_exit_2(tmp_path: Path, options: list[str], capsys) -> None:
    assert main([*options, "--out", str(tmp_path / "run")]) == EXIT_USAGE
    assert "vtrack demo: error:" in capsys.readouterr().err


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.timeout(150)
def test_wallclock_demo_tracks_on_the_wall_clock(processes, tmp_path: Path) -> None:
    from test_demo import demo, finish

    out = tmp_path / "run"
    proc = demo(processes, out, "--wallclock", "--duration", "6", "--settle", "3")
    assert finish(processes, proc, 120) == EXIT_OK, processes.log(proc)
    s = json.loads((out / "summary.json").read_text())
    print({k: s[k] for k in ("image_error_rms_px", "control_periods_missed", "lost")})
    assert s["time_mode"] == "wallclock" and s["controller_trigger"] == "timer"
    assert not s["diverged"] and s["lost"] == []
    # t ≥ 3 s of 6; measured 0.52 px (0.48 over t ≥ 5 s of 8), load average 8.5-12 on 2 cores
    assert s["image_error_rms_px"] < 1.0
    params = yaml.safe_load((out / "params.yaml").read_text())
    assert all(params[n]["ros__parameters"]["use_sim_time"] is False for n in NODES)
    log = (out / "logs" / "sim_bridge.log").read_text()
    assert "wallclock bridge" in log and "physics starts" in log
