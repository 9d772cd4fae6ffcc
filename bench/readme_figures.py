"""The README's figures, from runs made by this bench (issue 13: no hand-copied numbers).

    python bench/readme_figures.py [--part all|demo|own-arm] [--readme README.md]

``demo`` (section ``readme-demo``): the quick start's ``vtrack demo`` as it is (defaults:
12 s lockstep, the paper's controller on the circle); its figure becomes docs/demo_figure.png
and its summary.json the paragraph under it.

``own-arm`` (section ``readme-own-arm``, issue 11): the "On your own arm" recipe run on an arm
no file in config/robots/ ships, the Unitree Z1 of example-robot-data. Its only input is the
hand-written robot description docs/examples/z1.yaml; the bench runs the commands a user
would (``vtrack simulate`` with exact and 0.5x parameters, ``no_adaptation`` for comparison,
``vtrack demo --robot`` through the whole ROS 2 stack, ``vtrack plot`` on its bag, which
gives docs/own_arm.png) with the shipped config/controller.yaml, and writes the YAML, the
commands, the figure and a table of their numbers. A run that does not track is written so.

Every run goes to runs/readme/NAME (not committed; replaced at each run). Each section says
when, on which CPU, under which load and on which commit it ran; the bench prints how long each
part took. Exit status 1 when the default demo did not converge or a run of the recipe wrote no
summary or figure (the own-arm section is still written, saying so; the demo's section is
kept as it was when the demo wrote no summary).
"""

from __future__ import annotations

import argparse
import json
import re
import shlex
import shutil
import subprocess
import sys
import textwrap
import time
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import yaml
from demo_run import ROOT, run_demo
from provenance import code_version
from results import load_average, machine, write_section

from vtrack_ros.core.description import RobotDescription, load_description

Z1 = Path("docs/examples/z1.yaml")  # relative to ROOT, as the README's commands name it
SIM_TIMEOUT = 600.0  # wall s for one vtrack simulate / vtrack plot


def vtrack(args: list[str], log: Path) -> int:
    """Run ``vtrack ARGS`` (as ``python -m vtrack_ros.cli``) in the repository; exit status."""
    with open(log, "w") as out:
        cmd = [sys.executable, "-m", "vtrack_ros.cli", *args]
        return subprocess.run(
            cmd, cwd=ROOT, stdout=out, stderr=subprocess.STDOUT, timeout=SIM_TIMEOUT, check=False
        ).returncode


def header() -> str:
    return (
        f"Run by `python bench/readme_figures.py` on {machine()}, load average "
        f"{load_average()}, {code_version()}."
    )


def span(values: Iterable[int]) -> str:
    """``"1200–1201"``, or ``"1201"`` when all are equal."""
    values = list(values)
    low, high = min(values), max(values)
    return f"{low}" if low == high else f"{low}–{high}"


def px(value: float | None) -> str:
    return "–" if value is None else f"{value:.3g}"


# --------------------------------------------------------------------------------- the demo
def demo_text(s: dict[str, Any], wall_s: float) -> str:
    """The paragraph under the quick start's figure, from the default demo's summary.json."""
    sim = yaml.safe_load((ROOT / "config/sim.yaml").read_text())["sim_bridge"]["ros__parameters"]
    traj = sim["trajectory"]
    robot = load_description(s.get("robot", "arm3dof"))
    depth = (robot.camera_pose()[:3, 3] - robot.target_center) @ -robot.camera_pose()[:3, 2]
    counts = {k: v for k, v in s["message_counts"].items() if k != "/diagnostics"}
    periods = round(s["duration_s"] / s["control_period_s"]) + 1
    full = {k: v for k, v in counts.items() if v >= periods}
    others = "".join(f", {v} on `{k}`" for k, v in counts.items() if k not in full)
    outcome = "diverged" if s["diverged"] else "converged"
    missed = s["control_periods_missed"]
    return fill(
        f"The default `vtrack demo` ({s['duration_s']:.0f} s, {traj['amplitude'] * 100:g} cm "
        f"{traj['kind']} at {traj['frequency']:g} Hz, {depth:.2f} m in front of the camera, "
        f"{s['controller']} controller, {s['time_mode']}) {outcome}: image error "
        f"{px(s['image_error_rms_px'])} px RMS and {px(s['image_error_max_px'])} px max over "
        f"t ≥ {s['settle_s']:g} s, settled below {s['settle_threshold_px']:g} px after "
        f"{px(s['settle_time_s'])} s, torque peak {s['torque_peak_nm']:.2f} N m, "
        f"{'no' if missed == 0 else missed} control period{'' if missed == 1 else 's'} missed; "
        f"the bag holds {span(full.values())} messages on each of its {len(full)} 100 Hz "
        f"topics{others} ({periods} periods"
        f"{', complete' if s.get('recording_complete') else ', INCOMPLETE'}). Real-time factor "
        f"{s['real_time_factor']:.2f} ({s['run_wall_s']:.1f} s wall for the run, "
        f"{s['startup_wall_s']:.1f} s start-up, {wall_s:.0f} s for the whole command). "
        f"{header()} (a) the image errors, (b) the estimated object position x̂ (solid) against "
        "the truth (dashed), (c) the estimated parameters."
    )


def part_demo(readme: Path, runs: Path) -> tuple[float, bool]:
    """Run the quick start's demo, write its section and figure; (wall s, it converged)."""
    t0 = time.monotonic()
    out = fresh(runs / "demo")
    s, _, status = run_demo(out, [])
    wall = time.monotonic() - t0
    if s is None:  # the README keeps its last section (with its date); the bench exits 1
        print(f"demo: FAILED, exit {status}, no summary; see {out}.log", file=sys.stderr)
        return wall, False
    shutil.copyfile(out / "figure.png", ROOT / "docs/demo_figure.png")
    write_section(readme, "readme-demo", demo_text(s, wall))
    print(f"demo: exit {status}, {s['image_error_rms_px']:.3f} px RMS, {wall:.0f} s wall")
    return wall, status == 0


# ------------------------------------------------------------------------------ own arm: Z1
SIM_RUNS = {  # name: extra options of `vtrack simulate --robot docs/examples/z1.yaml`
    "exact": [],
    "half": ["--param-scale", "0.5"],
    "half-no-adaptation": ["--param-scale", "0.5", "--controller", "no_adaptation"],
    "exact-12s": ["--duration", "12"],  # the demo's length, to compare the ROS 2 stack with
}
TABLE_HEAD = (
    "| command | result | image error RMS / max [px] | settled < 5 px [s] | torque peak [N m] "
    "| joint limits | ROS 2 run |\n|---|---|---|---|---|---|---|"
)


def shown(path: Path) -> str:
    """``path`` relative to the repository when inside it (as the README's commands name it)."""
    return str(path.relative_to(ROOT)) if path.is_relative_to(ROOT) else str(path)


def fresh(out: Path) -> Path:
    """``out`` with this bench's previous run there (and its logs) removed."""
    shutil.rmtree(out, ignore_errors=True)
    for log in out.parent.glob(f"{out.name}*.log"):
        log.unlink()
    return out


def row(command: str, s: dict[str, Any] | None, extra: str = "") -> str:
    """One table row: the command and what its summary.json says."""
    if s is None:
        return f"| `{command}` | failed: no summary | | | | | |"
    result = "does **not** track (diverged)" if s["diverged"] else "tracks"
    limits = ", ".join(f"{j} {e:.3f} rad" for j, e in s["joint_limit_excess_rad"].items())
    return (
        f"| `{command}` | {result} | {px(s['image_error_rms_px'])} / "
        f"{px(s['image_error_max_px'])} (t ≥ {s['settle_s']:g} s) | {px(s['settle_time_s'])} | "
        f"{s['torque_peak_nm']:.2f} | {limits or 'none left'} | {extra or '–'} |"
    )


def derived_gains(logs: Path) -> str | None:
    """The controller's log line with the gains it derived from the model, if it logged one."""
    for log in sorted(logs.glob("controller*")):
        for line in log.read_text(errors="replace").splitlines():
            match = re.search(r"gains at the posture: (.*)", line)
            if match:
                return match.group(1)
    return None


def part_own_arm(readme: Path, runs: Path) -> tuple[float, bool]:
    """Run the recipe on the Z1, write its section and figure; (wall s, everything ran)."""
    t0 = time.monotonic()
    commands: list[str] = []
    rows: list[str] = []
    sims: dict[str, dict[str, Any] | None] = {}
    for name, options in SIM_RUNS.items():
        out = fresh(runs / f"z1-{name}")
        args = ["simulate", "--robot", str(Z1), *options, "--out", shown(out)]
        status = vtrack(args, Path(f"{out}.log"))
        summary = out / "summary.json"
        sims[name] = json.loads(summary.read_text()) if summary.exists() else None
        commands.append("vtrack " + " ".join(args))
        rows.append(row(commands[-1], sims[name]))
        print(f"z1 simulate {name}: exit {status}")
    out = fresh(runs / "z1-demo")
    demo, _, status = run_demo(out, ["--robot", str(Z1)])
    print(f"z1 demo: exit {status}")
    commands.append(f"vtrack demo --robot {Z1} --out {shown(out)}")
    rtf = (
        f"real-time factor {demo['real_time_factor']:.2f}, {demo['run_wall_s']:.0f} s wall, "
        f"{demo['control_periods_missed']} periods missed"
        if demo
        else ""
    )
    rows.append(row(commands[-1], demo, rtf))
    title = f"Unitree Z1 ({Z1}), paper controller, circle (lockstep)"
    plot_args = ["plot", shown(out / "bag"), "-o", "docs/own_arm.png", "--title", title]
    plot_status = vtrack(plot_args, Path(f"{out}-plot.log"))
    print(f"z1 plot: exit {plot_status}")
    commands.append("vtrack " + shlex.join(plot_args))
    wall = time.monotonic() - t0
    text = own_arm_text(load_description(ROOT / Z1), commands, rows, sims, demo, out, wall)
    if plot_status != 0:
        text += f"\n\n**`vtrack plot` failed (exit {plot_status}): the figure is not this run's.**"
    write_section(readme, "readme-own-arm", text)
    print(f"own-arm: {wall:.0f} s wall")
    return wall, demo is not None and plot_status == 0 and all(sims.values())


def fill(text: str) -> str:
    """A paragraph wrapped at 96 columns (inline code kept whole)."""
    return textwrap.fill(" ".join(text.split()), 96, break_on_hyphens=False, break_long_words=False)


def verdict(sims: dict[str, dict[str, Any] | None], demo: dict[str, Any] | None) -> str:
    """Whether the Z1 tracked with the shipped gains, and what adaptation and ROS 2 change."""
    paper = {"vtrack simulate": sims["exact"], "--param-scale 0.5": sims["half"], "demo": demo}
    failed = [k for k, s in paper.items() if s is None or s["diverged"]]
    gains = "With the gains of the shipped `config/controller.yaml`, unchanged,"
    if failed:
        text = (
            f"{gains} the Z1 does **not** track in every run: {', '.join(failed)} failed or "
            "diverged (see the table). The gains were not tuned for it here."
        )
    else:
        text = f"{gains} the Z1 tracks in every run of the paper's controller."
    half, none = sims["half"], sims["half-no-adaptation"]
    if half and none and not half["diverged"]:
        ratio = none["image_error_rms_px"] / half["image_error_rms_px"]
        text += f" With 0.5× parameters, adaptation makes the image error {ratio:.0f}× smaller."
    short = sims["exact-12s"]
    if demo and short and short["image_error_rms_px"] > 0:
        diff = demo["image_error_rms_px"] / short["image_error_rms_px"] - 1
        text += (
            f" Through the whole ROS 2 stack the RMS error is {abs(diff) * 100:.1f} % "
            f"{'above' if diff > 0 else 'below'} the ROS-free loop's over the same 12 s."
        )
    return text


def own_arm_text(
    robot: RobotDescription,
    commands: list[str],
    rows: list[str],
    sims: dict[str, dict[str, Any] | None],
    demo: dict[str, Any] | None,
    out: Path,
    wall: float,
) -> str:
    """The own-arm section: the description, the commands, the figure, the numbers."""
    locked = ", ".join(f"`{j}`" for j in robot.locked) or "none"
    intro = (
        "The recipe, run on an arm that no file in `config/robots/` ships: the Unitree Z1 of "
        f"`example-robot-data` ({len(robot.joints)} joints controlled, {locked} locked). Its "
        f"only input is the robot description `{Z1}`, written by hand: step 1's URDF (as "
        "installed, its `package://` URI), joints and camera mount (`camera_link`, `hand_eye`), "
        "and a start pose `q0` where the camera looks at the target (by default the target "
        "moves 0.45 m along the optical axis at `q0`, in the image plane)."
    )
    runs = (
        "The commands: the closed loop without ROS (the paper's controller with exact and with "
        "0.5× dynamic parameters, the same without adaptation, and a run as long as the demo's), "
        "then the bridge, vision, controller and recorder over ROS 2, and the figure from the "
        "demo's bag:"
    )
    after = verdict(sims, demo) + (
        " The demo hands the description to the controller as step 1's parameters (`urdf_path`, "
        f"`joints`, `camera_frame`, `hand_eye`; see `{shown(out)}/params.yaml`). On the real "
        f"arm, `ros2 launch vtrack_ros tracking.launch.py sim:=false robot:={Z1}` gives it to "
        "the controller the same way (a full ROS 2 install; not run by this bench), with steps "
        "2, 3 and 5 for the torque interface, the camera and the time."
    )
    gains = derived_gains(out / "logs")
    if gains:
        after += f" The gains the controller derived from the model, as it logged them: {gains}"
    footer = (
        f"{header()} The whole recipe took {wall:.0f} s wall. Errors over the second half of "
        "each run; `runs/` is not in the repository: `python bench/readme_figures.py --part "
        "own-arm` reruns it."
    )
    yaml_text = (ROOT / Z1).read_text().rstrip()
    return "\n\n".join(
        [
            fill(intro),
            f"```yaml\n{yaml_text}\n```",
            fill(runs),
            "```sh\n" + "\n".join(commands) + "\n```",
            fill(after),
            f"![vtrack demo --robot {Z1}: image errors, x̂, φ̂](docs/own_arm.png)",
            TABLE_HEAD + "\n" + "\n".join(rows),
            fill(footer),
        ]
    )


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--part", choices=("all", "demo", "own-arm"), default="all")
    p.add_argument("--readme", type=Path, default=ROOT / "README.md")
    args = p.parse_args()
    runs = ROOT / "runs" / "readme"
    runs.mkdir(parents=True, exist_ok=True)
    took: dict[str, tuple[float, bool]] = {}
    if args.part in ("all", "demo"):
        took["demo"] = part_demo(args.readme, runs)
    if args.part in ("all", "own-arm"):
        took["own-arm"] = part_own_arm(args.readme, runs)
    print("wall time per part: " + ", ".join(f"{k} {v:.0f} s" for k, (v, _) in took.items()))
    return 0 if all(ok for _, ok in took.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
