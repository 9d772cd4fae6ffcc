"""The controller told a wrong calibration, the world keeping the true one, per arm.

    python bench/calibration.py [--arms arm3dof,ur5,panda] [--duration 20]

For each arm, `vtrack simulate`'s loop (in process, config/controller.yaml, default circle,
exact dynamic parameters) with no calibration error, the intrinsics' focal lengths × 1.1, the
hand-eye turned 3° and shifted 1 cm (vtrack_ros.core.camera.miscalibrated), and both; the RMS
image error over the second half of the run. Writes docs/data/calibration.json
(bench/templates/calibration.py words it).
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from results import Run  # noqa: E402

from vtrack_ros.closed_loop import run  # noqa: E402
from vtrack_ros.sim_config import SimSettings, load_config  # noqa: E402

INTRINSICS = 0.10  # relative focal-length error
HAND_EYE = (3.0, 10.0)  # [°, mm]
CASES = {
    "none": {},
    "intrinsics": {"intrinsics_error": INTRINSICS},
    "hand_eye": {"hand_eye_error_deg": HAND_EYE[0], "hand_eye_error_mm": HAND_EYE[1]},
    "both": {"intrinsics_error": INTRINSICS, "hand_eye_error_deg": HAND_EYE[0],
             "hand_eye_error_mm": HAND_EYE[1]},
}  # fmt: skip
KEEP = ("image_error_rms_px", "image_error_max_px", "diverged", "failure", "x_hat_error_rms_m")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--arms", default="arm3dof,ur5,panda", help="comma-separated robot names")
    p.add_argument("--duration", type=float, default=20.0, help="sim s per run")
    args = p.parse_args(argv)
    gains, sim = load_config(None)
    base = replace(SimSettings(**sim), duration=args.duration, settle=args.duration / 2)
    run_ = Run("calibration")
    rows = []
    for arm in args.arms.split(","):
        for case, errors in CASES.items():
            print(f"{arm} {case} ...", file=sys.stderr, flush=True)
            s = run(replace(base, robot=arm, **errors), gains).summary
            rows.append({"arm": arm, "case": case, **{k: s[k] for k in KEEP}})
    run_.write({"duration_s": args.duration, "settle_s": args.duration / 2,
                "intrinsics_error": INTRINSICS, "hand_eye_error_deg": HAND_EYE[0],
                "hand_eye_error_mm": HAND_EYE[1], "rows": rows})  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
