"""The N-point law on a moving marker, per robot (bench/multipoint.py)."""

from __future__ import annotations

import math

from templates.fmt import num


def render(record: dict) -> str:
    d = record["data"]
    t = d["trajectory"]
    intro = (
        f"A square marker of side {d['side_m'] * 100:g} cm, held facing the camera at the "
        f"nominal depth: its centre on a {t['amplitude'] * 100:g} cm, {t['frequency']:g} Hz "
        f"circle, ± {t['depth_amplitude']:g} m along the line of sight and "
        f"± {math.degrees(t['roll_amplitude']):g}° of roll about it at "
        f"{t['depth_frequency']:g} Hz (`approach`); {d['duration_s']:g} s, errors over "
        f"t ≥ {d['settle_s']:g} s, `core/marker_loop.py` (ideal measurement, the model's own "
        "dynamics as the plant)."
    )
    parts = [intro]
    by = {(r["robot"], r["row"]): r for r in d["runs"]}
    for robot in d["robots"]:
        lines = [
            f"**{robot}**",
            "",
            "| law | RMS over the points [px] | distance error RMS [mm] | roll error RMS [°] |",
            "|---|---|---|---|",
        ]
        for row in d["rows"]:
            r = by[(robot, row)]
            if r["diverged"]:
                lines.append(f"| {row} | **diverged** | | |")
                continue
            roll = None if r["roll_rms_rad"] is None else math.degrees(r["roll_rms_rad"])
            dist = None if r["distance_rms_m"] is None else 1000 * r["distance_rms_m"]
            lines.append(
                f"| {row} | {num(r['point_rms_px'], 3)} | {num(dist, 3)} | {num(roll, 4)} |"
            )
        parts.append("\n".join(lines))
    return "\n\n".join(parts)
