"""Cost of the port step (`ports.kinematics`) and of the crane drive model built on it.

The subject is the reference model with its wire (`reference_model(wire=True)`): vessel
plus the 3-joint crane, n = 9, the crane tip and the three thruster points as ports, with
f_p (momentum_rate=True), as `vesselsim.system.loop_kinematics` asks for it in the explicit
right-hand side. Each function is jitted and called `--calls` times inside one
`jax.lax.fori_loop` (each call's input depends on the last call's output, so nothing is
hoisted out of the loop); the time is the minimum of `--runs` runs, per call. The size of
each traced program is its number of jaxpr equations, counted at the top level and
recursively through every sub-jaxpr (pjit, custom_jvp, …).

Measured:
    kinematics          `ports.kinematics(..., momentum_rate=True)`, tip and thrusters;
    kinematics + crane  the same, then `crane_dynamics_from_kinematics` on its output
                        (the crane model's marginal cost is the difference);
    crane_dynamics      the public vessel-fixed model `crane_dynamics(mb, q_c, ω_c)`;
    gradient of both    reverse mode of a scalar of "kinematics + crane" in (q, p).
The compile time is that of the whole fori_loop program.

Run: taskset -c 1 python benchmarks/bench_multibody.py [--calls 500] [--runs 7]
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import jax
import jax.numpy as jnp

import vesselsim  # enables float64
from vesselsim import ports
from vesselsim.control.crane import crane_dynamics, crane_dynamics_from_kinematics
from vesselsim.reference import default_dp_controller, reference_model


def count_equations(jaxpr) -> int:
    """Equations of a jaxpr and of every jaxpr nested in its equations' parameters."""
    total = 0
    for eqn in jaxpr.eqns:
        total += 1
        for value in eqn.params.values():
            for sub in value if isinstance(value, tuple | list) else (value,):
                if isinstance(sub, jax.extend.core.ClosedJaxpr):
                    total += count_equations(sub.jaxpr)
                elif isinstance(sub, jax.extend.core.Jaxpr):
                    total += count_equations(sub)
    return total


def _scalar(tree) -> jax.Array:
    leaves = [x for x in jax.tree.leaves(tree) if isinstance(x, jax.Array)]
    return sum(jnp.sum(x) for x in leaves)


def looped(fn, calls: int):
    """x ↦ x after `calls` calls of fn, each input nudged by the last output."""

    def body(_, x):
        return jax.tree.map(lambda leaf: leaf + 1e-18 * _scalar(fn(*x)), x)

    return jax.jit(lambda x: jax.lax.fori_loop(0, calls, body, x))


def measure(name, fn, args, calls, runs) -> dict:
    jaxpr = jax.make_jaxpr(fn)(*args)
    tick = time.perf_counter()
    compiled = looped(fn, calls).lower(args).compile()
    compile_s = time.perf_counter() - tick
    jax.block_until_ready(compiled(args))
    times = []
    for _ in range(runs):
        tick = time.perf_counter()
        jax.block_until_ready(compiled(args))
        times.append(time.perf_counter() - tick)
    return {
        "name": name,
        "top": len(jaxpr.eqns),
        "all": count_equations(jaxpr.jaxpr),
        "per_call_us": min(times) / calls * 1e6,
        "compile_s": compile_s,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=500, help="calls per fori_loop")
    parser.add_argument("--runs", type=int, default=7, help="runs; the minimum is kept")
    args = parser.parse_args()

    model = reference_model(wire=True)
    mb, added, tip = model.multibody, model.added_mass(), model.tip
    thrusters = default_dp_controller().thrusters.position
    g = model.hydro.g
    q = jnp.array([3.0, -2.0, 0.4, 0.05, -0.03, 0.7, 1.2, 0.4, 0.6])
    omega = jnp.array([0.3, -0.2, 0.05, 0.02, -0.01, 0.04, 0.2, -0.1, 0.3])
    p = (vesselsim.mass_matrix(mb, q) + added) @ omega

    def fields(k):
        return (k.omega, k.inertia, k.momentum_rate, k.cg, k.tip, k.tip_velocity_ned, k.thrusters)

    def kin(q, p):
        return fields(ports.kinematics(mb, added, q, p, tip=tip, thruster_points=thrusters))

    def kin_crane(q, p):
        k = ports.kinematics(mb, added, q, p, tip=tip, thruster_points=thrusters)
        return fields(k), crane_dynamics_from_kinematics(mb, k, g)

    def fixed(q_c, omega_c):
        return crane_dynamics(mb, q_c, omega_c, g)

    def kin_grad(q, p):
        # Reverse mode through the port step, as gradient-based tuning runs it.
        return jax.grad(lambda q, p: _scalar(kin_crane(q, p)), argnums=(0, 1))(q, p)

    rows = [
        measure("kinematics", kin, (q, p), args.calls, args.runs),
        measure("kinematics + crane", kin_crane, (q, p), args.calls, args.runs),
        measure("crane_dynamics", fixed, (q[6:], omega[6:]), args.calls, args.runs),
        measure("gradient of both", kin_grad, (q, p), args.calls, args.runs),
    ]
    print(f"machine: {platform.machine()} {platform.processor() or ''}, {os.cpu_count()} cpus")
    print(f"affinity: cpus {sorted(os.sched_getaffinity(0))}")
    print(f"jax {jax.__version__} ({jax.devices()[0].platform})")
    print(f"vesselsim from {os.path.dirname(vesselsim.__file__)}")
    print(f"{args.calls} calls per fori_loop, minimum of {args.runs} runs")
    print(f"{'':20s} {'eqns (top)':>10s} {'eqns (all)':>10s} {'µs / call':>10s} {'compile s':>10s}")
    for r in rows:
        print(
            f"{r['name']:20s} {r['top']:10d} {r['all']:10d} {r['per_call_us']:10.2f}"
            f" {r['compile_s']:10.2f}"
        )
    crane = rows[1]["per_call_us"] - rows[0]["per_call_us"]
    extra = rows[1]["all"] - rows[0]["all"]
    print(f"{'crane (marginal)':20s} {'':10s} {extra:10d} {crane:10.2f}")


if __name__ == "__main__":
    main()
