"""runtime.run: what every node process gets besides rclpy's spin (issue 15)."""

from __future__ import annotations

import os
import subprocess
import sys

PROBE = """
import gc
from rclpy.node import Node
from vtrack_ros.nodes.runtime import run

class Probe(Node):
    def __init__(self):
        super().__init__("freeze_probe")
        self.create_timer(0.01, self.tick)

    def tick(self):
        print("frozen", gc.get_freeze_count(), flush=True)
        raise SystemExit(0)

print("before", gc.get_freeze_count(), flush=True)
run(Probe, ["probe"])
"""


def test_objects_of_the_start_up_are_frozen_before_the_spin(ros_env) -> None:
    out = subprocess.run(
        [sys.executable, "-c", PROBE],
        env={**os.environ, **ros_env},
        capture_output=True,
        text=True,
        timeout=60,
    )
    counts = dict(line.split() for line in out.stdout.splitlines() if line)
    assert counts["before"] == "0", out.stderr
    # measured: 31 800 objects frozen (rclpy, numpy and the probe node)
    assert int(counts["frozen"]) > 16_000, out.stderr
