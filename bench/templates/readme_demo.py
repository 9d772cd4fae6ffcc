"""The paragraph under the quick start's figure: the default `vtrack demo`
(bench/readme_figures.py --part demo)."""

from __future__ import annotations

from templates.fmt import fill, sig


def span(values: list[int]) -> str:
    """``"1200–1201"``, or ``"1201"`` when all are equal."""
    low, high = min(values), max(values)
    return f"{low}" if low == high else f"{low}–{high}"


def render(record: dict) -> str:
    d = record["data"]
    s, traj = d["summary"], d["trajectory"]
    counts = {k: v for k, v in s["message_counts"].items() if k != "/diagnostics"}
    periods = round(s["duration_s"] / s["control_period_s"]) + 1
    full = {k: v for k, v in counts.items() if v >= periods}
    others = "".join(f", {v} on `{k}`" for k, v in counts.items() if k not in full)
    outcome = "diverged" if s["diverged"] else "converged"
    missed = s["control_periods_missed"]
    return fill(
        f"The default `vtrack demo` ({s['duration_s']:.0f} s, {traj['amplitude'] * 100:g} cm "
        f"{traj['kind']} at {traj['frequency']:g} Hz, {d['depth_m']:.2f} m in front of the "
        f"camera, {s['controller']} controller, {s['time_mode']}) {outcome}: image error "
        f"{sig(s['image_error_rms_px'])} px RMS and {sig(s['image_error_max_px'])} px max over "
        f"t ≥ {s['settle_s']:g} s, settled below {s['settle_threshold_px']:g} px after "
        f"{sig(s['settle_time_s'])} s, torque peak {s['torque_peak_nm']:.2f} N m, "
        f"{'no' if missed == 0 else missed} control period{'' if missed == 1 else 's'} missed; "
        f"the bag holds {span(list(full.values()))} messages on each of its {len(full)} 100 Hz "
        f"topics{others} ({periods} periods"
        f"{', complete' if s.get('recording_complete') else ', INCOMPLETE'}). Real-time factor "
        f"{s['real_time_factor']:.2f} ({s['run_wall_s']:.1f} s wall for the run, "
        f"{s['startup_wall_s']:.1f} s start-up, {d['command_wall_s']:.0f} s for the whole "
        "command). (a) the image errors, (b) the estimated object position x̂ (solid) against "
        "the truth (dashed), (c) the estimated parameters."
    )
