"""The accuracy matrix of one arm (bench/accuracy.py --part matrix): every controller in every
cell, and whether the goals hold."""

from __future__ import annotations

from templates.fmt import diverged, fill, num, rms


def table(rows: list[dict]) -> str:
    head = "| cell | controller | RMS px | max px | settle s | torque peak N m | diverged |"
    lines = [head, "|" + "---|" * 7]
    for r in rows:
        lines.append(
            f"| {r['cell']} | {r['controller']} | {num(r['image_error_rms_px'], 3)} | "
            f"{num(r['image_error_max_px'])} | {num(r['settle_time_s'])} | "
            f"{num(r['torque_peak_nm'])} | {diverged(r['diverged'])} |"
        )
    return "\n".join(lines)


def goals(rows: list[dict], moving: list[str]) -> list[str]:
    by = {(r["cell"], r["controller"]): rms(r) for r in rows}
    out = []
    bad = [r["cell"] for r in rows if r["controller"] == "paper" and r["diverged"]]
    out.append(
        f"- paper converges in every cell: {'met' if not bad else 'NOT met: ' + ', '.join(bad)}"
    )
    ratios = {c: by[(c, "kinematic_ibvs")] / max(by[(c, "paper")], 1e-9) for c in moving}
    worst = min(ratios, key=ratios.__getitem__)
    out.append(
        f"- moving targets, paper ≥ 20× below kinematic IBVS: "
        f"{'met' if ratios[worst] >= 20 else 'NOT met'} "
        f"(smallest ratio {ratios[worst]:.0f}× on {worst})"
    )
    ref = by[("circle 0.3 Hz (ref)", "paper")]
    for cell in ("params 0.5x", "params 1.5x"):
        p, n = by[(cell, "paper")] / ref, by[(cell, "no_adaptation")] / ref
        out.append(
            f"- {cell}: paper within 2× of exact ({p:.2f}×): {'met' if p <= 2 else 'NOT met'}; "
            f"no_adaptation {n:.1f}× ({'outside 2× as expected' if n > 2 else 'NOT outside 2×'})"
        )
    nl = by[("noise + latency", "paper")]
    out.append(
        f"- noise + latency on the 0.3 Hz circle ≤ 2 px RMS: {'met' if nl <= 2 else 'NOT met'} "
        f"({nl:.2f} px)"
    )
    half = by[("params 0.5x", "paper")]
    out.append(
        f"- circle ≤ 1 px RMS with exact parameters: {'met' if ref <= 1 else 'NOT met'} "
        f"({ref:.3f} px); ≤ 2 px with 0.5× parameters: {'met' if half <= 2 else 'NOT met'} "
        f"({half:.3f} px)"
    )
    gain = by[("params 0.5x", "no_adaptation")] / max(half, 1e-9)
    out.append(
        f"- 0.5× parameters: paper ≥ 10× below no_adaptation: "
        f"{'met' if gain >= 10 else 'NOT met'} ({gain:.0f}×)"
    )
    beyond = [f"{r['cell']} ({r['controller']})" for r in rows if r["joint_limit_excess_rad"]]
    out.append(
        "- no joint beyond its URDF limits in any run: "
        + ("met" if not beyond else "NOT met: " + ", ".join(beyond))
    )
    physical = all(r["phi_physical"] is not False for r in rows)
    out.append(f"- φ̂ physical at the end of every run: {'yes' if physical else 'NOT in every run'}")
    return out


def render(record: dict) -> str:
    d = record["data"]
    intro = (
        f"`vtrack simulate`'s closed loop on {d['robot']}: each run {d['duration_s']:g} s at "
        f"100 Hz control, 1 kHz plant; errors over t ≥ {d['settle_s']:g} s. One factor changed "
        "at a time from the reference cell (4 cm, 0.3 Hz circle at 0.45 m, exact parameters, "
        "x̂(0) on the first ray at the true depth, ideal measurement). Gains: "
        f"{d['config']} for every controller (kinematic IBVS uses λ and ibvs_kv)."
    )
    return "\n".join(
        [fill(intro), "", table(d["rows"]), "", "Goals:", *goals(d["rows"], d["moving"])]
    )
