"""vmap batches of sea states and load cases for tuning and Monte Carlo.

A batch member is one (load case, sea state) pair. Every member has the same structure
(no wire, the crane held by `JointHold`), so the whole batch is one `vmap` of one Tsit5
solve. The loaded case is the payload's **quasi-static load**: its submerged weight
(payload + wire − buoyancy) as a point mass fixed at the crane tip. That gives the heel,
trim and the load's inertia at the tip, but not the pendulum swing: a DP tuned for a
3000 s manoeuvre cares about the first, and the explicit solve stays ~10× cheaper than
the stiff wire's IMEX one. Tuned gains are checked on the full wire model afterwards.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from vesselsim.control.observer import measurement_noise
from vesselsim.hydro import Environment
from vesselsim.reference import (
    PAYLOAD_MASS,
    SEA_HS,
    SEA_TP,
    case_study_initial,
    case_study_schedule,
    default_dp_controller,
    reference_environment,
    reference_model,
    reference_payload,
    reference_wire,
)
from vesselsim.simulate import canonical
from vesselsim.system import (
    ClosedLoopState,
    DPController,
    JointHold,
    VesselModel,
    default_joint_hold,
    initial_closed_loop_state,
)
from vesselsim.user_input import integer, number
from vesselsim.user_input import seed as seed_value
from vesselsim.wire import PayloadParams, WireParams, static_tip_load

CASES = ("unloaded", "loaded")
MODES = {"unloaded": ("unloaded",), "robust": ("unloaded", "loaded")}
# Position-reference noise of a DGNSS and a gyro compass: 0.5 m and 0.1° (1 sigma).
NOISE_SIGMA = (0.5, 0.5, np.deg2rad(0.1))


def quasi_static_load_model(wire: WireParams | None = None) -> VesselModel:
    """The reference model with the load of `wire` (default: the reference wire and 100 t
    payload) as a point mass at the crane tip: the documented quasi-static reduction of
    the wire-and-payload model.

    The mass is `static_tip_load`: the static top tension over g, (payload + wire) mass
    minus buoyancy, at the reference pose. `vesselsim.with_static_tip_load` maps such a
    mass back onto the payload's `PayloadParams`, so an identified load runs in the case
    study with the full wire.
    """
    loaded = reference_model(wire=reference_wire() if wire is None else wire)
    hydro = loaded.hydro
    load = static_tip_load(
        loaded.wire, loaded.tip_position(reference_pose(loaded)), hydro.rho, hydro.g
    )
    return with_tip_mass(reference_model(wire=False), load)


def reference_pose(model: VesselModel) -> jnp.ndarray:
    """The vessel at the origin, level, the crane at `model.crane_pose`: where the
    quasi-static load is taken."""
    return jnp.zeros(model.n).at[6:].set(model.crane_pose)


def with_tip_mass(model: VesselModel, mass) -> VesselModel:
    """`model` with a point mass [kg] fixed at the crane tip (`model.tip` in the last
    link), merged into the last link by the parallel-axis rule. Traceable in `mass`."""
    mb = model.multibody
    link = mb.links[-1]
    body = link.body
    mass = jnp.asarray(mass, dtype=float)
    tip = jnp.asarray(model.tip)
    total = body.mass + mass
    cg = (body.mass * body.cg + mass * tip) / total

    def shift(m, r):  # inertia about the new CG of mass m at offset r from it
        return m * (jnp.dot(r, r) * jnp.eye(3) - jnp.outer(r, r))

    inertia = body.inertia + shift(body.mass, body.cg - cg) + shift(mass, tip - cg)
    return eqx.tree_at(
        lambda m: (
            m.multibody.links[-1].body.mass,
            m.multibody.links[-1].body.cg,
            m.multibody.links[-1].body.inertia,
        ),
        model,
        (total, cg, inertia),
    )


class Batch(eqx.Module):
    """A stacked batch of B members: every array leaf has a leading axis B.

    models: `VesselModel`; envs: `Environment`; states: `ClosedLoopState` (at rest in
    hydrostatic equilibrium); holds: `JointHold`; noises: measurement noise
    interpolations; ts: (T,) save times [s] shared by all; labels: B strings; span:
    (ts[0], ts[-1]) [s] as numbers, so that a fixed-step cost knows its step count when
    the batch is traced.
    """

    models: VesselModel
    envs: Environment
    states: ClosedLoopState
    holds: JointHold
    noises: object
    ts: jnp.ndarray
    base: DPController
    labels: tuple[str, ...] = eqx.field(static=True)
    span: tuple[float, float] = eqx.field(static=True)

    @property
    def size(self) -> int:
        return len(self.labels)


def _stack(items):
    return jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *items)


def make_batch(
    cases=("unloaded",),
    seeds=(0,),
    horizon: float = 300.0,
    dt: float = 1.0,
    hs=SEA_HS,
    tp=SEA_TP,
    waves_from_deg=(0.0,),
    noise: bool = False,
    base: DPController | None = None,
    wire: WireParams | None = None,
) -> Batch:
    """Members (case, seed, Hs, Tp, heading) for every combination; the §13 manoeuvre.

    cases: subset of ("unloaded", "loaded"); seeds: sea-state seeds (wave phases and
    measurement noise); horizon [s] from the start of the case study (the northward move
    starts at 100 s); dt: save step [s] of the cost; hs [m], tp [s]: scalars or sequences;
    waves_from_deg: waves from [deg, compass]. noise: add position and heading sensor
    noise (NOISE_SIGMA). It is off by default: with it on, the fixed-step cost was measured
    to jump by up to 1e-3 of its value for a 5e-5 change in a gain (a line scan), so
    neither finite differences nor the descent see a smooth function; without it the
    cost is smooth and jax.grad matches central differences to 1e-6. The sea state is
    still the disturbance, and the observer still filters the wave motion out of the
    position it is given. base: the controller whose thrusters,
    reference model and schedule are used (default: `default_dp_controller` with the §13
    schedule, smooth saturations for gradients). wire: the wire and payload whose
    quasi-static load the "loaded" members carry (default: the reference wire, 100 t).
    """
    cases = tuple(cases)
    bad = [c for c in cases if c not in CASES]
    if not cases or bad:
        raise ValueError(f"cases must be a non-empty subset of {list(CASES)}, got {list(cases)}")
    if not horizon > 0 or not dt > 0 or dt > horizon:
        raise ValueError(f"horizon and dt must be > 0 s with dt <= horizon, got {horizon}, {dt}")
    seeds = [int(s) for s in np.atleast_1d(seeds)]
    hs_list = [float(h) for h in np.atleast_1d(hs)]
    tp_list = [float(t) for t in np.atleast_1d(tp)]
    headings = [float(h) for h in np.atleast_1d(waves_from_deg)]
    for name, values, low in (("hs", hs_list, 0.0), ("tp", tp_list, 1.0)):
        if any(not (v >= low and np.isfinite(v)) for v in values):
            raise ValueError(f"{name} must be finite and >= {low:g}, got {values}")
    if base is None:
        base = default_dp_controller(
            schedule=case_study_schedule(), start=case_study_initial(), smooth=True
        )
    ts = jnp.arange(0.0, horizon + dt / 2, dt)
    noise_ts = jnp.arange(0.0, horizon + 2.0, 1.0)
    models = {"unloaded": reference_model(wire=False), "loaded": quasi_static_load_model(wire)}
    start = {c: initial_closed_loop_state(models[c], base) for c in set(cases)}
    holds = {c: default_joint_hold(models[c], start[c].q[6:]) for c in set(cases)}
    members, labels = [], []
    for case in cases:
        for seed in seeds:
            for h in hs_list:
                for t in tp_list:
                    for heading in headings:
                        env = reference_environment(seed, h, t, heading)
                        key = jax.random.fold_in(jax.random.key(seed), 7)
                        sigma = jnp.asarray(NOISE_SIGMA) * (1.0 if noise else 0.0)
                        members.append(
                            (
                                models[case],
                                env,
                                start[case],
                                holds[case],
                                measurement_noise(key, noise_ts, sigma),
                            )
                        )
                        labels.append(f"{case} seed {seed} Hs {h:g} m Tp {t:g} s from {heading:g}°")
    stacked = [_stack([m[i] for m in members]) for i in range(5)]
    models_b, envs_b, states_b, holds_b, noises_b = canonical(tuple(stacked))
    span = (float(ts[0]), float(ts[-1]))
    return Batch(models_b, envs_b, states_b, holds_b, noises_b, ts, base, tuple(labels), span)


#: Upper bounds of the tuners' and the Monte Carlo's options: generous for real use, they
#: refuse runs that could never finish (a day of simulated time, a 1000 t load, ...).
HORIZON_MAX = 86_400.0  # s
PAYLOAD_MASS_MAX = 1e6  # kg
ITERATIONS_MAX = 10_000
LEARNING_RATE_MAX = 1.0  # in θ: the relative change of a gain per step
SEEDS_MAX = 1_000  # values per seed option


def seeds_argument(name: str, values) -> list[int]:
    """The seeds of option `name`: each in [0, 2³² − 1], distinct, at most SEEDS_MAX."""
    values = list(values)
    if len(values) > SEEDS_MAX:
        raise ValueError(f"{name} takes at most {SEEDS_MAX} seeds, got {len(values)}")
    seeds = [seed_value(name, v) for v in values]
    repeated = sorted({s for s in seeds if seeds.count(s) > 1})
    if repeated:
        raise ValueError(f"{name} must not repeat a seed, got {repeated} more than once")
    return seeds


def horizon_argument(name: str, value, low: float = 1.0) -> float:
    """A simulated time [s] in [low, HORIZON_MAX]."""
    return number(name, value, low=low, high=HORIZON_MAX, unit="s")


def step_count_argument(horizon: float, dt: float, most: int, dt_name: str = "--dt") -> None:
    """ValueError naming --horizon and `dt_name` if the fixed steps over the horizon are
    more than `most` (the solve's step bound) or the step is longer than the horizon."""
    if dt > horizon:
        raise ValueError(f"{dt_name} ({dt:g} s) must not exceed --horizon ({horizon:g} s)")
    steps = horizon / dt
    if steps > most:
        raise ValueError(
            f"--horizon {horizon:g} s at {dt_name} {dt:g} s is {steps:.0f} fixed steps; at most "
            f"{most} are allowed (a shorter --horizon or a longer {dt_name})"
        )


def add_tuning_arguments(parser, horizon: float) -> None:
    """The options every tuner shares: tuning and held-out seeds, the cost horizon [s] and
    the payload of the loaded case."""
    parser.add_argument(
        "--seeds", type=int, nargs="+", default=[0, 1], help="tuning seeds, in [0, 2^32 - 1]"
    )
    parser.add_argument(
        "--heldout-seeds",
        type=int,
        nargs="+",
        default=[100, 101],
        help="seeds never seen in tuning, for the comparison with the defaults",
    )
    parser.add_argument(
        "--horizon",
        type=float,
        default=horizon,
        help=f"cost horizon [s], in [1, {HORIZON_MAX:g}] (default {horizon:g})",
    )
    add_payload_argument(parser)


def tuning_arguments(args, tuning: bool = True) -> tuple[list[int], list[int], float]:
    """(seeds, held-out seeds, horizon) of `add_tuning_arguments`, checked: ValueError
    naming the option. tuning: the run tunes on --seeds, so the held-out seeds must differ
    from them (False: it only evaluates on the held-out seeds)."""
    seeds = seeds_argument("--seeds", args.seeds)
    heldout = seeds_argument("--heldout-seeds", args.heldout_seeds)
    shared = sorted(set(seeds) & set(heldout))
    if shared and tuning:
        raise ValueError(f"--heldout-seeds must not repeat a tuning seed, got {shared} in both")
    return seeds, heldout, horizon_argument("--horizon", args.horizon)


def iterations_arguments(args) -> tuple[int, float]:
    """(--iterations, --learning-rate), checked."""
    iterations = integer("--iterations", args.iterations, low=1, high=ITERATIONS_MAX)
    rate = number(
        "--learning-rate", args.learning_rate, low=0.0, low_open=True, high=LEARNING_RATE_MAX
    )
    return iterations, rate


def add_payload_argument(parser) -> None:
    """--payload-mass KG: the steel payload of the loaded case (`payload_argument`)."""
    parser.add_argument(
        "--payload-mass",
        type=float,
        default=PAYLOAD_MASS,
        metavar="KG",
        help="dry mass of the steel payload of the loaded case [kg], in "
        f"[0, {PAYLOAD_MASS_MAX:g}] (default 100000)",
    )


def payload_argument(args) -> PayloadParams:
    """The `PayloadParams` of --payload-mass; ValueError naming the option if out of range."""
    mass = number("--payload-mass", args.payload_mass, low=0.0, high=PAYLOAD_MASS_MAX, unit="kg")
    return reference_payload(mass)
