"""Soak: the whole system in lockstep with image noise for M sim minutes.

    .venv/bin/python bench/soak.py [--minutes 10] [--noise 2.0] [--out DIR]

Recorder, vision, controller and bridge as processes (test/system.py, as ``vtrack demo``
starts them), a random smooth target (0.5 Hz band, 4 cm) and Gaussian image noise. Every
``--sample`` wall seconds the resident memory (VmRSS) of every node process is read from
/proc. At the end the bag is checked and a table printed:

- image error |Δy| after the first 2 s: RMS, max (bounded: below ``MAX_ERROR_PX``);
- φ̂: the largest |φ̂ − φ̂(0)| / scale, which the projection keeps ≤ ``phi_bound``, and
  non-finite values (none);
- memory: per node, RSS at the first sample after 20 % of the run and at the end; growth
  must stay below ``MEMORY_BOUND_MB`` + ``MEMORY_PER_MIN_MB`` per sim minute;
- lockstep: every period 0 .. end has its joint state and its command, the controller's
  period series shows no skipped period.

``test/test_soak.py`` runs one sim minute of it. Exit status 1 when a check fails.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT), str(ROOT / "test")]

from conftest import Processes  # noqa: E402
from system import PERIOD, ROBOT, System  # noqa: E402

from vtrack_ros import topics  # noqa: E402
from vtrack_ros.analysis.bag import Recording  # noqa: E402
from vtrack_ros.analysis.metrics import error_norm, periods_missed  # noqa: E402
from vtrack_ros.core.adaptation import parameter_scales  # noqa: E402
from vtrack_ros.paths import config_path  # noqa: E402

MAX_ERROR_PX = 20.0  # |Δy| bound after the first 2 s (noise 2 grey levels: about 1 px RMS)
MEMORY_BOUND_MB = 8.0  # RSS growth allowed per node ...
MEMORY_PER_MIN_MB = 1.0  # ... plus this per sim minute
NODES = ("sim_bridge", "vision", "controller", "recorder")


def rss_mb(pid: int) -> float:
    """Resident memory of a process [MB] (NaN once it is gone)."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return float("nan")


@dataclass
class Soak:
    """What a soak run measured."""

    minutes: float
    wall_s: float = 0.0
    periods: int = 0
    counts: dict[str, int] = field(default_factory=dict)
    missed: int = 0
    error_rms_px: float = float("nan")
    error_max_px: float = float("nan")
    phi_ratio: float = float("nan")  # max |φ̂ − φ̂(0)| / scale
    phi_bound: float = float("nan")
    phi_finite: bool = False
    memory: dict[str, tuple[float, float]] = field(default_factory=dict)  # node: start, end MB
    failures: list[str] = field(default_factory=list)

    @property
    def memory_bound_mb(self) -> float:
        return MEMORY_BOUND_MB + MEMORY_PER_MIN_MB * self.minutes

    def table(self) -> str:
        rows = [
            ("sim time", f"{60 * self.minutes:g} s in {self.wall_s:.0f} s wall"),
            ("periods in the bag", f"{self.counts.get(topics.JOINT_STATES, 0)} joint states, "
             f"{self.counts.get(topics.EFFORT_COMMAND, 0)} commands of {self.periods}"),
            ("skipped periods", str(self.missed)),
            ("|dy| after 2 s", f"RMS {self.error_rms_px:.2f} px, max {self.error_max_px:.2f} px"
             f" (bound {MAX_ERROR_PX:g})"),
            ("phi_hat", f"max |phi - phi0|/scale {self.phi_ratio:.3f} (bound {self.phi_bound:g}),"
             f" finite {self.phi_finite}"),
        ]  # fmt: skip
        for name, (start, end) in self.memory.items():
            rows.append((f"RSS {name}", f"{start:.1f} -> {end:.1f} MB ({end - start:+.1f}; "
                                        f"bound +{self.memory_bound_mb:.0f})"))  # fmt: skip
        width = max(len(k) for k, _ in rows)
        lines = [f"{k:<{width}}  {v}" for k, v in rows]
        lines.append("OK" if not self.failures else "FAILED: " + "; ".join(self.failures))
        return "\n".join(lines)


def run_soak(processes: Processes, workdir: Path, minutes: float, noise: float = 2.0,
             sample: float = 2.0) -> Soak:  # fmt: skip
    """Run the soak with ``processes`` (the test fixture or one of this script's own)."""
    result = Soak(minutes)
    duration = round(60 * minutes, 2)
    system = System(processes, workdir)
    memory: list[tuple[float, dict[str, float]]] = []  # (sim time, node -> MB)
    start = time.monotonic()
    try:
        system.start(
            duration,
            sim_bridge={"trajectory.kind": "random", "trajectory.frequency": 0.5,
                        "image.noise_sigma": noise, "image.seed": 1, "trajectory.seed": 1},
        )  # fmt: skip
        bridge = system.procs["sim_bridge"]
        while bridge.poll() is None:
            system.spin_for(sample)
            memory.append((system.sim_time, {n: rss_mb(system.procs[n].pid) for n in NODES}))
        result.wall_s = time.monotonic() - start
        rec = system.finish()
    finally:
        system.close()
    check(result, rec, memory, duration)
    return result


def check(result: Soak, rec: Recording, memory: list, duration: float) -> None:
    """Fill ``result`` from the bag and the memory samples; list what exceeds its bound."""
    result.periods = round(duration / PERIOD) + 1
    result.counts = dict(rec.counts)
    fail = result.failures.append
    for topic in (topics.JOINT_STATES, topics.EFFORT_COMMAND):
        if rec.counts.get(topic) != result.periods:
            fail(f"{topic}: {rec.counts.get(topic)} of {result.periods} periods")
    result.missed = periods_missed(rec.get("timing").v[:, 1], PERIOD)
    if result.missed:
        fail(f"{result.missed} skipped periods")
    err = rec.get("image_error")
    e = error_norm(err.v[err.t >= 2.0])
    result.error_rms_px = float(np.sqrt(np.mean(e**2)))
    result.error_max_px = float(e.max())
    if not result.error_max_px < MAX_ERROR_PX:
        fail(f"|dy| up to {result.error_max_px:.1f} px")
    phi = rec.get("phi_hat").v
    result.phi_finite = bool(np.all(np.isfinite(phi)))
    gains = yaml.safe_load(config_path("controller.yaml").read_text())
    result.phi_bound = float(gains["controller"]["ros__parameters"]["phi_bound"])
    scales = parameter_scales(ROBOT.phi_names, ROBOT.phi)
    result.phi_ratio = float(np.max(np.abs(phi - ROBOT.phi) / scales))
    if not (result.phi_finite and result.phi_ratio <= result.phi_bound + 1e-9):
        fail(f"phi_hat beyond its bound ({result.phi_ratio:.3f})")
    later = [m for t, m in memory if t >= 0.2 * duration] or [m for _, m in memory]
    if len(later) >= 2:
        for name in NODES:
            values = [m[name] for m in later if np.isfinite(m[name])]
            if values:
                result.memory[name] = (values[0], values[-1])
                if values[-1] - values[0] > result.memory_bound_mb:
                    fail(f"{name} RSS grew {values[-1] - values[0]:.1f} MB")
    else:
        fail("too few memory samples")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--minutes", type=float, default=10.0, help="sim minutes")
    parser.add_argument("--noise", type=float, default=2.0, help="image noise [grey levels]")
    parser.add_argument("--sample", type=float, default=2.0, help="wall s between RSS samples")
    parser.add_argument("--out", type=Path, help="keep the bag and logs here")
    args = parser.parse_args(argv)
    env = dict(os.environ)
    env.update(
        ROS_DOMAIN_ID=str(200 + os.getpid() % 30),
        ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
        PYTHONUNBUFFERED="1",
        PYTHONPATH=os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")]),
    )
    with tempfile.TemporaryDirectory() as tmp:
        workdir = args.out or Path(tmp)
        workdir.mkdir(parents=True, exist_ok=True)
        processes = Processes(env, workdir)
        try:
            result = run_soak(processes, workdir, args.minutes, args.noise, args.sample)
        finally:
            processes.close()
    print(result.table())
    return 1 if result.failures else 0


if __name__ == "__main__":
    sys.exit(main())
