"""Tune the winch's active heave compensation (AHC) by gradient descent through the loop.

The scenario: the loaded vessel keeps station under the default DP in a sea state while
its crane holds its pose (the default crane drives) and the winch holds the payload on
`WIRE_LENGTH` of wire with the compensator on (`vesselsim.control.winch`: a = 1). The
tuned leaves of `WinchGains` are the payout feedback k_l [1/s], the drum-speed PI's
k_p [N·m·s/rad] and k_i [N·m/rad] and, with `washout=True`, the washout time T_h [s]; the
descent moves their logs θ (`to_params`), so every step gives positive gains. The other
gains stay those of the initial set.

The cost of one member (a sea-state seed, Hs, Tp and wave heading), over the hold window
[t_s, T] of the save grid (every `SAVE_DT` s; t_s = `settle`, after the start transient
of a sea that starts at full height on a vessel at rest):

    J = w_heave · var(z_payload) / var(z_tip)              residual heave, [-]
      + w_power · rms(τ ω) / P_max                         drum power, [-]

with the variances about their means over the window [m²], z NED (+ down), τ ω the
drive's power [W] and P_max its rated power (`WinchParams.max_power`). Without
compensation the payload rides the tip (first term ≈ 1); the second charges the drive's
work (see "What bounds the gains" below). The batch cost is the mean over members: every
combination of seeds × Hs × Tp × headings, one `vmap`.

Gradients. As in the crane tuner (`tuning.tune_crane`), the loaded loop is solved with an
IMEX scheme at a fixed step, every saturation and the wire's slack law in their smooth
forms (`tuning.scenarios.for_gradients`: the scenario's DP and wire smooth; the crane's
and the winch's `smooth`), so the cost is a smooth function of the gains and `jax.grad`
is the derivative of the discrete map (checked against central differences in
tests/tuning/test_tune_ahc.py). The scheme is the structured `vesselsim.solver.WireIMEX`
(KenCarp3 tableau, fixed chord iterations) driven by `lax.scan` over fixed steps
(`solve_hold`), each step checkpointed. Timed on 20 s of this loop at a 0.02 s step
(2-core x86_64; trace and compile of the gradient, then one gradient):
`solve_closed_loop(..., dt=)` (`diffeqsolve`, `RecursiveCheckpointAdjoint`, KenCarp5)
230 s and 21 s; the scan with KenCarp5 117 s and 10 s (the same cost and gradient to
rounding), without the checkpoints 260 s and 12 s; the scan with KenCarp3 113 s and 5 s,
its cost within 2e-6 and its gradient within 2e-5 of KenCarp5's.
The default step 0.05 s gave the cost of 0.02 s to 3e-5 relative; 0.1 s diverged.

The horizon. Compiling the gradient takes about two minutes whatever the horizon; a
gradient then costs, on a 2-core x86_64 machine, 1.6 s for one member over 15 s and
10-11 s for the vmapped four of two seeds × two headings over 60 s. The default
`DEFAULT_HORIZON` (60 s: a 55 s window, about seven peak periods of an 8 s sea) keeps a
descent step of such a batch well under a minute; a longer horizon estimates the
variances better, at a cost in proportion. The held-out comparison of the tuned and
initial gains runs forward only.

What bounds the gains. The residual heave falls as k_p, k_i and k_l grow, ever more
slowly. The drum's RMS power is set mostly by the work of following the tip (the wet
weight times the tip's heave rate: 0.3 MW in head seas of Hs 1.5 m, Tp 8 s) and hardly
depends on the gains: at the defaults ∂(rms(τ ω)/P_max)/∂ log k is +3e-5 for k_p and
−2e-4 for k_i and k_l (following the tip more closely takes less power), where the heave
term's is −1.5e-5 to −7e-5. So the power term brakes k_p only, and only once the heave
term has flattened; what holds a descent back is Adam's step (about the learning rate in
log-gain a step) and the divergence guard (`tuning.descent.descend`: a step whose loop
diverges is undone and the step halved). The washout time T_h is tuned only on request:
the washout leaves about 1/(ω T_h) of the tip's heave in the payload's (2 % at T_h = 60 s,
ω = 0.79 rad/s: the largest part of the default's residual), so on any window shorter
than the draught drift T_h is there for, the descent only lengthens it.

Run: vesselsim tune-ahc --iterations 10 --seeds 0 1 --hs 1.5 --tp 8 --heading 0 90
    --out results/tuning/ahc
It writes winch_gains.json (`vesselsim.control.design.load_winch_gains` reads it),
history.csv and history.png into --out.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import io
import math
import pathlib
import sys
import time
from dataclasses import dataclass

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from vesselsim import options
from vesselsim.control.crane import CraneController, default_crane_controller
from vesselsim.control.design import load_winch_gains, save_winch_gains
from vesselsim.control.winch import PayoutPlan, WinchGains
from vesselsim.hydro import Environment
from vesselsim.reference import reference_scenario
from vesselsim.scenario import Scenario
from vesselsim.simulate import SimulationError, canonical, solve_closed_loop_fixed
from vesselsim.solver import WireIMEX
from vesselsim.system import (
    ClosedLoop,
    ClosedLoopState,
    DPController,
    VesselModel,
    WinchLoop,
    initial_closed_loop_state,
    with_winch_at_rest,
)
from vesselsim.user_input import (
    input_file,
    number,
    output_folder,
    run_command,
    write_file_atomically,
    written_atomically,
)
from vesselsim.winch import WinchParams

from . import commands
from .cluster import optional_cluster
from .cost import steps_per_save
from .descent import TuningResult, descend, score_designs
from .distributed_cost import MEMBER_LABEL, MemberGradients
from .scenarios import (
    cached_by_digest,
    for_gradients,
    loaded_model,
)

DEFAULT_HORIZON = 60.0  # s: see the module docstring
DEFAULT_SETTLE = 5.0  # s: the first wave crests reach the tip in ~4 s
SAVE_DT = 0.5  # s: the cost's sampling step, 16 samples a period of an 8 s sea
DEFAULT_DT = 0.05  # s: the fixed step (0.1 s diverged at the default gains)
DT_MAX = SAVE_DT  # s: the largest --dt
MIN_WINDOW = 10.0  # s: the shortest hold window a variance is taken over
MAX_FIXED_STEPS = 100_000  # reverse mode keeps one state (103 floats) a step and member
METHOD = "KenCarp3"  # `WireIMEX`'s tableau (module docstring)
#: The payout plan's speed [m/s]; the plan holds the initial length, so it never moves.
PLAN_SPEED = 0.5
#: The gains the descent moves (their logs), in θ's order; `WASHOUT` with washout=True.
TUNED = ("payout_feedback", "kp", "ki")
WASHOUT = "washout_time"
#: Units of the tuned gains, for the history's columns.
UNITS = {
    "payout_feedback": "per_s",
    "kp": "N_m_s_per_rad",
    "ki": "N_m_per_rad",
    "washout_time": "s",
}
# The sea's, the load's and the wire's ranges are the command line's (`vesselsim.options`).
MEMBERS_MAX = 1_000
# The calmest sea the command tunes in [m of Hs]: the cost divides by the tip's heave
# variance, which falls as Hs²; below 0.1 m the tip heaves by millimetres, no sea a heave
# compensator is tuned for, and toward 1e-150 m the variance underflows to a 0/0 cost.
HS_MIN = 0.1
POWER_WEIGHT_MAX = 1e3


@dataclass(frozen=True)
class AHCWeights:
    """Weights of the two cost terms (module docstring). The default power weight makes
    the power term about a tenth of the heave term at the default gains in the reference
    sea (Hs 1.5 m, Tp 8 s: residual heave ≈ 8e-4 of the tip's variance, drum power ≈
    0.1 P_max)."""

    heave: float = 1.0
    power: float = 1e-3


class AHCBatch(eqx.Module):
    """B members (sea states) of the AHC hold; only `envs` has the leading axis B.

    model: the loaded `VesselModel` (smooth wire); envs: `Environment` (B,); state: the
    loop at rest (wire hanging, crane state), without its winch (`with_winch_at_rest`
    adds it for the gains at hand); crane: `CraneController`; dp: `DPController`;
    params: `WinchParams`; gains: the initial `WinchGains` (the untuned leaves come from
    here); plan: the hold's `PayoutPlan`; ts: (T,) save times [s]; labels: B strings;
    span: (ts[0], ts[-1]) [s]; window: index of the first save in the hold window.
    """

    model: VesselModel
    envs: Environment
    state: ClosedLoopState
    crane: CraneController
    dp: DPController
    params: WinchParams
    gains: WinchGains
    plan: PayoutPlan
    ts: jax.Array
    labels: tuple[str, ...] = eqx.field(static=True)
    span: tuple[float, float] = eqx.field(static=True)
    window: int = eqx.field(static=True)

    @property
    def size(self) -> int:
        return len(self.labels)


def make_ahc_batch(
    scenario: Scenario,
    seeds=(0,),
    hs=None,
    tp=None,
    headings=None,
    horizon: float = DEFAULT_HORIZON,
    settle: float = DEFAULT_SETTLE,
    gains: WinchGains | None = None,
    params: WinchParams | None = None,
) -> AHCBatch:
    """The AHC hold of `scenario` (its model with its wire and payload, the wire's length
    the one held; its DP and current) for every combination of seeds × hs [m] × tp [s] ×
    headings [deg, waves from, compass] (each None: the scenario's sea's), each member's
    sea `scenario.with_sea(...)`; the winch `params` (default: the scenario's lowering's
    winch, else `WinchParams()`), initial `gains` (default: the scenario's lowering's
    gains, else `WinchGains()`, compensation on); saved every `SAVE_DT` s over
    [0, horizon], the cost's window from `settle` [s]. The wire's slack law and the
    controllers' saturations are their smooth forms (`tuning.scenarios.for_gradients`)."""
    sea = scenario.sea
    seeds = [int(s) for s in np.atleast_1d(seeds)]
    seas = [
        (s, float(h), float(t), float(d))
        for s in seeds
        for h in np.atleast_1d(sea.hs if hs is None else hs)
        for t in np.atleast_1d(sea.tp if tp is None else tp)
        for d in np.atleast_1d(sea.waves_from_deg if headings is None else headings)
    ]
    if not seas:
        raise ValueError("the batch needs at least one seed, Hs, Tp and heading")
    if any(not (h > 0 and np.isfinite(h)) for _, h, _, _ in seas):
        raise ValueError(f"hs must be finite and > 0 m, got {sorted({h for _, h, _, _ in seas})}")
    if not (settle >= 0 and horizon - settle >= MIN_WINDOW):
        raise ValueError(
            f"the hold window [settle, horizon] must be at least {MIN_WINDOW:g} s, "
            f"got settle {settle} s, horizon {horizon} s"
        )
    lowering = scenario.lowering
    if gains is None:
        gains = lowering.gains if lowering is not None and lowering.gains is not None else None
    if params is None:
        params = lowering.winch if lowering is not None and lowering.winch is not None else None
    gains = WinchGains() if gains is None else gains
    params = WinchParams() if params is None else params
    scenario = for_gradients(scenario)
    dp = scenario.dp_controller()
    model = loaded_model(scenario)
    q0 = initial_closed_loop_state(model, dp).q
    # The drive gains placed on the crane's own inertia at its pose, as in the case study.
    crane = default_crane_controller(model.multibody, q0[6:], smooth=True)
    state = initial_closed_loop_state(model, dp, q0, crane)
    envs = [
        scenario.with_sea(seed=s, hs=h, tp=t, waves_from_deg=d).environment() for s, h, t, d in seas
    ]
    envs = jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *envs)
    plan = PayoutPlan(model.wire.length, PLAN_SPEED)
    ts = jnp.arange(0.0, horizon + SAVE_DT / 2, SAVE_DT)
    window = int(math.ceil(settle / SAVE_DT - 1e-9))
    labels = tuple(f"seed {s} Hs {h:g} m Tp {t:g} s from {d:g}°" for s, h, t, d in seas)
    leaves = canonical((model, envs, state, crane, dp, params, gains, plan))
    span = (float(ts[0]), float(ts[-1]))
    return AHCBatch(*leaves, ts, labels, span, window)


def to_params(gains: WinchGains, washout: bool = False) -> dict[str, jax.Array]:
    """θ of `gains`: {"log_<name>": log gain} for `TUNED` (and `WASHOUT`); ValueError if
    a tuned gain is not > 0 (its log is the parameter)."""
    names = TUNED + ((WASHOUT,) if washout else ())
    theta = {}
    for name in names:
        value = float(np.asarray(getattr(gains, name)))
        if not value > 0:
            raise ValueError(f"{name} must be > 0 to be tuned (its log is), got {value}")
        # A strong float64: a weakly typed θ would compile again after the first update.
        theta[f"log_{name}"] = jnp.log(jnp.asarray(value, dtype=float))
    return theta


def from_params(theta: dict, base: WinchGains) -> WinchGains:
    """`base` with each tuned gain exp(θ) (traceable: jax.grad reaches θ)."""
    names = [key.removeprefix("log_") for key in theta]
    values = tuple(jnp.exp(theta[f"log_{name}"]) for name in names)
    return eqx.tree_at(lambda g: tuple(getattr(g, n) for n in names), base, values)


def tuned_names(theta: dict) -> list[str]:
    """The gains θ tunes, in θ's order."""
    return [key.removeprefix("log_") for key in theta]


def solve_hold(loop: ClosedLoop, state0: ClosedLoopState, ts, steps: int, solver=None):
    """The closed loop `loop` from `state0` in fixed steps of `solver` (default
    `WireIMEX(method=METHOD)`), `steps` (static) of them between consecutive saves of the
    uniform grid `ts` (T,) [s] (`vesselsim.simulate.solve_closed_loop_fixed`). Pure,
    jittable, differentiable.

    Returns (states, ok): the `ClosedLoopState` at each save (leading axis T) and a bool,
    False if a state is not finite or an implicit stage's chord iterations did not
    converge (`WireIMEX` then returns an infinite error: at a fixed step nothing else
    would tell). Each step is checkpointed: the reverse pass keeps one state a step and
    re-runs the step's stages (module docstring).
    """
    solver = WireIMEX(method=METHOD) if solver is None else solver
    run = solve_closed_loop_fixed(
        loop.plant,
        loop.env,
        loop.dp,
        state0,
        ts,
        loop.crane,
        loop.noise,
        steps_per_save=steps,
        solver=solver,
        winch=loop.winch,
    )
    return run.state, run.result == diffrax.RESULTS.successful


def member_terms(ys: ClosedLoopState, model: VesselModel, window: int, p_ref):
    """The cost terms (unweighted) of one run's saved states `ys` over the saves from
    `window` on: "heave" var(z_payload)/var(z_tip) [-] and "power" rms(τ ω)/p_ref [-]
    (p_ref [W]); with "payload_variance", "tip_variance" [m²] and "power_rms" [W]."""
    z_payload = ys.wire.pos[window:, -1, 2]
    z_tip = jax.vmap(model.tip_position)(ys.q[window:])[:, 2]
    power = ys.winch.torque[window:] * ys.winch.drum_speed[window:]
    payload_var, tip_var = jnp.var(z_payload), jnp.var(z_tip)
    power_rms = jnp.sqrt(jnp.mean(power**2))
    return {
        "heave": payload_var / tip_var,
        "power": power_rms / p_ref,
        "payload_variance": payload_var,
        "tip_variance": tip_var,
        "power_rms": power_rms,
    }


def member_cost(gains: WinchGains, env: Environment, batch: AHCBatch, weights, steps: int):
    """(J, terms, ok) of the member of sea `env` with winch `gains`."""
    winch = WinchLoop(batch.params, gains, batch.plan, smooth=True)
    # The drive holds the load and the PI integral its torque for these gains (k_i moves).
    state0 = with_winch_at_rest(batch.model, batch.state, winch)
    loop = ClosedLoop(batch.model, env, batch.dp, batch.crane, None, winch)
    ys, ok = solve_hold(loop, state0, batch.ts, steps)
    terms = member_terms(ys, batch.model, batch.window, batch.params.max_power)
    cost = weights.heave * terms["heave"] + weights.power * terms["power"]
    return cost, terms, ok & jnp.isfinite(cost)


@eqx.filter_jit
def batch_cost(gains: WinchGains, batch: AHCBatch, weights=AHCWeights(), dt=DEFAULT_DT):
    """Mean cost over the batch at fixed step ≤ `dt` [s] (the save step over
    `steps_per_save`); aux = {"cost": (B,), "terms": {name: (B,)}, "ok": (B,) bool}."""
    steps = steps_per_save(batch.span, batch.ts.shape[0], dt)

    def one(env):
        return member_cost(gains, env, batch, weights, steps)

    cost, terms, ok = jax.vmap(one)(batch.envs)
    return jnp.mean(cost), {"cost": cost, "terms": terms, "ok": ok}


def _loss(theta, batch, weights, dt):
    return batch_cost(from_params(theta, batch.gains), batch, weights, dt)


#: ((J, aux), ∂J/∂θ) of the batch cost: one module-level program, so every call with a
#: batch of the same shapes (and labels) reuses one compilation.
value_and_grad = jax.jit(jax.value_and_grad(_loss, has_aux=True), static_argnames=("weights", "dt"))


@dataclass(frozen=True)
class AHCMember:
    """One member of the AHC tuning cost, for a Dask worker: its sea (seed, Hs [m], Tp
    [s], heading [deg]), horizon, settle and fixed step [s], the weights, the initial
    gains as (name, value) pairs and the scenario (`make_ahc_batch`'s)."""

    seed: int
    hs: float
    tp: float
    heading: float
    horizon: float
    settle: float
    dt: float
    weights: AHCWeights
    initial: tuple
    scenario: Scenario

    def value_and_grad(self, theta):
        """((J, aux), ∂J/∂θ) of this member at θ, as numpy (a worker's task)."""
        batch = member_batch(self)
        theta = jax.tree_util.tree_map(jnp.asarray, theta)
        return jax.device_get(value_and_grad(theta, batch, self.weights, self.dt))


@cached_by_digest()
def member_batch(spec: AHCMember) -> AHCBatch:
    """The one-member batch of `spec`, built once per process; its labels are those of
    every member, so one program serves them all."""
    batch = make_ahc_batch(
        spec.scenario,
        (spec.seed,),
        (spec.hs,),
        (spec.tp,),
        (spec.heading,),
        spec.horizon,
        spec.settle,
        WinchGains(**dict(spec.initial)),
    )
    return dataclasses.replace(batch, labels=MEMBER_LABEL)


def member_value_and_grad(theta, spec: AHCMember):
    """((J, aux), ∂J/∂θ) of the one member `spec` at θ, as numpy (a worker's task)."""
    return spec.value_and_grad(theta)


def _host(theta: dict) -> dict:
    return {k: np.asarray(v, dtype=float) for k, v in theta.items()}


def _gains_pairs(gains: WinchGains) -> tuple:
    return tuple(
        (f.name, float(np.asarray(getattr(gains, f.name)))) for f in dataclasses.fields(gains)
    )


class _Recorder:
    """`value_and_grad` that keeps the θ of each call, in call order (the descent's step
    numbers), for the history's gains columns."""

    def __init__(self, fn):
        self.fn = fn
        self.thetas: list[dict] = []

    def __call__(self, theta):
        self.thetas.append(jax.tree_util.tree_map(np.asarray, theta))
        return self.fn(theta)


@dataclass
class AHCTuning(TuningResult):
    """`TuningResult` with the θ of every step (`thetas[record["step"]]`)."""

    thetas: list = dataclasses.field(default_factory=list)


def tune(
    scenario: Scenario,
    seeds=(0, 1),
    hs=None,
    tp=None,
    headings=None,
    horizon: float = DEFAULT_HORIZON,
    iterations: int = 10,
    learning_rate: float = 0.1,
    weights: AHCWeights = AHCWeights(),
    initial: WinchGains | None = None,
    washout: bool = False,
    progress: bool = True,
    dt: float = DEFAULT_DT,
    settle: float = DEFAULT_SETTLE,
    batch: AHCBatch | None = None,
    client=None,
) -> AHCTuning:
    """Adam on θ (`to_params`) over the batch seeds × hs × tp × headings of `scenario`
    (`make_ahc_batch`: its vessel, wire and payload, the wire's length the one held;
    hs, tp, headings None: the scenario's sea's); returns the best gains seen, with the
    history (`tuning.descent.descend`: a diverged step is undone and the step size
    halved).

    iterations >= 1; learning_rate > 0 (in θ: the relative change of a gain per step);
    initial: the starting gains (default: the scenario's lowering's, else `WinchGains()`);
    washout: tune T_h too; dt: the fixed step [s]; batch: a prepared `make_ahc_batch(...)`
    (overrides the sea states, horizon, settle and initial gains). client: a Dask client;
    each member's value and gradient is then a task on its cluster
    (`tuning.distributed_cost.MemberGradients`), summed in member order.
    """
    if not (isinstance(iterations, int) and iterations >= 1):
        raise ValueError(f"iterations must be an integer >= 1, got {iterations!r}")
    if not learning_rate > 0:
        raise ValueError(f"learning_rate must be > 0, got {learning_rate}")
    if batch is not None and client is not None:
        raise ValueError("give a batch or a client, not both: workers build their members")
    if batch is not None:
        initial = batch.gains
    lowering = scenario.lowering
    if initial is None and lowering is not None:
        initial = lowering.gains
    initial = WinchGains() if initial is None else initial
    theta0 = to_params(initial, washout)
    if client is not None:
        sea = scenario.sea
        members = [
            AHCMember(
                int(s),
                float(h),
                float(t),
                float(d),
                float(horizon),
                float(settle),
                float(dt),
                weights,
                _gains_pairs(initial),
                scenario,
            )  # fmt: skip
            for s in seeds
            for h in np.atleast_1d(sea.hs if hs is None else hs)
            for t in np.atleast_1d(sea.tp if tp is None else tp)
            for d in np.atleast_1d(sea.waves_from_deg if headings is None else headings)
        ]
        fn = MemberGradients(client, members, task=member_value_and_grad)
    else:
        if batch is None:
            batch = make_ahc_batch(scenario, seeds, hs, tp, headings, horizon, settle, initial)

        def fn(theta):
            # θ as NumPy: after the first Adam update its arrays are committed to the
            # device, and a committed argument compiles the program again (once, for
            # minutes); host arrays give every call the same signature.
            return value_and_grad(_host(theta), batch, weights, dt)

    recorder = _Recorder(fn)
    theta, history, rejected = descend(recorder, theta0, iterations, learning_rate, progress, "ahc")
    return AHCTuning(from_params(theta, initial), initial, history, rejected, recorder.thetas)


def evaluate(gains: dict[str, WinchGains], batch: AHCBatch, weights=AHCWeights(), dt=DEFAULT_DT):
    """{name: {"cost", "terms", "per_member"}} of each set of gains on `batch` (e.g. the
    held-out seeds); RuntimeError naming the gains if a member's solve failed."""
    return score_designs(gains, lambda g: batch_cost(g, batch, weights, dt), batch.labels)


# --- Outputs --------------------------------------------------------------------------


def gains_si(gains: WinchGains) -> dict[str, float]:
    """Every gain as a float, SI units (`vesselsim.control.design.WINCH_GAINS_FIELDS`)."""
    return dict(_gains_pairs(gains))


def history_rows(result: AHCTuning) -> list[dict]:
    """One row per descent step, in step order: step, accepted (1/0), cost, the terms'
    means and the tuned gains (SI, the column names carry the units), wall time [s]."""
    rows = []
    records = [(r, 1) for r in result.history] + [(r, 0) for r in result.rejected]
    for record, accepted in sorted(records, key=lambda x: x[0]["step"]):
        row = {"step": record["step"], "accepted": accepted, "cost": record["cost"]}
        row.update(record["terms"])
        if result.thetas:
            theta = result.thetas[record["step"]]
            for name in tuned_names(theta):
                row[f"{name}_{UNITS[name]}"] = float(np.exp(theta[f"log_{name}"]))
        row["wall_s"] = record["wall_s"]
        rows.append(row)
    return rows


def history_csv(rows: list[dict]) -> str:
    """The rows of `history_rows` as CSV text (a header line, then one line a step)."""
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=list(rows[0]), lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: (f"{v:.10g}" if isinstance(v, float) else v) for k, v in row.items()})
    return buffer.getvalue()


def plot_history(rows: list[dict], weights: AHCWeights, path) -> pathlib.Path:
    """history.png: the batch cost and its two weighted terms against the step (log
    scale); rejected (diverged) steps marked."""
    from vesselsim.studies.figures import pyplot

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.0), layout="constrained")
    good = [r for r in rows if r["accepted"]]
    steps = [r["step"] for r in good]
    ax.semilogy(steps, [r["cost"] for r in good], "o-", label="cost J")
    ax.semilogy(steps, [weights.heave * r["heave"] for r in good], "s--", label="heave term")
    ax.semilogy(steps, [weights.power * r["power"] for r in good], "^:", label="power term")
    bad = [r for r in rows if not r["accepted"]]
    for r in bad:
        ax.axvline(r["step"], color="0.7", lw=0.8)
    ax.xaxis.get_major_locator().set_params(integer=True)
    ax.set_xlabel("descent step")
    ax.set_ylabel("batch mean [-]")
    title = "AHC tuning: residual heave / tip heave + drum power"
    ax.set_title(title + (" (grey: diverged)" if bad else ""), fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    path = pathlib.Path(path)
    with written_atomically(path) as tmp:  # never a partial figure
        fig.savefig(tmp, dpi=120, format="png")
    plt.close(fig)
    return path


# --- Command line ---------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    """The parser of `vesselsim tune-ahc` (`tuning.commands`), as `python -m
    tuning.tune_ahc`."""
    return commands.TUNE_AHC_COMMAND.parser("python -m tuning.tune_ahc")


def main(argv=None) -> int:
    """`python -m tuning.tune_ahc`: `run` of the parsed command line."""
    return commands.run_as(run, build_parser().parse_args(argv))


def run(args) -> int:
    """`vesselsim tune-ahc`: every option is checked before a model is built (ValueError
    naming the option), a failed solve is a `SimulationError`."""
    workers, scheduler = options.cluster(args)
    seeds, heldout, horizon, iterations, learning_rate = commands.tuning(args)
    payload_mass, wire_length = options.load(args)
    hs, tp, headings = options.seas(args)
    for h in hs:
        if h < HS_MIN:  # the cost divides by the tip's heave
            raise ValueError(
                f"--hs must be in [{HS_MIN:g}, {options.RANGES['--hs'].high:g}] m here (the "
                f"cost divides by the tip's heave), got {h:g}"
            )
    members = len(seeds) * len(hs) * len(tp) * len(headings)
    if members > MEMBERS_MAX:
        raise ValueError(
            f"--seeds x --hs x --tp x --heading is {members} sea states; at most "
            f"{MEMBERS_MAX} are allowed"
        )
    options.check_sea_validity([(h, t) for h in hs for t in tp], args.force, commands.prog())
    if horizon < MIN_WINDOW:
        raise ValueError(
            f"--horizon must be at least {MIN_WINDOW:g} s (the shortest hold window), "
            f"got {horizon:g}"
        )
    settle = number("--settle", args.settle, low=0.0, high=horizon - MIN_WINDOW, unit="s")
    dt = number("--dt", args.dt, low=0.0, low_open=True, high=DT_MAX, unit="s")
    commands.step_count(horizon, dt, MAX_FIXED_STEPS)
    power_weight = number("--power-weight", args.power_weight, low=0.0, high=POWER_WEIGHT_MAX)
    weights = AHCWeights(power=power_weight)
    out = output_folder("--out", args.out)
    for name in ("winch_gains.json", "history.csv", "history.png"):
        if (out / name).is_dir():
            raise ValueError(f"--out {str(out)!r} holds a folder {name!r} where a file goes")
    initial = None
    if args.initial:
        try:
            initial = load_winch_gains(input_file("--initial", args.initial))
            to_params(initial, args.washout)
        except ValueError as err:
            message = str(err)
            raise ValueError(
                message if message.startswith("--initial") else f"--initial: {err}"
            ) from None
    print(
        f"{commands.prog()}: {members} sea state{'s' if members != 1 else ''} (seeds {seeds}, "
        f"Hs {hs} m, Tp {tp} s, from {headings}°), {horizon:g} s (window from {settle:g} s), "
        f"fixed step {dt:g} s; payload {payload_mass / 1e3:g} t on {wire_length:g} m"
    )
    scenario = reference_scenario(
        payload_mass=payload_mass, wire_length=wire_length, manoeuvre=False
    )
    tick = time.perf_counter()
    with optional_cluster(workers, scheduler, commands.prog()) as client:
        result = tune(
            scenario, seeds, hs, tp, headings, horizon, iterations, learning_rate, weights,
            initial, args.washout, dt=dt, settle=settle, client=client,
        )  # fmt: skip
    wall = time.perf_counter() - tick
    if not result.history:
        raise SimulationError(
            "no step had a finite cost and a closed loop that solved; "
            "try a smaller --dt or other --initial gains"
        )
    batch = make_ahc_batch(scenario, heldout, hs, tp, headings, horizon, settle, result.initial)
    try:
        scores = evaluate({"initial": result.initial, "tuned": result.design}, batch, weights, dt)
    except RuntimeError as err:
        raise SimulationError(f"on the held-out seeds: {err}") from None
    names = list(TUNED) + ([WASHOUT] if args.washout else [])
    print(f"held-out seeds {heldout}:")
    print(f"  {'gains':8s} {'cost':>10s} {'heave':>10s} {'power':>8s}  {'  '.join(names)}")
    for name, gains in (("initial", result.initial), ("tuned", result.design)):
        sc, si = scores[name], gains_si(gains)
        values = "  ".join(f"{si[n]:.4g}" for n in names)
        print(
            f"  {name:8s} {sc['cost']:10.4g} {sc['terms']['heave']:10.4g} "
            f"{sc['terms']['power']:8.4g}  {values}"
        )
    change = scores["tuned"]["cost"] / scores["initial"]["cost"] - 1.0
    print(f"  tuned cost {change:+.1%} against the initial gains; tuning took {wall:.0f} s")
    rows = history_rows(result)
    info = {
        "tuned": names,
        "tuning_seeds": seeds,
        "hs_m": hs,
        "tp_s": tp,
        "waves_from_deg": headings,
        "horizon_s": horizon,
        "settle_s": settle,
        "dt_s": dt,
        "payload_mass_kg": payload_mass,
        "wire_length_m": wire_length,
        "weights": dataclasses.asdict(weights),
        "initial": gains_si(result.initial),
        "heldout_seeds": heldout,
        "heldout": scores,
        "history": result.history,
        "rejected_steps": result.rejected,
        "tuning_wall_s": wall,
    }
    print(f"  wrote {save_winch_gains(result.design, out / 'winch_gains.json', info)}")
    print(f"  wrote {write_file_atomically(out / 'history.csv', history_csv(rows))}")
    print(f"  wrote {plot_history(rows, weights, out / 'history.png')}")
    return 0


if __name__ == "__main__":
    sys.exit(run_command("python -m tuning.tune_ahc", main, interrupt=True))
