"""Which code a bench ran on: the commit and the files that differed from it.

Several people change the controller at once; a figure without the code it came from cannot be
checked. ``code_version()`` gives e.g. ``"commit 33b70e1 + uncommitted changes to
vtrack_ros/core/controller.py"``.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _git(*args: str) -> str:
    out = subprocess.run(
        ["git", *args], cwd=ROOT, capture_output=True, text=True, check=False, timeout=30
    )
    return out.stdout.strip() if out.returncode == 0 else ""


def code_version() -> str:
    """The HEAD commit and the tracked package/config files with uncommitted changes."""
    head = _git("rev-parse", "--short", "HEAD") or "unknown"
    dirty = [p for p in _git("diff", "--name-only", "HEAD", "--", "vtrack_ros", "config").split()]
    if not dirty:
        return f"commit {head}"
    return f"commit {head} + uncommitted changes to {', '.join(dirty)}"
