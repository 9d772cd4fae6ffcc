"""The controller core's step per arm and controller type (bench/controller_speed.py)."""

from __future__ import annotations

from templates.fmt import fill


def render(record: dict) -> str:
    d = record["data"]
    lines = [
        "| robot | controller | step p50 [ms] | step p99 [ms] | +rates p50 [ms] | "
        "+rates p99 [ms] |",
        "|---|---|---|---|---|---|",
    ]
    paper = {}
    for r in d["rows"]:
        lines.append(
            f"| {r['robot']} | {r['controller']} | {r['step_p50_ms']:.3f} | "
            f"{r['step_p99_ms']:.3f} | {r['period_p50_ms']:.3f} | {r['period_p99_ms']:.3f} |"
        )
        if r["controller"] == "paper":
            paper[r["robot"]] = r["step_p50_ms"]
    intro = (
        f"`TrackingController.step` alone and the node's whole period work (`FeatureRates.at` "
        f"with the image Jacobian, then `step`), {d['steps']} periods per arm and controller "
        "on a moving target seen from a moving arm, one process (the machine is shared: "
        "upper bounds)."
    )
    slow = [
        f"{r['robot']} {r['controller']}"
        for r in d["rows"]
        if r["step_p50_ms"] > d["goal_median_ms"] or r["step_p99_ms"] > d["goal_p99_ms"]
    ]
    goals = [
        f"- step median ≤ {d['goal_median_ms']:g} ms and p99 ≤ {d['goal_p99_ms']:g} ms: "
        + ("met" if not slow else "NOT met by " + ", ".join(slow))
    ]
    if "panda" in paper and "arm3dof" in paper:
        ratio = paper["panda"] / paper["arm3dof"]
        goals.append(
            f"- 7-DOF Panda paper step / 3-DOF step: {ratio:.2f}× "
            f"({'met' if ratio <= 2 else 'NOT met'}: goal ≤ 2×)"
        )
    return "\n".join([fill(intro), "", *lines, "", "Goals:", *goals])
