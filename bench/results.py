"""Where the benches put their output: one JSON file per result, docs/data/NAME.json.

A bench measures and writes data; bench/render.py turns the data into text (bench/templates/)
wherever README.md or docs/*.md holds ``<!-- render:NAME -->`` … ``<!-- /render:NAME -->``.

    run = Run("accuracy_ur5", template="accuracy")   # at the start: date, load, commit
    ...                                              # measure
    run.write({"robot": "ur5", "rows": rows})        # at the end: load, wall, the file

The file holds the record render.py and the templates read::

    {"name", "template", "command", "date", "machine": {"cpu", "cores"},
     "load": {"start", "end"}, "wall_s", "commit", "changed": [files],
     "commit_end": null or the HEAD at the end when it moved, "data": {...}}

``command`` is how the bench was started (relative to the repository), so that
``python bench/render.py --run NAME`` can rerun it. Numbers in ``data`` are stored as
measured; the templates round them.
"""

from __future__ import annotations

import json
import math
import os
import platform
import shlex
import sys
import time
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from provenance import ROOT, commit_and_changes

DATA = ROOT / "docs" / "data"


def cpu_name() -> str:
    """The CPU's model name (from /proc/cpuinfo on Linux)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def load_average() -> str:
    """The 1, 5 and 15 min load averages, e.g. ``"1.52 1.10 0.98"``."""
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def invocation() -> str:
    """This process's command line as a user would type it in the repository."""
    script = Path(sys.argv[0]).resolve()
    shown = script.relative_to(ROOT) if script.is_relative_to(ROOT) else script
    return shlex.join(["python", str(shown), *sys.argv[1:]])


def plain(value: Any) -> Any:
    """``value`` as JSON can hold it: numpy scalars and arrays to numbers and lists, NaN and
    infinities to None (a figure the bench could not measure)."""
    if isinstance(value, dict):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [plain(v) for v in value]
    if hasattr(value, "tolist"):  # numpy scalar or array
        return plain(value.tolist())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


class Run:
    """One bench run: what it ran on, from its start to the data file it writes."""

    def __init__(self, name: str, template: str | None = None, command: str | None = None):
        self.name, self.template = name, template or name
        self.command = command or invocation()
        self.date = datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC")
        self.load_start = load_average()
        self.commit, self.changed = commit_and_changes()
        self._t0 = time.monotonic()

    def elapsed(self) -> float:
        """Wall seconds since the start of the run."""
        return time.monotonic() - self._t0

    def record(self, data: dict[str, Any]) -> dict[str, Any]:
        """The whole record of this run with ``data``, as written to its file."""
        return {
            "name": self.name,
            "template": self.template,
            "command": self.command,
            "date": self.date,
            "machine": {"cpu": cpu_name(), "cores": os.cpu_count()},
            "load": {"start": self.load_start, "end": load_average()},
            "wall_s": round(self.elapsed(), 1),
            "commit": self.commit,
            "changed": self.changed,
            # a commit or merge during the run: later processes of it may have run other code
            "commit_end": None if (end := commit_and_changes()[0]) == self.commit else end,
            "data": plain(data),
        }

    def write(self, data: dict[str, Any], directory: Path = DATA) -> Path:
        """Write docs/data/NAME.json; returns its path (a run that measures several things
        writes one file each: set ``name`` between writes)."""
        path = directory / f"{self.name}.json"
        path.parent.mkdir(parents=True, exist_ok=True)
        text = json.dumps(self.record(data), indent=1, ensure_ascii=False, allow_nan=False)
        path.write_text(text + "\n")
        print(f"wrote {path.relative_to(ROOT) if path.is_relative_to(ROOT) else path}")
        return path
