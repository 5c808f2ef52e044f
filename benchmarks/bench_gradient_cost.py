"""Cost of one gradient of the DP tuning cost against one forward solve of the same batch.

The batch: `tuning.scenarios.make_batch` (unloaded, seeds 0 and 1, 300 s, fixed Tsit5
step 0.05 s), the tuner's θ. For each of forward (J) and value-and-gradient (J, ∂J/∂θ):
compile time, the best of three run times, and XLA's memory analysis of the compiled
program (the temporaries it allocates, the arguments and outputs). Each part runs in a
fresh process (`--part`), so the peak resident memory of the process is its own.

Run: python benchmarks/bench_gradient_cost.py [--horizon 300] [--seeds 0 1]
"""

import argparse
import json
import platform
import resource
import subprocess
import sys
import time


def measure(part: str, horizon: float, seeds: list[int]) -> dict:
    import jax

    from tuning.cost import batch_cost
    from tuning.design import from_params, to_params
    from tuning.scenarios import make_batch
    from vesselsim.control.design import default_design

    batch = make_batch(("unloaded",), seeds, horizon)
    theta = to_params(default_design(), 8.0)

    def cost(th):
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
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--horizon", type=float, default=300.0)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    parser.add_argument("--part", choices=["forward", "gradient"], default=None)
    args = parser.parse_args()
    if args.part:
        print(json.dumps(measure(args.part, args.horizon, args.seeds)))
        return 0
    import jax

    print(
        f"{platform.machine()} {platform.processor() or ''}, JAX {jax.__version__}, "
        f"backend {jax.default_backend()}; batch: unloaded, seeds {args.seeds}, "
        f"{args.horizon:g} s, Tsit5 fixed 0.05 s"
    )
    rows = []
    for part in ("forward", "gradient"):
        cmd = [sys.executable, __file__, "--part", part, "--horizon", str(args.horizon)]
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
    print(
        f"gradient / forward: run time {g['run_s'] / f['run_s']:.2f}x, XLA temporaries "
        f"{g['temp_mb'] / max(f['temp_mb'], 1e-9):.1f}x"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
