"""Real-time factor of the 600 s free-floating run: reference vessel + crane in the
reference sea (Hs 1.5 m, Tp 8 s, from the north) and current, crane joints held.

Run: python benchmarks/bench_free_floating.py [--duration 600] [--rtol 1e-6]
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import jax
import jax.numpy as jnp
import numpy as np

import vesselsim
from vesselsim.hydro.model import Environment
from vesselsim.reference import reference_model, reference_sea_state
from vesselsim.simulate import simulate_free_floating
from vesselsim.system import static_equilibrium


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--duration", type=float, default=600.0, help="simulated time [s]")
    parser.add_argument("--rtol", type=float, default=1e-6, help="relative tolerance")
    args = parser.parse_args()

    model = reference_model()
    env = Environment(reference_sea_state(jax.random.key(0)), [-0.2, 0.0, 0.0])
    q0 = static_equilibrium(model).at[5].set(np.deg2rad(-25.0))
    ts = jnp.linspace(0.0, args.duration, int(args.duration * 4) + 1)
    options = dict(rtol=args.rtol, atol=args.rtol)

    start = time.perf_counter()
    simulate_free_floating(model, env, ts * 1e-3, q0=q0, **options)  # same shapes: compiles
    compile_s = time.perf_counter() - start
    runs = []
    for _ in range(3):
        start = time.perf_counter()
        traj = simulate_free_floating(model, env, ts, q0=q0, **options)
        runs.append(time.perf_counter() - start)
    wall = min(runs)
    print(f"machine: {platform.machine()} {platform.processor() or ''}, {os.cpu_count()} cpus")
    print(f"jax {jax.__version__} ({jax.devices()[0].platform}), vesselsim {vesselsim.__version__}")
    print(f"free-floating {args.duration:g} s, Tsit5 rtol={args.rtol:g}")
    print(f"  compile + first short run : {compile_s:8.2f} s")
    print(f"  run (best of 3)           : {wall:8.2f} s, {int(traj.num_steps)} steps")
    print(f"  per step                  : {wall / int(traj.num_steps) * 1e6:8.1f} µs")
    print(f"  real-time factor          : {args.duration / wall:8.1f}")


if __name__ == "__main__":
    main()
