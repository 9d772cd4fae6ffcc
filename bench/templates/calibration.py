"""The controller told a wrong calibration, per arm (bench/calibration.py)."""

from __future__ import annotations

from templates.fmt import fill, mm, num, rms

LIMIT_PX = 1.0  # the RMS an arm must stay within with both errors
CASES = ("none", "intrinsics", "hand_eye", "both")


def cell(r: dict) -> str:
    return "**diverged**" if r["diverged"] else num(r["image_error_rms_px"], 3)


def render(record: dict) -> str:
    d = record["data"]
    intro = (
        f"Each arm {d['duration_s']:g} s on the default circle, exact dynamic parameters, "
        f"config/controller.yaml, RMS image error over t ≥ {d['settle_s']:g} s; the world's "
        "camera keeps the description's calibration, the controller is told focal lengths × "
        f"{1 + d['intrinsics_error']:g} and/or a hand-eye turned {d['hand_eye_error_deg']:g}° "
        f"about and shifted {d['hand_eye_error_mm']:g} mm along the optical frame's (1, 1, 1)/√3 "
        f"(`vtrack simulate --intrinsics-error`, `--hand-eye-error`). An arm passes with both "
        f"at most {LIMIT_PX:g} px."
    )
    head = (
        "| arm | exact [px] | intrinsics [px] | hand-eye [px] | both [px] | x̂ error RMS, both "
        "[mm] | passes |\n|---|---|---|---|---|---|---|"
    )
    by = {(r["arm"], r["case"]): r for r in d["rows"]}
    lines = []
    for arm in dict.fromkeys(r["arm"] for r in d["rows"]):
        both = by[(arm, "both")]
        ok = rms(both) <= LIMIT_PX
        cells = " | ".join(cell(by[(arm, c)]) for c in CASES)
        lines.append(
            f"| {arm} | {cells} | {mm(both['x_hat_error_rms_m'])} | {'yes' if ok else '**no**'} |"
        )
    return f"{fill(intro)}\n\n{head}\n" + "\n".join(lines)
