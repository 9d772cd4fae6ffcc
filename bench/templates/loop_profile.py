"""CPU per control period of each process of a lockstep `vtrack demo`, and where the main
thread's goes (bench/loop_profile.py)."""

from __future__ import annotations

import math
import statistics
from collections import defaultdict

from templates.fmt import fill


def ms(x: float) -> str:
    return "—" if math.isnan(x) else f"{x:.2f}"


def table(d: dict) -> str:
    runs, categories = d["runs"], list(d["categories"])
    names = [n for n in d["nodes"] if any(r["cpu"].get(n) for r in runs)]
    head = ["process", "CPU ms/period", "main thread", "DDS threads", "other threads", *categories]
    rows, total = [], []
    for name in names:
        per = defaultdict(list)
        for r in runs:
            c = r["cpu"].get(name)
            if not c or r["periods"] <= 0:
                continue
            k = 1e3 / r["periods"]
            for kind in ("main", "dds", "threads"):
                per[kind].append(c[kind] * k)
            per["total"].append(sum(c.values()) * k)
            counts = r["samples"].get(name, {})
            active = sum(counts.values())
            for cat in categories:
                share = counts.get(cat, 0) / active if active else math.nan
                per[cat].append(share * c["main"] * k)
        med = {k: statistics.median(v) for k, v in per.items()}
        total.append(med["total"])
        rows.append(
            [name, f"**{ms(med['total'])}**", ms(med["main"]), ms(med["dds"]),
             ms(med["threads"]), *(ms(med[c]) for c in categories)]
        )  # fmt: skip
    rows.append(["**all**", f"**{ms(sum(total))}**", *[""] * (len(head) - 2)])
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    return "\n".join(lines + ["| " + " | ".join(r) + " |" for r in rows])


def render(record: dict) -> str:
    d = record["data"]
    runs = d["runs"]
    rtfs = [r["summary"]["real_time_factor"] for r in runs]
    per_run = "; ".join(
        f"RTF {r['summary']['real_time_factor']:.2f} ({r['summary']['run_wall_s']:.1f} s wall, "
        f"start-up {r['summary']['startup_wall_s']:.1f} s, bag complete "
        f"{r['summary']['recording_complete']}, exit {r['status']}, load {r['load'][0]} → "
        f"{r['load'][1]})"
        for r in runs
    )
    opts = " ".join(d["options"])
    intro = (
        ("" if d["label"] == "current" else f"{d['label']}: ")
        + f"{len(runs)} run(s) of `vtrack demo --duration {d['duration_s']:g}"
        f"{' ' + opts if opts else ''}` in lockstep (start-up excluded); median real-time "
        f"factor **{statistics.median(rtfs):.2f}**. Runs: {per_run}. CPU milliseconds per 10 ms "
        "control period (medians over the runs; /proc per thread; the main thread split by "
        "py-spy's active samples, 100 Hz; a publish is overstated against the rest, see the "
        "bench's docstring):"
    )
    legend = "\n".join(f"- {k}: {v}" for k, v in d["categories"].items())
    return "\n\n".join([fill(intro), table(d), "Categories:\n\n" + legend])
