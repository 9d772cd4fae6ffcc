"""The README's table of the departures (bench/departures.py): the first robot, the default's
RMS → the RMS with that one departure switched back."""

from __future__ import annotations

from templates.departures import cell, runs_by
from templates.fmt import fill


def render(record: dict) -> str:
    d = record["data"]
    robot, by = d["robots"][0], runs_by(d)
    default = next(r["name"] for r in d["rows"] if r["kind"] == "default")
    lines = [
        f"| departure | the paper prints | the package does | {' | '.join(d['columns'])} |",
        "|" + "---|" * (3 + len(d["columns"])),
    ]
    order = {"departure": 0, "printed": 1, "all": 2}  # each departure alone, then together
    for row in sorted(
        (r for r in d["rows"] if r["kind"] != "default"), key=lambda r: order[r["kind"]]
    ):
        effect = " | ".join(
            f"{cell(by[(robot, default, c)], True)} → {cell(by[(robot, row['name'], c)], True)}"
            for c in d["columns"]
        )
        printed, package = (row[k].replace("|", "\\|") for k in ("printed", "package"))
        lines.append(f"| {row['name']} | {printed} | {package} | {effect} |")
    others = ", other robots" if len(d["robots"]) > 1 else ""
    intro = (
        f"Measured effect of each departure on {robot} (4 cm 0.3 Hz circle, "
        f"{d['duration_s']:g} s): RMS |Δy| [px] over t ≥ {d['settle_s']:g} s of the package "
        "default → with that one departure switched back to the printed form; **div.**: "
        f"diverged (details, max errors{others}: docs/results.md, section *Departures from the "
        "paper*)."
    )
    return fill(intro) + "\n\n" + "\n".join(lines)
