"""Solver choice for the full model: vessel, waves, DP, crane drives and the loaded wire.

The loaded case of the case study (MODEL.md §13) over its first `--t1` seconds (default
600 s: the northward move starts at 100 s), in the reference sea. Each IMEX solver
(implicit: the wire element forces and the tip force they put on the crane; explicit:
everything else) runs jitted twice: compile time = first call − second call, run time =
the second call. Errors are against a tight-tolerance KenCarp4 (Newton) reference (rtol 1e-6) at
1 s save times: vessel position (N, E) [m], roll [deg], payload position [m] and top
tension [kN].

An explicit solver (Tsit5, adaptive) is run over a short horizon only (`--explicit-t1`,
default 10 s): the wire's stiff modes cap its step, and its step count is given per
simulated second next to the others.

Run: python benchmarks/bench_full_model.py [--t1 600] [--explicit-t1 10]
"""

from __future__ import annotations

import argparse
import platform
import time

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

import vesselsim  # noqa: F401  (float64)
from vesselsim import ports
from vesselsim.control.crane import default_crane_controller
from vesselsim.reference import (
    case_study_initial,
    case_study_schedule,
    default_dp_controller,
    reference_environment,
    reference_model,
)
from vesselsim.simulate import canonical, closed_loop_terms
from vesselsim.system import ClosedLoop, initial_closed_loop_state
from vesselsim.wire import top_force


def _newton():
    return diffrax.with_stepsize_controller_tols(optx.Newton)()


SOLVERS = {
    "KenCarp4 IMEX, chord (default)": (lambda: diffrax.KenCarp4(), 1e-4),
    "KenCarp3 IMEX, chord": (lambda: diffrax.KenCarp3(), 1e-4),
    "KenCarp4 IMEX, Newton": (lambda: diffrax.KenCarp4(root_finder=_newton()), 1e-4),
}
# Newton for the reference: at tight tolerances the chord iteration keeps failing and
# shrinking the step (a chord reference at rtol 1e-6 did not finish in 25 min).
REFERENCE = (lambda: diffrax.KenCarp4(root_finder=_newton()), 1e-6)


def setup():
    model = reference_model(wire=True)
    env = reference_environment(0)
    ctrl = default_dp_controller(schedule=case_study_schedule(), start=case_study_initial())
    q0 = initial_closed_loop_state(reference_model(wire=0.0), ctrl).q
    crane = default_crane_controller(model.multibody, q0[6:])
    state0 = initial_closed_loop_state(model, ctrl, None, crane)
    return canonical((model, env, ctrl, state0, crane))


def make_solve(solver, rtol, t1):
    ts = jnp.arange(0.0, t1 + 0.5, 1.0)

    @eqx.filter_jit
    def solve(model, env, ctrl, state0, crane):
        sol = diffrax.diffeqsolve(
            closed_loop_terms(solver, model),
            solver,
            0.0,
            t1,
            None,
            state0,
            ClosedLoop(model, env, ctrl, crane),
            saveat=diffrax.SaveAt(ts=ts),
            stepsize_controller=diffrax.PIDController(rtol=rtol, atol=rtol),
            max_steps=2_000_000,
        )
        ys = sol.ys

        def tension(y):
            mb = model.multibody
            kin = ports.kinematics(
                mb, model.added_mass(), y.q, y.p, tip=model.tip, momentum_rate=False
            )
            force = top_force(
                model.wire, y.wire.pos, y.wire.vel, kin.tip.position, kin.tip_velocity_ned
            )
            return jnp.linalg.norm(force)

        out = dict(
            ne=ys.q[:, 0:2],
            roll=ys.q[:, 3],
            payload=ys.wire.pos[:, -1],
            tension=jax.vmap(tension)(ys),
        )
        return out, sol.stats["num_steps"], sol.stats["num_rejected_steps"]

    return solve


def timed(solve, args):
    start = time.perf_counter()
    jax.block_until_ready(solve(*args))
    first = time.perf_counter() - start
    start = time.perf_counter()
    out = jax.block_until_ready(solve(*args))
    run = time.perf_counter() - start
    return out, first - run, run


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--t1", type=float, default=600.0)
    parser.add_argument("--explicit-t1", type=float, default=10.0)
    args = parser.parse_args()
    setup_args = setup()
    print(
        f"JAX {jax.__version__}, {platform.processor() or platform.machine()}, "
        f"{jax.default_backend()}, float64; {jax.device_count()} device(s)"
    )
    print(f"loaded case study, first {args.t1:g} s, reference sea; save every 1 s")
    rows = []
    head = f"{'solver':32s} {'rtol':>6s} {'compile s':>9s} {'run s':>7s} {'RTF':>6s}"
    print(head + f" {'steps':>7s} {'rej':>5s}", flush=True)
    for name, (make, rtol) in SOLVERS.items():
        (out, steps, rejected), compile_s, run = timed(
            make_solve(make(), rtol, args.t1), setup_args
        )
        rows.append((name, {k: np.asarray(v) for k, v in out.items()}))
        print(
            f"{name:32s} {rtol:6.0e} {compile_s:9.1f} {run:7.1f} {args.t1 / run:6.2f} "
            f"{int(steps):7d} {int(rejected):5d}",
            flush=True,
        )
    t1 = args.explicit_t1
    (out, steps, rejected), compile_s, run = timed(
        make_solve(diffrax.Tsit5(), 1e-4, t1), setup_args
    )
    print(
        f"{'Tsit5 explicit (short horizon)':32s} {1e-4:6.0e} {compile_s:9.1f} {run:7.1f} "
        f"{t1 / run:6.2f} {int(steps):7d} {int(rejected):5d}  over {t1:g} s only: "
        f"{int(steps) / t1:.0f} steps per simulated s",
        flush=True,
    )
    # The reference last: its tight solve is the slowest part, the table above stands alone.
    make, rtol = REFERENCE
    start = time.perf_counter()
    ref, ref_steps, _ = jax.block_until_ready(make_solve(make(), rtol, args.t1)(*setup_args))
    ref_run = time.perf_counter() - start
    ref = {k: np.asarray(v) for k, v in ref.items()}
    print(
        f"reference: KenCarp4 IMEX (Newton) rtol {rtol:g}: {int(ref_steps)} steps, "
        f"{ref_run:.1f} s (compile included)"
    )
    print(
        f"{'errors against it, max over 1 s saves':38s} {'N,E m':>8s} {'roll °':>8s} "
        f"{'payload m':>9s} {'T kN':>7s}"
    )
    for name, out in rows:
        err_ne = np.max(np.abs(out["ne"] - ref["ne"]))
        err_roll = np.rad2deg(np.max(np.abs(out["roll"] - ref["roll"])))
        err_payload = np.max(np.linalg.norm(out["payload"] - ref["payload"], axis=1))
        err_t = np.max(np.abs(out["tension"] - ref["tension"])) / 1e3
        print(f"{name:38s} {err_ne:8.1e} {err_roll:8.1e} {err_payload:9.1e} {err_t:7.2f}")


if __name__ == "__main__":
    main()
