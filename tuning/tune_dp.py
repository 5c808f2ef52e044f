"""Tune the DP PID and observer gains by gradient descent through the closed loop.

The cost (`tuning.cost`) is averaged over a `vmap` batch of sea-state seeds and load
cases. Mode "unloaded" tunes on the unloaded vessel, as the paper did; "robust" puts the
loaded (quasi-static payload) and unloaded vessel in one batch. The tuner moves the
unconstrained θ of `tuning.design`, so every step gives positive, stable gains. A step
whose cost or gradient is not finite, or whose closed loop failed, is reported and
undone, the step size halved, and the last good gains kept.

Run: python -m tuning.tune_dp --mode unloaded --out results/tuning/dp_unloaded.json
Then: vesselsim case-study --gains results/tuning/dp_unloaded.json
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np
import optax

from vesselsim.control.design import Design, default_design, load_gains, save_gains
from vesselsim.reference import PAYLOAD_MASS, reference_wire
from vesselsim.simulate import SimulationError
from vesselsim.user_input import ArgumentParser, input_file, number, output_file, run_command
from vesselsim.wire import PayloadParams

from .cluster import add_cluster_arguments, cluster_arguments, optional_cluster
from .cost import DEFAULT_DT, CostWeights, batch_cost
from .design import from_params, to_params
from .distributed_cost import DPMember, MemberGradients
from .scenarios import (
    CASES,
    ITERATIONS_MAX,
    LEARNING_RATE_MAX,
    MODES,
    add_tuning_arguments,
    iterations_arguments,
    make_batch,
    payload_argument,
    step_count_argument,
    tuning_arguments,
)

DEFAULT_WEIGHTS = CostWeights()
# s: fixed step with the load at the tip (dt = 0.05 s diverged there, 0.02 s did not).
LOADED_DT = 0.02
TP = 8.0  # s: the design peak period of the observer's wave filter (MODEL.md §13)
DT_MAX = 1.0  # s: the largest --dt, the cost's save step
# The most fixed steps over the horizon: reverse mode keeps a checkpoint per step
# (`tuning.cost.batch_cost`), so memory grows with horizon / dt (3000 s at 0.02 s is 150000).
MAX_FIXED_STEPS = 200_000


@dataclass
class TuningResult:
    """The tuned design, the default it started from and the history of the descent."""

    design: Design
    initial: Design
    history: list[dict] = field(default_factory=list)
    rejected: list[dict] = field(default_factory=list)


def _finite(tree) -> bool:
    return all(bool(jnp.all(jnp.isfinite(x))) for x in jax.tree_util.tree_leaves(tree))


def tune(
    mode: str = "unloaded",
    seeds=(0, 1),
    horizon: float = 300.0,
    iterations: int = 20,
    learning_rate: float = 0.05,
    weights: CostWeights = DEFAULT_WEIGHTS,
    initial: Design | None = None,
    progress: bool = True,
    dt: float = DEFAULT_DT,
    batch=None,
    payload: PayloadParams | None = None,
    client=None,
) -> TuningResult:
    """Adam on θ over the batch of `mode` × `seeds`; returns the best design seen.

    mode: "unloaded" or "robust"; seeds: sea-state seeds for tuning; horizon [s];
    iterations >= 1; learning_rate > 0 (in θ, i.e. relative change of a gain per step);
    dt: the fixed solver step [s]. batch: a prepared `make_batch(...)` (overrides mode,
    seeds and horizon). payload: the load of the "loaded" members (default: 100 t).
    client: a Dask client; each member's value and gradient is then a task on its
    cluster (`tuning.distributed_cost.MemberGradients`), summed in member order, and
    the result does not depend on the number of workers.
    """
    if mode not in MODES:
        raise ValueError(f"mode must be one of {list(MODES)}, got {mode!r}")
    if not (isinstance(iterations, int) and iterations >= 1):
        raise ValueError(f"iterations must be an integer >= 1, got {iterations!r}")
    if not learning_rate > 0:
        raise ValueError(f"learning_rate must be > 0, got {learning_rate}")
    initial = default_design() if initial is None else initial
    if client is not None:
        if batch is not None:
            raise ValueError("give a batch or a client, not both: workers build their members")
        value_and_grad = MemberGradients(
            client, dp_members(mode, seeds, horizon, dt, weights, payload)
        )
    else:
        if batch is None:
            batch = make_batch(MODES[mode], seeds, horizon, wire=reference_wire(payload=payload))

        def loss(th):
            return batch_cost(from_params(th, TP), batch, weights, dt=dt)

        value_and_grad = jax.jit(jax.value_and_grad(loss, has_aux=True))
    theta, history, rejected = descend(
        value_and_grad, to_params(initial, TP), iterations, learning_rate, progress, mode
    )
    return TuningResult(from_params(theta, TP), initial, history, rejected)


def dp_members(mode, seeds, horizon, dt, weights=DEFAULT_WEIGHTS, payload=None):
    """The `DPMember`s of `mode` × `seeds` in `make_batch`'s order (case, then seed)."""
    mass = float(PAYLOAD_MASS if payload is None else payload.mass)
    return [
        DPMember(case, int(seed), float(horizon), float(dt), mass, weights)
        for case in MODES[mode]
        for seed in seeds
    ]


def descend(value_and_grad, theta, iterations, learning_rate, progress=True, name=""):
    """Adam from `theta`; returns (best θ, history, rejected steps).

    value_and_grad(θ) -> ((cost, aux), grad) with aux["ok"] (bool array) and aux["terms"].
    A step with a non-finite cost or gradient, or a failed member, is reported on stderr
    and undone: θ returns to the best good point and the step size is halved.
    """
    rate = learning_rate
    optimiser = optax.adam(rate)
    opt_state = optimiser.init(theta)
    history, rejected = [], []
    best = (np.inf, theta)
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=iterations, unit="step", desc=f"tune {name}".strip())
    for step in range(iterations):
        tick = time.perf_counter()
        (cost, aux), grad = value_and_grad(theta)
        ok = bool(np.all(np.asarray(aux["ok"]))) and _finite((cost, grad))
        record = {
            "step": step,
            "cost": float(cost),
            "terms": {k: float(np.mean(v)) for k, v in aux["terms"].items()},
            "wall_s": time.perf_counter() - tick,
        }
        if bar is not None:
            bar.update(1)
        if not ok:
            rejected.append(record)
            print(
                f"tune: step {step}: cost {float(cost):.4g}, closed loop ok "
                f"{np.asarray(aux['ok']).tolist()}: the step diverged; keeping the last good "
                f"gains (cost {best[0]:.4g}) and halving the step to {rate / 2:.3g}",
                file=sys.stderr,
            )
            theta = best[1]
            rate /= 2.0
            optimiser = optax.adam(rate)
            opt_state = optimiser.init(theta)
            continue
        history.append(record)
        if float(cost) < best[0]:
            best = (float(cost), theta)
        updates, opt_state = optimiser.update(grad, opt_state, theta)
        theta = optax.apply_updates(theta, updates)
        if bar is not None:
            bar.set_postfix(cost=f"{float(cost):.4g}")
    if bar is not None:
        bar.close()
    return best[1], history, rejected


def evaluate(
    designs: dict[str, Design],
    cases,
    seeds,
    horizon=300.0,
    dt=DEFAULT_DT,
    weights=DEFAULT_WEIGHTS,
    payload: PayloadParams | None = None,
):
    """Cost and terms of each design on the batch `cases` × `seeds` (e.g. held-out seeds),
    the loaded members carrying `payload` (default: 100 t).

    Returns {name: {"cost": mean J, "terms": {term: mean}, "per_member": [J, ...]}}.
    """
    batch = make_batch(cases, seeds, horizon, wire=reference_wire(payload=payload))
    return score_designs(designs, lambda d: batch_cost(d, batch, weights, dt=dt), batch.labels)


def score_designs(designs: dict, cost_of, labels) -> dict:
    """{name: {"cost", "terms", "per_member"}} of each design; cost_of(design) returns a
    batch cost's (J, aux). RuntimeError naming the design if a member's solve failed."""
    out = {}
    for name, design in designs.items():
        cost, aux = cost_of(design)
        if not bool(np.all(np.asarray(aux["ok"]))):
            raise RuntimeError(f"the closed loop of design {name!r} failed on {labels}")
        out[name] = {
            "cost": float(cost),
            "terms": {k: float(np.mean(v)) for k, v in aux["terms"].items()},
            "per_member": np.asarray(aux["cost"]).tolist(),
        }
    return out


def build_parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(
        prog="python -m tuning.tune_dp",
        description="Tune the DP PID and observer gains through the closed-loop simulation.",
    )
    parser.add_argument("--mode", default="unloaded", choices=list(MODES))
    add_tuning_arguments(parser, horizon=300.0)
    parser.add_argument(
        "--iterations", type=int, default=20, help=f"descent steps, in [1, {ITERATIONS_MAX}]"
    )
    parser.add_argument(
        "--learning-rate",
        type=float,
        default=0.05,
        help=f"Adam step in θ (the relative change of a gain), in (0, {LEARNING_RATE_MAX:g}]",
    )
    parser.add_argument(
        "--out",
        default="results/tuning/dp_gains.json",
        metavar="FILE.json",
        help="gains file to write (checked before the tuning starts)",
    )
    parser.add_argument(
        "--initial",
        default=None,
        metavar="FILE",
        help="start from these gains (default: the pole-placement and observer-recipe defaults)",
    )
    parser.add_argument(
        "--dt",
        type=float,
        default=None,
        help=f"fixed solver step [s], in (0, {DT_MAX:g}], at most {MAX_FIXED_STEPS} steps over "
        f"--horizon (default {DEFAULT_DT:g}; robust {LOADED_DT:g}: the load at the crane tip "
        "makes the crane modes faster)",
    )
    parser.add_argument(
        "--evaluate",
        nargs="+",
        metavar="FILE",
        default=None,
        help="no tuning: compare these gains files with the defaults on --heldout-seeds "
        "and --cases",
    )
    parser.add_argument(
        "--cases",
        nargs="+",
        default=None,
        choices=list(CASES),
        help="cases for --evaluate (default: those of --mode)",
    )
    add_cluster_arguments(parser)
    return parser


def compare(files, cases, seeds, horizon, designs=None, payload=None, dt=None) -> dict:
    """Held-out cost of the defaults and of each gains file; prints a table. designs:
    the files' designs, if already read; dt: the fixed step [s] (default: `LOADED_DT` if
    the cases hold the loaded one, else `DEFAULT_DT`)."""
    if designs is None:
        designs = {str(f): load_gains(f, TP) for f in files}
    designs = {"default": default_design(), **designs}
    if dt is None:
        dt = LOADED_DT if "loaded" in cases else DEFAULT_DT
    scores = evaluate(designs, cases, seeds, horizon, dt=dt, payload=payload)
    base = scores["default"]
    print(f"held-out seeds {list(seeds)}, cases {list(cases)}, {horizon:g} s:")
    print(
        f"  {'gains':40s} {'cost':>8s} {'vs default':>10s} {'energy':>8s} {'pos m²':>8s} "
        f"{'head deg²':>9s} {'rate':>8s}"
    )
    for name, sc in scores.items():
        t = sc["terms"]
        print(
            f"  {name:40s} {sc['cost']:8.4f} {sc['cost'] / base['cost'] - 1:+10.1%} "
            f"{t['energy']:8.4f} {t['position']:8.4f} {t['heading']:9.4f} {t['thrust_rate']:8.4f}"
        )
    return scores


def _gains(option: str, path) -> Design:
    """The design of the gains file of `option`; ValueError naming the option."""
    try:
        return load_gains(input_file(option, path), TP)
    except ValueError as err:
        message = str(err)
        raise ValueError(message if message.startswith(option) else f"{option}: {err}") from None


def main(argv=None) -> int:
    """The command line; every argument is checked before a model is built (ValueError
    naming the option), a failed solve is a `SimulationError`."""
    args = build_parser().parse_args(argv)
    workers, scheduler = cluster_arguments(args)
    seeds, heldout, horizon = tuning_arguments(args, tuning=not args.evaluate)
    payload = payload_argument(args)
    if args.dt is None:
        dt = LOADED_DT if "loaded" in MODES[args.mode] else DEFAULT_DT
    else:
        dt = number("--dt", args.dt, low=0.0, low_open=True, high=DT_MAX, unit="s")
    if args.evaluate:
        if workers is not None or scheduler is not None:
            raise ValueError("--workers and --scheduler apply to the tuning; --evaluate runs here")
        cases = args.cases or MODES[args.mode]
        if args.dt is None:
            dt = LOADED_DT if "loaded" in cases else DEFAULT_DT
        step_count_argument(horizon, dt, MAX_FIXED_STEPS)
        designs = {str(f): _gains("--evaluate", f) for f in args.evaluate}
        compare(args.evaluate, cases, heldout, horizon, designs, payload, dt)
        return 0
    if args.cases:
        raise ValueError("--cases applies to --evaluate only; the tuning's cases are --mode's")
    step_count_argument(horizon, dt, MAX_FIXED_STEPS)
    iterations, learning_rate = iterations_arguments(args)
    out = output_file("--out", args.out, ".json")
    initial = _gains("--initial", args.initial) if args.initial else None
    with optional_cluster(workers, scheduler, "tune_dp") as client:
        result = tune(
            args.mode,
            seeds,
            horizon,
            iterations,
            learning_rate,
            initial=initial,
            dt=dt,
            payload=payload,
            client=client,
        )
    if not result.history:
        raise SimulationError(
            "no step had a finite cost and a closed loop that solved; "
            "try a smaller --dt or other --initial gains"
        )
    cases = MODES[args.mode]
    try:
        scores = evaluate(
            {"default": default_design(), "tuned": result.design},
            cases,
            heldout,
            horizon,
            dt=dt,
            payload=payload,
        )
    except RuntimeError as err:
        raise SimulationError(f"on the held-out seeds: {err}") from None
    d, t = scores["default"], scores["tuned"]
    change = t["cost"] / d["cost"] - 1.0
    energy = t["terms"]["energy"] / d["terms"]["energy"] - 1.0
    print(f"held-out seeds {heldout}, cases {list(cases)}:")
    print(f"  cost   default {d['cost']:.4g}  tuned {t['cost']:.4g}  ({change:+.1%})")
    print(f"  energy (mean power) change {energy:+.1%}")
    info = {
        "mode": args.mode,
        "tuning_seeds": seeds,
        "heldout": scores,
        "history": result.history,
        "rejected_steps": result.rejected,
    }
    path = save_gains(result.design, out, TP, info)
    print(f"  wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(run_command("tune_dp", main, interrupt=True))
