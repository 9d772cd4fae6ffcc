"""The speed figures, one command: ``python bench/speed.py``.

    python bench/speed.py [--steps 2000] [--frames 300] [--repeat 3] [--demo 20]
                          [--jitter 60] [--out runs/results.md] [--runs runs/bench-speed]

Prints and writes into the results file (between the ``speed`` markers), with the date, the
CPU and the load average at the start and the end (other programs share the machine, so
the micro benches keep the best of ``--repeat`` runs, the least disturbed one):

- core step time p50/p99 per controller, 3-DOF arm and 6-DOF UR5
  (``bench/controller_speed.py``: ``bench_core``);
- vision ms per frame at 640x400 and 1280x800, prediction window and full image, and the
  vision node's latency (``bench/vision_speed.py``);
- renderer frames/s, physics steps/s, real-time factor of the world and of the bridge node
  in lockstep (``bench/bridge_speed.py``);
- ``vtrack demo`` in lockstep (``--demo`` sim s): its real-time factor (summary.json), and
  the peak memory (VmHWM) of each node process, sampled from /proc by command line;
- ``vtrack demo --realtime`` (``--jitter`` sim s): the period of the controller's 100 Hz
  loop from /vtrack/timing in its bag (p50, p99, max, missed periods), its peak memory,
  and whether it tracked.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import bridge_speed  # noqa: E402
import controller_speed  # noqa: E402
import vision_speed  # noqa: E402
from demo_run import run_demo, shown  # noqa: E402
from results import load_average, machine, write_section  # noqa: E402

from sim_bridge.world import ImageOptions  # noqa: E402
from vtrack_ros.analysis.bag import BagError, load  # noqa: E402
from vtrack_ros.analysis.metrics import periods_missed  # noqa: E402
from vtrack_ros.core.gains import CONTROLLER_TYPES  # noqa: E402
from vtrack_ros.nodes.runtime import use_default_dds_profile  # noqa: E402

PERIOD = 0.01  # s, the controller's 100 Hz loop
GOAL_FPS, GOAL_BRIDGE_RTF = 300.0, 3.0  # fast renderer frames/s, bridge real-time factor


def num(x: float | None, digits: int = 2) -> str:
    return "—" if x is None else f"{x:.{digits}f}"


def table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return "\n".join(lines + ["| " + " | ".join(r) + " |" for r in rows])


# --- the parts measured by the other benches ---------------------------------------------


def core(steps: int, repeat: int) -> tuple[str, list[str]]:
    rows, goals = [], []
    g50, g99 = controller_speed.GOAL_MEDIAN_MS, controller_speed.GOAL_P99_MS
    for robot in controller_speed.ROBOTS:
        for controller in CONTROLLER_TYPES:
            trials = []
            for _ in range(repeat):  # the run with the lowest median: the least disturbed
                step_s, period_s = controller_speed.bench_core(robot, controller, steps)
                trials.append([v for x in (step_s, period_s) for v in controller_speed.ms(x[10:])])
            s50, s99, p50, p99 = min(trials)
            ok = s50 <= g50 and s99 <= g99
            rows.append([robot, controller, f"{s50:.3f}", f"{s99:.3f}", f"{p50:.3f}",
                         f"{p99:.3f}", "met" if ok else "**not met**"])  # fmt: skip
            if robot == "arm3dof":
                goals.append((controller, s50, s99, ok))
    bad = [f"{c} ({a:.3f}/{b:.3f} ms)" for c, a, b, ok in goals if not ok]
    worst50, worst99 = max(g[1] for g in goals), max(g[2] for g in goals)
    verdict = "met" if not bad else "NOT met: " + ", ".join(bad)
    head = ["robot", "controller", "step p50 ms", "step p99 ms", "rates+step p50 ms",
            "rates+step p99 ms", f"goal ≤ {g50}/{g99} ms"]  # fmt: skip
    text = (
        f"Core step (`TrackingController.step`; rates+step adds the node's `FeatureRates.at`), "
        f"{steps} periods on a moving target seen from a moving arm, best of {repeat} runs:\n\n"
        + table(head, rows)
    )
    return text, [
        f"- core step ≤ {g50} ms p50 and ≤ {g99} ms p99 (3-DOF, every controller): "
        f"{verdict} (slowest p50 {worst50:.3f} ms, p99 {worst99:.3f} ms)"
    ]


def vision(frames: int, node_seconds: float, repeat: int) -> tuple[str, list[str]]:
    trials = [vision_speed.detector_rows(frames) for _ in range(repeat)]
    best = [min(row, key=lambda r: float(r[4])) for row in zip(*trials, strict=True)]
    rows = [r for r in best if r[2] == "rgb8"]
    out = [[size, diam, mode, med, p99] for size, diam, _, mode, med, p99, _ in rows]
    inside, trip, sent, got = vision_speed.node_latency(node_seconds, 100.0)
    (i50, i99), (t50, t99) = vision_speed.percentiles(inside), vision_speed.percentiles(trip)
    goals = []
    for mode, goal in vision_speed.GOALS.items():
        worst = max(float(r[4]) for r in rows if r[0] == "640x400" and r[3] == mode)
        verdict = "met" if worst <= goal else "NOT met"
        goals.append(f"{mode} ≤ {goal:g} ms: {verdict} ({worst:.3f} ms)")
    text = (
        f"Vision, detector per frame (rgb8, red target on texture, noise σ = 5, {frames} "
        f"frames a row, best of {repeat} runs; window = the node's prediction window):\n\n"
        + table(["image", "target diameter px", "search", "median ms", "p99 ms"], out)
        + f"\n\nVision node in-process, 640x400 at 100 Hz for {node_seconds:g} s: {got} "
        f"features of {sent} images; callback → publish {i50:.3f} ms median ({i99:.3f} p99), "
        f"publish → feature received {t50:.3f} ms median ({t99:.3f} p99)."
    )
    return text, ["- vision at 640x400 (median, worst target size): " + "; ".join(goals)]


def bridge(seconds: float, repeat: int) -> tuple[str, list[str]]:
    fast = max(bridge_speed.renderer_fps("fast", 2000) for _ in range(repeat))
    rtf, timeouts = bridge_speed.bridge_rtf(seconds, False)
    rtf_img, timeouts_img = max(bridge_speed.bridge_rtf(seconds, True) for _ in range(repeat))
    rows = [
        ["fast renderer [frames/s]", f"{fast:.0f}"],
        ["fast renderer + noise σ 3 [frames/s]",
         f"{bridge_speed.renderer_fps('fast', 1000, ImageOptions(noise_sigma=3.0)):.0f}"],
        ["fast renderer + motion blur [frames/s]",
         f"{bridge_speed.renderer_fps('fast', 1000, ImageOptions(motion_blur=True)):.0f}"],
        ["TinyRenderer, whole scene [frames/s]", f"{bridge_speed.renderer_fps('tiny', 40):.0f}"],
        ["physics steps/s (3 joints, armature)", f"{bridge_speed.physics_rate(5000):.0f}"],
        ["world alone, 1 kHz physics + 100 frames/s [× real time]",
         f"{bridge_speed.world_rtf(seconds):.1f}"],
        ["bridge node, lockstep, zero responder [× real time]", f"{rtf:.1f} ({timeouts} timeouts)"],
        ["bridge node, lockstep, + image subscriber [× real time]",
         f"{rtf_img:.1f} ({timeouts_img} timeouts)"],
    ]  # fmt: skip
    text = (
        f"Bridge (640x400, 1 kHz physics, 10 ms period; node runs {seconds:g} sim s; fast "
        f"renderer and the bridge with an image subscriber: best of {repeat} runs):\n\n"
    )
    text += table(["what", "value"], rows)
    return text, [
        f"- fast renderer ≥ {GOAL_FPS:g} frames/s: "
        f"{'met' if fast >= GOAL_FPS else 'NOT met'} ({fast:.0f}); bridge ≥ {GOAL_BRIDGE_RTF:g}× "
        f"real time in lockstep (with the image subscriber): "
        f"{'met' if rtf_img >= GOAL_BRIDGE_RTF else 'NOT met'} ({rtf_img:.1f}×)"
    ]


# --- whole demo runs ---------------------------------------------------------------------


def jitter(bag: Path) -> tuple[np.ndarray, int] | None:
    """Periods [ms] of the controller's loop in a recorded run and the periods missed."""
    try:
        timing = load(bag).get("timing")
    except BagError:
        return None
    if timing is None:
        return None
    period = timing.v[:, 1]
    period = period[np.isfinite(period) & (period > 0)]
    return 1e3 * period, periods_missed(period, PERIOD)


def demos(runs: Path, demo_s: float, jitter_s: float) -> tuple[str, list[str]]:
    stamp = time.strftime("%Y%m%d-%H%M%S")
    lock_out, rt_out = runs / f"{stamp}-lockstep", runs / f"{stamp}-realtime"
    lock, lock_mem, lock_status = run_demo(lock_out, ["--duration", f"{demo_s:g}"])
    rt, rt_mem, rt_status = run_demo(rt_out, ["--realtime", "--duration", f"{jitter_s:g}"])
    lines = []
    if lock is not None:
        lines.append(
            f"`vtrack demo --duration {demo_s:g}` (lockstep, paper controller, 0.3 Hz circle; "
            f"exit {lock_status}): real-time factor **{num(lock['real_time_factor'])}** "
            f"({num(lock['run_wall_s'], 1)} s wall for the run, "
            f"{num(lock['startup_wall_s'], 1)} s start-up), image error "
            f"{num(lock['image_error_rms_px'], 3)} px RMS / {num(lock['image_error_max_px'])} "
            f"px max after {num(lock['settle_s'], 1)} s, bag "
            f"complete: {lock['recording_complete']}. Run: `{shown(lock_out)}`."
        )
    else:
        lines.append(f"`vtrack demo` (lockstep) wrote no summary (exit {lock_status}).")
    periods = jitter(rt_out / "bag")
    if periods is not None and len(periods[0]):
        p, missed = periods
        tracked = (
            "no summary"
            if rt is None
            else (
                f"{'**diverged**' if rt['diverged'] else 'tracked'}, image error "
                f"{num(rt['image_error_rms_px'])} px RMS after {num(rt['settle_s'], 1)} s"
            )
        )
        stats = [f"{x:.3f}" for x in (np.median(p), np.percentile(p, 99), p.max())]
        stats.append(str(missed))
        lines += [
            "",
            f"Real-time mode, `vtrack demo --realtime --duration {jitter_s:g}` (exit "
            f"{rt_status}; {tracked}): period of the controller's 100 Hz timer over "
            f"{len(p)} periods (/vtrack/timing):",
            "",
            table(["p50 ms", "p99 ms", "max ms", "missed periods"], [stats]),
        ]
    else:
        lines += ["", f"`vtrack demo --realtime` recorded no controller timing (exit {rt_status})."]
    names = sorted(set(lock_mem) | set(rt_mem))
    rows = [[n, num(lock_mem.get(n), 0), num(rt_mem.get(n), 0)] for n in names]
    lines += ["", "Peak memory (VmHWM) of each process of the demo runs:", ""]
    lines.append(table(["process", "lockstep MiB", "realtime MiB"], rows))
    goals = []
    if lock is not None:
        goals.append(f"- demo real-time factor in lockstep: {num(lock['real_time_factor'])}")
    return "\n".join(lines), goals


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--steps", type=int, default=2000, help="core periods per controller")
    p.add_argument("--frames", type=int, default=300, help="frames per detector row")
    p.add_argument("--repeat", type=int, default=3, help="runs of each micro bench (best kept)")
    p.add_argument("--bridge", type=float, default=5.0, help="sim s per bridge RTF run")
    p.add_argument("--demo", type=float, default=20.0, help="sim s of the lockstep demo")
    p.add_argument("--jitter", type=float, default=60.0, help="s of the realtime demo")
    p.add_argument("--out", default=str(ROOT / "runs/results.md"))  # text, not data
    p.add_argument("--runs", default=str(ROOT / "runs/bench-speed"), help="demo out dirs")
    args = p.parse_args(argv)
    os.environ.setdefault("ROS_DOMAIN_ID", str(200 + os.getpid() % 30))
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    use_default_dds_profile()
    t0, load0 = time.perf_counter(), load_average()
    parts, goals = [], []
    for name, measure in (
        ("core step", lambda: core(args.steps, args.repeat)),
        ("vision", lambda: vision(args.frames, 5.0, args.repeat)),
        ("bridge", lambda: bridge(args.bridge, max(1, args.repeat - 1))),
        ("demo runs", lambda: demos(Path(args.runs).resolve(), args.demo, args.jitter)),
    ):
        print(f"[{time.perf_counter() - t0:5.0f} s] {name} ...", file=sys.stderr, flush=True)
        text, g = measure()
        parts.append(text)
        goals += g
    wall = time.perf_counter() - t0
    goals.append(f"- this bench within 30 min (aim 15): it took {wall / 60:.1f} min")
    text = "\n\n".join([
        "## Speed",
        f"{machine()}; `python bench/speed.py` took {wall:.0f} s wall; load average "
        f"(1/5/15 min) {load0} at the start, {load_average()} at the end (other programs "
        "shared the machine: wall-clock figures are upper bounds of an idle machine's).",
        *parts,
        "Goals:\n\n" + "\n".join(goals),
    ])  # fmt: skip
    print(text)
    write_section(Path(args.out), "speed", text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
