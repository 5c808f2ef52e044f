"""Cost of one wave-excitation evaluation: general panel sum vs closed-form grid sum.

Reference hull (MODEL.md §12): L 107 m, B 22 m, keel at T₀ = 5.1184 m, 100 × 5 bottom
panels, JONSWAP Hs 1.5 m, Tp 8 s, γ 3 with 50 components. Both paths are jitted; each is
timed after a warm-up call, over many repeats with a fresh pose and time per call (so
nothing is constant-folded), and reported in µs per call with the compile time. Also the
cost of one reverse-mode gradient (what an implicit solver's Jacobian or a tuning loop
pays), and the O(N) vs O(N²) drift. "µs / call" includes Python dispatch of a jitted
call; "µs in graph" is the cost inside one compiled loop, as in a diffrax solve.

Also the closed form on the whole wetted box (`wetted_box`, bottom, sides and ends; the
reference model's `HULL_PANELS` by default).

Run: python benchmarks/bench_waves.py [--repeats 2000]
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from vesselsim.hydro.drift import drift_force, drift_force_double_sum  # noqa: E402
from vesselsim.hydro.sea import sea_state  # noqa: E402
from vesselsim.hydro.waves import (  # noqa: E402
    box_bottom_grid,
    wave_excitation_box,
    wave_excitation_grid,
    wave_excitation_mesh,
    wetted_box,
)
from vesselsim.kinematics import rotation  # noqa: E402

L, B, T0 = 107.0, 22.0, 5.1184
MASS = 12_350e3
ADDED = jnp.array([0.05, 0.2, 1.0]) * MASS


def _cpu_name() -> str:
    name = platform.processor()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return name or platform.machine()


def _time_in_graph(fn, args_list, repeats: int) -> float:
    """Median µs per evaluation with the loop inside one jitted `lax.map` (no dispatch).

    This is how the excitation runs inside a diffrax solve: one compiled program calls it
    many times. The poses are stacked and mapped over sequentially (not vectorised).
    """
    stacked = jax.tree.map(lambda *xs: jnp.stack(xs), *args_list)
    shared, varying = stacked[:3], stacked[3:]
    shared = jax.tree.map(lambda x: x[0], shared)

    @jax.jit
    def loop(shared, varying):
        return jax.lax.map(lambda v: fn(*shared, *v), varying)

    jax.block_until_ready(loop(shared, varying))
    samples = []
    for _ in range(max(1, repeats // len(args_list))):
        t0 = time.perf_counter()
        jax.block_until_ready(loop(shared, varying))
        samples.append((time.perf_counter() - t0) / len(args_list))
    return 1e6 * float(np.median(samples))


def _time(fn, args_list, repeats: int) -> tuple[float, float]:
    """(compile + first call [s], median µs per call over `repeats` calls)."""
    t0 = time.perf_counter()
    jax.block_until_ready(fn(*args_list[0]))
    compile_s = time.perf_counter() - t0
    for args in args_list[:20]:  # warm-up
        jax.block_until_ready(fn(*args))
    samples = []
    batch = 50
    for start in range(0, repeats, batch):
        chunk = [args_list[(start + i) % len(args_list)] for i in range(batch)]
        t0 = time.perf_counter()
        for args in chunk:
            out = fn(*args)
        jax.block_until_ready(out)
        samples.append((time.perf_counter() - t0) / batch)
    return compile_s, 1e6 * float(np.median(samples))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=2000)
    parser.add_argument("--panels", type=int, nargs=2, default=(100, 5), metavar=("NX", "NY"))
    parser.add_argument("--components", type=int, default=50)
    parser.add_argument(
        "--box-panels", type=int, nargs=3, default=(100, 22, 8), metavar=("NX", "NY", "NZ")
    )
    opts = parser.parse_args()

    grid = box_bottom_grid(L, B, T0, *opts.panels)
    mesh = grid.to_mesh()
    box = wetted_box(L, B, T0, *opts.box_panels)
    sea = sea_state(1.5, 8.0, 3.0, opts.components, np.pi, jax.random.PRNGKey(0))
    rng = np.random.default_rng(0)
    poses = []
    for _ in range(64):
        theta = jnp.array([*rng.uniform(-0.05, 0.05, 2), rng.uniform(-np.pi, np.pi)])
        position = jnp.array([*rng.uniform(-50.0, 50.0, 2), rng.uniform(-0.5, 0.5)])
        poses.append((jnp.asarray(rng.uniform(0.0, 3000.0)), position, theta))

    # Hull, sea and added mass are arguments, not closed-over constants, so that XLA
    # cannot fold any of the work away (in the simulator they are traced leaves too).
    def mesh_fn(hull, sea, added, t, position, theta):
        return wave_excitation_mesh(hull, sea, t, position, rotation(theta), added)

    def grid_fn(hull, sea, added, t, position, theta):
        return wave_excitation_grid(hull, sea, t, position, rotation(theta), added)

    def box_fn(hull, sea, added, t, position, theta):
        return wave_excitation_box(hull, sea, t, position, rotation(theta), added)

    def grad_yaw(fn):
        return jax.grad(lambda *a: fn(*a)[4], argnums=5)

    mesh_args = [(mesh, sea, ADDED, *p) for p in poses]
    grid_args = [(grid, sea, ADDED, *p) for p in poses]
    box_args = [(box, sea, ADDED, *p) for p in poses]

    print(f"jax {jax.__version__}, backend {jax.default_backend()}, devices {jax.devices()}")
    print(
        f"machine: {platform.machine()} {_cpu_name()}, "
        f"{os.cpu_count()} CPUs, python {platform.python_version()}, {platform.system()}"
    )
    print(
        f"hull {L} x {B} m, keel z {T0} m, {grid.n_x} x {grid.n_y} = {grid.n_panels} panels, "
        f"{opts.components} components, float64, {opts.repeats} calls per timing\n"
    )
    print(f"{'':28s}{'compile [s]':>12s}{'µs / call':>12s}{'µs in graph':>13s}")
    results = {}
    for name, fn, args in [
        ("excitation, panel sum", mesh_fn, mesh_args),
        ("excitation, closed form", grid_fn, grid_args),
        ("d M_y / dΘ, panel sum", grad_yaw(mesh_fn), mesh_args),
        ("d M_y / dΘ, closed form", grad_yaw(grid_fn), grid_args),
        ("excitation, whole box", box_fn, box_args),
        ("d M_y / dΘ, whole box", grad_yaw(box_fn), box_args),
    ]:
        compile_s, us = _time(jax.jit(fn), args, opts.repeats)
        in_graph = _time_in_graph(fn, args, opts.repeats)
        results[name] = in_graph
        print(f"{name:28s}{compile_s:12.3f}{us:12.1f}{in_graph:13.1f}")

    drift_args = [(sea, p[0], p[2][2]) for p in poses]
    for name, fn in [
        ("drift, O(N)", lambda s, t, psi: drift_force(s, t, psi, L, B, 0.3, 0.5)),
        (
            "drift, O(N²) double sum",
            lambda s, t, psi: drift_force_double_sum(s, t, psi, L, B, 0.3, 0.5),
        ),
    ]:
        compile_s, us = _time(jax.jit(fn), drift_args, opts.repeats)
        print(f"{name:28s}{compile_s:12.3f}{us:12.1f}")

    ref = np.asarray(jax.jit(mesh_fn)(*mesh_args[0]))
    err = np.max(np.abs(ref - np.asarray(jax.jit(grid_fn)(*grid_args[0]))) / np.abs(ref).max())
    speedup = results["excitation, panel sum"] / results["excitation, closed form"]
    box_ratio = results["excitation, whole box"] / results["excitation, closed form"]
    print(
        f"\nin graph, the closed form is {speedup:.1f}x faster; "
        f"relative difference at one pose {err:.2g}; the whole wetted box "
        f"({box.n_x} x {box.n_y} x {box.n_z}) costs {box_ratio:.2f}x the bottom"
    )


if __name__ == "__main__":
    main()
