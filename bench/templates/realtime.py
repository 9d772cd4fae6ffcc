"""`vtrack demo --realtime` repeated, or its delay × latency matrix (bench/realtime.py)."""

from __future__ import annotations

import json

from templates.fmt import fill


def _num(v: float | None, fmt: str) -> str:
    return "—" if v is None else format(v, fmt)


def runs_table(rows: list[dict]) -> str:
    lines = [
        "| mode | run | RMS px | max px | diverged | periods missed | RTF | slipped s | "
        "load (1 min) | note |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['mode']} | {r['run'] + 1} | "
            f"{_num(r['rms'], '.3f')} | {_num(r['max'], '.3f')} | {r['diverged']} | "
            f"{_num(r['missed'], 'd')} | {_num(r['rtf'], '.3f')} | {_num(r['slipped'], '.3f')} | "
            f"{r['load1']:.1f} | {r['failure'] or ''} |"
        )
    return "\n".join(lines)


def span(sel: list[dict], key: str, fmt: str) -> str:
    vals = [r[key] for r in sel if r[key] is not None]
    if not vals:
        return "—"
    lo, hi = min(vals), max(vals)
    return format(lo, fmt) if lo == hi else f"{format(lo, fmt)}–{format(hi, fmt)}"


def matrix_table(rows: list[dict]) -> str:
    lines = [
        "| mode | actuation delay ms | latency frames | success | RMS px | max px | missed | RTF |",
        "|---|---|---|---|---|---|---|---|",
    ]
    cells: dict[tuple, list[dict]] = {}
    for r in rows:
        cells.setdefault((r["mode"], r["delay"], r["latency"]), []).append(r)
    for (mode, delay, latency), sel in cells.items():
        lines.append(
            f"| {mode} | {1e3 * delay:g} | {latency} | {sum(r['ok'] for r in sel)}/{len(sel)} | "
            f"{span(sel, 'rms', '.3g')} | {span(sel, 'max', '.3g')} | "
            f"{span(sel, 'missed', 'd')} | {span(sel, 'rtf', '.2f')} |"
        )
    return "\n".join(lines)


def success_line(d: dict) -> str:
    parts = []
    for mode in d["modes"]:
        sel = [r for r in d["rows"] if r["mode"] == mode]
        if sel:
            parts.append(f"{mode} {sum(r['ok'] for r in sel)} of {len(sel)}")
    return (
        f"Success (not diverged, ≤ {d['success_rms_px']:g} px RMS after settling): "
        + ", ".join(parts)
        + "."
    )


def render(record: dict) -> str:
    d = record["data"]
    load = {
        "none": "no load of its own (other work on the machine)",
        "demo": f"a lockstep `vtrack demo` beside each run ({d['load_demos']} started)",
        "cpu": f"{d['cores']} busy processes (one per core)",
    }[d["load"]]
    text = (
        f"`vtrack demo --realtime --duration {d['duration_s']:g}` (bridge paced to the wall "
        "clock; `sync`: a controller step on each joint state, `timer`: the controller's own "
        f"timer), background: {load}. Errors over t ≥ {d['settle_s']:g} s; RTF: the achieved "
        "real-time factor."
    )
    for name, values in d["configs"].items():
        text += f" `{name}`: `{json.dumps(values)}`."
    if d["matrix"]:
        text += (
            f" Matrix: bridge `actuation_delay` × `image.latency_frames`, {d['seeds']} seed(s) "
            "a cell."
        )
        table = matrix_table(d["rows"])
    else:
        table = runs_table(d["rows"])
    return f"{fill(text)}\n\n{table}\n\n{success_line(d)}"
