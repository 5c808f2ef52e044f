"""Error of the default solver on the loaded case study against a tight-tolerance solve.

Both solves run the loaded §13 case (`reference.case_study_loop`) from t = 0, saving every
0.5 s: the default solver (`default_solver`) at each rtol = atol of --tol (default 3e-4,
the case study's) and the reference (`WireIMEX(rtol=1e-7)` at rtol = atol = 1e-7, which
steps to each set-point jump as the default does). Printed: steps, wall time (second
call), and the largest absolute error over the save times of the horizontal position,
heading, roll, crane joints and the top element's tension.

Run: python benchmarks/accuracy_case_study.py [--duration 600] [--tol 1e-4 [3e-4 ...]]
"""

from __future__ import annotations

import argparse
import platform
import time

import jax
import jax.numpy as jnp
import numpy as np

import vesselsim  # noqa: F401  (float64)
from vesselsim.reference import case_study_loop
from vesselsim.simulate import solve_closed_loop
from vesselsim.solver import WireIMEX


def solve(loop, state, ts, tol, solver=None):
    """(run, steps, wall [s] of the second call) of one closed-loop solve."""
    run = jax.jit(
        lambda s: solve_closed_loop(
            loop.plant, loop.env, loop.dp, s, ts, loop.crane, solver=solver, rtol=tol, atol=tol
        )
    )
    jax.block_until_ready(run(state))
    tick = time.perf_counter()
    out = jax.block_until_ready(run(state))
    return out, int(out.num_steps), time.perf_counter() - tick


def errors(run, ref) -> dict:
    q, q_ref = np.asarray(run.state.q), np.asarray(ref.state.q)
    tension = np.asarray(run.signals.tension[:, 0])
    tension_ref = np.asarray(ref.signals.tension[:, 0])
    return {
        "position [mm]": 1e3 * np.max(np.linalg.norm(q[:, 0:2] - q_ref[:, 0:2], axis=1)),
        "heading [deg]": np.rad2deg(np.max(np.abs(q[:, 5] - q_ref[:, 5]))),
        "roll [deg]": np.rad2deg(np.max(np.abs(q[:, 3] - q_ref[:, 3]))),
        "crane joints [deg]": np.rad2deg(np.max(np.abs(q[:, 6:] - q_ref[:, 6:]))),
        "top tension [kN]": 1e-3 * np.max(np.abs(tension - tension_ref)),
    }


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=600.0)
    parser.add_argument("--tol", type=float, nargs="+", default=[3e-4])
    parser.add_argument("--case", choices=["loaded", "unloaded"], default="loaded")
    args = parser.parse_args()
    loop, state = case_study_loop(wire=True if args.case == "loaded" else 0.0)
    ts = jnp.arange(0.0, args.duration + 0.25, 0.5)
    ref, ref_steps, ref_wall = solve(loop, state, ts, 1e-7, WireIMEX(rtol=1e-7))
    print(
        f"JAX {jax.__version__}, {platform.machine()}, {jax.default_backend()}, float64; "
        f"{args.case} case study, {args.duration:g} s"
    )
    print(f"  reference (rtol = atol = 1e-7): {ref_steps} steps, {ref_wall:.2f} s")
    for tol in args.tol:
        run, steps, wall = solve(loop, state, ts, tol)
        print(f"  default solver, rtol = atol = {tol:g}: {steps} steps, {wall:.2f} s")
        for name, value in errors(run, ref).items():
            print(f"    {name:20s} {value:10.3g}")


if __name__ == "__main__":
    main()
