"""Compile of the loaded case study's solve, tracing and XLA's backend compile apart.

Jits `solve_closed_loop` of the loaded §13 case over `--duration` seconds (saves every
0.5 s), times `lower()` (tracing and lowering) and `compile()` (XLA) apart, then the best
of 6 runs of the compiled solve: its steps and cost per step. Run it in a fresh process
with the persistent cache off, so the compile is cold; set XLA_FLAGS to compare flags
(each in its own process: XLA reads them once).

Run: JAX_ENABLE_COMPILATION_CACHE=false python benchmarks/compile_case_study.py
     (pin it with `taskset -c N` for one core)
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import jax
import jax.numpy as jnp

import vesselsim  # noqa: F401  (float64, the XLA flags)
from vesselsim.reference import case_study_loop
from vesselsim.simulate import solve_closed_loop

TOL = 3e-4  # the case study's rtol = atol


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=60.0)
    args = parser.parse_args()
    loop, state = case_study_loop(wire=True)

    def solve(s, ts):
        return solve_closed_loop(
            loop.plant, loop.env, loop.dp, s, ts, loop.crane, rtol=TOL, atol=TOL
        )

    ts = jnp.arange(0.0, args.duration + 0.25, 0.5)
    tick = time.perf_counter()
    lowered = jax.jit(solve).lower(state, ts)
    trace = time.perf_counter() - tick
    tick = time.perf_counter()
    compiled = lowered.compile()
    backend = time.perf_counter() - tick
    run = jax.block_until_ready(compiled(state, ts))
    best = float("inf")
    for _ in range(6):
        tick = time.perf_counter()
        run = jax.block_until_ready(compiled(state, ts))
        best = min(best, time.perf_counter() - tick)
    steps = int(run.num_steps)
    print(
        f"JAX {jax.__version__}, {platform.machine()}, {jax.default_backend()}, "
        f"{len(os.sched_getaffinity(0))} CPU(s); XLA_FLAGS={os.environ.get('XLA_FLAGS', '')!r}"
    )
    print(f"  tracing and lowering {trace:6.1f} s")
    print(f"  XLA backend compile  {backend:6.1f} s")
    print(
        f"  {args.duration:g} s loaded: {steps} steps in {best:.3f} s, "
        f"{best / steps * 1e6:.0f} µs per step, real-time factor {args.duration / best:.1f}"
    )


if __name__ == "__main__":
    main()
