"""The README's "On your own arm" recipe run on the Unitree Z1 (bench/readme_figures.py --part
own-arm): the description, the commands, the figure and a table of their numbers."""

from __future__ import annotations

from templates.fmt import fill, sig

TABLE_HEAD = (
    "| command | result | image error RMS / max [px] | settled < 5 px [s] | torque peak [N m] "
    "| joint limits | ROS 2 run |\n|---|---|---|---|---|---|---|"
)


def row(command: str, s: dict | None, extra: str = "") -> str:
    """One table row: the command and what its summary.json says."""
    if s is None:
        return f"| `{command}` | failed: no summary | | | | | |"
    result = "does **not** track (diverged)" if s["diverged"] else "tracks"
    limits = ", ".join(f"{j} {e:.3f} rad" for j, e in s["joint_limit_excess_rad"].items())
    return (
        f"| `{command}` | {result} | {sig(s['image_error_rms_px'])} / "
        f"{sig(s['image_error_max_px'])} (t ≥ {s['settle_s']:g} s) | "
        f"{sig(s['settle_time_s'])} | {s['torque_peak_nm']:.2f} | {limits or 'none left'} | "
        f"{extra or '–'} |"
    )


def verdict(sims: dict[str, dict | None], demo: dict | None) -> str:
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


def render(record: dict) -> str:
    d = record["data"]
    z1, sims, demo, commands = d["description"], d["sims"], d["demo"], d["commands"]
    locked = ", ".join(f"`{j}`" for j in d["locked"]) or "none"
    intro = (
        "The recipe, run on the Unitree Z1 of "
        f"`example-robot-data` ({d['joints']} joints controlled, {locked} locked). Its "
        f"only input is the robot description `{z1}`, written by hand from the recipe alone: "
        "step 1's URDF (as "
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
        f"`joints`, `camera_frame`, `hand_eye`; see `{d['demo_out']}/params.yaml`). On the real "
        f"arm, `ros2 launch vtrack_ros tracking.launch.py sim:=false robot:={z1}` gives it to "
        "the controller the same way (a full ROS 2 install; not run by this bench), with steps "
        "2, 3 and 5 for the torque interface, the camera and the time."
    )
    if d["derived_gains"]:
        after += " The gains the controller derived from the model, as it logged them: "
        after += d["derived_gains"]
    rtf = (
        f"real-time factor {demo['real_time_factor']:.2f}, {demo['run_wall_s']:.0f} s wall, "
        f"{demo['control_periods_missed']} periods missed"
        if demo
        else ""
    )
    rows = [row(c, s) for c, s in zip(commands, sims.values(), strict=False)]
    rows.append(row(commands[len(sims)], demo, rtf))
    footer = (
        f"The whole recipe took {d['command_wall_s']:.0f} s wall. Errors over the second half of "
        "each run; `runs/` is not in the repository: `python bench/readme_figures.py --part "
        "own-arm` reruns it."
    )
    if d["plot_exit"] != 0:
        footer += (
            f" **`vtrack plot` failed (exit {d['plot_exit']}): the figure is not this run's.**"
        )
    return "\n\n".join(
        [
            fill(intro),
            f"```yaml\n{d['yaml'].rstrip()}\n```",
            fill(runs),
            "```sh\n" + "\n".join(commands) + "\n```",
            fill(after),
            f"![vtrack demo --robot {z1}: image errors, x̂, φ̂](docs/own_arm.png)",
            TABLE_HEAD + "\n" + "\n".join(rows),
            fill(footer),
        ]
    )
