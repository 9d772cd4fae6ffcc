"""A plant that is not the model, and where the observer matters (bench/accuracy.py --part
robustness)."""

from __future__ import annotations

from templates.fmt import diverged, fill, mm, num, rms, yes

OBSERVER_MATTERS = 1.2  # no_observer's RMS this × paper's (and 0.05 px more) counts as worse


def plant_table(rows: list[dict]) -> str:
    head = (
        "| plant | seed | controller | RMS px | max px | torque peak N m | diverged | φ̂ physical "
        "| φ̂ Coulomb at the end N m |"
    )
    lines = [head, "|" + "---|" * 9]
    for r in rows:
        c = r["coulomb_end"]
        lines.append(
            f"| {r['cell']} | {r.get('seed', 0)} | {r['controller']} | "
            f"{num(r['image_error_rms_px'], 3)} | {num(r['image_error_max_px'])} | "
            f"{num(r['torque_peak_nm'])} | {diverged(r['diverged'])} | {yes(r['phi_physical'])} | "
            f"{'—' if c is None else ', '.join(f'{v:.4f}' for v in c)} |"
        )
    return "\n".join(lines)


def observer_table(rows: list[dict]) -> str:
    head = ("| cell | controller | RMS px | max px | |x̂ − x| start mm | |x̂ − x| RMS mm | "
            "|x̂ − x| end mm | < 5 mm from s | diverged |")  # fmt: skip
    lines = [head, "|" + "---|" * 9]
    for r in rows:
        conv = r["x_hat_converged_s"]
        lines.append(
            f"| {r['cell']} | {r['controller']} | {num(r['image_error_rms_px'], 3)} | "
            f"{num(r['image_error_max_px'])} | {mm(r['x_hat_error_initial_m'])} | "
            f"{mm(r['x_hat_error_rms_m'])} | {mm(r['x_hat_error_final_m'])} | "
            f"{'never' if conv is None else f'{conv:.2f}'} | {diverged(r['diverged'])} |"
        )
    return "\n".join(lines)


def goals(plant: list[dict], observer: list[dict]) -> list[str]:
    out = []
    by = {(r.get("seed", 0), r["controller"]): r for r in plant if r["cell"] == "all of them"}
    seeds = sorted({s for s, _ in by})
    paper = [rms(by[(s, "paper")]) for s in seeds]
    ratio = [rms(by[(s, "no_adaptation")]) / max(rms(by[(s, "paper")]), 1e-9) for s in seeds]
    ok = max(paper) <= 2.0 and min(ratio) >= 5.0
    out.append(
        "- parameter errors, Coulomb friction and the differentiated encoder velocity together, "
        f"0.3 Hz circle, every seed: paper ≤ 2 px RMS and ≥ 5× better than no_adaptation: "
        f"{'met' if ok else 'NOT met'} (paper {max(paper):.3g} px worst, ratio "
        f"{min(ratio):.1f}× smallest)"
    )
    p5 = next(
        r
        for r in observer
        if r["cell"] == "circle, x̂(0) 5 cm off the ray" and r["controller"] == "paper"
    )
    conv = p5["x_hat_converged_s"]
    out.append(
        "- x̂(0) 5 cm off the ray: paper converges and |x̂ − x| falls below 5 mm: "
        + ("met" if conv is not None and not p5["diverged"] else "NOT met")
        + (f" (at t = {conv:.2f} s, {mm(p5['x_hat_error_final_m'])} mm at the end)"
           if conv is not None else "")
    )  # fmt: skip
    cells: dict[str, dict[str, dict]] = {r["cell"]: {} for r in observer}
    for r in observer:
        cells[r["cell"]][r["controller"]] = r
    worse = [
        f"{c} ({num(rms(v['no_observer']), 3)} vs {num(rms(v['paper']), 3)} px)"
        for c, v in cells.items()
        if rms(v["no_observer"]) > OBSERVER_MATTERS * rms(v["paper"])
        and rms(v["no_observer"]) > rms(v["paper"]) + 0.05
    ]
    out.append(
        f"- cells where no_observer tracks worse than paper (RMS > {OBSERVER_MATTERS:g}× and "
        f"+0.05 px): " + ("; ".join(worse) if worse else "none of these; the image error does "
                          "not depend on x̂ here, only the 3-D estimate does")
    )  # fmt: skip
    bad = [f"{r['cell']} ({r['controller']}, seed {r.get('seed', 0)})"
           for r in plant + observer if r["phi_physical"] is False]  # fmt: skip
    out.append(
        f"- φ̂ physical at the end of every run ({len(plant) + len(observer)} runs): "
        + ("yes" if not bad else f"NOT in {len(bad)}, e.g. " + "; ".join(bad[:3]))
    )
    return out


def render(record: dict) -> str:
    d = record["data"]
    e, a = d["plant_error"], d["approach"]
    plant = (
        f"`vtrack simulate` on {d['robot']}, the 0.3 Hz circle, {d['duration_s']:g} s runs, "
        f"errors over t ≥ {d['settle_s']:g} s, with a plant whose every dynamic parameter "
        "(mass, COM, principal second moments and axes per body, armature, viscous friction) is "
        f"off by an independent random factor in [{1 - e['param_error']:g}, "
        f"{1 + e['param_error']:g}] (seeded, physically consistent), Coulomb friction "
        f"{e['coulomb']:g} N m on every joint, a {e['encoder_bits']}-bit-per-revolution encoder "
        "and the joint velocity differentiated from it over the 10 ms period (`vtrack simulate "
        f"--param-error {e['param_error']:g} --coulomb {e['coulomb']:g} --encoder-bits "
        f"{e['encoder_bits']} --velocity-source {e['velocity_source']} --seed N`). The "
        "controller's model is the URDF's, whose Coulomb friction is 0: φ̂ holds a Coulomb "
        "parameter per joint (regressor column sat(q̇_r/ε), ε = 0.02 rad/s, adapting from 0 "
        "with the scale floor `coulomb_scale`; last column: what it adapted to, against the "
        f"plant's {e['coulomb']:g} N m; the plant's dry friction is a stick–slip model, not the "
        "smooth sign). Below them each effect alone (seed 0), and all of them with the paper's "
        "K3 sgn(s_q) term switched on."
    )
    observer = (
        "paper against no_observer (x̂ frozen at x̂(0)). `x̂(0) M cm off`: on the first "
        "measured ray at the true depth, then moved M cm perpendicular to it "
        "(`--x-hat-offset`); `0.5× depth`: on the ray at half the true depth. "
        f"Approaching/receding: ±{a['amplitude_m'] * 100:g} cm along the optical axis at "
        f"{a['frequency_hz']:g} Hz with the 4 cm, 0.3 Hz circle across the view. |x̂ − x| "
        "compares x̂ after each step with the target at the time it estimates (RMS over the "
        "same t as the image error); '< 5 mm from' is the time after which it stays below 5 mm. "
        "The observer (30)-(32) drives ξ = B[x̂; 1] to 0, i.e. x̂ onto the measured ray: it "
        "corrects an error across the ray, not one along it (the depth), unless the camera's "
        "motion makes the depth observable."
    )
    return "\n".join(
        [
            fill("**Plant ≠ model.** " + plant),
            "",
            plant_table(d["plant"]),
            "",
            fill("**Where the observer matters.** " + observer),
            "",
            observer_table(d["observer"]),
            "",
            "Goals:",
            *goals(d["plant"], d["observer"]),
        ]
    )
