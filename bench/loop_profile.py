"""Where the lockstep loop's CPU goes, per node process and control period.

    python bench/loop_profile.py [--duration 10] [--runs 1] [--label before] [--no-spy]
                                 [--baseline TREE] [--demo-option=--X ...]

Runs ``vtrack demo --duration D`` (lockstep) ``--runs`` times and, while it runs:

- samples every 0.2 s the CPU time (utime + stime from ``/proc/PID/task/*/stat``) of each
  node process (found by its command line, which names the run's params.yaml) and of the
  demo's own process, split into the Python main thread, Fast DDS's threads (``dds.*``) and
  other threads. The CPU of the run proper is taken between ``end - run_wall_s`` and
  ``end``: ``end`` the wall time of the bridge's "duration ... reached" log line,
  ``run_wall_s`` from the demo's summary.json (start-up excluded, as in the demo's RTF);
- records each node process with py-spy (``--nonblocking``, 100 Hz, active samples only)
  and sorts each stack into a category (:func:`category`); a category's share of the main
  thread's active samples times the main thread's CPU gives its ms per period.

Writes docs/data/loop_profile.json (``loop_profile_<label>.json`` for a baseline tree;
bench/templates/loop_profile.py makes the table): per process the CPU ms per 10 ms control
period, the split, the real-time factor of each run (median over runs), the bag's
completeness and the load average. The machine may be shared: CPU-seconds per period are
what to compare; wall-clock figures (RTF) are upper bounds of an idle machine's.

Caveat of the split: py-spy counts a thread as active while it is runnable, also when the
kernel has just preempted it for the process it woke (a publish wakes each subscriber's
process), so "publish" is overstated against the rest; the per-process totals (/proc) are
exact. CPU per period also grows with the machine's load (shared caches and cores), so
compare runs made back to back.

``--simulate N``: instead, ``vtrack simulate`` (ROS-free, default settings) N times, each in
a process of its own (with ``--baseline TREE`` alternating with N runs of that tree): the
real-time factor of its loop (``simulate.run``) on CPU time (what it costs) and on wall time
(what it got on the shared machine, with its CPU share and the load), and where one more
run's CPU goes (cProfile, own time per module): docs/data/simulate_speed.json.
"""

from __future__ import annotations

import argparse
import contextlib
import cProfile
import json
import os
import pstats
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "bench"))

from demo_run import DEMO_TIMEOUT, demo_processes, shown  # noqa: E402
from results import Run, load_average  # noqa: E402

PERIOD = 0.01  # s, the bridge's control period
TICK = os.sysconf("SC_CLK_TCK")
NODES = ("sim_bridge", "vision", "controller", "recorder")
DEMO = "demo (monitor)"
SPY_RATE = 100  # samples/s
# category -> what it holds; the order of the table's columns
CATEGORIES = {
    "wait": "executor: building and waiting on the wait set (rclpy executors.py, Python), or "
    "in the EventsExecutor's spin (C++)",
    "executor": "executor: dispatch, tasks, timers, guard conditions (rclpy, Python)",
    "take": "take + deserialise a message (rmw, typesupport, Python message objects)",
    "publish": "publish: serialise + DDS write (called from our code)",
    "messages": "building message objects and their fields (generated msg classes)",
    "rclpy": "other rclpy (clock, time, logging, parameters)",
    "ours": "our code (vtrack_ros, sim_bridge) and the libraries it calls (numpy, cv2, ...)",
    "other": "anything else (interpreter, unknown frames)",
}
_FRAME = re.compile(r"^(?P<func>.*) \((?P<file>[^()]*?)(?::\d+)?\)$")


def category(stack: list[tuple[str, str]]) -> str | None:
    """The category of one py-spy stack ([(function, file)], root first); None: start-up.

    The outermost rclpy boundary decides (a publish called from our code is "publish", a
    message built while taking one is "take"); without one, the innermost frame that is
    ours, a generated message class or rclpy.
    """
    for func, file in stack:
        name = func.rpartition(".")[2]  # py-spy names methods Class.method
        if "importlib" in file:
            return None  # imports at start-up
        if file.endswith("rclpy/publisher.py") and name == "publish":
            return "publish"
        if file.endswith("rclpy/executors.py") and "<locals>" not in func:
            if name == "_take_subscription":
                return "take"
            if "wait_for_ready_callbacks" in name:
                return "wait"
    if (
        stack
        and stack[-1][0].rpartition(".")[2] == "run"
        and stack[-1][1].endswith("vtrack_ros/nodes/runtime.py")
    ):
        return "wait"  # in the spin_once of a C++ executor (EventsExecutor): no Python frame
    for _func, file in reversed(stack):
        if "/msg/_" in file:
            return "messages"
        if file.startswith(("vtrack_ros/", "sim_bridge/")) or "/vtrack_ros/" in file:
            return "ours"
        if file.startswith("rclpy/executors.py"):
            return "executor"
        if file.startswith("rclpy/"):
            return "rclpy"
    return "other"


def parse_raw(path: Path) -> dict[str, int]:
    """Active samples per category of one py-spy ``--format raw`` file (start-up dropped)."""
    counts: dict[str, int] = defaultdict(int)
    if not path.exists():
        return counts
    for line in path.read_text(errors="replace").splitlines():
        text, _, n = line.rpartition(" ")
        if not text.strip() or not n.isdigit():
            continue  # an empty stack: a thread without Python frames
        stack = []
        for frame in text.split(";"):
            m = _FRAME.match(frame)
            stack.append((m["func"], m["file"]) if m else (frame, ""))
        cat = category(stack)
        if cat is not None:
            counts[cat] += int(n)
    return counts


def _threads(pid: int) -> dict[str, float]:
    """CPU seconds of one process: main thread, DDS threads, other threads."""
    out = {"main": 0.0, "dds": 0.0, "threads": 0.0}
    for task in Path(f"/proc/{pid}/task").iterdir():
        try:
            stat = (task / "stat").read_text()
        except OSError:
            continue
        comm = stat[stat.index("(") + 1 : stat.rindex(")")]
        fields = stat[stat.rindex(")") + 2 :].split()
        cpu = (int(fields[11]) + int(fields[12])) / TICK
        kind = "main" if int(task.name) == pid else "dds" if comm.startswith("dds.") else "threads"
        out[kind] += cpu
    return out


class Sampler(threading.Thread):
    """CPU time series per process of one demo run; starts py-spy on each node process."""

    def __init__(self, out: Path, pid: int, spy: bool, period: float = 0.2) -> None:
        super().__init__(daemon=True)
        self.marker, self.pid, self.spy, self.period = str(out), pid, spy, period
        self.series: dict[str, list[tuple[float, dict[str, float]]]] = defaultdict(list)
        self.pids: dict[str, int] = {}
        self.spies: dict[str, subprocess.Popen] = {}
        self.spy_dir = out.parent / f"{out.name}-spy"
        self.done = threading.Event()

    def run(self) -> None:
        while not self.done.is_set():
            self.sample()
            self.done.wait(self.period)

    def _find(self) -> None:
        self.pids.update(demo_processes(self.marker, self.pid, DEMO))

    def _start_spies(self) -> None:
        """py-spy each node once the bridge has built its world (its first log line, at the
        end of its start-up; the other nodes idle-spin before it)."""
        exe = shutil.which("py-spy", path=str(Path(sys.executable).parent)) or shutil.which(
            "py-spy"
        )
        if not self.spy or exe is None or "sim_bridge" not in self.pids or self.spies:
            return
        log = Path(self.marker) / "logs" / "sim_bridge.log"
        if "[sim_bridge]:" not in (log.read_text(errors="replace") if log.exists() else ""):
            return
        self.spy_dir.mkdir(parents=True, exist_ok=True)
        for name, pid in self.pids.items():
            if name in self.spies or name == DEMO:
                continue
            cmd = [exe, "record", "--pid", str(pid), "--format", "raw", "--nonblocking"]
            cmd += ["--rate", str(SPY_RATE), "-o", str(self.spy_dir / f"{name}.txt")]
            log = (self.spy_dir / f"{name}.log").open("w")
            self.spies[name] = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT)

    def sample(self) -> None:
        self._find()
        self._start_spies()
        now = time.time()
        for name, pid in self.pids.items():
            try:
                self.series[name].append((now, _threads(pid)))
            except OSError:
                continue  # exited

    def stop(self) -> dict[str, dict[str, int]]:
        """Stop sampling; the py-spy samples per category of each node."""
        self.done.set()
        self.join()
        samples = {}
        for name, spy in self.spies.items():
            try:
                spy.wait(20)
            except subprocess.TimeoutExpired:
                spy.send_signal(signal.SIGINT)
                spy.wait(10)
            samples[name] = parse_raw(self.spy_dir / f"{name}.txt")
        return samples


def cpu_between(series: list[tuple[float, dict[str, float]]], t0: float, t1: float):
    """CPU seconds per thread kind between wall times t0 and t1 (nearest samples)."""
    if not series:
        return None

    def at(t: float) -> dict[str, float]:
        return min(series, key=lambda s: abs(s[0] - t))[1]

    a, b = at(t0), at(t1)
    return {k: b[k] - a[k] for k in a}


def end_time(log: Path) -> float | None:
    """Wall time [epoch s] of the bridge's "duration ... reached" log line."""
    if not log.exists():
        return None
    for line in log.read_text(errors="replace").splitlines():
        m = re.search(r"\[(\d+\.\d+)\] \[sim_bridge\]: duration .* reached", line)
        if m:
            return float(m.group(1))
    return None


def run_once(
    out: Path, duration: float, options: list[str], spy: bool, root: Path = ROOT
) -> dict | None:
    """One demo run: summary, CPU per process and thread kind, py-spy categories."""
    out.parent.mkdir(parents=True, exist_ok=True)
    cmd = [sys.executable, "-m", "vtrack_ros.cli", "demo", "--out", str(out)]
    cmd += ["--duration", f"{duration:g}", *options]
    path = os.pathsep.join([str(root), os.environ.get("PYTHONPATH", "")])
    env = dict(os.environ, PYTHONPATH=path)
    load0 = load_average()
    with open(f"{out}.log", "w") as log:
        proc = subprocess.Popen(cmd, env=env, cwd=root, stdout=log, stderr=subprocess.STDOUT)
        sampler = Sampler(out, proc.pid, spy)
        sampler.start()
        try:
            status = proc.wait(DEMO_TIMEOUT)
        except subprocess.TimeoutExpired:
            proc.terminate()
            status = proc.wait(30)
        samples = sampler.stop()
    path = out / "summary.json"
    end = end_time(out / "logs" / "sim_bridge.log")
    if not path.exists() or end is None:
        print(f"run {out}: no summary or no end line (exit {status})", file=sys.stderr)
        return None
    s = json.loads(path.read_text())
    wall = s["run_wall_s"]
    cpu = {n: cpu_between(sampler.series[n], end - wall, end) for n in sampler.series}
    sim = (s["real_time_factor"] or 0) * wall
    return {"summary": s, "status": status, "cpu": cpu, "periods": sim / PERIOD,
            "samples": samples, "out": out, "load": (load0, load_average())}  # fmt: skip


def run_data(r: dict) -> dict:
    """What the data file keeps of one run: the figures the template shows."""
    keep = ("real_time_factor", "run_wall_s", "startup_wall_s", "recording_complete")
    return {"summary": {k: r["summary"].get(k) for k in keep}, "status": r["status"],
            "cpu": r["cpu"], "periods": r["periods"], "samples": r["samples"],
            "out": shown(r["out"]), "load": list(r["load"])}  # fmt: skip


def simulate_child(runs: int) -> int:
    """``--simulate-child N``: N timed loops of ``vtrack simulate`` (defaults) of the tree that
    comes first on sys.path (PYTHONPATH); one JSON line per run on stdout. The command's module
    is vtrack_ros.commands.simulate, or vtrack_ros.simulate in a tree from before the
    commands had a package of their own (a baseline)."""
    try:
        from vtrack_ros.commands import simulate
    except ImportError:
        from vtrack_ros import simulate

    loop, out = simulate.run, sys.stdout

    def timed(settings, *args, **kwargs):
        load, wall, cpu = os.getloadavg()[0], time.perf_counter(), time.process_time()
        result = loop(settings, *args, **kwargs)
        wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
        run = {"sim": settings.duration, "wall": wall, "cpu": cpu, "load": load}
        print(json.dumps({**run, "module": simulate.__file__}), file=out, flush=True)
        return result

    simulate.run = timed
    with tempfile.TemporaryDirectory() as tmp, open(os.devnull, "w") as null:
        for i in range(runs):
            with contextlib.redirect_stdout(null):
                simulate.main(["--out", str(Path(tmp) / str(i))])
    return 0


def simulate_runs(tree: Path) -> dict:
    """One timed ``vtrack simulate`` loop of ``tree`` in a process of its own."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    cmd = [sys.executable, str(Path(__file__).resolve()), "--simulate-child", "1"]
    out = subprocess.run(cmd, cwd=tree, env=env, capture_output=True, text=True, check=True)
    run = json.loads(out.stdout.splitlines()[-1])
    if not Path(run["module"]).resolve().is_relative_to(tree.resolve()):
        raise RuntimeError(f"{tree}: the run imported {run['module']}")
    return run


def simulate_split() -> list[tuple[str, float]]:
    """Own time share per module of one ``vtrack simulate`` loop of this tree under cProfile:
    the twelve largest, as (module, fraction of the total)."""
    from vtrack_ros.commands import simulate

    gains, sim = simulate.load_config(None)
    profile = cProfile.Profile()
    profile.runcall(simulate.run, simulate.SimSettings(**sim), gains)
    own: dict[str, float] = defaultdict(float)
    for (file, _, func), (_, _, tottime, _, _) in pstats.Stats(profile).stats.items():
        if "vtrack_ros" in file:
            key = file[file.index("vtrack_ros") :]
        elif "site-packages" in file:
            key = file.split("site-packages/")[1].split("/")[0]
        else:
            key = "python" if file != "~" else f"built-in {func.strip('<>')}"
        own[key] += tottime
    total = sum(own.values())
    return [(k, v / total) for k, v in sorted(own.items(), key=lambda kv: -kv[1])[:12]]


def simulate_profile(runs: int, baseline: Path | None, note: str) -> None:
    """``vtrack simulate`` (defaults) ``runs`` times, each loop in a process of its own, runs of
    the baseline tree (if any) alternating with this tree's so both see the same load: their
    wall and CPU times; then a cProfile split of this tree's loop. Writes
    docs/data/simulate_speed.json (bench/templates/simulate_speed.py).

    The machine is shared: a loop's CPU time is what it costs, its wall time what it got
    (CPU share = CPU / wall, the fraction of a core it ran on), so the CPU figure is the one
    to compare and the wall figure is reported beside it with the share and the load."""
    from results import Run

    run_ = Run("simulate_speed")
    trees = {"this tree": ROOT} | ({"baseline": baseline} if baseline else {})
    done: dict[str, list[dict]] = {name: [] for name in trees}
    for _ in range(runs):
        for name, tree in reversed(trees.items()):  # baseline first
            done[name].append(simulate_runs(tree))
    run_.write({"runs": done, "baseline": str(baseline) if baseline else None,
                "baseline_note": note, "split": simulate_split()})  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--duration", type=float, default=10.0, help="sim s of each demo")
    p.add_argument("--runs", type=int, default=1, help="demo runs (medians are reported)")
    p.add_argument("--label", default="current", help="data name suffix for another tree")
    p.add_argument("--no-spy", action="store_true", help="CPU from /proc only (no py-spy)")
    p.add_argument("--demo-option", action="append", default=[], help="passed to vtrack demo")
    p.add_argument("--dir", default=str(ROOT / "runs/bench-loop-profile"), help="run dirs")
    p.add_argument(
        "--simulate",
        type=int,
        metavar="N",
        help="time N runs of vtrack simulate instead (docs/data/simulate_speed.json)",
    )
    p.add_argument("--simulate-child", type=int, metavar="N", help=argparse.SUPPRESS)
    p.add_argument(
        "--baseline",
        type=Path,
        metavar="TREE",
        help="a source tree to compare with: its runs alternate with this tree's, and its "
        "table is written as section loop-profile-<baseline-label> (with --simulate: in the "
        "simulate-profile section)",
    )
    p.add_argument("--baseline-label", help="default: <label>-baseline")
    p.add_argument("--baseline-note", default="", help="what the baseline tree is, for the title")
    args = p.parse_args(argv)
    if args.simulate_child:
        return simulate_child(args.simulate_child)
    if args.simulate:
        simulate_profile(args.simulate, args.baseline, args.baseline_note)
        return 0
    stamp = time.strftime("%Y%m%d-%H%M%S")
    run_ = Run("loop_profile", template="loop_profile")
    trees = {args.label: ROOT}
    if args.baseline:  # back to back, baseline first, so both see the same load
        trees = {args.baseline_label or f"{args.label}-baseline": args.baseline.resolve(), **trees}
    runs: dict[str, list[dict]] = {label: [] for label in trees}
    for i in range(args.runs):
        for label, root in trees.items():
            out = Path(args.dir).resolve() / f"{stamp}-{label}-{i}"
            print(f"run {i + 1}/{args.runs} of {root}: {shown(out)}", file=sys.stderr, flush=True)
            r = run_once(out, args.duration, args.demo_option, not args.no_spy, root)
            if r is not None:
                runs[label].append(r)
    for label, done in runs.items():
        if not done:
            print(f"{label}: no run produced a summary", file=sys.stderr)
            return 1
        title = label if trees[label] == ROOT else f"{label} ({args.baseline_note or 'baseline'})"
        run_.name = "loop_profile" + ("" if label == "current" else f"_{label}")
        run_.write({"label": title, "duration_s": args.duration, "options": args.demo_option,
                    "nodes": [*NODES, DEMO], "categories": CATEGORIES,
                    "runs": [run_data(r) for r in done]})  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
