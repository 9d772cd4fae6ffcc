"""The floor of the lockstep chain: one control period of ROS 2 messaging with no work at all.

    python bench/chain_floor.py [--periods 1000] [--warmup 100] [--runs 3] [--domain 91]
                                [--composed] [--recorder] [--executor events|single_threaded]

The lockstep loop is a serial chain over topics, one 10 ms period of sim time at a time
(sim_bridge/node.py, vtrack_ros/nodes/): the bridge publishes period k (camera image 640x400
rgb8, 768 000 bytes, and its camera_info, /clock, joint states, the object's ground truth,
in sim_bridge's order), the vision node answers the image with a feature, the controller
answers the feature (and the joint state of the same stamp) with an effort command stamped k,
then its 7 state messages (and every 4th period the markers), and only then does the bridge
go on to period k + 1. This bench replays exactly that messaging with zero compute: nodes of
the same names, topics, message types and sizes, QoS (depth 10, reliable; the recorder's deep
queue), publish order, subscription kinds (the vision's raw image subscription, the polled
side-node subscriptions of vtrack_ros.nodes.runtime, the recorder's drain every 50 ms) and
``use_sim_time`` (every node's /clock subscription), the project's Fast DDS profile
(``use_default_dds_profile``) and ``gc.freeze`` after start-up, but no physics, rendering,
detection or control: the image is built once and only its stamp changes. Timers of the real
nodes (diagnostics, lockstep deadline, sync wait) are left out.

Configurations (by default all four, each ``--runs`` times, alternating):

- processes / events: bridge, vision and controller in three processes (this file with the
  hidden ``--role``), EventsExecutor (the project's default, ``make_executor``);
- processes / single_threaded: the same with rclpy's SingleThreadedExecutor;
- composed / events: the three nodes in one process, one executor (what putting the chain in
  one process would give);
- processes / events + recorder: a fourth process subscribed to every recorded topic (polled
  raw subscriptions drained every 50 ms, counted, never written): the recorder's reception load.

``--composed``, ``--recorder`` or ``--executor`` run just that one configuration. Every
executor spins with ``spin_once(timeout_sec=0.2)`` in a loop, as vtrack_ros.nodes.runtime
does. Processes run with ``ROS_DOMAIN_ID=--domain`` (91: outside the demo's 100-199) and
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``; the bridge starts once every publisher and every
subscription of every process is matched (60 s at most, else an error naming what is not).

Measured: the bridge's wall time per period (from the start of publishing period k to the
start of period k + 1, i.e. to the effort command k arriving) over ``--periods`` periods after
``--warmup``; median, p90, and the real-time-factor ceiling 10 ms / mean period (pooled over
the runs); the CPU time (utime + stime from ``/proc/PID/stat``, all threads) of each process
between the first and the last measured period, in ms per period (median over the runs), and
per run its minor page faults per period: a process whose allocator hands back and maps again
the pages of each 768 kB image buffer (glibc trimming the heap or mmap-ing large blocks) takes
hundreds of faults per period, costing CPU and wall time; which of the two a run gets can
change from run to run. The children inherit the environment (e.g. ``GLIBC_TUNABLES``, then
named in the data). Writes docs/data/chain_floor.json (bench/templates/chain_floor.py makes
the tables).
"""

from __future__ import annotations

import argparse
import ctypes
import json
import os
import select
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
from chain_nodes import DISCOVERY_TIMEOUT, PERIOD_NS, ROLES, child
from results import Run

PERIOD_MS = PERIOD_NS / 1e6
TICK = os.sysconf("SC_CLK_TCK")
PR_SET_PDEATHSIG = 1


# --- the orchestrator -----------------------------------------------------------------------


class ChainError(RuntimeError):
    """A run that did not complete (discovery, a stalled chain, a child that died)."""


@dataclass(frozen=True)
class Config:
    composed: bool
    executor: str
    recorder: bool

    @property
    def label(self) -> str:
        how = "composed (1 process)" if self.composed else "processes"
        return f"{how} / {self.executor}" + (" + recorder" if self.recorder else "")


ALL = (
    Config(False, "events", False),
    Config(False, "single_threaded", False),
    Config(True, "events", False),
    Config(False, "events", True),
)


def _die_with_parent() -> None:
    """In a child before exec: SIGTERM when the bench dies (no node left behind)."""
    ctypes.CDLL(None).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)


class Child:
    """One child process, its stdout read as JSON lines."""

    def __init__(self, role: str, cmd: list[str], env: dict[str, str]) -> None:
        self.role = role
        # closed by stop(), after the process has exited
        self.stderr: IO[bytes] = tempfile.TemporaryFile()  # noqa: SIM115
        self.proc = subprocess.Popen(
            cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=self.stderr, env=env,
            preexec_fn=_die_with_parent,
        )  # fmt: skip
        self.buf = b""

    def line(self) -> bytes | None:
        if b"\n" in self.buf:
            line, self.buf = self.buf.split(b"\n", 1)
            return line
        return None

    def tail(self, n: int = 15) -> str:
        self.stderr.seek(0)
        lines = self.stderr.read().decode(errors="replace").splitlines()[-n:]
        return "\n".join(f"    {line}" for line in lines)


def next_event(children: list[Child], deadline: float) -> tuple[Child, dict[str, Any]]:
    """The next JSON event any child prints; ChainError on a child's exit, error event or the
    deadline."""
    while True:
        for c in children:
            line = c.line()
            if line is None:
                continue
            try:
                event = json.loads(line)
            except ValueError:
                continue  # not ours
            if event.get("event") == "error":
                raise ChainError(f"{c.role}: {event['error']}")
            return c, event
        left = deadline - time.monotonic()
        if left <= 0:
            raise ChainError("timed out")
        ready, _, _ = select.select([c.proc.stdout for c in children], [], [], left)
        for c in children:
            if c.proc.stdout in ready:
                data = os.read(c.proc.stdout.fileno(), 65536)
                if not data:
                    c.proc.wait(timeout=5)
                    raise ChainError(f"{c.role} exited ({c.proc.returncode}):\n{c.tail()}")
                c.buf += data


def proc_stat(pid: int) -> tuple[float, int]:
    """utime + stime [s] and minor page faults of a process (all its threads)."""
    stat = Path(f"/proc/{pid}/stat").read_text()
    fields = stat[stat.rindex(")") + 2 :].split()
    return (int(fields[11]) + int(fields[12])) / TICK, int(fields[7])


def stop(children: list[Child]) -> None:
    for c in children:
        if c.proc.poll() is None:
            c.proc.terminate()
    for c in children:
        try:
            c.proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            c.proc.kill()
            c.proc.wait()
        c.stderr.close()


def run_once(cfg: Config, args: argparse.Namespace) -> dict[str, Any]:
    """One run of a configuration: per-period wall times [ms], CPU ms per period per process."""
    env = {**os.environ, "ROS_DOMAIN_ID": str(args.domain), "PYTHONUNBUFFERED": "1",
           "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}  # fmt: skip
    base = [sys.executable, str(Path(__file__).resolve()), "--executor", cfg.executor,
            "--periods", str(args.periods), "--warmup", str(args.warmup)]  # fmt: skip
    if cfg.recorder:
        base.append("--recorder")
    roles = [r for r in ROLES if r != "recorder" or cfg.recorder]
    spawn = ["composed"] if cfg.composed else roles
    children: list[Child] = []
    try:
        for role in spawn:
            children.append(Child(role, [*base, "--role", role], env))
        by_role = {c.role: c for c in children}
        bridge = by_role.get("bridge") or by_role["composed"]
        waiting = set(spawn)
        deadline = time.monotonic() + DISCOVERY_TIMEOUT + 15  # + start-up (imports)
        while waiting:
            try:
                c, event = next_event(children, deadline)
            except ChainError as exc:
                if str(exc) == "timed out":
                    raise ChainError(f"discovery: no ready from {sorted(waiting)}") from None
                raise
            if event["event"] == "ready":
                waiting.discard(c.role)
        bridge.proc.stdin.write(b"go\n")
        bridge.proc.stdin.flush()
        deadline = time.monotonic() + max(120.0, 0.1 * (args.warmup + args.periods))
        stat0: dict[str, tuple[float, int]] = {}
        stat1: dict[str, tuple[float, int]] = {}
        result: dict[str, Any] | None = None
        counts: dict[str, int] | None = None
        while result is None or (cfg.recorder and counts is None):
            try:
                c, event = next_event(children, deadline)
            except ChainError as exc:
                if result is not None and str(exc) == "timed out":
                    break  # the recorder's count is a check only
                raise
            kind = event["event"]
            if kind in ("measure", "end"):
                sample = {x.role: proc_stat(x.proc.pid) for x in children}
                (stat0 if kind == "measure" else stat1).update(sample)
                if kind == "end":
                    deadline = time.monotonic() + 15.0
            elif kind == "result":
                result = event
            elif kind == "recorded":
                counts = event["counts"]
        assert result is not None
        n = args.periods
        cpu = {r: 1e3 * (stat1[r][0] - stat0[r][0]) / n for r in stat1}
        faults = {r: (stat1[r][1] - stat0[r][1]) / n for r in stat1}
        return {"periods_ms": result["periods_ms"], "stale": result["stale"], "cpu": cpu,
                "faults": faults, "recorded": counts}  # fmt: skip
    finally:
        stop(children)


def summary(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """Pooled period statistics and median CPU per process over a configuration's runs."""
    pooled = [p for r in runs for p in r["periods_ms"]]
    mean = statistics.fmean(pooled)
    cpu_roles = {k for r in runs for k in r["cpu"]}
    return {
        "median": statistics.median(pooled),
        "p90": statistics.quantiles(pooled, n=10)[8],
        "mean": mean,
        "rtf": PERIOD_MS / mean,
        "rtf_runs": [PERIOD_MS / statistics.fmean(r["periods_ms"]) for r in runs],
        "cpu": {k: statistics.median(r["cpu"][k] for r in runs) for k in cpu_roles},
        "cpu_total": statistics.median(sum(r["cpu"].values()) for r in runs),
        "stale": sum(r["stale"] for r in runs),
        "recorded": [r["recorded"] for r in runs if r.get("recorded")],
    }


def run_stats(r: dict[str, Any]) -> dict[str, Any]:
    """One run's figures for the data file (its periods summarised, not listed)."""
    return {"median_ms": statistics.median(r["periods_ms"]),
            "mean_ms": statistics.fmean(r["periods_ms"]), "cpu": r["cpu"],
            "faults": r["faults"]}  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--periods", type=int, default=1000, help="measured periods per run")
    p.add_argument("--warmup", type=int, default=100, help="periods before measuring")
    p.add_argument("--runs", type=int, default=3, help="runs of each configuration")
    p.add_argument("--composed", action="store_true", help="only: all nodes in one process")
    p.add_argument("--recorder", action="store_true", help="only: with a recorder process")
    p.add_argument("--executor", choices=("events", "single_threaded"),
                   help="only this executor (default events)")  # fmt: skip
    p.add_argument("--domain", type=int, default=91, help="ROS_DOMAIN_ID of the nodes")
    p.add_argument("--role", choices=(*ROLES, "composed"), help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.role:
        args.executor = args.executor or "events"
        return child(args)
    if args.periods < 2 or args.warmup < 1 or args.runs < 1:
        p.error("--periods >= 2, --warmup >= 1, --runs >= 1")
    if args.composed or args.recorder or args.executor:
        configs: tuple[Config, ...] = (
            Config(args.composed, args.executor or "events", args.recorder),
        )
    else:
        configs = ALL
    run_ = Run("chain_floor")
    results: dict[Config, list[dict[str, Any]]] = {cfg: [] for cfg in configs}
    failed = False
    for i in range(args.runs):
        for cfg in configs:
            print(f"run {i + 1}/{args.runs}: {cfg.label}", file=sys.stderr, flush=True)
            t0 = time.monotonic()
            try:
                r = run_once(cfg, args)
            except KeyboardInterrupt:
                print("interrupted", file=sys.stderr)
                return 130
            except ChainError as exc:
                print(f"  failed: {exc}", file=sys.stderr, flush=True)
                failed = True
                continue
            rtf = PERIOD_MS / statistics.fmean(r["periods_ms"])
            took = time.monotonic() - t0
            median = statistics.median(r["periods_ms"])
            print(f"  median {median:.3f} ms, RTF ceiling {rtf:.1f}x ({took:.1f} s)",
                  file=sys.stderr, flush=True)  # fmt: skip
            results[cfg].append(r)
    configs_data = []
    for cfg, runs in results.items():
        stats = summary(runs) if runs else None
        if stats:
            stats["recorded"] = sorted({sum(c.values()) for c in stats["recorded"]})
            stats["recorded_topics"] = len(runs[0].get("recorded") or {})
        configs_data.append({"label": cfg.label, "composed": cfg.composed, "summary": stats,
                             "runs": [run_stats(r) for r in runs]})  # fmt: skip
    run_.write({"periods": args.periods, "warmup": args.warmup, "runs": args.runs,
                "glibc_tunables": os.environ.get("GLIBC_TUNABLES"), "cores": os.cpu_count(),
                "roles": list(ROLES), "configs": configs_data})  # fmt: skip
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
