"""Every named arm through the ROS 2 stack against the ROS-free loop (bench/demo_arms.py)."""

from __future__ import annotations

from templates.fmt import fill, num

DEMO_LIMIT_PX = 2.0  # the lockstep demo's RMS an arm must stay within


def verdict(ros: dict, sim: dict, within: float) -> str:
    r, s = ros.get("image_error_rms_px"), sim.get("image_error_rms_px")
    if r is None or s is None or ros.get("diverged"):
        return "**no**"
    close = abs(r - s) <= within * s
    return "yes" if r <= DEMO_LIMIT_PX and close else "**no**"


def row(r: dict, within: float) -> str:
    ros, sim = r["ros"] or {}, r["sim"]
    r_rms, s_rms = ros.get("image_error_rms_px"), sim.get("image_error_rms_px")
    ratio = "—" if r_rms is None or not s_rms else f"{(r_rms - s_rms) / s_rms:+.1%}"
    exit_note = "" if r["ros"] else f" (exit {r['ros_exit']})"
    return (
        f"| {r['arm']} | {num(r_rms, 3)}{exit_note} | {num(s_rms, 3)} | {ratio} | "
        f"{len(ros.get('lost') or [])} | {ros.get('recording_complete', '—')} | "
        f"{num(ros.get('real_time_factor'))} | {verdict(ros, sim, within)} |"
    )


def render(record: dict) -> str:
    d = record["data"]
    intro = (
        f"Each arm {d['duration_s']:g} s on the default circle, exact parameters, the shipped "
        f"config/controller.yaml, errors over t ≥ {d['settle_s']:g} s. ROS: `vtrack demo` in "
        "lockstep; ROS-free: `vtrack simulate`. An arm passes with the demo at most "
        f"{DEMO_LIMIT_PX:g} px RMS and within {d['within']:.0%} of the simulation."
    )
    head = (
        "| arm | ROS RMS [px] | ROS-free RMS [px] | ROS − ROS-free | lost spans | bag complete "
        "| real-time factor | passes |\n|---|---|---|---|---|---|---|---|"
    )
    body = "\n".join(row(r, d["within"]) for r in d["rows"])
    return f"{fill(intro)}\n\n{head}\n{body}"
