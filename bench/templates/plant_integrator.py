"""How the plants integrate the URDF's viscous friction (bench/plant_integrator.py): accuracy
against a fine reference and CPU per step, open loop on three arms, and `vtrack simulate`."""

from __future__ import annotations

from templates.fmt import fill, sig


def render(record: dict) -> str:
    d = record["data"]
    intro = (
        "Each arm driven open loop for 1 s from rest (gravity compensation plus a 1.3 Hz sine of "
        "2 % of each joint's effort limit, held over 10 ms periods), by each integrator at 1 ms. "
        "h λ_max: the 1 ms step times the largest eigenvalue of H⁻¹B at the start pose (the "
        "explicit rules are stable below 2). Error: the largest |q − q_ref| over the run, "
        "q_ref the explicit midpoint rule with steps ≤ 0.1 ms and h λ_max ≤ 0.25 (its own "
        "error, against half those steps, in the last column). CPU per 1 ms step: process "
        f"time, best of 3 runs (1 for the substepped rule). The explicit midpoint rule runs "
        f"from commit `{d['former_commit']}`; `Plant` is "
        "core/plant.py's Rosenbrock step; the substepped rule cuts each 1 ms step into "
        "⌈h λ_max⌉ explicit midpoint steps, λ_max taken each control period (the step chosen "
        "from the model's time constants)."
    )
    table = [
        "| arm | h λ_max | integrator | error rad | CPU µs / step | reference's error rad |",
        "|---|---|---|---|---|---|",
    ]
    for row in d["open_loop"]:
        for m in row["methods"]:
            error = m["failure"] or sig(m["error_rad"], 2)
            table.append(
                f"| {row['arm']} | {sig(row['h_lambda_max'], 3)} | {m['method']} | {error} | "
                f"{sig(m['us_per_step'], 3)} | {sig(row['reference_error_rad'], 2)} |"
            )
    closed = [
        "| plant | RMS px | CPU s | wall s | real-time factor, CPU | real-time factor, wall |",
        "|---|---|---|---|---|---|",
    ]
    for r in d["closed_loop"]:
        closed.append(
            f"| {r['method']} | {r['rms_px']!r} | {r['cpu_s']:.2f} | {r['wall_s']:.2f} | "
            f"{r['duration_s'] / r['cpu_s']:.1f}× | {r['duration_s'] / r['wall_s']:.1f}× |"
        )
    loop = (
        "`vtrack simulate`'s default run (arm3dof, 20 s, `simulate.run` only, the fastest of 3 "
        "runs by CPU time; the reference once) with each plant:"
    )
    bullet = [
        "| arm | bridge's Bullet arm | error rad | speed at the end rad/s | CPU µs / step |",
        "|---|---|---|---|---|",
    ]
    for r in d.get("bullet", []):
        bullet.append(
            f"| {r['robot']} | {r['variant']} | {sig(r['error_rad'], 2)} | "
            f"{sig(r['max_velocity'], 2)} | "
            f"{sig(r['us_per_step'] if r['variant'].endswith('(World)') else None, 3)} |"
        )
    bridge = (
        "The bridge (sim_bridge/world.py, Bullet's semi-implicit Euler at 1 ms) with the "
        "friction taken at the new velocity (World) and given to Bullet as −b q̇ (the step "
        "before). arm3dof: a torque step from q0 over 0.5 s, error against RK4 at 0.1 ms; the "
        "others: gravity compensation from rest for 1.5 s, error the drift from q0 (none is "
        "the exact motion). CPU: the best of three 0.5 s spans, per physics step, the Python "
        "around Bullet included (for World only: the explicit step is the bench's stand-in)."
    )
    parts = [fill(intro), "\n".join(table), fill(loop), "\n".join(closed)]
    if d.get("bullet"):
        parts += [fill(bridge), "\n".join(bullet)]
    return "\n\n".join(parts)
