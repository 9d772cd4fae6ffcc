"""Where the benches put their output: sections of docs/results.md between markers.

``write_section(path, "speed", text)`` replaces what lies between ``<!-- speed:start -->``
and ``<!-- speed:end -->`` (or appends the section), so each bench rewrites only its own
part; ``machine()`` says on what and under which load a bench ran.
"""

from __future__ import annotations

import os
import platform
from datetime import UTC, datetime
from pathlib import Path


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


def machine() -> str:
    """UTC date and time, CPU, core count: the header line of a section."""
    now = datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC")
    return f"{now}, {cpu_name()}, {os.cpu_count()} cores"


def write_section(path: Path, name: str, text: str) -> None:
    """Put ``text`` between the ``name`` markers of the file at ``path`` (created if needed)."""
    start, end = f"<!-- {name}:start -->", f"<!-- {name}:end -->"
    old = path.read_text() if path.exists() else "# Results\n\n"
    block = f"{start}\n{text}\n{end}"
    if start in old and end in old:
        new = old[: old.index(start)] + block + old[old.index(end) + len(end) :]
    else:
        new = old.rstrip() + "\n\n" + block + "\n"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(new)
