"""Tune the crane drive (PI + computed torque) and reference-model gains on the loaded case.

The scenario: the loaded vessel of the case study (the lumped wire and the submerged
payload on the crane tip) keeps station under the default DP in the reference sea while
the crane moves from the reference pose to a new set-point (`MOVE_DEG`: slew, luff, jib).
The DP tuner's quasi-static load (a point mass fixed at the tip) will not do here: it
makes the load part of the jib's inertia, some 30× the jib's own, and the drive gains
placed on the crane's inertia go unstable on it (measured: the jib swung through 180° in
a minute), while the real load hangs on the wire as a force the drives feed forward. The
solve is KenCarp4 IMEX (the wire implicit) at a fixed step, so the cost is a smooth
function of the gains.
The cost of one member, over [0, T] sampled every Δt:

    J = w_setpoint · mean Σⱼ ((q_j − q_r,j) / 1°)²            distance to the set-point
      + w_tracking · mean Σⱼ ((q_j − q_cd,j) / 0.1°)²         following the reference model
      + w_torque_rate · mean Σⱼ (Δτ_j/Δt / (B_jj · 1 rad/s²))² · 1 s²   drive torque rate

with q_r the set-point, q_cd the reference model's output, τ the drive torques and B_jj
each joint's inertia. The first term rewards a quick move (a faster reference model),
the second punishes lag, overshoot and the sway the waves put into the joints, the third
drive chatter. The batch cost is the mean over sea-state seeds; the descent, the
divergence guard and the held-out comparison are `tuning.descent`'s. The vessel, its
load, sea and current are the scenario's (`vesselsim.scenario.Scenario`; the paper's:
`vesselsim.reference.reference_scenario()`).

Run: vesselsim tune-crane --out results/tuning/crane_gains.json
Then: vesselsim case-study --crane-gains results/tuning/crane_gains.json
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from dataclasses import dataclass

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from vesselsim import options
from vesselsim.control.crane import CraneController, default_crane_controller, joint_inertia
from vesselsim.control.design import (
    CraneDesign,
    apply_crane_design,
    check_crane_design,
    default_crane_design,
    load_crane_gains,
    save_crane_gains,
)
from vesselsim.hydro import Environment
from vesselsim.reference import reference_scenario
from vesselsim.scenario import Scenario
from vesselsim.simulate import SimulationError, canonical, solve_closed_loop
from vesselsim.system import ClosedLoopState, DPController, VesselModel, initial_closed_loop_state
from vesselsim.user_input import input_file, number, output_file, run_command

from . import commands
from .cluster import optional_cluster
from .descent import TuningResult, descend, score_designs
from .design import logit
from .distributed_cost import MEMBER_LABEL, MemberGradients
from .scenarios import (
    cached_by_digest,
    for_gradients,
    loaded_model,
)

MOVE_DEG = (20.0, -5.0, 5.0)  # set-point change of slew, luff, jib [deg]
# s, the fixed KenCarp4 step. Newton iterations: at a fixed step the chord's frozen
# Jacobian diverged within 0.5 s (there is no rejected step to recover from); 0.05 s
# diverged; adaptive steps at rtol 1e-4 averaged 0.03 s.
DEFAULT_DT = 0.02
DEFAULT_HORIZON = 40.0  # s: the move takes ~12 s, then the crane holds in the waves
DT_MAX = 0.5  # s: the largest --dt, the cost's save step (SAVE_DT)
SAVE_DT = 0.5  # s: the cost's sampling step (`make_crane_batch`)
MAX_FIXED_STEPS = 100_000  # the solve's step bound (`member_cost`)


@dataclass(frozen=True)
class CraneWeights:
    """Weights of the three cost terms (see the module docstring)."""

    setpoint: float = 1.0
    tracking: float = 1.0
    torque_rate: float = 1.0


class CraneBatch(eqx.Module):
    """B members (sea-state seeds) of the loaded crane move; array leaves lead with B.

    models, envs, states: as in `tuning.scenarios.Batch`, with the wire; cranes: the default
    `CraneController` per member; inertia: (B, k) B_jj [kg·m²]; ts: (T,) [s]; dp: the DP
    controller shared by all; labels: B strings.
    """

    models: VesselModel
    envs: Environment
    states: ClosedLoopState
    cranes: CraneController
    inertia: jax.Array
    ts: jax.Array
    dp: DPController
    labels: tuple[str, ...] = eqx.field(static=True)


def make_crane_batch(
    scenario: Scenario,
    seeds=(0,),
    horizon: float = DEFAULT_HORIZON,
    dt: float = SAVE_DT,
) -> CraneBatch:
    """The loaded crane move of `scenario` (its model with its wire and payload, its DP)
    in the scenario's sea for each seed (`Scenario.with_sea`); cost saved every `dt` s.
    The wire's slack law and the controllers' saturations are their smooth forms
    (`tuning.scenarios.for_gradients`).

    The drive gains are placed on the unloaded crane's inertia at the set-point, as the
    case study places them (`vesselsim.run_case_study`), so a tuned design carries over to
    `vesselsim case-study --crane-gains` unchanged.
    """
    if not horizon > 0 or not dt > 0 or dt > horizon:
        raise ValueError(f"horizon and dt must be > 0 s with dt <= horizon, got {horizon}, {dt}")
    seeds = [int(s) for s in np.atleast_1d(seeds)]
    # Smooth slack law: the cost's gradient reaches through a wire that may go slack.
    scenario = for_gradients(scenario)
    dp = scenario.dp_controller()
    model = loaded_model(scenario)
    k = model.multibody.n_joints
    if len(MOVE_DEG) != k:
        raise ValueError(f"the crane move MOVE_DEG names {len(MOVE_DEG)} joints, the crane has {k}")
    q0 = initial_closed_loop_state(model, dp).q
    setpoint = q0[6:] + jnp.deg2rad(jnp.asarray(MOVE_DEG))
    # The wire is not part of the multibody: this is the unloaded crane's inertia.
    crane = default_crane_controller(model.multibody, setpoint, smooth=True)
    state = initial_closed_loop_state(model, dp, q0, crane)
    inertia = joint_inertia(model.multibody, setpoint)
    members = [
        (model, scenario.with_sea(seed=s).environment(), state, crane, inertia) for s in seeds
    ]
    stacked = jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *members)
    models, envs, states, cranes, inertias = canonical(stacked)
    ts = jnp.arange(0.0, horizon + dt / 2, dt)
    labels = tuple(f"loaded crane move, seed {s}" for s in seeds)
    return CraneBatch(models, envs, states, cranes, inertias, ts, dp, labels)


def to_params(design: CraneDesign) -> dict:
    """θ of `design`: logs of the positive numbers, r = 2ζ·sigmoid(θ)."""
    check_crane_design(design)
    return {
        "log_omega_n": jnp.log(design.omega_n),
        "log_zeta": jnp.log(design.zeta),
        "logit_integral": logit(design.integral_ratio / (2.0 * design.zeta)),
        "log_reference_omega": jnp.log(design.reference_omega),
    }


def from_params(theta: dict) -> CraneDesign:
    """The design of θ: positive and inside r < 2ζ for any θ."""
    zeta = jnp.exp(theta["log_zeta"])
    return CraneDesign(
        omega_n=jnp.exp(theta["log_omega_n"]),
        zeta=zeta,
        integral_ratio=2.0 * zeta * jax.nn.sigmoid(theta["logit_integral"]),
        reference_omega=jnp.exp(theta["log_reference_omega"]),
    )


def member_terms(run, crane, inertia, ts) -> dict[str, jax.Array]:
    """The three cost terms (unweighted) of one run saved at `ts`."""
    q_c = run.state.q[:, 6:]
    e_set = jnp.rad2deg(q_c - crane.setpoint[None, :])
    e_ref = jnp.rad2deg(q_c - run.signals.crane_reference) / 0.1
    rate = jnp.diff(run.signals.crane_torque, axis=0) / (ts[1] - ts[0]) / inertia[None, :]
    return {
        "setpoint": jnp.mean(jnp.sum(e_set**2, axis=1)),
        "tracking": jnp.mean(jnp.sum(e_ref**2, axis=1)),
        "torque_rate": jnp.mean(jnp.sum(rate**2, axis=1)),
    }


def member_cost(design, member, ts, dp, weights: CraneWeights, dt):
    """(J, terms, ok) of one member."""
    model, env, state0, base, inertia = member
    crane = apply_crane_design(design, base, inertia)
    # The initial integral holds a torque K_I ∫e; keep that torque with the new K_I.
    integral = state0.crane.integral * base.gains.ki / crane.gains.ki
    state0 = eqx.tree_at(lambda s: s.crane.integral, state0, integral)
    solver = diffrax.KenCarp4(root_finder=optx.Newton(rtol=1e-6, atol=1e-6))
    run = solve_closed_loop(
        model, env, dp, state0, ts, crane, None, solver=solver, dt=dt, max_steps=MAX_FIXED_STEPS
    )
    terms = member_terms(run, crane, inertia, ts)
    cost = (
        weights.setpoint * terms["setpoint"]
        + weights.tracking * terms["tracking"]
        + weights.torque_rate * terms["torque_rate"]
    )
    ok = (run.result == diffrax.RESULTS.successful) & jnp.all(jnp.isfinite(run.state.q))
    return cost, terms, ok


@eqx.filter_jit
def batch_cost(design: CraneDesign, batch: CraneBatch, weights=CraneWeights(), dt=DEFAULT_DT):
    """Mean cost over the batch; aux = {"cost": (B,), "terms": {name: (B,)}, "ok": (B,)}."""
    members = (batch.models, batch.envs, batch.states, batch.cranes, batch.inertia)

    def one(member):
        return member_cost(design, member, batch.ts, batch.dp, weights, dt)

    cost, terms, ok = jax.vmap(one)(members)
    return jnp.mean(cost), {"cost": cost, "terms": terms, "ok": ok}


def _loss(theta, batch, weights, dt):
    return batch_cost(from_params(theta), batch, weights, dt)


#: ((J, aux), ∂J/∂θ) of the crane batch cost: one module-level program, so every call with
#: a batch of the same shapes (and labels) reuses one compilation.
value_and_grad = jax.jit(jax.value_and_grad(_loss, has_aux=True), static_argnames=("weights", "dt"))


@dataclass(frozen=True)
class CraneMember:
    """One member of the crane tuning cost, for a Dask worker: a sea-state seed, the
    horizon and fixed step [s], the weights and the scenario (`make_crane_batch`'s)."""

    seed: int
    horizon: float
    dt: float
    weights: CraneWeights
    scenario: Scenario

    def value_and_grad(self, theta):
        """((J, aux), ∂J/∂θ) of this member at θ, as numpy (a worker's task)."""
        batch = member_batch(self)
        theta = jax.tree_util.tree_map(jnp.asarray, theta)
        return jax.device_get(value_and_grad(theta, batch, self.weights, self.dt))


@cached_by_digest()
def member_batch(spec: CraneMember) -> CraneBatch:
    """The one-member batch of `spec`, built once per process; its labels are those of
    every member, so one program serves them all."""
    batch = make_crane_batch(spec.scenario, (spec.seed,), spec.horizon)
    return dataclasses.replace(batch, labels=MEMBER_LABEL)


def tune(
    scenario: Scenario,
    seeds=(0, 1),
    horizon: float = DEFAULT_HORIZON,
    iterations: int = 10,
    learning_rate: float = 0.1,
    weights: CraneWeights = CraneWeights(),
    initial: CraneDesign | None = None,
    progress: bool = True,
    dt: float = DEFAULT_DT,
    client=None,
) -> TuningResult:
    """Adam on θ over the loaded crane move of `scenario` for `seeds` (its wire and
    payload on the tip); returns the best design seen. initial: the design to start from
    (default: the scenario's `crane_design`, else `default_crane_design()`). client: a
    Dask client; each seed's value and gradient is then a task on its cluster, summed in
    seed order (`tuning.distributed_cost.MemberGradients`)."""
    if not (isinstance(iterations, int) and iterations >= 1):
        raise ValueError(f"iterations must be an integer >= 1, got {iterations!r}")
    if not learning_rate > 0:
        raise ValueError(f"learning_rate must be > 0, got {learning_rate}")
    if initial is None:
        initial = scenario.crane_design
    if initial is None:
        initial = default_crane_design(scenario.model.multibody.n_joints)
    if client is not None:
        members = [CraneMember(int(s), float(horizon), float(dt), weights, scenario) for s in seeds]
        fn = MemberGradients(client, members)
    else:
        batch = make_crane_batch(scenario, seeds, horizon)

        def fn(theta):
            return value_and_grad(theta, batch, weights, dt)

    theta, history, rejected = descend(
        fn, to_params(initial), iterations, learning_rate, progress, "crane"
    )
    return TuningResult(from_params(theta), initial, history, rejected)


def evaluate(
    scenario: Scenario,
    designs: dict[str, CraneDesign],
    seeds,
    horizon=DEFAULT_HORIZON,
    dt=DEFAULT_DT,
    weights=None,
):
    """Cost and terms of each design on `seeds` (e.g. held-out ones) of `scenario`."""
    batch = make_crane_batch(scenario, seeds, horizon)
    weights = weights or CraneWeights()
    return score_designs(designs, lambda d: batch_cost(d, batch, weights, dt), batch.labels)


def build_parser() -> argparse.ArgumentParser:
    """The parser of `vesselsim tune-crane` (`tuning.commands`), as `python -m
    tuning.tune_crane`."""
    return commands.TUNE_CRANE_COMMAND.parser("python -m tuning.tune_crane")


def main(argv=None) -> int:
    """`python -m tuning.tune_crane`: `run` of the parsed command line."""
    return commands.run_as(run, build_parser().parse_args(argv))


def run(args) -> int:
    """`vesselsim tune-crane`: every option is checked before a model is built (ValueError
    naming the option), a failed solve is a `SimulationError`."""
    workers, scheduler = options.cluster(args)
    seeds, heldout, horizon, iterations, learning_rate = commands.tuning(args)
    payload_mass, _ = options.load(args)
    dt = number("--dt", args.dt, low=0.0, low_open=True, high=DT_MAX, unit="s")
    commands.step_count(horizon, dt, MAX_FIXED_STEPS)
    out = output_file("--out", args.out, ".json")
    initial = None
    if args.initial:
        try:
            initial = load_crane_gains(input_file("--initial", args.initial))
        except ValueError as err:
            message = str(err)
            raise ValueError(
                message if message.startswith("--initial") else f"--initial: {err}"
            ) from None
    scenario = reference_scenario(payload_mass=payload_mass, manoeuvre=False)
    with optional_cluster(workers, scheduler, commands.prog()) as client:
        result = tune(
            scenario,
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
    designs = {"default": default_crane_design(), "tuned": result.design}
    try:
        scores = evaluate(scenario, designs, heldout, horizon, dt)
    except RuntimeError as err:
        raise SimulationError(f"on the held-out seeds: {err}") from None
    d, t = scores["default"], scores["tuned"]
    print(f"held-out seeds {heldout}, loaded crane move {MOVE_DEG} deg:")
    print(f"  {'gains':8s} {'cost':>9s} {'set-point':>10s} {'tracking':>9s} {'torque rate':>11s}")
    for name, sc in scores.items():
        tm = sc["terms"]
        print(
            f"  {name:8s} {sc['cost']:9.4g} {tm['setpoint']:10.4g} {tm['tracking']:9.4g} "
            f"{tm['torque_rate']:11.4g}"
        )
    print(f"  tuned cost {t['cost'] / d['cost'] - 1.0:+.1%} against the defaults")
    info = {"tuning_seeds": seeds, "heldout": scores, "history": result.history}
    print(f"  wrote {save_crane_gains(result.design, out, info)}")
    return 0


if __name__ == "__main__":
    sys.exit(run_command("python -m tuning.tune_crane", main, interrupt=True))
