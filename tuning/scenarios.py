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

import dataclasses
import functools
import hashlib
import pickle

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from vesselsim.control.observer import measurement_noise
from vesselsim.hydro import Environment
from vesselsim.scenario import Scenario
from vesselsim.simulate import canonical
from vesselsim.system import (
    ClosedLoopState,
    DPController,
    JointHold,
    VesselModel,
    default_joint_hold,
    initial_closed_loop_state,
)
from vesselsim.wire import static_tip_load

CASES = ("unloaded", "loaded")
MODES = {"unloaded": ("unloaded",), "robust": ("unloaded", "loaded")}
# Position-reference noise of a DGNSS and a gyro compass: 0.5 m and 0.1° (1 sigma).
NOISE_SIGMA = (0.5, 0.5, np.deg2rad(0.1))


def digest(value) -> str:
    """A hex digest of everything `value` holds (a `Scenario`, or a spec that carries one):
    the SHA-256 of its pickle, equal for equal values in any process, so that a process
    keys what it builds from a scenario by it (a `Scenario` holds arrays and is not
    hashable itself)."""
    return hashlib.sha256(pickle.dumps(value, protocol=4)).hexdigest()


def cached_by_digest(maxsize: int = 64):
    """A decorator: `build(value)` computed once per process for each `digest(value)`, the
    `maxsize` latest kept (`functools.lru_cache` for values that are not hashable)."""

    def decorate(build):
        cache: dict[str, object] = {}

        @functools.wraps(build)
        def cached(value):
            key = digest(value)
            if key in cache:
                cache[key] = cache.pop(key)  # the latest use last
            else:
                cache[key] = build(value)
                while len(cache) > maxsize:
                    cache.pop(next(iter(cache)))
            return cache[key]

        cached.cache = cache
        return cached

    return decorate


def unloaded_model(scenario: Scenario) -> VesselModel:
    """The scenario's model without its wire (and payload): the vessel and its crane."""
    return dataclasses.replace(scenario.model, wire=None)


def loaded_model(scenario: Scenario) -> VesselModel:
    """The scenario's model with its wire loaded (`Scenario.case(True)`); ValueError if
    the model has no wire."""
    if scenario.model.wire is None:
        raise ValueError("the scenario's model has no wire (model.wire is None): no load")
    return scenario.case(True)


def for_gradients(scenario: Scenario) -> Scenario:
    """`scenario` with every saturation in its smooth form (`Scenario.smooth`) and, if it
    has a wire, the wire's smooth slack law (`WireParams.smooth`): a cost whose gradient
    reaches through a wire that may go slack."""
    model = scenario.model
    if model.wire is not None and not model.wire.smooth:
        model = dataclasses.replace(model, wire=dataclasses.replace(model.wire, smooth=True))
    return scenario.replace(model=model, smooth=True)


def quasi_static_load_model(scenario: Scenario) -> VesselModel:
    """The scenario's model with the load of its wire and payload as a point mass at the
    crane tip: the documented quasi-static reduction of the wire-and-payload model.

    The mass is `static_tip_load`: the static top tension over g, (payload + wire) mass
    minus buoyancy, at the model's crane pose. `vesselsim.with_static_tip_load` maps such
    a mass back onto the payload's `PayloadParams`, so an identified load runs in the case
    study with the full wire.
    """
    loaded = loaded_model(scenario)
    hydro = loaded.hydro
    load = static_tip_load(
        loaded.wire, loaded.tip_position(reference_pose(loaded)), hydro.rho, hydro.g
    )
    return with_tip_mass(unloaded_model(scenario), load)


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
    scenario: Scenario,
    cases=("unloaded",),
    seeds=(0,),
    horizon: float = 300.0,
    dt: float = 1.0,
    hs=None,
    tp=None,
    waves_from_deg=None,
    noise: bool = False,
    base: DPController | None = None,
) -> Batch:
    """Members (case, seed, Hs, Tp, heading) of `scenario` for every combination.

    cases: subset of ("unloaded", "loaded"): the scenario's model without its wire, or
    with its wire and payload as the quasi-static load (`quasi_static_load_model`);
    seeds: sea-state seeds (wave phases and measurement noise); horizon [s] from the
    start of the scenario's DP schedule (the §13 manoeuvre's northward move starts at
    100 s); dt: save step [s] of the cost; hs [m], tp [s]: scalars or sequences;
    waves_from_deg: waves from [deg, compass] (each None: the scenario's sea's). Each
    member's sea is `scenario.with_sea(...)`, its environment `.environment()` (the
    scenario's current and wind). noise: add position and heading sensor noise
    (NOISE_SIGMA). It is off by default: with it on, the fixed-step cost was measured to
    jump by up to 1e-3 of its value for a 5e-5 change in a gain (a line scan), so neither
    finite differences nor the descent see a smooth function; without it the cost is
    smooth and jax.grad matches central differences to 1e-6. The sea state is still the
    disturbance, and the observer still filters the wave motion out of the position it is
    given. base: the controller whose thrusters, reference model and schedule are used
    (default: the scenario's DP, `Scenario.dp_controller`, with smooth saturations for
    gradients, designed for the scenario's own sea).
    """
    cases = tuple(cases)
    bad = [c for c in cases if c not in CASES]
    if not cases or bad:
        raise ValueError(f"cases must be a non-empty subset of {list(CASES)}, got {list(cases)}")
    if not horizon > 0 or not dt > 0 or dt > horizon:
        raise ValueError(f"horizon and dt must be > 0 s with dt <= horizon, got {horizon}, {dt}")
    sea = scenario.sea
    seeds = [int(s) for s in np.atleast_1d(seeds)]
    hs_list = [float(h) for h in np.atleast_1d(sea.hs if hs is None else hs)]
    tp_list = [float(t) for t in np.atleast_1d(sea.tp if tp is None else tp)]
    headings = [
        float(h)
        for h in np.atleast_1d(sea.waves_from_deg if waves_from_deg is None else waves_from_deg)
    ]
    for name, values, low in (("hs", hs_list, 0.0), ("tp", tp_list, 1.0)):
        if any(not (v >= low and np.isfinite(v)) for v in values):
            raise ValueError(f"{name} must be finite and >= {low:g}, got {values}")
    if base is None:
        base = scenario.replace(smooth=True).dp_controller()
    ts = jnp.arange(0.0, horizon + dt / 2, dt)
    noise_ts = jnp.arange(0.0, horizon + 2.0, 1.0)
    models = {}
    for case in set(cases):
        loaded = case == "loaded"
        models[case] = quasi_static_load_model(scenario) if loaded else unloaded_model(scenario)
    start = {c: initial_closed_loop_state(models[c], base) for c in set(cases)}
    holds = {c: default_joint_hold(models[c], start[c].q[6:]) for c in set(cases)}
    members, labels = [], []
    for case in cases:
        for seed in seeds:
            for h in hs_list:
                for t in tp_list:
                    for heading in headings:
                        sea_of = dict(seed=seed, hs=h, tp=t, waves_from_deg=heading)
                        env = scenario.with_sea(**sea_of).environment()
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
