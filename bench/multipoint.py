"""The N-point law on a square marker that moves in six dimensions (core/marker_loop.py).

    python bench/multipoint.py [--robots ur5 panda] [--duration 20]

Per robot: the paper's law over the 4 corners with exact parameters, with 0.5×, and with the
paper's per-point observer alone (no depth term); the one-point task (the marker's centre);
kinematic IBVS over the 4 corners with the true depths and with a constant depth. Writes
docs/data/multipoint.json (bench/results.py), rendered into docs/multipoint.md.
"""

from __future__ import annotations

import argparse
from dataclasses import asdict, replace

from results import Run

from vtrack_ros.core.marker_loop import MarkerSettings, run_marker

ROWS = (  # (name, settings changes)
    ("paper, 4 corners", {}),
    ("paper, 4 corners, 0.5× parameters", {"param_scale": 0.5}),
    ("paper, 4 corners, per-point observer alone", {"depth_gain": 0.0}),
    ("paper, 1 point (the centre)", {"points": 1}),
    ("kinematic IBVS, 4 corners, true depths", {"law": "ibvs_true"}),
    ("kinematic IBVS, 4 corners, constant depth", {"law": "ibvs_constant"}),
)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--robots", nargs="+", default=["ur5", "panda"])
    p.add_argument("--duration", type=float, default=20.0)
    args = p.parse_args()
    run_ = Run("multipoint")
    base = MarkerSettings(duration=args.duration, settle=args.duration / 2)
    runs = []
    for robot in args.robots:
        for name, changes in ROWS:
            s = run_marker(replace(base, robot=robot, **changes)).summary
            print(f"{robot}: {name}: {s['point_rms_px']:.3f} px", flush=True)
            runs.append({"row": name, **s})
    spec = base.trajectory
    run_.write(
        {
            "robots": args.robots,
            "rows": [name for name, _ in ROWS],
            "side_m": base.side,
            "duration_s": base.duration,
            "settle_s": base.settle,
            "trajectory": asdict(spec),
            "runs": runs,
        }
    )


if __name__ == "__main__":
    main()
