"""Vision, renderer, bridge and whole-demo speed, and each process's memory (bench/speed.py)."""

from __future__ import annotations

from templates.fmt import fill, num


def table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return "\n".join(lines + ["| " + " | ".join(r) + " |" for r in rows])


def vision(v: dict) -> tuple[str, str]:
    rows = [
        [r["image"], f"{r['diameter_px']:.0f}", r["search"], f"{r['median_ms']:.3f}",
         f"{r['p99_ms']:.3f}"]
        for r in v["detector"]
    ]  # fmt: skip
    (i50, i99), (t50, t99) = v["callback_to_publish_ms"], v["publish_to_receipt_ms"]
    text = (
        fill(
            f"**Vision**, detector per frame (rgb8, red target on texture, noise σ = 5, "
            f"{v['frames']} frames a row, best of {v['repeat']} runs; window = the node's "
            "prediction window):"
        )
        + "\n\n"
        + table(["image", "target diameter px", "search", "median ms", "p99 ms"], rows)
        + "\n\n"
        + fill(
            f"Vision node in-process, 640x400 at 100 Hz for {v['node_seconds']:g} s: "
            f"{v['features_received']} features of {v['images_sent']} images; callback → "
            f"publish {i50:.3f} ms median ({i99:.3f} p99), publish → feature received "
            f"{t50:.3f} ms median ({t99:.3f} p99)."
        )
    )
    goals = []
    for mode, goal in v["goals_ms"].items():
        worst = max(
            r["median_ms"] for r in v["detector"] if r["image"] == "640x400" and r["search"] == mode
        )
        goals.append(
            f"{mode} ≤ {goal:g} ms: {'met' if worst <= goal else 'NOT met'} ({worst:.3f} ms)"
        )
    return text, "- vision at 640x400 (median, worst target size): " + "; ".join(goals)


def bridge(b: dict) -> tuple[str, str]:
    rows = [
        ["fast renderer [frames/s]", f"{b['fast_fps']:.0f}"],
        ["fast renderer + noise σ 3 [frames/s]", f"{b['fast_noise_fps']:.0f}"],
        ["fast renderer + motion blur [frames/s]", f"{b['fast_blur_fps']:.0f}"],
        ["TinyRenderer, whole scene [frames/s]", f"{b['tiny_fps']:.0f}"],
        ["physics steps/s (3 joints, armature)", f"{b['physics_steps_per_s']:.0f}"],
        ["world alone, 1 kHz physics + 100 frames/s [× real time]", f"{b['world_rtf']:.1f}"],
        ["bridge node, lockstep, zero responder [× real time]",
         f"{b['bridge_rtf']:.1f} ({b['bridge_timeouts']} timeouts)"],
        ["bridge node, lockstep, + image subscriber [× real time]",
         f"{b['bridge_image_rtf']:.1f} ({b['bridge_image_timeouts']} timeouts)"],
    ]  # fmt: skip
    text = (
        fill(
            f"**Bridge** (640x400, 1 kHz physics, 10 ms period; node runs {b['seconds']:g} sim "
            f"s; fast renderer and the bridge with an image subscriber: best of {b['repeat']} "
            "runs):"
        )
        + "\n\n"
        + table(["what", "value"], rows)
    )
    fast, rtf = b["fast_fps"], b["bridge_image_rtf"]
    goal = (
        f"- fast renderer ≥ {b['goal_fps']:g} frames/s: "
        f"{'met' if fast >= b['goal_fps'] else 'NOT met'} ({fast:.0f}); bridge ≥ "
        f"{b['goal_bridge_rtf']:g}× real time in lockstep (with the image subscriber): "
        f"{'met' if rtf >= b['goal_bridge_rtf'] else 'NOT met'} ({rtf:.1f}×)"
    )
    return text, goal


def demos(d: dict) -> str:
    lock, rt = d["lockstep"], d["realtime"]
    s = lock["summary"]
    if s is None:
        out = [f"`vtrack demo` (lockstep) wrote no summary (exit {lock['exit']})."]
    else:
        out = [
            fill(
                f"**Demo**: `vtrack demo --duration {d['demo_s']:g}` (lockstep, paper controller, "
                f"0.3 Hz circle; exit {lock['exit']}): real-time factor "
                f"**{num(s['real_time_factor'])}** ({num(s['run_wall_s'], 1)} s wall for the run, "
                f"{num(s['startup_wall_s'], 1)} s start-up), image error "
                f"{num(s['image_error_rms_px'], 3)} px RMS / {num(s['image_error_max_px'])} px max "
                f"after {num(s['settle_s'], 1)} s, bag complete: {s['recording_complete']}."
            )
        ]
    timer, r = rt["timer"], rt["summary"]
    if timer is None:
        out += ["", f"`vtrack demo --realtime` recorded no controller timing (exit {rt['exit']})."]
    else:
        tracked = (
            "no summary"
            if r is None
            else f"{'**diverged**' if r['diverged'] else 'tracked'}, image error "
            f"{num(r['image_error_rms_px'])} px RMS after {num(r['settle_s'], 1)} s"
        )
        stats = [f"{timer[k]:.3f}" for k in ("p50_ms", "p99_ms", "max_ms")] + [str(timer["missed"])]
        out += [
            "",
            fill(
                f"Real-time mode, `vtrack demo --realtime --duration {d['jitter_s']:g}` (exit "
                f"{rt['exit']}; {tracked}): period of the controller's 100 Hz timer over "
                f"{timer['periods']} periods (/vtrack/timing):"
            ),
            "",
            table(["p50 ms", "p99 ms", "max ms", "missed periods"], [stats]),
        ]
    rows = [[n, num(a, 0), num(b, 0)] for n, (a, b) in d["peak_mib"].items()]
    out += ["", "Peak memory (VmHWM) of each process of the demo runs:", ""]
    out.append(table(["process", "lockstep MiB", "realtime MiB"], rows))
    return "\n".join(out)


def render(record: dict) -> str:
    d = record["data"]
    v_text, v_goal = vision(d["vision"])
    b_text, b_goal = bridge(d["bridge"])
    return "\n\n".join([v_text, b_text, demos(d["demos"]), "Goals:\n\n" + v_goal + "\n" + b_goal])
