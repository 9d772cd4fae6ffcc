"""Any arm (bench/any_arm.py): the named arms' table, the generated arms per family, every
failure with its cause and what check-robot said before the run."""

from __future__ import annotations

from templates.fmt import fill, num


def _run(row: dict, scale: float) -> dict | None:
    return next((r for r in row["runs"] if r["param_scale"] == scale), None)


def _cell(run: dict | None) -> str:
    if run is None:
        return "—"
    if run["rms_px"] is None:
        return f"**{run['cause']}**"
    return num(run["rms_px"], 3) if run["ok"] else f"**{num(run['rms_px'], 3)}**"


def _said(row: dict) -> str:
    problems = row.get("check_robot", [])
    if not problems:
        return "ready"
    level = "refused" if any(p["level"] == "refused" for p in problems) else "warnings"
    return f"{level}: " + ", ".join(dict.fromkeys(p["joint"] for p in problems))


def render(record: dict) -> str:
    d = record["data"]
    limits = d["limits_px"]
    s = d["summary"]
    named = [r for r in d["rows"] if r["kind"] == "named"]
    generated = [r for r in d["rows"] if r["kind"] == "generated"]
    out = [
        fill(
            f"`vtrack simulate`'s closed loop (ROS-free) with the shipped config/controller.yaml, "
            f"the 4 cm, 0.3 Hz circle 0.45 m along the optical axis at q0, "
            f"{d['duration_s']:g} s, RMS image error over the second half; an arm passes with "
            f"≤ {limits['1']:g} px with the exact model and ≤ {limits['0.5']:g} px with every "
            f"dynamic parameter × 0.5. Named arms (config/robots/, example-robot-data's URDFs "
            f"as installed): {s['named']['ok_1x']} of {s['named']['arms']} pass exact, "
            f"{s['named']['ok_0.5x']} at 0.5×. Generated arms (test/arm_factory.py): "
            f"{s['generated']['ok_1x']} of {s['generated']['arms']} pass exact, "
            f"{s['generated']['ok_0.5x']} at 0.5×."
        ),
        "",
        "| arm | joints | exact: RMS px | 0.5×: RMS px | check-robot before the run |",
        "|---|---|---|---|---|",
    ]
    for row in named:
        if not row["runs"]:
            out.append(f"| {row['arm']} | — | {row['cause']} | — | — |")
            continue
        out.append(
            f"| {row['arm']} | {row.get('joints', '—')} | {_cell(_run(row, 1.0))} | "
            f"{_cell(_run(row, 0.5))} | {_said(row)} |"
        )
    families: dict[str, list[dict]] = {}
    for row in generated:
        families.setdefault(row["family"], []).append(row)
    if families:
        out += ["", "| generated family | arms | pass exact | pass 0.5× |", "|---|---|---|---|"]
    for family, rows in families.items():
        ok = [sum(bool(_run(r, k) and _run(r, k)["ok"]) for r in rows) for k in (1.0, 0.5)]
        out.append(f"| {family} | {len(rows)} | {ok[0]} | {ok[1]} |")
    failed = [(r, x) for r in named + generated for x in r["runs"] if not x["ok"]]
    if failed:
        out += ["", "Runs that fail:", "",
                "| arm | family, joints | parameters | cause | check-robot before the run |",
                "|---|---|---|---|---|"]  # fmt: skip
        for row, run in failed:
            family = f"{row['family']}, {row['joints']}" if "family" in row else row["joints"]
            out.append(
                f"| {row['arm']} | {family} | {run['param_scale']:g}× | {run['cause']} | "
                f"{_said(row)} |"
            )
    return "\n".join(out)
