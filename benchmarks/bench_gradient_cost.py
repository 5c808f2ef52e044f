"""Cost of one gradient of the DP tuning cost against one forward solve of the same batch.

The batch: `tuning.scenarios.make_batch` (unloaded, seeds 0 and 1, 300 s, fixed Tsit5
step 0.05 s), the tuner's θ. For each of forward (J) and value-and-gradient (J, ∂J/∂θ):
compile time, the best of three run times, and XLA's memory analysis of the compiled
program (the temporaries it allocates, the arguments and outputs). Each part runs in a
fresh process (`--part`), so the peak resident memory of the process is its own.

--solve scan (default): the cost as the tuner runs it, `tuning.cost.batch_cost` (the
fixed steps as a scan, `vesselsim.solve_closed_loop_fixed`). --solve diffeqsolve: the same
cost through `diffrax.diffeqsolve` with `ConstantStepSize` and one checkpoint per step
(`RecursiveCheckpointAdjoint`), the way it was computed before, for comparison.

Run: python benchmarks/bench_gradient_cost.py [--horizon 300] [--seeds 0 1] [--solve scan]
"""

import argparse
import json
import platform
import resource
import subprocess
import sys
import time


def diffeqsolve_cost(design, batch, dt=0.05):
    """`batch_cost` with its fixed steps through `diffeqsolve`, a checkpoint per step."""
    import diffrax
    import jax
    import jax.numpy as jnp

    from tuning.cost import CostWeights, member_terms, steps_per_save, weighted
    from vesselsim.control.design import apply_design
    from vesselsim.simulate import solve_closed_loop

    steps = steps_per_save(batch.span, batch.ts.shape[0], dt) * (batch.ts.shape[0] - 1) + 1
    dt = (batch.span[1] - batch.span[0]) / (steps - 1)

    def one(member):
        model, env, state0, hold, noise = member
        ctrl = apply_design(design, batch.base)
        run = solve_closed_loop(
            model,
            env,
            ctrl,
            state0,
            batch.ts,
            hold,
            noise,
            solver=diffrax.Tsit5(),
            dt=dt,
            max_steps=steps,
            adjoint=diffrax.RecursiveCheckpointAdjoint(checkpoints=steps),
        )
        return weighted(member_terms(run, batch.ts, ctrl.allocation.t_max), CostWeights())

    members = (batch.models, batch.envs, batch.states, batch.holds, batch.noises)
    return jnp.mean(jax.vmap(one)(members))


def measure(part: str, horizon: float, seeds: list[int], solve: str) -> dict:
    import jax

    from tuning.cost import batch_cost
    from tuning.design import from_params, to_params
    from tuning.scenarios import make_batch
    from vesselsim.control.design import default_design
    from vesselsim.reference import reference_scenario

    batch = make_batch(reference_scenario(), ("unloaded",), seeds, horizon)
    theta = to_params(default_design(), 8.0)

    def cost(th):
        if solve == "diffeqsolve":
            return diffeqsolve_cost(from_params(th, 8.0), batch)
        return batch_cost(from_params(th, 8.0), batch)[0]

    fn = jax.jit(cost if part == "forward" else jax.value_and_grad(cost))
    tick = time.perf_counter()
    compiled = fn.lower(theta).compile()
    compile_s = time.perf_counter() - tick
    runs = []
    for _ in range(3):
        tick = time.perf_counter()
        jax.block_until_ready(compiled(theta))
        runs.append(time.perf_counter() - tick)
    mem = compiled.memory_analysis()
    return {
        "part": part,
        "compile_s": compile_s,
        "run_s": min(runs),
        "temp_mb": mem.temp_size_in_bytes / 1e6,
        "argument_mb": mem.argument_size_in_bytes / 1e6,
        "output_mb": mem.output_size_in_bytes / 1e6,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e3,
        "simulated_s": horizon * len(seeds),
        "cost": float(compiled(theta)[0] if part == "gradient" else compiled(theta)),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--horizon", type=float, default=300.0)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    parser.add_argument("--part", choices=["forward", "gradient"], default=None)
    parser.add_argument("--solve", choices=["scan", "diffeqsolve"], default="scan")
    args = parser.parse_args()
    if args.part:
        print(json.dumps(measure(args.part, args.horizon, args.seeds, args.solve)))
        return 0
    import jax

    print(
        f"{platform.machine()} {platform.processor() or ''}, JAX {jax.__version__}, "
        f"backend {jax.default_backend()}; batch: unloaded, seeds {args.seeds}, "
        f"{args.horizon:g} s, Tsit5 fixed 0.05 s, solved by {args.solve}"
    )
    rows = []
    for part in ("forward", "gradient"):
        cmd = [sys.executable, __file__, "--part", part, "--horizon", str(args.horizon)]
        cmd += ["--solve", args.solve]
        out = subprocess.run(
            cmd + ["--seeds", *map(str, args.seeds)], capture_output=True, text=True, check=True
        )
        rows.append(json.loads(out.stdout.strip().splitlines()[-1]))
    print(
        f"{'':9s} {'compile s':>9s} {'run s':>7s} {'RTF':>6s} {'XLA temp MB':>11s} "
        f"{'peak RSS MB':>11s}"
    )
    for r in rows:
        print(
            f"{r['part']:9s} {r['compile_s']:9.1f} {r['run_s']:7.2f} "
            f"{r['simulated_s'] / r['run_s']:6.1f} {r['temp_mb']:11.1f} {r['peak_rss_mb']:11.0f}"
        )
    f, g = rows
    print(f"cost J: forward {f['cost']:.12g}, with the gradient {g['cost']:.12g}")
    print(
        f"gradient / forward: run time {g['run_s'] / f['run_s']:.2f}x, XLA temporaries "
        f"{g['temp_mb'] / max(f['temp_mb'], 1e-9):.1f}x"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
