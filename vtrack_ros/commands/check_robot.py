"""``vtrack check-robot NAME|FILE.yaml``: what the tools will make of a robot description.

Loads the description as every tool does (:func:`~vtrack_ros.core.description.load_description`)
and the controller as `vtrack simulate` builds it (the gains of ``--config``, default
config/controller.yaml, derived at q0 for the control period), then prints the chain and its
joint order; per joint the margin of q0 to the limits, the inertia (with armature), damping,
armature, the gains and the sampled loop's bounds (:func:`~vtrack_ros.core.stability.analyse`);
the singular values of the image Jacobian D̂/ẑ at q0 (px/rad, for the default target), where
the camera looks, where the default target lands (base frame and image) and whether the image
is upright; writes a picture of the arm at q0 with the camera's view cone and the target's
path; ends with one verdict line: ready (exit 0), warnings (exit 1) or refused (exit 2), with
the fix of each problem. :func:`start_warnings` gives the warnings for `vtrack simulate` and
`vtrack demo` to print at start."""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import yaml

from vtrack_ros.core import jacobians as jac
from vtrack_ros.core.baselines import make_controller
from vtrack_ros.core.description import DescriptionError, RobotDescription, load_description
from vtrack_ros.core.gains import ControllerOptions, GainError, Gains
from vtrack_ros.core.stability import Problem, analyse
from vtrack_ros.core.trajectories import TrajectorySpec, make_trajectory
from vtrack_ros.sim_config import SimSettings, load_config

LIMIT_MARGIN = 0.1  # rad: a q0 closer to a limit leaves the target's motion no room
SINGULAR_RATIO = 0.05  # σ_min/σ_max of D̂/ẑ below this: near a singular pose at q0
UPRIGHT_DEG = 30.0  # image "down" within this of the world's down counts as upright
CLEARANCE = 0.05  # m: the target's path closer than this to a link is inside the arm


@dataclass
class Findings:
    """What check-robot found: the report's lines, the problems, the scene for the picture."""

    lines: list[str] = field(default_factory=list)
    problems: list[Problem] = field(default_factory=list)
    robot: RobotDescription | None = None
    skeleton: list[tuple[np.ndarray, np.ndarray]] = field(default_factory=list)  # (3,) pairs
    T_c: np.ndarray | None = None  # (4, 4) optical frame at q0, base frame
    path: np.ndarray | None = None  # (N, 3) the default target's path [m]
    corners: np.ndarray | None = None  # (4, 3) image corners at the nominal depth, base frame

    def _of(self, level: str) -> list[Problem]:
        return [p for p in self.problems if p.level == level]

    @property
    def exit_code(self) -> int:
        """2 refused, 1 warnings, 0 ready (problems of another level, notes, do not count)."""
        return 2 if self._of("refused") else 1 if self._of("warning") else 0

    def verdict(self) -> str:
        """One line: ready, or refused / warnings with the fix of each problem (each once)."""
        refused, warnings = self._of("refused"), self._of("warning")
        if not refused and not warnings:
            return "verdict: ready"
        level, problems = ("refused", refused) if refused else ("warnings", warnings)
        fixes = "; ".join(dict.fromkeys(p.fix for p in problems))
        return f"verdict: {level} ({len(problems)}); fix: {fixes}"


def inspect(
    robot: str | Path,
    config: str | Path | None = None,
    loaded: tuple[Gains, dict[str, Any]] | None = None,
) -> Findings:
    """Check the description ``robot`` (a name under config/robots/ or a YAML file) with the
    controller settings of ``config`` (or ``loaded``, what :func:`load_config` made of it
    already); never raises for a bad description (it is refused)."""
    out = Findings()
    try:
        gains, sim = loaded if loaded is not None else load_config(config)
        settings = replace(SimSettings(**sim), robot=str(robot))
    except (ValueError, OSError, yaml.YAMLError) as exc:
        fix = "correct the --config file, or leave --config out for config/controller.yaml"
        out.problems.append(Problem("refused", "config", f"{config}: {exc}", fix))
        return out
    try:
        desc = load_description(robot, gains.nominal_depth)
        model = desc.robot_model()
        camera = desc.camera()
        controller = make_controller(
            model,
            camera,
            gains,
            ControllerOptions(settings.controller_type, torque_limit=model.effort_limit),
        )
        # the gains for the period the tools run at, as the controller's first step makes them
        controller.set_posture(desc.q0, settings.control_period)
        # no physics_period: the plants integrate the viscous friction implicitly, so their
        # step is not bounded by it (the table gives the bound an explicit plant would have)
        report = analyse(controller, settings.control_period)
    except GainError as exc:
        fix = "give that gain one value or one per joint in the --config file"
        out.problems.append(Problem("refused", "config", str(exc), fix))
        return out
    except (DescriptionError, ValueError, OSError, np.linalg.LinAlgError) as exc:
        fix = "correct what the message names in the description (README, Robots)"
        out.problems.append(Problem("refused", "description", str(exc), fix))
        return out
    out.robot = desc
    _chain(out, desc, model)
    _joints(out, desc, model, controller, report)
    _camera(out, desc, model, camera, controller, settings.trajectory)
    return out


def _chain(out: Findings, desc: RobotDescription, model) -> None:
    """The description, the chain root -> camera_link, the joint order, the locked joints."""
    out.lines += [
        f"robot {desc.name}: {desc.urdf_path}",
        f"  camera_link {desc.camera_link}, {model.n} controlled joints; joints, q0 and every "
        "array are in this order (the chain's, root to tip):",
        "  " + " -> ".join(desc.joints),
    ]
    if desc.locked:
        locked = ", ".join(f"{j} {v:g}" for j, v in desc.locked.items())
        out.lines.append(f"  locked (held at these positions, rad or m): {locked}")


COLUMNS = (  # (title, unit, width) of the per-joint table
    ("q0", "rad", 8), ("margin", "rad", 8), ("inertia", "kg m²", 9), ("free", "kg m²", 9),
    ("damping", "N m s", 9), ("armature", "kg m²", 9), ("K1", "N m s", 9), ("DᵀK2D", "N m s", 9),
    ("k_max", "N m s", 9), ("h·gain", "", 8), ("physics", "step s", 8),
)  # fmt: skip


def _joints(out: Findings, desc: RobotDescription, model, controller, report) -> None:
    """Per joint (:func:`~vtrack_ros.core.stability.analyse` at the control period): q0 and
    its margin to the limits, the inertia H_ii (with armature) and the free one 1/(H⁻¹)_ii,
    damping, armature, the gains K1 and D̂ᵀK2D̂ (diagonals), the largest stable velocity gain,
    the joint's per-period loop gain and the stable explicit physics step; then the loops."""
    lower, upper = model.model.lowerPositionLimit, model.model.upperPositionLimit
    h = report.period
    out.lines += [
        "",
        f"  per joint at q0, control period {h:g} s (free: the inertia with the other joints "
        "free; k_max: the largest stable velocity gain; h·gain: the joint's per-period loop "
        "gain, stable below 2; physics step: the largest explicit step of its viscous "
        "friction, for a plant that does not integrate it implicitly as vtrack's do):",
        "  " + f"{'joint':<22}" + "".join(f"{t:>{w}}" for t, _, w in COLUMNS),
        "  " + f"{'':<22}" + "".join(f"{u:>{w}}" for _, u, w in COLUMNS),
    ]
    for i, (j, js) in enumerate(zip(desc.joints, report.joints, strict=True)):
        margin = min(desc.q0[i] - lower[i], upper[i] - desc.q0[i])
        values = (desc.q0[i], margin, js.inertia, js.free_inertia, js.damping, js.armature,
                  js.K1, js.image, js.gain_limit, js.loop_gain, js.physics_step)  # fmt: skip
        cells = [f"{desc.q0[i]:>8.3f}", f"{margin:>8.3f}"]
        cells += [f"{v:>{w}.3g}" for v, (_, _, w) in zip(values[2:], COLUMNS[2:], strict=True)]
        out.lines.append(f"  {j:<22}" + "".join(cells))
        if margin < LIMIT_MARGIN:
            out.problems.append(Problem(
                "warning", j, f"q0 = {desc.q0[i]:g} is {margin:.3f} rad from its limit "
                f"[{lower[i]:g}, {upper[i]:g}]",
                f"move q0's {j} at least {LIMIT_MARGIN:g} rad inside its limits",
            ))  # fmt: skip
    g = controller.gains
    source = "from the model at q0" if g.from_model("K1") else "explicit"
    K2 = ", ".join(f"{v:.3g}" for v in np.diag(controller.K2))
    modes = report.mode_loop_gains
    loops = ", ".join(f"{k} {v:.2g}" for k, v in report.loops.items())
    out.lines += [
        f"  K1, K2 {source}: K2 diag ({K2}) N m/(px² m) s; adaptation K5⁻¹ = {g.adapt_gain:g} "
        f"scale² / {controller.inertia_scale:.3g} kg m² (mean joint inertia; a joint's "
        "armature and friction over its own, links the loop at rest barely sees raised)",
        f"  per-period loop gains: the modes of h·H⁻¹(K1 + D̂ᵀK2D̂) {modes[0]:.2g} to "
        f"{modes[-1]:.2g} (reverse above 1, diverge above 2), the adaptation "
        f"{report.adaptation_loop:.2g}, {loops}",
    ]
    out.problems += report.problems


def _camera(out: Findings, desc, model, camera, controller, spec: TrajectorySpec) -> None:
    """Where the camera looks at q0, where the target lands, D̂/ẑ's σ, upright or not."""
    T_e, J = model.kinematics(desc.q0)
    T_c = T_e @ desc.hand_eye
    out.T_c = T_c
    c, d = T_c[:3, 3], T_c[:3, 2]
    below = math.degrees(math.asin(float(np.clip(-d[2], -1.0, 1.0))))
    x = desc.target_center
    y, z = camera.project(T_e, x)
    out.lines += [
        "",
        f"camera at q0: at {_v(c)} m (base frame), looking along {_v(d)}, "
        f"{abs(below):.0f}° {'below' if below >= 0 else 'above'} the horizon",
        f"  default target at {_v(x)} m: depth {z:.3f} m, image ({y[0]:.1f}, {y[1]:.1f}) px "
        f"of {camera.width} x {camera.height}",
    ]
    sigma = np.linalg.svd(jac.D_matrix(camera, T_e, J, y, x) / z, compute_uv=False)
    out.lines.append(
        f"  image Jacobian D̂/ẑ at q0: singular values {sigma[0]:.0f}, {sigma[-1]:.0f} px/rad"
    )
    if sigma[-1] < SINGULAR_RATIO * sigma[0]:
        out.problems.append(
            Problem(
                "warning",
                "q0",
                f"near a singular pose: the image Jacobian's singular values are "
                f"{sigma[0]:.0f} and {sigma[-1]:.0f} px/rad",
                "choose a q0 with the elbow and the wrist bent (no two joint axes in line)",
            )
        )
    _upright(out, T_c)
    target = make_trajectory(desc.place(spec))
    period = 1.0 / spec.frequency if spec.frequency > 0 else 20.0
    out.path = np.array([target.position(t) for t in np.linspace(0.0, period, 121)])
    depths = np.array([camera.project(T_e, p)[1] for p in out.path])
    inside = all(camera.in_image(camera.project(T_e, p)[0]) for p in out.path)
    out.lines.append(
        f"  the target's path ({spec.kind}, {spec.amplitude:g} m): heights "
        f"{out.path[:, 2].min():.3f} to {out.path[:, 2].max():.3f} m, depths {depths.min():.3f} "
        f"to {depths.max():.3f} m, {'in' if inside else 'partly outside'} the image at q0"
    )
    w, h = camera.width, camera.height
    ray = np.linalg.solve(camera.K, [[0, w, w, 0], [0, 0, h, h], [1, 1, 1, 1]])  # (3, 4)
    out.corners = (T_c[:3, :3] @ (ray * z) + c[:, None]).T
    out.skeleton = [*_skeleton(model, desc.q0), (T_e[:3, 3].copy(), c.copy())]
    clear = min((_distance(p, a, b) for p in out.path for a, b in out.skeleton), default=np.inf)
    if clear < CLEARANCE:
        out.problems.append(
            Problem(
                "warning",
                "q0",
                f"the target's path passes {clear:.3f} m from a link of the arm at q0",
                "choose a q0 that looks away from the arm, or a target_center in front of it",
            )
        )


def _upright(out: Findings, T_c: np.ndarray) -> None:
    """Whether the image's down (optical +y) is the world's down, and the hand_eye turn."""
    down = T_c[:3, :3].T @ np.array([0.0, 0.0, -1.0])  # the world's down, optical frame
    if math.hypot(down[0], down[1]) < 0.3:
        out.lines.append("  the camera looks (nearly) vertically: the image has no up")
        return
    roll = round(math.degrees(math.atan2(down[0], down[1]))) + 0  # 0: down along image +y
    if abs(roll) <= UPRIGHT_DEG:
        out.lines.append(f"  image upright (turned {roll}° from the world's vertical)")
        return
    out.lines.append(f"  image not upright: the world's down points {roll}° from image down")
    out.problems.append(
        Problem(
            "warning",
            "hand_eye",
            f"the image is turned {roll}° from upright at q0",
            f"turn hand_eye's rotation {-roll}° about its optical z axis "
            f"(R · Rz({-roll}°)), or choose a q0 whose last joint turns it",
        )
    )


def _skeleton(model, q: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """Segments (a, b) from each joint's origin to its child joints' origins at q, every
    joint of the URDF (locked ones included), the base frame first."""
    pm, data = model.model, model.data
    pin.framesForwardKinematics(pm, data, q)
    kinds = (pin.FrameType.JOINT, pin.FrameType.FIXED_JOINT)
    segments = []
    for i, f in enumerate(pm.frames):
        if i == 0 or f.type not in kinds:
            continue
        k = f.parentFrame
        while k > 0 and pm.frames[k].type not in kinds:
            k = pm.frames[k].parentFrame
        a, b = data.oMf[k].translation.copy(), data.oMf[i].translation.copy()
        if np.linalg.norm(b - a) > 1e-6:
            segments.append((a, b))
    return segments


def _distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    t = np.clip((p - a) @ ab / max(ab @ ab, 1e-12), 0.0, 1.0)
    return float(np.linalg.norm(p - a - t * ab))


def _v(x: np.ndarray) -> str:
    return "(" + ", ".join(f"{float(v):.3f}" for v in x) + ")"


def picture(found: Findings, path: Path) -> Path:
    """The arm at q0 (its joints and links), the camera's view cone to the target's depth and
    the target's path, in 3-D, as a PNG at ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    for a, b in found.skeleton:
        ax.plot(*np.stack([a, b]).T, color="0.35", lw=4, solid_capstyle="round")
        ax.scatter(*b, color="0.1", s=12)
    c = found.T_c[:3, 3]
    for corner, nxt in zip(found.corners, np.roll(found.corners, -1, axis=0), strict=True):
        ax.plot(*np.stack([c, corner]).T, color="tab:blue", lw=1)
        ax.plot(*np.stack([corner, nxt]).T, color="tab:blue", lw=1)
    ax.plot(*found.path.T, color="tab:red", lw=2, label="target path")
    ax.scatter(*found.robot.target_center, color="tab:red", s=20)
    ax.scatter(*c, color="tab:blue", s=25, label="camera")
    points = np.vstack([np.zeros((1, 3)), *[np.stack(s) for s in found.skeleton], found.corners])
    mid, half = points.mean(axis=0), (points.max(axis=0) - points.min(axis=0)).max() / 2 + 0.05
    lo, hi = mid - half, mid + half
    ax.set(xlim=(lo[0], hi[0]), ylim=(lo[1], hi[1]), zlim=(lo[2], hi[2]))
    ax.set(xlabel="x [m]", ylabel="y [m]", zlabel="z [m]")
    ax.set_box_aspect((1, 1, 1))
    ax.view_init(elev=20, azim=-60)
    ax.set_title(f"{found.robot.name} at q0: camera view cone to the target depth")
    ax.legend(loc="upper left")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def start_warnings(
    robot: str | Path,
    config: str | Path | None = None,
    loaded: tuple[Gains, dict[str, Any]] | None = None,
) -> list[str]:
    """The warnings of check-robot for ``robot`` (one line each, with its fix), for a tool to
    print at start; a refused description is left to the tool's own error."""
    found = inspect(robot, config, loaded)
    return [f"check-robot {p.line()}" for p in found.problems if p.level == "warning"]


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="vtrack check-robot",
        description="What the tools make of a robot description: the chain and joint order, "
        "the model and gains per joint, the sampled loops, the camera and the target at q0, a "
        "picture; a verdict (exit 0 ready, 1 warnings, 2 refused) with the fix of each problem.",
    )
    p.add_argument("robot", help="NAME (config/robots/) or FILE.yaml")
    p.add_argument("--config", default=None, help="YAML (default: config/controller.yaml)")
    p.add_argument("--picture", default=None, help="PNG path (default: runs/check-robot/NAME.png)")
    p.add_argument("--no-picture", action="store_true", help="write no picture")
    return p


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    found = inspect(args.robot, args.config)
    if found.lines:
        print("\n".join(found.lines))
    if found.robot is not None and not args.no_picture:
        default = Path("runs") / "check-robot" / f"{found.robot.name}.png"
        print(f"picture: {picture(found, Path(args.picture or default))}")
    if found.problems and found.lines:
        print("")
    for problem in found.problems:
        print(problem.line())
    print(found.verdict())
    return found.exit_code
