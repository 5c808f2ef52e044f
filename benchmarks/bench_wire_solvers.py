"""Implicit, IMEX and explicit solvers on the stiff wire + payload (MODEL.md §11–12).

Reference wire and payload (40 m, 5 elements, 100 t), hanging from a crane tip at z = −20 m
(payload submerged, drag on, current 0.2 m/s south), the tip heaving 1 m with an 8 s period:
x_0(t) = x_0 + [0, 0, sin(2π t / 8)]. 60 s from the static hanging state. Each solver is
jitted; the compile time is the first call minus a second (timed) call. The error is the
max over 121 save times of the payload position error [m] against a tight-tolerance
Kvaerno5 reference (rtol 1e-10).

Run: python benchmarks/bench_wire_solvers.py [--t1 60]
"""

from __future__ import annotations

import argparse
import platform
import time

import jax

jax.config.update("jax_enable_x64", True)

import diffrax  # noqa: E402
import equinox as eqx  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import optimistix as optx  # noqa: E402

from vesselsim.reference import reference_wire  # noqa: E402
from vesselsim.wire import hanging_initial_state, wire_derivative  # noqa: E402

TOP0 = jnp.array([0.0, 0.0, -20.0])
CURRENT = jnp.array([-0.2, 0.0, 0.0])
OMEGA = 2.0 * jnp.pi / 8.0
UP = jnp.array([0.0, 0.0, 1.0])


def _field(part):
    def field(t, y, params):
        pos, vel = y
        top = TOP0 + jnp.sin(OMEGA * t) * UP
        top_vel = OMEGA * jnp.cos(OMEGA * t) * UP
        return wire_derivative(params, pos, vel, top, top_vel, CURRENT, part=part)

    return field


def _newton():
    return diffrax.with_stepsize_controller_tols(optx.Newton)()


SOLVERS = {
    "KenCarp4 IMEX (wire implicit)": lambda: (
        diffrax.KenCarp4(root_finder=_newton()),
        diffrax.MultiTerm(diffrax.ODETerm(_field("nonstiff")), diffrax.ODETerm(_field("stiff"))),
    ),
    "Kvaerno5 implicit": lambda: (
        diffrax.Kvaerno5(root_finder=_newton()),
        diffrax.ODETerm(_field("all")),
    ),
    "Tsit5 explicit": lambda: (diffrax.Tsit5(), diffrax.ODETerm(_field("all"))),
}


def make_solve(name, rtol, t1, n_save):
    solver, term = SOLVERS[name]()

    @eqx.filter_jit
    def solve(params, y0):
        sol = diffrax.diffeqsolve(
            term,
            solver,
            t0=0.0,
            t1=t1,
            dt0=1e-3,
            y0=y0,
            args=params,
            saveat=diffrax.SaveAt(ts=jnp.linspace(0.0, t1, n_save)),
            stepsize_controller=diffrax.PIDController(rtol=rtol, atol=rtol * 1e-2),
            max_steps=1_000_000,
        )
        return sol.ys[0][:, -1], sol.stats["num_steps"]

    return solve


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--t1", type=float, default=60.0)
    args = parser.parse_args()
    t1, n_save = args.t1, 121
    params = reference_wire()
    y0 = hanging_initial_state(params, TOP0)

    print(f"JAX {jax.__version__}, {platform.processor() or platform.machine()}, float64")
    print(f"wire + payload, tip heave 1 m / 8 s, {t1:g} s simulated")
    ref, ref_steps = make_solve("Kvaerno5 implicit", 1e-10, t1, n_save)(params, y0)
    ref = np.asarray(ref)
    print(f"reference: Kvaerno5 rtol 1e-10, {int(ref_steps)} steps")
    print(
        f"payload heave amplitude {np.ptp(ref[:, 2]) / 2:.4f} m, "
        f"max surge {np.max(np.abs(ref[:, 0])):.4f} m"
    )
    header = f"{'solver':32s} {'rtol':>7s} {'compile s':>9s} {'run s':>7s} {'RTF':>7s}"
    print(header + f" {'steps':>8s} {'max err m':>10s}")
    for name in SOLVERS:
        for rtol in (1e-4, 1e-6):
            solve = make_solve(name, rtol, t1, n_save)
            start = time.perf_counter()
            jax.block_until_ready(solve(params, y0))
            first = time.perf_counter() - start
            start = time.perf_counter()
            out, steps = jax.block_until_ready(solve(params, y0))
            run = time.perf_counter() - start
            err = np.max(np.linalg.norm(np.asarray(out) - ref, axis=1))
            print(
                f"{name:32s} {rtol:7.0e} {first - run:9.2f} {run:7.3f} {t1 / run:7.1f} "
                f"{int(steps):8d} {err:10.2e}"
            )


if __name__ == "__main__":
    main()
