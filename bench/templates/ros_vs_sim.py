"""The whole ROS 2 stack in lockstep against the ROS-free loop (bench/ros_vs_sim.py)."""

from __future__ import annotations

from templates.fmt import fill, num


def diff(a: float | None, b: float | None) -> str:
    return "—" if a is None or b is None else f"{a - b:+.3f}"


def row(r: dict) -> str:
    ros, sim = r["ros"] or {}, r["sim"]
    r_rms, r_max = ros.get("image_error_rms_px"), ros.get("image_error_max_px")
    s_rms, s_max = sim["image_error_rms_px"], sim["image_error_max_px"]
    verdict = "yes" if ros.get("diverged") else "no" if ros else f"no result (exit {r['ros_exit']})"
    return (
        f"| {r['controller']} | {r['trajectory']} | {num(r_rms, 3)} | {num(r_max)} | "
        f"{num(s_rms, 3)} | {num(s_max)} | {diff(r_rms, s_rms)} | {diff(r_max, s_max)} | "
        f"{verdict} / {'yes' if sim['diverged'] else 'no'} | "
        f"{ros.get('recording_complete', '—')} | {num(ros.get('real_time_factor'))} |"
    )


def render(record: dict) -> str:
    d = record["data"]
    ratios = [
        abs(r["ros"]["image_error_rms_px"] - r["sim"]["image_error_rms_px"])
        / r["sim"]["image_error_rms_px"]
        for r in d["rows"]
        if r["ros"]
        and r["ros"]["image_error_rms_px"] is not None
        and r["sim"]["image_error_rms_px"]
    ]
    intro = (
        f"{d['robot']}: each run {d['duration_s']:g} s, errors over t ≥ {d['settle_s']:g} s. "
        "ROS: `vtrack demo` in lockstep (PyBullet arm, rendered camera, vision node, controller "
        "node, recorder); ROS-free: `vtrack simulate` (ideal projection, midpoint plant); same "
        "gains (config/controller.yaml) and target motion."
    )
    worst = f"{100 * max(ratios):.0f} %" if ratios else "— (no pair measured)"
    return "\n".join([
        fill(intro),
        "",
        "| controller | target | ROS RMS px | ROS max px | ROS-free RMS px | ROS-free max px "
        "| Δ RMS px | Δ max px | diverged ROS / ROS-free | ROS bag complete "
        "| ROS real-time factor (lockstep, start-up excluded) |",
        "|" + "---|" * 11,
        *(row(r) for r in d["rows"]),
        "",
        f"Largest relative RMS difference: {worst} (Δ = ROS − ROS-free; goal: within 10 %).",
    ])  # fmt: skip
