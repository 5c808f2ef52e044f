"""The DP tuning cost's value and gradient with each member on a Dask worker: 1 worker
against 2 (or more), leaf by leaf, and the wall time of a warm evaluation.

Run: python benchmarks/bench_distributed_gradient.py [--mode robust --seeds 0 1
     --horizon 100 --workers 1 2]

Each cluster evaluates the cost at the default gains twice: the first call includes each
worker's compile, the second is timed. The value and every gradient leaf must be equal
bit for bit between the clusters (each member is one compiled program on one CPU, and
the client sums the members in a fixed order); the script exits 1 if they are not.
"""

from __future__ import annotations

import argparse
import sys

import jax
import numpy as np

from tuning.cluster import cluster_client
from tuning.cost import DEFAULT_DT
from tuning.design import to_params
from tuning.distributed_cost import MemberGradients
from tuning.tune_dp import LOADED_DT, TP, dp_members
from vesselsim.control.design import default_design
from vesselsim.reference import reference_scenario


def evaluate(workers: int, members, theta):
    """((J, aux), grad), the warm call's wall time [s] and the first call's, on a local
    cluster of `workers`."""
    with cluster_client(workers) as client:
        cost = MemberGradients(client, members)
        cost(theta)
        out = cost(theta)
    return out, cost.seconds[1], cost.seconds[0]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mode", default="robust", choices=["unloaded", "robust"])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    parser.add_argument("--horizon", type=float, default=100.0)
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    args = parser.parse_args()
    dt = LOADED_DT if args.mode == "robust" else DEFAULT_DT
    members = dp_members(reference_scenario(), args.mode, args.seeds, args.horizon, dt)
    theta = to_params(default_design(), TP)
    print(
        f"DP cost over {len(members)} members ({args.mode}, seeds {args.seeds}), "
        f"{args.horizon:g} s at dt {dt:g} s; jax {jax.__version__}"
    )
    runs = {w: evaluate(w, members, theta) for w in args.workers}
    base_workers = args.workers[0]
    ((base_j, _), base_grad), base_warm, _ = runs[base_workers]
    print(f"{'workers':>7s} {'J':>22s} {'first call s':>12s} {'warm call s':>11s} {'speed-up':>8s}")
    equal = True
    for w, (((j, aux), grad), warm, first) in runs.items():
        same = bool(np.array_equal(j, base_j)) and all(
            np.array_equal(a, b)
            for a, b in zip(
                jax.tree_util.tree_leaves(grad), jax.tree_util.tree_leaves(base_grad), strict=True
            )
        )
        equal &= same
        print(
            f"{w:7d} {float(j):22.17g} {first:12.2f} {warm:11.2f} {base_warm / warm:8.2f}"
            f"  {'equal' if same else 'DIFFERENT'} to {base_workers} worker(s), leaf by leaf;"
            f" members ok {np.asarray(aux['ok']).tolist()}"
        )
    for name, leaf in sorted(base_grad.items()):
        print(f"  dJ/d{name} = {np.asarray(leaf).tolist()}")
    return 0 if equal else 1


if __name__ == "__main__":
    sys.exit(main())
