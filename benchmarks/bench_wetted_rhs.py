"""Cost of the case study's explicit right-hand side with the waves on the bottom (the
paper's) and on the whole wetted hull, measured in one run.

For each surface: the loaded case study (`vesselsim.reference.case_study_loop`), advanced
to t = 30 s, then `closed_loop_explicit_field` (what `WireIMEX` evaluates at each stage)
and the whole `closed_loop_vector_field` called 2000 times inside a compiled `fori_loop`
at a traced time (as in a solve), best of 5, in µs per call; and the ratio hull / bottom.

Run: python benchmarks/bench_wetted_rhs.py   (pin it with `taskset -c N` for timings)
"""

from __future__ import annotations

import platform
import time

import jax
import jax.flatten_util
import jax.numpy as jnp

import vesselsim  # noqa: F401  (float64)
from vesselsim.reference import case_study_loop
from vesselsim.simulate import solve_closed_loop
from vesselsim.system import closed_loop_explicit_field, closed_loop_vector_field

REPEATS = 2000


def in_loop(fn, loop, flat, unravel) -> float:
    """Best of 5 mean cost [µs] of fn(t, state, loop) in a compiled loop, t traced."""

    def body(i, acc):
        out = fn(30.0 + 1e-6 * i, unravel(flat + 1e-12 * i), loop)
        return acc + sum(jnp.sum(x) for x in jax.tree_util.tree_leaves(out))

    run = jax.jit(lambda loop: jax.lax.fori_loop(0, REPEATS, body, 0.0))
    run(loop).block_until_ready()
    best = float("inf")
    for _ in range(5):
        tick = time.perf_counter()
        run(loop).block_until_ready()
        best = min(best, time.perf_counter() - tick)
    return best / REPEATS * 1e6


def main():
    print(f"JAX {jax.__version__}, {platform.machine()}, {jax.default_backend()}, float64")
    costs = {}
    for wetted in ("bottom", "hull"):
        loop, state = case_study_loop(wire=True, wetted=wetted)
        warm = jax.jit(
            lambda s, loop: solve_closed_loop(
                loop.plant, loop.env, loop.dp, s, jnp.linspace(0.0, 30.0, 61), loop.crane
            )
        )(state, loop)
        state = jax.tree_util.tree_map(lambda x: x[-1], warm.state)
        flat, unravel = jax.flatten_util.ravel_pytree(state)
        costs[wetted] = (
            in_loop(closed_loop_explicit_field, loop, flat, unravel),
            in_loop(closed_loop_vector_field, loop, flat, unravel),
        )
        print(
            f"  {wetted:6s} explicit part {costs[wetted][0]:7.1f} µs, "
            f"whole right-hand side {costs[wetted][1]:7.1f} µs"
        )
    (eb, vb), (eh, vh) = costs["bottom"], costs["hull"]
    print(f"  hull / bottom: explicit part {eh / eb:.2f}x, whole right-hand side {vh / vb:.2f}x")


if __name__ == "__main__":
    main()
