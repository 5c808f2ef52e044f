"""Tune the DP PID and observer gains by gradient descent through the closed loop.

The cost (`tuning.cost`) is averaged over a `vmap` batch of sea-state seeds and load
cases. Mode "unloaded" tunes on the unloaded vessel, as the paper did; "robust" puts the
loaded (quasi-static payload) and unloaded vessel in one batch. The tuner moves the
unconstrained θ of `tuning.design`, so every step gives positive, stable gains. A step
whose cost or gradient is not finite, or whose closed loop failed, is reported and
undone, the step size halved, and the last good gains kept.

Run: vesselsim tune-dp --mode unloaded --out results/tuning/dp_unloaded.json
Then: vesselsim case-study --gains results/tuning/dp_unloaded.json
"""

from __future__ import annotations

import argparse
import dataclasses
import sys

import jax
import jax.numpy as jnp

from vesselsim import options
from vesselsim.control.design import Design, default_design, load_gains, save_gains
from vesselsim.reference import reference_scenario
from vesselsim.scenario import Scenario
from vesselsim.simulate import SimulationError
from vesselsim.user_input import input_file, number, output_file, run_command

from . import commands
from .cluster import optional_cluster
from .cost import DEFAULT_DT, CostWeights, batch_cost
from .descent import TuningResult, descend, score_designs
from .design import from_params, to_params
from .distributed_cost import MEMBER_LABEL, MemberGradients
from .scenarios import (
    MODES,
    cached_by_digest,
    make_batch,
)

DEFAULT_WEIGHTS = CostWeights()
# s: fixed step with the load at the tip (dt = 0.05 s diverged there, 0.02 s did not).
LOADED_DT = 0.02
TP = 8.0  # s: the design peak period of the observer's wave filter (MODEL.md §13)
DT_MAX = 1.0  # s: the largest --dt, the cost's save step
# The most fixed steps over the horizon: reverse mode keeps a checkpoint per step
# (`tuning.cost.batch_cost`), so memory grows with horizon / dt (3000 s at 0.02 s is 150000).
MAX_FIXED_STEPS = 200_000


def _loss(theta, batch, weights, dt):
    return batch_cost(from_params(theta, TP), batch, weights, dt=dt)


#: ((J, aux), ∂J/∂θ) of the DP batch cost: one module-level program, so every call with a
#: batch of the same shapes (and labels) reuses one compilation.
value_and_grad = jax.jit(jax.value_and_grad(_loss, has_aux=True), static_argnames=("weights", "dt"))


@dataclasses.dataclass(frozen=True)
class DPMember:
    """One member of the DP tuning cost, for a Dask worker: a load case ("unloaded" /
    "loaded"), a sea-state seed, the horizon and fixed step [s], the weights and the
    scenario (`make_batch`'s)."""

    case: str
    seed: int
    horizon: float
    dt: float
    weights: CostWeights
    scenario: Scenario

    def value_and_grad(self, theta):
        """((J, aux), ∂J/∂θ) of this member at θ, as numpy (a worker's task)."""
        batch = member_batch(self)
        theta = jax.tree_util.tree_map(jnp.asarray, theta)
        return jax.device_get(value_and_grad(theta, batch, self.weights, self.dt))


@cached_by_digest()
def member_batch(spec: DPMember):
    """The one-member batch of `spec`, built once per process; its labels are those of
    every member, so one program serves them all."""
    batch = make_batch(spec.scenario, (spec.case,), (spec.seed,), spec.horizon)
    return dataclasses.replace(batch, labels=MEMBER_LABEL)


def tune(
    scenario: Scenario,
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
    client=None,
) -> TuningResult:
    """Adam on θ over the batch of `mode` × `seeds` of `scenario`; returns the best design
    seen.

    scenario: the vessel, its load (the "loaded" members carry its wire and payload as the
    quasi-static load, `tuning.scenarios.make_batch`), sea, current and DP schedule (the
    paper's: `vesselsim.reference.reference_scenario()`). mode: "unloaded" or "robust";
    seeds: sea-state seeds for tuning; horizon [s]; iterations >= 1; learning_rate > 0 (in
    θ, i.e. relative change of a gain per step); dt: the fixed solver step [s]. batch: a
    prepared `make_batch(...)` (overrides mode, seeds and horizon). client: a Dask client;
    each member's value and gradient is then a task on its cluster
    (`tuning.distributed_cost.MemberGradients`), summed in member order, and the result
    does not depend on the number of workers.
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
        fn = MemberGradients(client, dp_members(scenario, mode, seeds, horizon, dt, weights))
    else:
        if batch is None:
            batch = make_batch(scenario, MODES[mode], seeds, horizon)

        def fn(th):
            return value_and_grad(th, batch, weights, dt)

    theta, history, rejected = descend(
        fn, to_params(initial, TP), iterations, learning_rate, progress, mode
    )
    return TuningResult(from_params(theta, TP), initial, history, rejected)


def dp_members(scenario: Scenario, mode, seeds, horizon, dt, weights=DEFAULT_WEIGHTS):
    """The `DPMember`s of `mode` × `seeds` in `make_batch`'s order (case, then seed)."""
    return [
        DPMember(case, int(seed), float(horizon), float(dt), weights, scenario)
        for case in MODES[mode]
        for seed in seeds
    ]


def evaluate(
    scenario: Scenario,
    designs: dict[str, Design],
    cases,
    seeds,
    horizon=300.0,
    dt=DEFAULT_DT,
    weights=DEFAULT_WEIGHTS,
):
    """Cost and terms of each design on the batch `cases` × `seeds` of `scenario` (e.g.
    held-out seeds).

    Returns {name: {"cost": mean J, "terms": {term: mean}, "per_member": [J, ...]}}.
    """
    batch = make_batch(scenario, cases, seeds, horizon)
    return score_designs(designs, lambda d: batch_cost(d, batch, weights, dt=dt), batch.labels)


def build_parser() -> argparse.ArgumentParser:
    """The parser of `vesselsim tune-dp` (`tuning.commands`), as `python -m tuning.tune_dp`."""
    return commands.TUNE_DP_COMMAND.parser("python -m tuning.tune_dp")


def compare(scenario, files, cases, seeds, horizon, designs=None, dt=None) -> dict:
    """Held-out cost of the defaults and of each gains file on `scenario`; prints a table.
    designs: the files' designs, if already read; dt: the fixed step [s] (default:
    `LOADED_DT` if the cases hold the loaded one, else `DEFAULT_DT`)."""
    if designs is None:
        designs = {str(f): load_gains(f, TP) for f in files}
    designs = {"default": default_design(), **designs}
    if dt is None:
        dt = LOADED_DT if "loaded" in cases else DEFAULT_DT
    scores = evaluate(scenario, designs, cases, seeds, horizon, dt=dt)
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
    """`python -m tuning.tune_dp`: `run` of the parsed command line."""
    return commands.run_as(run, build_parser().parse_args(argv))


def run(args) -> int:
    """`vesselsim tune-dp`: every option is checked before a model is built (ValueError
    naming the option), a failed solve is a `SimulationError`."""
    workers, scheduler = options.cluster(args)
    seeds, heldout, horizon, iterations, learning_rate = commands.tuning(
        args, tuning=not args.evaluate
    )
    payload_mass, _ = options.load(args)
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
        commands.step_count(horizon, dt, MAX_FIXED_STEPS)
        designs = {str(f): _gains("--evaluate", f) for f in args.evaluate}
        scenario = reference_scenario(payload_mass=payload_mass)
        compare(scenario, args.evaluate, cases, heldout, horizon, designs, dt)
        return 0
    if args.cases:
        raise ValueError("--cases applies to --evaluate only; the tuning's cases are --mode's")
    commands.step_count(horizon, dt, MAX_FIXED_STEPS)
    out = output_file("--out", args.out, ".json")
    initial = _gains("--initial", args.initial) if args.initial else None
    scenario = reference_scenario(payload_mass=payload_mass)
    with optional_cluster(workers, scheduler, commands.prog()) as client:
        result = tune(
            scenario,
            args.mode,
            seeds,
            horizon,
            iterations,
            learning_rate,
            initial=initial,
            dt=dt,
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
            scenario,
            {"default": default_design(), "tuned": result.design},
            cases,
            heldout,
            horizon,
            dt=dt,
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
    sys.exit(run_command("python -m tuning.tune_dp", main, interrupt=True))
