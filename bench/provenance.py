"""Which code a bench ran on: the commit and the files that differed from it.

Several people change the controller at once; a figure without the code it came from cannot be
checked. ``commit_and_changes()`` gives the HEAD commit (40 hex) and the tracked package and
config files with uncommitted changes; bench/results.py records both with every run and
bench/render.py shows them under each block.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CODE = ("vtrack_ros", "sim_bridge", "config")  # what a measurement depends on


def _git(*args: str) -> str:
    out = subprocess.run(
        ["git", *args], cwd=ROOT, capture_output=True, text=True, check=False, timeout=30
    )
    return out.stdout.strip() if out.returncode == 0 else ""


def commit_and_changes() -> tuple[str, list[str]]:
    """(HEAD's full hash or ``"unknown"``, tracked files of CODE that differ from HEAD)."""
    head = _git("rev-parse", "HEAD") or "unknown"
    return head, _git("diff", "--name-only", "HEAD", "--", *CODE).split()
