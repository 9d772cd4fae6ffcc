"""Each departure from the paper as printed, per robot (bench/departures.py): full tables."""

from __future__ import annotations

from templates.fmt import fill


def cell(r: dict, compact: bool = False) -> str:
    """'RMS / max' [px]; a diverged run marked, with the time it was stopped at if it was.
    ``compact``: the RMS alone, 'div.' for diverged (README)."""
    stopped = r["end_s"] < r["duration_s"] - 0.015  # the run was stopped before its end
    if r["diverged"] and (stopped or r["image_error_rms_px"] is None):
        return "**div.**" if compact else f"**diverged** at {r['end_s']:.2f} s"
    rms = r["image_error_rms_px"]
    if compact:
        return f"{rms:.3g} **div.**" if r["diverged"] else f"{rms:.3f}"
    text = f"{rms:.3f} / {r['image_error_max_px']:.3f}"
    return f"**diverged** (peak {r['peak_px']:.0f}): {text}" if r["diverged"] else text


def runs_by(d: dict) -> dict[tuple[str, str, str], dict]:
    """(robot, row, column) → run."""
    return {(r["robot"], r["row"], r["column"]): r for r in d["runs"]}


def full_table(d: dict, robot: str) -> str:
    by = runs_by(d)
    head = "| row | " + " | ".join(f"{c}: RMS / max px" for c in d["columns"]) + " |"
    lines = [head, "|" + "---|" * (1 + len(d["columns"]))]
    for row in d["rows"]:
        cells = " | ".join(cell(by[(robot, row["name"], c)]) for c in d["columns"])
        lines.append(f"| {row['name']} | {cells} |")
    return "\n".join(lines)


def render(record: dict) -> str:
    d = record["data"]
    p = d["prediction_s"]
    if "diverge_bound_px" in d:  # the rule of metrics.diverged the run was judged by
        rule = (
            f"|Δy| above {d['diverge_bound_px']:g} px at some time or a mean above "
            f"{d['diverge_end_px']:g} px over the last tenth of the run"
        )
    else:
        rule = (
            f"a non-finite value or a mean |Δy| above {d['diverge_end_px']:g} px over the last "
            "tenth of the run"
        )
    intro = (
        f"`vtrack simulate`'s closed loop (ROS-free), 4 cm 0.3 Hz circle, {d['duration_s']:g} s, "
        f"errors over t ≥ {d['settle_s']:g} s. **diverged**: {rule} (`analysis/metrics.py`); "
        f"'at T s': stopped there (|Δy| > {d['stop_px']:g} px or the target behind the camera)."
    )
    if d["code_changed_during_run"]:
        intro += " **The code changed during the run.**"
    rows = (
        "Rows: the package default (config/controller.yaml); the paper as printed "
        "(config/paper_as_printed.yaml: ẏ differentiated from the features, K3 sgn(s_q) "
        "without a boundary layer, undamped D̂⁺); then each departure switched back to the "
        "printed form alone on top of the default; last, all of them together. With ẏ from "
        "the features (`polyfit`) q̇_r = −D̂⁺(ẑλΔy − Ḃx̂) depends on q̇ through Ḃ(q, y, q̇, ẏ), "
        "as printed; with `ego_motion` (ẏ = Ĵq̇ + w) the q̇ terms cancel and "
        "q̇_r = −ẑD̂⁺(λΔy + w). 'x̂(0) off the ray': perpendicular to the first measured ray at "
        "`nominal_depth`; 'at 1.5× depth': on the ray at 1.5× the true depth (default: on the "
        "ray at `nominal_depth`, the true depth of this target; 'everything as printed' has "
        "both). 'no armature, no friction': φ̂(0) with those entries 0 (they still adapt by "
        "(33), from their floor scale). Columns: " + "; ".join(d["columns"]) + ". `prediction` "
        "as the configs give it: " + ", ".join(f"{k} {v:g} s" for k, v in p.items()) + ". "
        "(peak N): the largest |Δy| of the run [px]. Not switchable by a gain and not measured "
        "here: the joint/velocity-limit bounds of q̇_r, the gains derived from the model."
    )
    out = [fill(intro), "", fill(rows)]
    for robot in d["robots"]:
        out += ["", f"**{robot}**", "", full_table(d, robot)]
    return "\n".join(out)
