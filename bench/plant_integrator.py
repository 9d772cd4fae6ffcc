"""How the plants integrate the URDF's viscous friction: accuracy and cost per step.

    python bench/plant_integrator.py          # ~3 min; writes docs/data/plant_integrator.json

Arms: arm3dof (0.02 N m s/rad, 0.01 kg m² armature), TIAGo's 7-joint arm as installed
(example-robot-data; 1 N m s/rad on joints as light as 4e-6 kg m²) and the generated light-wrist
arm of the tests (test/damped_arm.py, 5 N m s/rad on a 2e-5 kg m² roll wrist). Each is driven
open loop for 1 s by gravity compensation plus a 1.3 Hz sine of 2 % of each joint's effort limit
(zero-order hold at 100 Hz), from rest at a pose away from the limits.

Integrators, each at 1 ms unless said: the explicit midpoint rule (the plant of ``--former``,
loaded from git); :class:`vtrack_ros.core.plant.Plant` (the Rosenbrock step, γ = 1 − 1/√2), and
with the other L-stable γ = 1 + 1/√2; the explicit midpoint rule with the 1 ms step cut into
⌈h λ_max⌉ substeps, λ_max the largest eigenvalue of H⁻¹B at the start of each control period
(the step chosen from the model's time constants, h λ ≤ 1 against the limit 2). The reference
is that substepped rule with steps ≤ 0.1 ms and h λ_max ≤ 0.25; the same with half the steps
says how far the reference itself is from the continuous motion. Errors: the largest
|q − q_ref| over the samples every 10 ms; cost: CPU time per 1 ms of motion, the best of 3 runs
(1 for the substepped rule; process time: the machine is shared).
The closed loop: `vtrack simulate`'s default run (arm3dof, 20 s) with the explicit midpoint rule and
this one, its RMS image error, and its CPU and wall time. The bridge's Bullet arm with the friction
taken implicitly (sim_bridge/world.py) and explicitly (the step before): a torque step on
arm3dof against RK4 at 0.1 ms, gravity compensation of the shipped arms for 1.5 s (drift and
speed at the end), CPU per physics step (the best of three 0.5 s spans, the step's Python
around Bullet included).
"""

from __future__ import annotations

import argparse
import importlib.util
import math
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from provenance import ROOT
from results import Run

sys.path.insert(0, str(ROOT / "test"))

from damped_arm import CAMERA, damped_arm_urdf

import vtrack_ros.closed_loop as loop
import vtrack_ros.core.plant as plant_module
from vtrack_ros.core.description import load_description, read_urdf
from vtrack_ros.core.robot import RobotModel
from vtrack_ros.sim_config import SimSettings, load_config

TIAGO = "package://example-robot-data/robots/tiago_description/robots/tiago_no_hand.urdf"
DURATION, PERIOD, H = 1.0, 0.01, 1e-3
ROSENBROCK_GAMMAS = {"Rosenbrock γ = 1 − 1/√2 (Plant)": 1 - 1 / math.sqrt(2),
                     "Rosenbrock γ = 1 + 1/√2": 1 + 1 / math.sqrt(2)}  # fmt: skip


def arms() -> list[tuple[str, RobotModel, np.ndarray]]:
    d = load_description("arm3dof")
    _, tiago_xml, _ = read_urdf(TIAGO)
    tiago = RobotModel.from_urdf(tiago_xml, "arm_7_link", [f"arm_{i}_joint" for i in range(1, 8)])
    generated = RobotModel.from_urdf(damped_arm_urdf(5.0), CAMERA)
    return [
        ("arm3dof", d.robot_model(), np.array([0.05, 0.3, -0.4])),
        ("TIAGo arm (7)", tiago, np.array([0.2, 0.3, -0.5, 1.0, 0.5, 0.3, 0.1])),
        ("generated light wrist, b = 5", generated, np.array([0.0, 0.2, 0.0])),
    ]


def stiffness(robot: RobotModel, q: np.ndarray) -> float:
    """λ_max [1/s]: the largest eigenvalue of H⁻¹B at q (B = diag(b))."""
    H = robot.mass_matrix(q)
    return float(np.max(np.linalg.eigvals(np.linalg.solve(H, np.diag(robot.friction))).real))


def torques(robot: RobotModel, q: np.ndarray, t: float) -> np.ndarray:
    """The open-loop drive at period start t: gravity compensation plus the sine."""
    limit = np.where(np.isfinite(robot.effort_limit), robot.effort_limit, 1.0)
    phase = np.arange(robot.n)
    return robot.gravity(q) + 0.02 * limit * np.sin(2 * np.pi * 1.3 * t + phase)


class Substepped:
    """The explicit midpoint rule, each 1 ms step cut into max(⌈h λ_max / ``ratio``⌉,
    h / ``cap``) substeps, λ_max at the start of each :meth:`advance` (a control period)."""

    def __init__(self, robot: RobotModel, q0: np.ndarray, ratio: float, cap: float) -> None:
        self.robot, self.q, self.qd = robot, q0.copy(), np.zeros_like(q0)
        self.ratio, self.cap = ratio, cap

    def advance(self, tau: np.ndarray, duration: float) -> None:
        f = self.robot.forward_dynamics
        lam = stiffness(self.robot, self.q)
        n = max(math.ceil(H * lam / self.ratio), round(H / self.cap))
        dt = H / n
        for _ in range(round(duration / dt)):
            v_mid = self.qd + 0.5 * dt * f(self.q, self.qd, tau)
            a_mid = f(self.q + 0.5 * dt * self.qd, v_mid, tau)
            self.q, self.qd = self.q + dt * v_mid, self.qd + dt * a_mid


def drive(make, robot: RobotModel, q0: np.ndarray) -> tuple[np.ndarray, float, str | None]:
    """(q every period (N, n), CPU s per 1 ms of motion, failure) of one open-loop run."""
    plant, qs, failure = make(), [], None
    t0 = time.process_time()
    with np.errstate(all="ignore"):
        for k in range(round(DURATION / PERIOD)):
            try:
                plant.advance(torques(robot, plant.q, k * PERIOD), PERIOD)
            except plant_module.PlantError as exc:
                failure = str(exc)
                break
            if not np.isfinite(plant.q).all():
                failure = f"state not finite at t = {(k + 1) * PERIOD:.2f} s"
                break
            qs.append(plant.q.copy())
    cpu = (time.process_time() - t0) / (len(qs) * PERIOD / H) if qs else math.nan
    return np.array(qs), cpu, failure


def former_plant(commit: str):
    """The core/plant.py of ``commit`` as a module."""
    text = subprocess.run(
        ["git", "show", f"{commit}:vtrack_ros/core/plant.py"],
        cwd=ROOT, check=True, capture_output=True, text=True,
    ).stdout  # fmt: skip
    path = Path(tempfile.mkdtemp()) / "former_plant.py"
    path.write_text(text)
    spec = importlib.util.spec_from_file_location("former_plant", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules["former_plant"] = module
    spec.loader.exec_module(module)
    return module


def open_loop(former) -> list[dict]:
    rows = []
    for name, robot, q0 in arms():
        lam = stiffness(robot, q0)
        ref, _, _ = drive(lambda r=robot, q=q0: Substepped(r, q, 0.25, 1e-4), robot, q0)
        finer, _, _ = drive(lambda r=robot, q=q0: Substepped(r, q, 0.125, 5e-5), robot, q0)
        methods = {"explicit midpoint": lambda r=robot, q=q0: former.Plant(r, q, H)}
        for label, gamma in ROSENBROCK_GAMMAS.items():
            methods[label] = lambda r=robot, q=q0, g=gamma: _rosenbrock(r, q, g)
        substepped = "explicit midpoint, ⌈h λ_max⌉ substeps"
        methods[substepped] = lambda r=robot, q=q0: Substepped(r, q, 1.0, H)
        row = {"arm": name, "n": robot.n, "h_lambda_max": H * lam, "methods": [],
               "reference_error_rad": float(np.abs(ref - finer).max())}  # fmt: skip
        for label, make in methods.items():
            costs, failure, qs = [], None, None
            for _ in range(1 if label == substepped else 3):
                qs, cpu, failure = drive(make, robot, q0)
                costs.append(cpu)
            error = float(np.abs(qs - ref[: len(qs)]).max()) if len(qs) and not failure else None
            row["methods"].append({"method": label, "error_rad": error, "failure": failure,
                                   "us_per_step": min(costs) * 1e6})  # fmt: skip
        rows.append(row)
        print(row, flush=True)
    return rows


def _rosenbrock(robot: RobotModel, q0: np.ndarray, gamma: float) -> plant_module.Plant:
    plant_module.GAMMA = gamma  # read by Plant's constructor and each step
    return plant_module.Plant(robot, q0, H)


def closed_loop(former) -> list[dict]:
    gains, sim = load_config(None)
    settings = SimSettings(**sim)
    rows = []
    plant_module.GAMMA = 1 - 1 / math.sqrt(2)
    cases = (("explicit midpoint", former.Plant, settings, 3),
             ("Plant", plant_module.Plant, settings, 3),
             ("Plant at 0.1 ms (reference)", plant_module.Plant,
              replace(settings, physics_period=1e-4), 1))  # fmt: skip
    for label, cls, settings_, repeats in cases:
        loop.Plant = cls
        best = None
        for _ in range(repeats):
            t0, w0 = time.process_time(), time.perf_counter()
            result = loop.run(settings_, gains)
            cpu, wall = time.process_time() - t0, time.perf_counter() - w0
            best = (cpu, wall) if best is None or cpu < best[0] else best
        rms = result.summary["image_error_rms_px"]
        rows.append({"method": label, "rms_px": rms, "cpu_s": best[0], "wall_s": best[1],
                     "duration_s": settings.duration})  # fmt: skip
        print(rows[-1], flush=True)
    loop.Plant = plant_module.Plant
    return rows


def explicit_step(arm, model: RobotModel):
    """The bridge's step with the friction torque given to Bullet explicitly (as before the
    implicit step): τ − b q̇ − I_a q̈, q̈ from the model's ABA with the friction at q̇."""
    armature = arm.armature
    order = arm._to_model

    def step(q: np.ndarray, dq: np.ndarray, tau: np.ndarray):
        applied = tau - arm.friction * dq
        if np.any(armature):
            i = slice(None) if order is None else order
            acc = model.forward_dynamics(q[i], dq[i], tau[i])
            applied = applied - armature * (acc if order is None else acc[arm._from_model])
        arm._torque(forces=applied.tolist())
        arm._step()
        return arm.state()

    return step


def bullet() -> list[dict]:
    """The bridge's Bullet arm, friction implicit (World) and explicit: a torque step on
    arm3dof against RK4 at 0.1 ms, gravity compensation on TIAGo's arm, CPU per step."""
    from sim_bridge.world import World, WorldConfig

    rows = []
    for robot in ("arm3dof", "ur5", "panda", "tiago_arm"):
        d = load_description(robot)
        for label in ("friction implicit (World)", "friction explicit"):
            with World(WorldConfig.of(d)) as world:
                model = world.model
                if label == "friction explicit":
                    world.arm.step = explicit_step(world.arm, model)
                q0 = world.state()[0]
                if robot == "arm3dof":  # the torque step of test_sim_world
                    tau = np.array([0.03, -0.42, -0.1])
                    qs = []
                    for _ in range(500):
                        world.step(tau, H)
                        qs.append(world.state()[0])
                    error = float(np.abs(np.array(qs) - rk4_step_response(model, q0, tau)).max())
                    cpu = math.nan
                else:
                    cpu = math.inf
                    for _ in range(3):  # 0.5 s each, the best by CPU
                        t0 = time.process_time()
                        for _ in range(50):
                            world.step(model.gravity(world.state()[0]), PERIOD)
                        cpu = min(cpu, (time.process_time() - t0) / 500)
                    error = float(np.abs(world.state()[0] - q0).max())
                rows.append({"robot": robot, "variant": label, "error_rad": error,
                             "max_velocity": float(np.abs(world.state()[1]).max()),
                             "us_per_step": cpu * 1e6})  # fmt: skip
                print(rows[-1], flush=True)
    return rows


def rk4_step_response(model: RobotModel, q0: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """q every 1 ms over 0.5 s from rest under τ held, RK4 at 0.1 ms (pinocchio's ABA)."""
    n, h = len(q0), 1e-4
    x = np.concatenate([q0, np.zeros(n)])

    def f(x):
        return np.concatenate([x[n:], model.forward_dynamics(x[:n], x[n:], tau)])

    out = []
    for k in range(5000):
        k1 = f(x)
        k2 = f(x + h / 2 * k1)
        k3 = f(x + h / 2 * k2)
        k4 = f(x + h * k3)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        if k % 10 == 9:
            out.append(x[:n].copy())
    return np.array(out)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--former", default="cc5f686", help="commit of the explicit plant")
    args = p.parse_args()
    if not Path(plant_module.__file__).is_relative_to(ROOT):
        sys.exit(f"vtrack_ros is imported from {plant_module.__file__}: set PYTHONPATH={ROOT}")
    run = Run("plant_integrator")
    former = former_plant(args.former)
    data = {"former_commit": args.former, "open_loop": open_loop(former),
            "closed_loop": closed_loop(former), "bullet": bullet()}  # fmt: skip
    plant_module.GAMMA = 1 - 1 / math.sqrt(2)
    run.write(data)


if __name__ == "__main__":
    main()
