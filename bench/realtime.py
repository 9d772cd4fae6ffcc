"""Does ``vtrack demo --realtime`` hold on a loaded machine? Repeated runs, and the realtime
part of the timing matrix.

    python bench/realtime.py [--runs 10] [--duration 15] [--modes sync,timer] [--load none|demo|cpu]
    python bench/realtime.py --matrix [--seeds 1] [--duration 10] [--load ...] [--config F]

Repeated runs: ``--runs`` demos in realtime (bridge paced to the wall clock at ≤ 1×, /clock)
per controller mode: ``sync`` (``sync_inputs: true``, a step on each joint state, the demo's
default) and ``timer`` (the demo's ``--timer``: ``sync_inputs: false``, the controller's own
100 Hz timer, as with a hardware driver). ``--matrix``: {realtime} × {sync, timer} × bridge
``actuation_delay`` {0, 5, 10, 20 ms} × camera ``image.latency_frames`` {0, 1, 2},
``--seeds`` runs a cell (the ``--seed`` of the demo; realtime runs are not deterministic
anyway). The lockstep part of the matrix is bench/timing.py's (ROS-free).

Background load (``--load``): ``none`` (whatever else runs; the load average is recorded),
``demo`` (a lockstep ``vtrack demo`` beside each run, restarted when it ends, in a domain of
its own) or ``cpu`` (one busy process per core). Per run, from the demo's summary.json: image
error RMS and max after settling (t ≥ duration / 2), diverged, control periods missed (the
controller's /vtrack/timing), the achieved real-time factor and the sim time the bridge
slipped. Success: the demo finished (no node failure), did not diverge, ≤ 2 px RMS.
Writes docs/data/realtime_runs.json or realtime_matrix.json (``+NAME`` per ``--config
NAME.yaml``); bench/templates/realtime.py makes the tables.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import yaml
from results import Run

ROOT = Path(__file__).resolve().parent.parent
MODES = ("sync", "timer")
DELAYS = (0.0, 0.005, 0.01, 0.02)  # s, bridge actuation_delay
LATENCIES = (0, 1, 2)  # frames, bridge image.latency_frames
SUCCESS_RMS_PX = 2.0
RUN_TIMEOUT = 300.0  # wall s for one demo


def environment() -> dict[str, str]:
    """The demos' environment: the package importable; no ROS_DOMAIN_ID, so that each demo
    takes a free domain of its own (the measured run and the load demo never share one)."""
    env = dict(os.environ)
    env.pop("ROS_DOMAIN_ID", None)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")])
    return env


def demo_command(mode: str, options: list[str]) -> list[str]:
    timer = ["--timer"] if mode == "timer" else []
    return [sys.executable, "-m", "vtrack_ros.cli", "demo", *timer, *options]


class Load:
    """The background load of ``--load``: started with the bench, stopped at its end."""

    def __init__(self, kind: str, workdir: Path) -> None:
        self.kind, self.workdir = kind, workdir
        self.procs: list[subprocess.Popen] = []
        self.demos = 0

    def _spawn(self, cmd: list[str], log: Path) -> subprocess.Popen:
        with open(log, "w") as out:
            return subprocess.Popen(
                cmd, cwd=ROOT, env=environment(), stdout=out, stderr=subprocess.STDOUT,
                start_new_session=True,
            )  # fmt: skip

    def start(self) -> None:
        if self.kind == "cpu":
            busy = [sys.executable, "-c", "while True: pass"]
            self.procs = [
                self._spawn(busy, self.workdir / "cpu.log") for _ in range(os.cpu_count())
            ]
        self.poll()

    def poll(self) -> None:
        """``demo``: (re)start the lockstep demo beside the measured run when it has ended."""
        if self.kind != "demo" or (self.procs and self.procs[0].poll() is None):
            return
        self.demos += 1
        out = self.workdir / f"load-demo-{self.demos}"
        cmd = [
            sys.executable,
            "-m",
            "vtrack_ros.cli",
            "demo",
            "--duration",
            "60",
            "--out",
            str(out),
        ]
        self.procs = [self._spawn(cmd, self.workdir / f"load-demo-{self.demos}.log")]

    def stop(self) -> None:
        for proc in self.procs:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGINT)
        for proc in self.procs:
            try:
                proc.wait(20)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(5)


def one_run(mode: str, options: list[str], out: Path, load: Load) -> dict[str, Any]:
    """One realtime demo; the figures of its summary.json (or why there are none)."""
    cmd = demo_command(mode, ["--realtime", "--out", str(out), *options])
    start, load_before = time.monotonic(), os.getloadavg()[0]
    with open(f"{out}.log", "w") as log:
        proc = subprocess.Popen(
            cmd, cwd=ROOT, env=environment(), stdout=log, stderr=subprocess.STDOUT,
            start_new_session=True,
        )  # fmt: skip
        while proc.poll() is None and time.monotonic() - start < RUN_TIMEOUT:
            load.poll()
            time.sleep(0.5)
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGINT)
            proc.wait(30)
    s = json.loads((out / "summary.json").read_text()) if (out / "summary.json").exists() else {}
    rms = s.get("image_error_rms_px")
    failure = s.get("failure") or (None if s else f"no summary (exit {proc.returncode})")
    ok = failure is None and s.get("diverged") is False and rms is not None
    return {
        "mode": mode,
        "status": proc.returncode,
        "rms": rms,
        "max": s.get("image_error_max_px"),
        "diverged": s.get("diverged"),
        "missed": s.get("control_periods_missed"),
        "rtf": s.get("real_time_factor"),
        "slipped": s.get("bridge_slipped_s"),
        "failure": failure,
        "ok": bool(ok and rms <= SUCCESS_RMS_PX),
        "wall_s": round(time.monotonic() - start, 1),
        "load1": round((load_before + os.getloadavg()[0]) / 2, 2),
    }


def bridge_config(path: Path, delay: float, latency: int) -> Path:
    """A ``--config`` file with the bridge's actuation delay and camera latency."""
    params = {"actuation_delay": delay, "image": {"latency_frames": latency}}
    path.write_text(yaml.safe_dump({"sim_bridge": {"ros__parameters": params}}))
    return path


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--runs", type=int, default=10, help="runs per mode (default 10)")
    p.add_argument("--duration", type=float, help="sim s per run (default 15; matrix 10)")
    p.add_argument("--modes", default="sync,timer", help="controller modes (default sync,timer)")
    p.add_argument("--load", choices=("none", "demo", "cpu"), default="none")
    p.add_argument("--matrix", action="store_true", help="the delay x latency matrix instead")
    p.add_argument("--seeds", type=int, default=1, help="matrix: runs per cell (default 1)")
    p.add_argument(
        "--config",
        action="append",
        default=[],
        help="a demo --config for every run (e.g. other controller gains; repeatable)",
    )
    p.add_argument("--keep", type=Path, help="keep the runs' directories here (default: deleted)")
    args = p.parse_args(argv)
    modes = [m for m in args.modes.split(",") if m]
    if set(modes) - set(MODES):
        p.error(f"--modes: one of {MODES}")
    duration = args.duration or (10.0 if args.matrix else 15.0)

    # one data file per kind of measurement and set of --config files
    name = "realtime_" + ("matrix" if args.matrix else "runs")
    name += "".join(f"+{Path(c).stem}" for c in args.config)
    run_ = Run(name, template="realtime")
    tmp = None if args.keep else tempfile.TemporaryDirectory(prefix="vtrack-realtime-")
    workdir = args.keep or Path(tmp.name)
    workdir.mkdir(parents=True, exist_ok=True)
    load = Load(args.load, workdir)
    base = ["--duration", f"{duration:g}", *(a for c in args.config for a in ("--config", c))]
    rows: list[dict[str, Any]] = []
    load.start()
    try:
        if args.matrix:
            for delay in DELAYS:
                for latency in LATENCIES:
                    config = bridge_config(workdir / f"d{delay}_l{latency}.yaml", delay, latency)
                    for mode in modes:
                        for seed in range(args.seeds):
                            tag = f"{mode}-d{1e3 * delay:g}-l{latency}-s{seed}"
                            options = [*base, "--config", str(config), "--seed", str(seed)]
                            r = one_run(mode, options, workdir / tag, load)
                            rows.append({**r, "delay": delay, "latency": latency, "seed": seed})
                            print(tag, {k: r[k] for k in ("ok", "rms", "missed", "rtf")})
        else:
            for i in range(args.runs):
                for mode in modes:  # interleaved: both modes see the same spells of load
                    r = one_run(mode, base, workdir / f"{mode}-{i}", load)
                    rows.append({**r, "run": i})
                    print(mode, i, {k: r[k] for k in ("ok", "rms", "missed", "rtf", "failure")})
    finally:
        load.stop()
        if tmp is not None:
            tmp.cleanup()

    rows.sort(key=lambda r: MODES.index(r["mode"]))
    run_.write({
        "matrix": args.matrix, "duration_s": duration, "settle_s": duration / 2,
        "seeds": args.seeds, "load": args.load, "load_demos": load.demos,
        "cores": os.cpu_count(), "success_rms_px": SUCCESS_RMS_PX, "modes": list(MODES),
        # what a --config set, since its file may not be kept
        "configs": {Path(c).name: yaml.safe_load(Path(c).read_text()) for c in args.config},
        "rows": rows,
    })  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
