"""Any arm: every serial arm of example-robot-data and a hundred generated arms, ROS-free.

    python bench/any_arm.py [--seeds 1-100] [--named all|none|ur5,panda,...] [--workers 2]
                            [--duration 20] [--data-dir docs/data]

Each arm runs `vtrack simulate`'s closed loop (:func:`vtrack_ros.closed_loop.run`) with the
shipped config/controller.yaml, the default 4 cm, 0.3 Hz circle at 0.45 m along the optical
axis at q0, for ``--duration`` s: once with the exact model and once with every dynamic
parameter of the controller's model × 0.5 (``--param-scale 0.5``); the RMS image error over
the second half. An arm passes with ≤ 1 px exact and ≤ 2 px at 0.5×. The named arms are the
robot descriptions of config/robots/ whose URDF is example-robot-data's, as installed; the
generated ones come from test/arm_factory.py (seeds ``--seeds``). A run that fails is listed
with its cause (an error, a divergence and when, a plant state that is not finite, or the RMS)
and what `vtrack check-robot` said of the arm before any run (its problems, in the JSON).

Results: printed, and written to ``--data-dir``/any_arm.json (:class:`results.Run`: date,
machine, load, commit, command; the data: one row per arm with its runs), which
bench/templates/any_arm.py words.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from dataclasses import replace
from multiprocessing import Pool
from pathlib import Path

import numpy as np
import yaml
from results import DATA, Run

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "test"))  # the arm generator of the test suite
from arm_factory import generate_arm, write_arm  # noqa: E402

from vtrack_ros.check_robot import inspect  # noqa: E402
from vtrack_ros.closed_loop import run  # noqa: E402
from vtrack_ros.core.description import load_description, robots_dir, shipped_robots  # noqa: E402
from vtrack_ros.sim_config import SimSettings, load_config  # noqa: E402

LIMITS = {1.0: 1.0, 0.5: 2.0}  # param_scale -> RMS [px] a run must stay within


def named_arms() -> list[str]:
    """The robots of config/robots/ whose URDF is example-robot-data's, as installed."""
    return [
        name
        for name in shipped_robots()
        if str(
            yaml.safe_load((robots_dir() / f"{name}.yaml").read_text()).get("urdf", "")
        ).startswith("package://example-robot-data/")
    ]


def _seeds(text: str) -> list[int]:
    """``"1-100"`` or ``"3,5,9"`` (or both, comma-separated) as a list of seeds."""
    out: list[int] = []
    for part in filter(None, text.split(",")):
        lo, _, hi = part.partition("-")
        out += list(range(int(lo), int(hi or lo) + 1))
    return out


def _run(path: str, scale: float, duration: float) -> dict:
    """One closed-loop run of the description at ``path``: its row (RMS, cause, ...)."""
    gains, sim = load_config(None)
    settings = replace(
        SimSettings(**sim), robot=path, duration=duration, settle=duration / 2, param_scale=scale
    )
    start = time.perf_counter()
    row: dict = {"param_scale": scale}
    try:
        result = run(settings, gains)
    except Exception as exc:  # any failure is a row of the bench, with its cause
        row.update(ok=False, rms_px=None, cause=f"{type(exc).__name__}: {exc}".splitlines()[0])
        return row
    s = result.summary
    row.update(
        rms_px=s["image_error_rms_px"],
        max_px=s["image_error_max_px"],
        torque_peak_nm=s["torque_peak_nm"],
        diverged=s["diverged"],
        joint_limit_excess_rad=s["joint_limit_excess_rad"],
        wall_s=round(time.perf_counter() - start, 2),
    )
    cause = None
    if s["diverged"]:
        t_end = len(result.tau_plant) * settings.physics_period  # the last step simulated
        finite = bool(np.all(np.isfinite(result.q)))
        cause = f"diverged at t = {t_end:.2f} s" + ("" if finite else ", plant state not finite")
    elif s["image_error_rms_px"] is None or s["image_error_rms_px"] > LIMITS[scale]:
        cause = f"RMS {s['image_error_rms_px']:.3f} px > {LIMITS[scale]:g} px"
    if cause is not None:
        cause = ", ".join([cause, *_symptoms(result, load_description(path))])
    row.update(ok=cause is None, cause=cause)
    return row


def _symptoms(result, robot) -> list[str]:
    """What a failed run shows: torque at its limits, a torque that reverses every period
    (a sampled loop beyond its range), over the last two quarters an error still falling
    (slow adaptation), else a standing offset or an oscillation; joints beyond their limits."""
    out = []
    tau, names = result.tau, robot.joints
    if len(tau) < 4:
        return out
    effort = robot.robot_model().effort_limit
    saturated = float(np.mean(np.any(np.abs(tau) >= 0.999 * effort, axis=1)))
    if saturated > 0.05:
        out.append(f"torque at its limit in {saturated:.0%} of the periods")
    reversals = np.mean(tau[1:] * tau[:-1] < 0, axis=0)  # (n,) share of sign changes
    j = int(np.argmax(reversals))
    if reversals[j] > 0.3:
        out.append(f"{names[j]}'s torque reverses in {reversals[j]:.0%} of the periods")
    e = np.linalg.norm(result.dy, axis=1)
    quarter = len(e) // 4
    late, last = e[-2 * quarter : -quarter].mean(), e[-quarter:].mean()
    offset = float(np.linalg.norm(result.dy[-quarter:].mean(axis=0)))
    if last < 0.8 * late:
        out.append(f"still converging (mean error {late:.3g} then {last:.3g} px)")
    elif offset > 0.5 * last:
        out.append(f"a standing offset of {offset:.3g} px")
    else:
        out.append(f"an oscillation about y_d (mean error {last:.3g} px, offset {offset:.2g} px)")
    excess = result.summary["joint_limit_excess_rad"]
    if excess:
        out.append("beyond the limits: " + ", ".join(f"{k} {v:.2g} rad" for k, v in excess.items()))
    return out


def _arm(job: tuple[str, str, int | None, str, float]) -> dict:
    """Both runs of one arm (named, or generated from a seed into ``directory``)."""
    kind, name, seed, directory, duration = job
    if seed is not None:
        path = str(write_arm(seed, directory))
        arm = generate_arm(seed)
        info = {"family": arm.family, "joints": len(arm.joints), "seed": seed}
    else:
        path = str(robots_dir() / f"{name}.yaml")
        if not Path(path).is_file():
            return {"arm": name, "kind": kind, "runs": [], "cause": f"no config/robots/{name}.yaml"}
        info = {}
    found = inspect(path)
    if found.robot is not None:
        info["joints"] = len(found.robot.joints)
    problems = [
        {"level": p.level, "joint": p.joint, "what": p.what, "fix": p.fix} for p in found.problems
    ]
    runs = [_run(path, scale, duration) for scale in LIMITS]
    return {"arm": name, "kind": kind, **info, "check_robot": problems, "runs": runs}


def _warned(row: dict) -> str:
    """What check-robot said of the arm before its runs, in a few words."""
    problems = row.get("check_robot", [])
    if not problems:
        return "check-robot: ready"
    subjects = ", ".join(dict.fromkeys(p["joint"] for p in problems))
    levels = "refused" if any(p["level"] == "refused" for p in problems) else "warnings"
    return f"check-robot: {levels} on {subjects}"


def _line(row: dict) -> str:
    if not row["runs"]:
        return f"{row['arm']:<14} {row['cause']}"
    cells = []
    for r in row["runs"]:
        rms = "—" if r["rms_px"] is None else f"{r['rms_px']:.3f}"
        cells.append(
            f"{r['param_scale']:g}×: {rms:>8} px" + ("" if r["ok"] else f" ({r['cause']})")
        )
    family = f"{row.get('family', '')} {row.get('joints', '')}".strip()
    return f"{row['arm']:<14} {family:<10} " + "; ".join(cells)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seeds", default="1-100", help="generated arms, e.g. 1-100 or 3,5 ('' none)")
    p.add_argument("--named", default="all", help="all, none or a comma-separated list")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--duration", type=float, default=20.0, help="s")
    p.add_argument("--data-dir", default=str(DATA), help="where any_arm.json goes")
    args = p.parse_args(argv)
    named = {"all": named_arms(), "none": []}.get(args.named) or args.named.split(",")
    record = Run("any_arm")
    print(f"any arm: {record.date}, load {record.load_start}, commit {record.commit[:10]}")
    with tempfile.TemporaryDirectory(prefix="any_arm_") as directory:
        jobs = [("named", n, None, directory, args.duration) for n in named]
        jobs += [
            ("generated", f"gen{s:03d}", s, directory, args.duration) for s in _seeds(args.seeds)
        ]
        rows = []
        with Pool(max(1, min(args.workers, 2))) as pool:  # the machine is shared: 2 at most
            for row in pool.imap_unordered(_arm, jobs):
                print(_line(row), flush=True)
                rows.append(row)
    order = {job[1]: i for i, job in enumerate(jobs)}
    rows.sort(key=lambda r: order[r["arm"]])
    summary = {}
    for kind in ("named", "generated"):
        group = [r for r in rows if r["kind"] == kind]
        summary[kind] = {"arms": len(group)} | {
            f"ok_{scale:g}x": sum(
                any(x["ok"] and x["param_scale"] == scale for x in r["runs"]) for r in group
            )
            for scale in LIMITS
        }
    print("\nsummary:", json.dumps(summary))
    print("failures:")
    for row in rows:
        if not row["runs"]:
            print(f"  {row['arm']}: {row['cause']}")
        for r in row["runs"]:
            if not r["ok"]:
                print(f"  {row['arm']} {r['param_scale']:g}×: {r['cause']} [{_warned(row)}]")
    record.write(
        {"duration_s": args.duration, "limits_px": {f"{k:g}": v for k, v in LIMITS.items()},
         "summary": summary, "rows": rows},
        Path(args.data_dir),
    )  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
