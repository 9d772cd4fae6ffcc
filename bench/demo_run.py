"""Run ``vtrack demo`` as a user would and watch its processes (for the benches).

``run_demo(out, options)`` starts ``python -m vtrack_ros.cli demo --out OUT OPTIONS`` (its
output in ``OUT.log``) and samples, while it runs, the peak resident memory (VmHWM from
/proc) of the demo's process and of each node process it started (found by their command
lines, which name ``OUT/params.yaml``); it returns summary.json, the peaks and the status.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
DEMO_TIMEOUT = 600.0  # wall s for one demo run


def shown(path: Path) -> str:
    """``path`` relative to the repository when inside it."""
    return str(path.relative_to(ROOT)) if path.is_relative_to(ROOT) else str(path)


def demo_processes(marker: str, demo_pid: int, demo_name: str) -> dict[str, int]:
    """Process ids of a running ``vtrack demo`` (``demo_pid``, as ``demo_name``) and of its
    nodes, by name: the ``vtrack node NAME`` processes whose command line holds ``marker``
    (the demo's output directory)."""
    found: dict[str, int] = {}
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            args = (proc / "cmdline").read_bytes().decode(errors="replace").split("\0")
        except OSError:
            continue
        if int(proc.name) == demo_pid:
            found[demo_name] = demo_pid
        elif "node" in args and any(marker in a for a in args):
            found[args[args.index("node") + 1]] = int(proc.name)
    return found


class PeakMemory(threading.Thread):
    """Peak resident memory (VmHWM) [MiB] per process of one demo run, sampled from /proc.

    A node process is one whose command line has ``vtrack_ros.cli node NAME`` and the run's
    out directory (its params.yaml); the demo's own process is ``pid``.
    """

    def __init__(self, out: Path, pid: int, period: float = 0.25) -> None:
        super().__init__(daemon=True)
        self.marker, self.pid, self.period = str(out), pid, period
        self.peak: dict[str, float] = {}
        self.done = threading.Event()

    def run(self) -> None:
        while not self.done.is_set():
            self.sample()
            self.done.wait(self.period)

    def sample(self) -> None:
        for name, pid in demo_processes(self.marker, self.pid, "demo (orchestrator)").items():
            try:
                status = Path(f"/proc/{pid}/status").read_text()
            except OSError:
                continue
            for line in status.splitlines():
                if line.startswith("VmHWM:"):
                    mib = int(line.split()[1]) / 1024
                    self.peak[name] = max(self.peak.get(name, 0.0), mib)

    def stop(self) -> dict[str, float]:
        self.done.set()
        self.join()
        self.sample()
        return self.peak


def run_demo(out: Path, options: list[str]) -> tuple[dict[str, Any] | None, dict[str, float], int]:
    """(summary.json or None, peak MiB per process, exit status) of one ``vtrack demo``."""
    out.parent.mkdir(parents=True, exist_ok=True)
    cmd = [sys.executable, "-m", "vtrack_ros.cli", "demo", "--out", str(out), *options]
    path = os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])
    env = dict(os.environ, PYTHONPATH=path)
    with open(f"{out}.log", "w") as log:
        proc = subprocess.Popen(cmd, env=env, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT)
        memory = PeakMemory(out, proc.pid)
        memory.start()
        try:
            status = proc.wait(DEMO_TIMEOUT)
        except subprocess.TimeoutExpired:
            proc.terminate()
            status = proc.wait(30)
        peak = memory.stop()
    summary = out / "summary.json"
    return (json.loads(summary.read_text()) if summary.exists() else None), peak, status
