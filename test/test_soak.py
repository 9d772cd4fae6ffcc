"""The soak of bench/soak.py, 20 sim seconds (under a wall minute on 2 cores) instead of 10
minutes: image noise on, lockstep; image error and φ̂ bounded, node memory flat, no period
missed. The 10-minute run: ``python bench/soak.py``, which prints its figures."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "bench"))
from soak import run_soak

pytestmark = [pytest.mark.ros, pytest.mark.slow]


@pytest.mark.timeout(240)
def test_short_soak_stays_bounded(processes, tmp_path) -> None:
    result = run_soak(processes, tmp_path, minutes=1 / 3, sample=2.0)
    print(result.table())
    assert not result.failures, result.table()
    assert len(result.memory) == 4  # every node was sampled
