"""The soak of bench/soak.py, 30 sim seconds (about a wall minute here) instead of 10 minutes:
image noise on, lockstep; image error and φ̂ bounded, node memory flat, no period missed."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "bench"))
from soak import run_soak

pytestmark = [pytest.mark.ros, pytest.mark.slow]


@pytest.mark.timeout(240)
def test_half_minute_soak_stays_bounded(processes, tmp_path) -> None:
    result = run_soak(processes, tmp_path, minutes=0.5, sample=2.0)
    print(result.table())
    assert not result.failures, result.table()
    assert len(result.memory) == 4  # every node was sampled
