"""How much delay the loop tolerates, ROS-free (bench/timing.py): a table per cell and goals."""

from __future__ import annotations

import math

from templates.fmt import fill


def span(values: list[float | None], digits: int = 2) -> str:
    """One value, or min–max over seeds; ``—`` when none was measured."""
    vals = [v for v in values if v is not None]
    if not vals:
        return "—"
    lo, hi = (f"{v:.{digits}f}" for v in (min(vals), max(vals)))
    return lo if lo == hi else f"{lo}–{hi}"  # equal as printed: one figure


def key(r: dict) -> tuple:
    return (r["scale"], r["delay"], r["latency"], r["jitter"])


def table(rows: list[dict]) -> str:
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault(key(r), []).append(r)
    lines = [
        "| params | actuation delay ms | camera latency frames | jitter ms | runs | success | "
        "RMS px | max px | diverged |",
        "|" + "---|" * 9,
    ]
    for (scale, delay, latency, jitter), rs in groups.items():
        lines.append(
            f"| {scale:g}× | {delay * 1000:g} | {latency} | {jitter * 1000:g} | {len(rs)} | "
            f"{sum(r['ok'] for r in rs)}/{len(rs)} | {span([r['rms'] for r in rs], 3)} | "
            f"{span([r['max'] for r in rs])} | {sum(r['diverged'] for r in rs)} |"
        )
    return "\n".join(lines)


def goals(d: dict) -> list[str]:
    rows, jitter = d["rows"], d["jitter_s"]

    def worst(scale: float, delay: float, latency: int) -> float:
        rs = [r for r in rows if key(r) == (scale, delay, latency, jitter)]
        return max(math.inf if r["rms"] is None or r["diverged"] else r["rms"] for r in rs)

    out = []
    for scale, bound in ((1.0, 1.0), (0.5, 2.0)):
        rms = worst(scale, 0.01, 2)
        out.append(
            f"- 10 ms actuation delay + 2 frames latency + jitter, {scale:g}× parameters, "
            f"≤ {bound:g} px RMS on every seed: {'met' if rms <= bound else 'NOT met'} "
            + (f"(worst {rms:.3g} px)" if math.isfinite(rms) else "(a run diverged)")
        )
    for scale in d["param_scales"]:
        fine = [
            delay
            for delay in d["delays_s"]
            if all(r["ok"] for r in rows if r["scale"] == scale and r["delay"] <= delay)
        ]
        out.append(
            f"- {scale:g}× parameters: every run succeeds up to an actuation delay of "
            + (f"{max(fine) * 1000:g} ms" if fine else "— (not even without delay)")
            + " (all latencies, with and without jitter)"
        )
    largest = max(d["delays_s"])
    at = [r for r in rows if r["delay"] == largest]
    div = sum(r["diverged"] for r in at)
    out.append(
        f"- {largest * 1000:g} ms actuation delay does not diverge: "
        f"{'met' if not div else 'NOT met'} ({div} of {len(at)} runs diverged)"
    )
    return out


def render(record: dict) -> str:
    d = record["data"]
    intro = (
        "`vtrack simulate`'s closed loop in lockstep: the reference cell (4 cm, 0.3 Hz circle, "
        f"paper controller, x̂(0) on the ray at the true depth), {d['duration_s']:g} s runs, "
        f"errors over t ≥ {d['settle_s']:g} s; a command acts on the plant `actuation delay` + "
        "jitter after its sample (physics-step resolution, 1 ms), jitter uniform in "
        f"[0, {d['jitter_s'] * 1000:g} ms] per tick, {d['seeds']} seeds where jittered. "
        f"Success: not diverged and ≤ {d['success_rms_px']:g} px RMS. Gains: {d['config']}. "
        "The ROS bridge on the wall clock is the real-time section's."
    )
    return "\n".join([fill(intro), "", table(d["rows"]), "", "Goals:", *goals(d)])
