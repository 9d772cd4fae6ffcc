"""How fast `vtrack simulate`'s loop runs (bench/loop_profile.py --simulate N): real-time factor
on CPU and on wall time per run, and where the CPU goes."""

from __future__ import annotations

import statistics

from templates.fmt import fill


def render(record: dict) -> str:
    d = record["data"]
    first = next(iter(d["runs"].values()))
    sim = first[0]["sim"]
    table = [
        "| tree | run | wall s | CPU s | RTF wall | RTF CPU | CPU share | load (1 min) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    lines = []
    for name, rs in d["runs"].items():
        for i, r in enumerate(rs):
            table.append(
                f"| {name} | {i + 1} | {r['wall']:.2f} | {r['cpu']:.2f} | {sim / r['wall']:.1f} "
                f"| {sim / r['cpu']:.1f} | {100 * r['cpu'] / r['wall']:.0f} % | {r['load']:.1f} |"
            )
        wall = statistics.median(r["wall"] for r in rs)
        cpu = statistics.median(r["cpu"] for r in rs)
        what = "" if name == "this tree" else f" (`{d['baseline']}`, {d['baseline_note']})"
        lines.append(
            f"- {name}{what}: real-time factor on CPU time **{sim / cpu:.1f}×** (median; best "
            f"{sim / min(r['cpu'] for r in rs):.1f}×), on wall time {sim / wall:.1f}× (median; "
            f"the loop ran on {100 * cpu / wall:.0f} % of a core)."
        )
    intro = (
        f"`vtrack simulate` with its default settings (3-DOF arm, {sim:g} s circle, plant "
        f"1 kHz, controller 100 Hz), {len(first)} runs of `simulate.run` per tree (the loop; "
        "imports and file output excluded), each in a process of its own"
        + (", the two trees alternating so that both see the same load" if d["baseline"] else "")
        + ". The machine is shared: CPU time is what the loop costs, wall time what it got "
        "(CPU share: the fraction of a core it ran on)."
    )
    split = ["| module | own time share |", "|---|---|"]
    split += [f"| `{k}` | {100 * v:.1f} % |" for k, v in d["split"]]
    return "\n\n".join(
        [
            fill(intro),
            "\n".join(lines),
            "\n".join(table),
            "Own time per module of one more run of this tree under cProfile (its overhead "
            "inflates Python-level calls):",
            "\n".join(split),
        ]
    )
