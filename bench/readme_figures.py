"""The README's figures, from runs made by this bench.

    python bench/readme_figures.py [--part all|demo|own-arm]

``demo`` (docs/data/readme_demo.json): the quick start's ``vtrack demo`` as it is (defaults:
12 s lockstep, the paper's controller on the circle); its figure becomes docs/demo_figure.png
and its summary.json the paragraph under it (bench/templates/readme_demo.py).

``own-arm`` (docs/data/readme_own_arm.json): the "On your own arm" recipe run on the Unitree Z1
of example-robot-data. Its only input is the robot description config/robots/z1.yaml, written
by hand from the recipe alone; the bench runs the commands a user
would (``vtrack simulate`` with exact and 0.5x parameters, ``no_adaptation`` for comparison,
``vtrack demo --robot`` through the whole ROS 2 stack, ``vtrack plot`` on its bag, which
gives docs/own_arm.png) with the shipped config/controller.yaml, and keeps the YAML, the
commands and their summaries (bench/templates/readme_own_arm.py words them; a run that does
not track is written so).

Every run goes to runs/readme/NAME (not committed; replaced at each run); the bench prints how
long each part took. Exit status 1 when the default demo did not converge or a run of the
recipe wrote no summary or figure (the own-arm data are still written, saying so; the demo's
are kept as they were when the demo wrote no summary).
"""

from __future__ import annotations

import argparse
import json
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import yaml
from demo_run import ROOT, run_demo
from results import Run

from vtrack_ros.core.description import load_description

Z1 = Path("config/robots/z1.yaml")  # relative to ROOT, as the README's commands name it
SIM_TIMEOUT = 600.0  # wall s for one vtrack simulate / vtrack plot


def vtrack(args: list[str], log: Path) -> int:
    """Run ``vtrack ARGS`` (as ``python -m vtrack_ros.cli``) in the repository; exit status."""
    with open(log, "w") as out:
        cmd = [sys.executable, "-m", "vtrack_ros.cli", *args]
        return subprocess.run(
            cmd, cwd=ROOT, stdout=out, stderr=subprocess.STDOUT, timeout=SIM_TIMEOUT, check=False
        ).returncode


# --------------------------------------------------------------------------------- the demo
def part_demo(runs: Path) -> tuple[float, bool]:
    """Run the quick start's demo, write its data and figure; (wall s, it converged)."""
    run_ = Run("readme_demo")
    out = fresh(runs / "demo")
    s, _, status = run_demo(out, [])
    if s is None:  # the README keeps its last data (with its date); the bench exits 1
        print(f"demo: FAILED, exit {status}, no summary; see {out}.log", file=sys.stderr)
        return run_.elapsed(), False
    shutil.copyfile(out / "figure.png", ROOT / "docs/demo_figure.png")
    sim = yaml.safe_load((ROOT / "config/sim.yaml").read_text())["sim_bridge"]["ros__parameters"]
    robot = load_description(s.get("robot", "arm3dof"))
    depth = (robot.camera_pose()[:3, 3] - robot.target_center) @ -robot.camera_pose()[:3, 2]
    wall = run_.elapsed()
    run_.write({"summary": s, "trajectory": sim["trajectory"], "depth_m": depth,
                "command_wall_s": wall})  # fmt: skip
    print(f"demo: exit {status}, {s['image_error_rms_px']:.3f} px RMS, {wall:.0f} s wall")
    return wall, status == 0


# ------------------------------------------------------------------------------ own arm: Z1
SIM_RUNS = {  # name: extra options of `vtrack simulate --robot config/robots/z1.yaml`
    "exact": [],
    "half": ["--param-scale", "0.5"],
    "half-no-adaptation": ["--param-scale", "0.5", "--controller", "no_adaptation"],
    "exact-12s": ["--duration", "12"],  # the demo's length, to compare the ROS 2 stack with
}


def shown(path: Path) -> str:
    """``path`` relative to the repository when inside it (as the README's commands name it)."""
    return str(path.relative_to(ROOT)) if path.is_relative_to(ROOT) else str(path)


def fresh(out: Path) -> Path:
    """``out`` with this bench's previous run there (and its logs) removed."""
    shutil.rmtree(out, ignore_errors=True)
    for log in out.parent.glob(f"{out.name}*.log"):
        log.unlink()
    return out


def derived_gains(logs: Path) -> str | None:
    """The controller's log line with the gains it derived from the model, if it logged one."""
    for log in sorted(logs.glob("controller*")):
        for line in log.read_text(errors="replace").splitlines():
            match = re.search(r"gains at the posture: (.*)", line)
            if match:
                return match.group(1)
    return None


def part_own_arm(runs: Path) -> tuple[float, bool]:
    """Run the recipe on the Z1, write its data and figure; (wall s, everything ran)."""
    run_ = Run("readme_own_arm")
    commands: list[str] = []
    sims: dict[str, dict[str, Any] | None] = {}
    for name, options in SIM_RUNS.items():
        out = fresh(runs / f"z1-{name}")
        args = ["simulate", "--robot", str(Z1), *options, "--out", shown(out)]
        status = vtrack(args, Path(f"{out}.log"))
        summary = out / "summary.json"
        sims[name] = json.loads(summary.read_text()) if summary.exists() else None
        commands.append("vtrack " + " ".join(args))
        print(f"z1 simulate {name}: exit {status}")
    out = fresh(runs / "z1-demo")
    demo, _, status = run_demo(out, ["--robot", str(Z1)])
    print(f"z1 demo: exit {status}")
    commands.append(f"vtrack demo --robot {Z1} --out {shown(out)}")
    title = f"Unitree Z1 ({Z1}), paper controller, circle (lockstep)"
    plot_args = ["plot", shown(out / "bag"), "-o", "docs/own_arm.png", "--title", title]
    plot_status = vtrack(plot_args, Path(f"{out}-plot.log"))
    print(f"z1 plot: exit {plot_status}")
    commands.append("vtrack " + shlex.join(plot_args))
    robot = load_description(ROOT / Z1)
    wall = run_.elapsed()
    run_.write({
        "description": str(Z1), "yaml": (ROOT / Z1).read_text(),
        "joints": len(robot.joints), "locked": list(robot.locked),
        "commands": commands, "sims": sims, "demo": demo, "demo_out": shown(out),
        "plot_exit": plot_status, "derived_gains": derived_gains(out / "logs"),
        "command_wall_s": wall,
    })  # fmt: skip
    print(f"own-arm: {wall:.0f} s wall")
    return wall, demo is not None and plot_status == 0 and all(sims.values())


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--part", choices=("all", "demo", "own-arm"), default="all")
    args = p.parse_args()
    runs = ROOT / "runs" / "readme"
    runs.mkdir(parents=True, exist_ok=True)
    took: dict[str, tuple[float, bool]] = {}
    if args.part in ("all", "demo"):
        took["demo"] = part_demo(runs)
    if args.part in ("all", "own-arm"):
        took["own-arm"] = part_own_arm(runs)
    print("wall time per part: " + ", ".join(f"{k} {v:.0f} s" for k, (v, _) in took.items()))
    return 0 if all(ok for _, ok in took.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
