"""The ``vtrack`` dispatcher as a shell uses it."""

from __future__ import annotations

import subprocess
import sys


def test_a_reader_that_goes_away_ends_the_command_without_a_traceback(tmp_path) -> None:
    """``vtrack simulate ... | head -1``: the pipe closes after the first line."""
    cmd = [sys.executable, "-m", "vtrack_ros.cli", "simulate", "--duration", "0.2",
           "--out", str(tmp_path)]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    first = proc.stdout.readline()
    proc.stdout.close()  # as head does after its line
    err = proc.stderr.read().decode()
    assert proc.wait(120) in (0, 1) and first.startswith(b"paper on circle")
    assert "Traceback" not in err and "BrokenPipeError" not in err, err
