"""Where the time of one step of the loaded case study goes (the default `WireIMEX` solver).

One step of `vesselsim.solver.WireIMEX` (KenCarp5 by default: 8 stages) computes at each
stage, once, what its implicit solve and its explicit part share: the pose (B(q) by CRBA
and its Cholesky factor, the CG and tip ports), the port coupling (the tip, joint and
thruster port maps) and the DP command. It then evaluates the explicit part of the model
and, at each implicit stage, builds the block-tridiagonal matrix of the wire and ports and
the thrusters' 3 × 3 blocks and runs its chord iterations. This script advances the loaded
case study to t = 30 s, then times each piece called 200 times inside a compiled
`fori_loop` (as the solver calls it; best of 5; the explicit part and the solve net of the
shared part), one whole solver step the same way, and a 100 s solve (steps, wall time),
and prints the cost per step of each part and the remainder: the solver's own overhead.

Run: python benchmarks/profile_case_study.py   (pin it with `taskset -c N` for timings)
"""

from __future__ import annotations

import platform
import time

import jax
import jax.flatten_util
import jax.numpy as jnp

import vesselsim  # noqa: F401  (float64)
from vesselsim import solver as imex
from vesselsim.reference import case_study_loop
from vesselsim.simulate import default_solver, solve_closed_loop
from vesselsim.system import (
    closed_loop_explicit_field,
    closed_loop_pose,
    dp_command,
    joint_damping,
)

REPEATS = 200


def in_loop(fn, flat, unravel, repeats=REPEATS) -> float:
    """Best of 5 mean cost [µs] of fn(state) called `repeats` times in a compiled loop."""

    def body(i, acc):
        out = fn(unravel(flat + 1e-12 * i))
        return acc + sum(jnp.sum(x) for x in jax.tree_util.tree_leaves(out))

    run = jax.jit(lambda: jax.lax.fori_loop(0, repeats, body, 0.0))
    run().block_until_ready()
    best = float("inf")
    for _ in range(5):
        tick = time.perf_counter()
        run().block_until_ready()
        best = min(best, time.perf_counter() - tick)
    return best / repeats * 1e6


def main():
    loop, state = case_study_loop(wire=True)
    model, env, ctrl, crane = loop.plant, loop.env, loop.dp, loop.crane
    tol = 3e-4  # the case study's
    solver = default_solver(model).with_tolerances(tol, tol)

    run = jax.jit(
        lambda s, ts: solve_closed_loop(model, env, ctrl, s, ts, crane, rtol=tol, atol=tol)
    )
    warm = run(state, jnp.linspace(0.0, 30.0, 61))
    state = jax.tree_util.tree_map(lambda x: x[-1], warm.state)
    flat, unravel = jax.flatten_util.ravel_pytree(state)
    ts = jnp.linspace(30.0, 130.0, 201)
    jax.block_until_ready(run(state, ts))
    tick = time.perf_counter()
    sol = jax.block_until_ready(run(state, ts))
    solve_wall = time.perf_counter() - tick
    steps = int(sol.num_steps)

    damping = joint_damping(crane, model.multibody.n_joints)
    hg = 0.25 * 0.25  # γ h at a typical step

    def shared(y):
        """What a stage computes once for its solve and its explicit part."""
        at_pose = closed_loop_pose(loop, y.q)
        return at_pose, imex.port_coupling(loop, y.q, at_pose), dp_command(loop, 30.0, y)

    def explicit_part(y):
        at_pose, _, command = shared(y)
        return closed_loop_explicit_field(30.0, y, loop, command, at_pose)

    def implicit_part(y):
        _, coupling, command = shared(y)
        return imex._stage_solve(
            loop, y, coupling, damping, command.thrust, y, hg, solver.iterations, solver.scale
        )

    common = in_loop(shared, flat, unravel)
    explicit = in_loop(explicit_part, flat, unravel) - common
    stage = in_loop(implicit_part, flat, unravel) - common
    step = in_loop(
        lambda y: solver.step(None, 30.0, 30.25, y, loop, None, False)[0], flat, unravel, 50
    )
    tableau = imex._ARK[solver.method][0].tableau.tableaus[0]
    stages = len(tableau.c) + 1
    parts = {
        f"pose, port coupling, DP command × {stages} stages": stages * common,
        f"explicit part × {stages} stages": stages * explicit,
        # Stage 0 is explicit (a_00 = 0): no solve.
        f"implicit stage solve × {stages - 1} ({solver.iterations} chord iterations each)": (
            stages - 1
        )
        * stage,
    }
    print(
        f"JAX {jax.__version__}, {platform.machine()}, {jax.default_backend()}, float64; "
        f"state size {flat.shape[0]}; loaded case study at t = 30 s, rtol = atol = {tol:g}"
    )
    print(f"  pose, port coupling, DP command, once {common:8.1f} µs")
    print(f"  explicit part, one evaluation         {explicit:8.1f} µs")
    print(f"  implicit stage, one solve             {stage:8.1f} µs")
    print(f"  one WireIMEX step (in a loop)         {step:8.1f} µs")
    print("  per step:")
    for name, us in parts.items():
        print(f"    {name:58s} {us:8.1f} µs")
    rest = step - sum(parts.values())
    print(f"    {'solver overhead (stage combinations, error norm, rest)':58s} {rest:8.1f} µs")
    per_step = solve_wall / steps * 1e6
    print(
        f"  100 s solve from t = 30 s: {steps} steps, {solve_wall:.2f} s wall, "
        f"{per_step:.0f} µs per step in diffeqsolve (its loop, step control and saving add "
        f"{per_step - step:.0f} µs), real-time factor {100.0 / solve_wall:.1f}"
    )


if __name__ == "__main__":
    main()
