"""Which code a bench ran on: the commit and the files that differed from it.

Several people change the controller at once; a figure without the code it came from cannot be
checked. ``commit_and_changes()`` gives the HEAD commit (40 hex) and the tracked package and
config files with uncommitted changes; ``code_version()`` says the same in words, e.g.
``"commit 33b70e1 + uncommitted changes to vtrack_ros/core/controller.py"``.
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


def code_version() -> str:
    """The HEAD commit (short) and the files that differ from it, as a phrase."""
    head, dirty = commit_and_changes()
    short = head[:7]
    if not dirty:
        return f"commit {short}"
    return f"commit {short} + uncommitted changes to {', '.join(dirty)}"
