"""The lockstep chain's ROS 2 messaging alone, no work in any node (bench/chain_floor.py)."""

from __future__ import annotations

from templates.fmt import fill


def roles_text(d: dict, composed: bool, values: dict[str, float], fmt: str) -> str:
    """Per-process figures of one run, in the roles' order (composed: the one process)."""
    if composed:
        return format(values["composed"], fmt)
    return " / ".join(format(values[r], fmt) for r in d["roles"] if r in values)


def render(record: dict) -> str:
    d = record["data"]
    head = ["configuration", "median ms/period", "p90 ms", "RTF ceiling (10 ms / mean)",
            "RTF per run", "CPU ms/period: bridge", "vision", "controller", "recorder",
            "all processes", "cores busy"]  # fmt: skip
    rows, per_run, notes = [], [], []
    for c in d["configs"]:
        s, label = c["summary"], c["label"]
        if s is None:
            rows.append([label, "no run completed", *[""] * (len(head) - 2)])
            continue
        cpu = s["cpu"]
        per_role = (
            ["(one process)", "", "", ""]
            if c["composed"]
            else [f"{cpu[r]:.2f}" if r in cpu else "—" for r in d["roles"]]
        )
        rows.append([
            label, f"**{s['median']:.3f}**", f"{s['p90']:.3f}", f"**{s['rtf']:.1f}x**",
            " / ".join(f"{x:.1f}" for x in s["rtf_runs"]), *per_role, f"{s['cpu_total']:.2f}",
            f"{s['cpu_total'] / s['mean']:.2f}",
        ])  # fmt: skip
        for i, r in enumerate(c["runs"]):
            per_run.append([
                label, str(i + 1), f"{r['median_ms']:.3f}", f"{r['mean_ms']:.3f}",
                roles_text(d, c["composed"], r["cpu"], ".2f"),
                roles_text(d, c["composed"], r["faults"], ".0f"),
            ])  # fmt: skip
        if len(c["runs"]) < d["runs"]:
            notes.append(f"{label}: {d['runs'] - len(c['runs'])} run(s) failed")
        if s["stale"]:
            notes.append(f"{label}: {s['stale']} effort commands of another period")
        if s["recorded"]:
            each = " / ".join(str(t) for t in s["recorded"])
            notes.append(
                f"{label}: up to its drain of the last effort command, the recorder took {each} "
                f"messages ({s['recorded'][-1] / (d['warmup'] + d['periods']):.2f} per period) "
                f"on {s['recorded_topics']} topics"
            )
    table = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    table += ["| " + " | ".join(r) + " |" for r in rows]
    head2 = ["configuration", "run", "median ms", "mean ms",
             "CPU ms/period (bridge / vision / controller / recorder)",
             "minor page faults/period (same order)"]  # fmt: skip
    table2 = ["| " + " | ".join(head2) + " |", "|" + "---|" * len(head2)]
    table2 += ["| " + " | ".join(r) + " |" for r in per_run]
    tunables = f" with `GLIBC_TUNABLES={d['glibc_tunables']}`" if d["glibc_tunables"] else ""
    text = [
        fill(
            f"{d['periods']} measured periods after {d['warmup']} of warm-up, {d['runs']} run(s) "
            f"per configuration, alternating{tunables}. The wall time of one 10 ms control period "
            "of the lockstep chain when no process does any work but its messaging: the bridge "
            "publishes the period's messages (a 768 kB rgb8 image, its camera_info, /clock, "
            "joint states, ground truth), the vision node answers the image with a feature, the "
            "controller answers it with the effort command (then its state topics), and the "
            "bridge waits for that command before the next period; same topics, types, sizes, "
            "QoS, publish order and Fast DDS profile as the nodes, no physics, rendering, "
            "detection or control. The lockstep loop's real-time factor cannot exceed 10 ms / "
            "this period (the RTF ceiling). Median and p90 are pooled over the runs; CPU is "
            "utime + stime of each process between the first and the last measured period, "
            "median over the runs; cores busy: all processes' CPU per period / the mean period "
            f"(of the machine's {d['cores']})."
        ),
        "\n".join(table),
        "Per run (minor page faults from /proc over the same periods):",
        "\n".join(table2),
    ]
    if notes:
        text.append(fill("Notes: " + "; ".join(notes) + "."))
    return "\n\n".join(text)
