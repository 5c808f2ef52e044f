"""One Monte Carlo task: a chunk of sea-state members of the loaded lift, solved in one
compiled program on whatever process runs it (a Dask worker, or this one).

A member is one sea state (seed, Hs, Tp, wave direction relative to the bow) and wind
(mean speed at 10 m, direction relative to the bow) of the study's scenario
(`StudyConfig.scenario`, a `vesselsim.scenario.Scenario`: the vessel, its wire and payload, the
current, the solver's settings and, for a lowering, the plan): each member's sea is
`scenario.with_sea(...)` and its environment `.environment()`, while the DP is designed
once, for the scenario's own sea (`Scenario.dp_controller`, holding its start).
`solve_members(config, members)` builds the case once per process and `StudyConfig`
(`prepared`, cached by the scenario's digest), solves the chunk as one `vmap` of one IMEX
solve (a chunk of one on CPU: an adaptive solve in a vmap takes the smallest step of any member),
and returns one record per member: its window statistics (`STATS`), step count, whether
it solved and why not, and the seconds it took and spent compiling. Every member of every
chunk of a study has the same shapes, so a process compiles the solve once and reuses it
for every chunk it runs.

A member that fails is a record too, never an exception: `ok` False and `reason` saying
what the solver reported (its diffrax message), that the state became non-finite, or the
error raised while building or solving it.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from vesselsim.constants import GRAVITY
from vesselsim.control.crane import default_crane_controller
from vesselsim.control.wind_feedforward import measured_wind
from vesselsim.programs import stored_program
from vesselsim.scenario import Scenario, WindSpec
from vesselsim.simulate import canonical, default_solver, solve_closed_loop
from vesselsim.studies.common import station_keeping_dp, wetted_surface
from vesselsim.system import initial_closed_loop_state
from vesselsim.wire import tip_loads

from .commands import running_as, warn
from .scenarios import cached_by_digest, digest, loaded_model

STATS = {
    "max_roll_deg": "max |roll| [deg]",
    "max_tension_kn": "max top tension [kN]",
    "p95_tension_kn": "95th percentile top tension [kN]",
    "max_footprint_m": "max horizontal distance to the set-point [m]",
    "p95_footprint_m": "95th percentile horizontal distance to the set-point [m]",
    "energy_kwh": "thruster energy over the window [kWh]",
    "min_tension_kn": "min top tension [kN]",
    "dynamic_amplification": "max top tension / static top tension [-]",
    "slack_events": "crossings below the slack-sling line, 10 % of the weight in air [-]",
}
#: What a member of a study is: the loaded lift (the case study's, fixed wire) or a
#: lowering (`vesselsim.studies.lowering`: from the air through the splash zone to depth,
#: then held there by the winch, with or without heave compensation).
SCENARIOS = ("lift", "lowering")
SLACK_FRACTION = 0.1  # DNV-RP-H103's slack-sling line, of the weight in air
START_HEIGHT = 5.0  # m: a lowering's payload starts this far above the calm surface (default)
GRID_COLUMNS = ("seed", "hs", "tp", "relative_deg", "wind_speed", "wind_relative_deg")
#: A member's time series at the save times (`StudyConfig.series`), with their meaning.
SERIES = {
    "north_m": "north position [m]",
    "east_m": "east position [m]",
    "down_m": "heave, down [m]",
    "roll_deg": "roll [deg]",
    "pitch_deg": "pitch [deg]",
    "heading_deg": "heading [deg]",
    "top_tension_kn": "top wire tension [kN]",
}
# A member's step budget: the loaded lift takes about 4 adaptive steps per simulated
# second; a sea that drives the solve to tiny steps (a diverging member) is stopped at
# this many, a few seconds of stepping, and flagged.
STEPS_PER_SIMULATED_S = 50
STEPS_MIN = 5_000
#: What a member's solve reports: its statistics are NaN unless ok.
OUTCOME_COLUMNS = ("steps", "ok", "reason")


@dataclass(frozen=True)
class StudyConfig:
    """What every member of a study shares, all that its result depends on besides its
    sea state and wind: the scenario (`vesselsim.scenario.Scenario`: the model with its wire and
    payload, thrusters, current, the DP's start, the solver's rtol, atol and save step
    `solver.dt`, and with `lowering` a lowering instead of the lift; its sea's gamma and
    component count are every member's, its wind's gusts and feed-forward every windy
    member's), horizon and settle (statistics after it) [s], and chunk, the members per
    compiled solve (a vmapped chunk steps in lockstep, so its members' results depend on
    it); series: each record also holds the member's time series (SERIES); wind: the
    members carry a wind (else their wind_speed is 0 and ignored)."""

    scenario: Scenario
    horizon: float = 300.0
    settle: float = 100.0
    chunk: int = 1
    series: bool = False
    wind: bool = False

    def __post_init__(self):
        if not isinstance(self.scenario, Scenario):
            raise ValueError(f"scenario must be a Scenario, got {type(self.scenario).__name__}")
        if self.scenario.model.wire is None:
            raise ValueError("the scenario's model has no wire (model.wire is None): no lift")
        if not self.horizon > self.settle >= 0:
            raise ValueError(
                f"need horizon > settle >= 0 s, got horizon {self.horizon}, settle {self.settle}"
            )
        dt = self.scenario.solver.dt
        if not 0 < dt <= self.horizon:
            raise ValueError(f"the scenario's solver.dt must be in (0, horizon] s, got {dt}")
        if not (isinstance(self.chunk, int) and self.chunk >= 1):
            raise ValueError(f"chunk must be an integer >= 1, got {self.chunk!r}")

    @property
    def kind(self) -> str:
        """What a member is (one of SCENARIOS): "lowering" if the scenario has a lowering."""
        return "lift" if self.scenario.lowering is None else "lowering"

    @property
    def dt(self) -> float:
        """The save step [s] (the scenario's `solver.dt`)."""
        return float(self.scenario.solver.dt)

    def study_scenario(self) -> Scenario:
        """The scenario every member starts from: its wind the members' kind (the
        scenario's `WindSpec`, or the default one, if the members carry a wind; else none),
        so that the DP is designed with or without its wind feed-forward."""
        if not self.wind:
            return self.scenario.replace(wind=None)
        return self.scenario.replace(wind=self.scenario.wind or WindSpec(0.0))

    def as_dict(self) -> dict:
        """The study's settings as JSON values: horizon, settle, chunk, series, wind and
        the scenario's description (`describe_scenario`)."""
        return {
            "scenario": describe_scenario(self.scenario),
            **{f.name: getattr(self, f.name) for f in dataclasses.fields(self)[1:]},
        }


def describe_scenario(scenario: Scenario) -> dict:
    """What a study's record says of its scenario (JSON values): its digest (of all it
    holds, `tuning.scenarios.digest`), kind, layout, wetted surface, payload mass [kg],
    sea, wind, solver and lowering plan (its numbers)."""
    lowering = scenario.lowering
    plan = None
    if lowering is not None:
        names = ("depth", "speed", "hold", "start_height", "ahc")
        plan = {k: getattr(lowering, k) for k in names}
    wire = scenario.model.wire
    return {
        "digest": digest(scenario),
        "kind": "lift" if lowering is None else "lowering",
        "thrusters": list(scenario.layout.thrusters),
        "joints": list(scenario.layout.joints),
        "wetted": wetted_surface(scenario.model),
        "payload_mass_kg": None if wire is None else float(wire.payload.mass),
        "sea": dataclasses.asdict(scenario.sea),
        "wind": None if scenario.wind is None else dataclasses.asdict(scenario.wind),
        "solver": dataclasses.asdict(scenario.solver),
        "lowering": plan,
    }


def setup(scenario: Scenario):
    """The loaded lift of `scenario`: (model, DP controller, crane controller, initial
    state). The model is the scenario's with its wire loaded, the DP holds the scenario's
    start (`vesselsim.studies.common.station_keeping_dp`), the crane drives are tuned on
    the unloaded vessel's static pose (as the case study's)."""
    model = loaded_model(scenario)
    ctrl = station_keeping_dp(scenario)
    q0 = initial_closed_loop_state(scenario.case(False), ctrl).q
    crane = default_crane_controller(model.multibody, q0[6:])
    state0 = initial_closed_loop_state(model, ctrl, None, crane)
    return model, ctrl, crane, state0


def lowering_setup(scenario: Scenario):
    """The lowering of `scenario` (`scenario.lowering`, set up by
    `vesselsim.studies.lowering.lowering_case`: from `start_height` above the surface down
    to `depth` [m] at `speed` [m/s]): (model, DP, crane, initial state, winch loop, static
    top tension at depth [N], slack-sling line [N])."""
    from vesselsim.studies import lowering

    case = lowering.lowering_case(scenario)
    return (
        case.model,
        case.dp,
        case.crane,
        case.state,
        case.loop,
        case.target.tension,
        case.slack_limit_n,
    )


def _prepare(key):
    """`prepared` of (scenario, horizon) `key`."""
    scenario, horizon = key
    if scenario.lowering is not None:
        model, ctrl, crane, state0, winch, static, slack = lowering_setup(scenario)
    else:
        model, ctrl, crane, state0 = setup(scenario)
        winch = None
        wire = model.wire
        static = float(
            tip_loads(wire, state0.wire, model.tip_position(state0.q), jnp.zeros(3))[1][0]
        )
        slack = SLACK_FRACTION * float(
            GRAVITY * (wire.payload.mass + wire.density * wire.area * wire.length)
        )
    dt = scenario.solver.dt
    args = canonical((model, ctrl, state0, crane, winch))
    ts = jnp.arange(0.0, horizon + dt / 2, dt)
    lines = jnp.asarray([static, slack])
    return args, float(ctrl.start[2]), default_solver(model, scenario.solver.rtol), ts, lines


_prepared = cached_by_digest(maxsize=4)(_prepare)


def prepared(config: StudyConfig):
    """The case, DP heading [rad], solver, save times and (static top tension, slack-sling
    line) [N] of a study, built once per process for each scenario and horizon."""
    return _prepared((config.study_scenario(), float(config.horizon)))


def environments(config: StudyConfig, columns, heading_rad: float):
    """The stacked `Environment`s of members given as grid columns (B,) each: the study's
    scenario with each member's sea (`Scenario.with_sea`: seed, Hs, Tp, waves from the
    heading plus relative_deg) and, if the members carry a wind (`config.wind`), its wind
    (its speed, from the heading plus wind_relative_deg, gusts from its seed)."""
    heading = float(np.rad2deg(heading_rad))
    base = config.study_scenario()
    envs = []
    for s, h, t, r, ws, wr in zip(*(columns[c] for c in GRID_COLUMNS), strict=True):
        member = base.with_sea(seed=int(s), hs=h, tp=t, waves_from_deg=heading + r)
        if config.wind:
            wind = dataclasses.replace(base.wind, speed=ws, from_deg=heading + wr)
            member = member.replace(wind=wind)
        envs.append(member.environment())
    return jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *envs)


def _chunk_stats(
    model, envs, ctrl, state0, crane, ts, settle, solver, rtol, atol, max_steps, winch, lines
):
    """Window statistics (STATS), steps, diffrax result code and finiteness of each member
    of the chunk `envs`, all (B,), and its time series at `ts` (SERIES, each (B, T)); each
    solve stops at `max_steps` (a Python int). winch: the lowering's `WinchLoop`, or None;
    lines: (2,) the static top tension and the slack-sling line [N]."""

    def one(env):
        start = state0
        if ctrl.wind is not None:
            # The anemometer's filter starts on its reading (`initial_closed_loop_state`).
            start = eqx.tree_at(
                lambda s: s.wind_filter, state0, measured_wind(ctrl.wind, env.wind, ts[0])
            )
        run = solve_closed_loop(
            model,
            env,
            ctrl,
            start,
            ts,
            crane,
            solver=solver,
            rtol=rtol,
            atol=atol,
            max_steps=max_steps,
            winch=winch,
        )
        keep = ts >= settle
        roll = jnp.rad2deg(jnp.abs(run.state.q[:, 3]))
        tension = run.signals.tension[:, 0] / 1e3
        offset = run.state.q[:, 0:2] - ctrl.start[None, 0:2]
        footprint = jnp.sqrt(jnp.sum(offset**2, axis=1))
        # Percentiles over the window: move the samples before `settle` to -inf.
        low = jnp.where(keep, 0.0, -jnp.inf)
        i0 = jnp.argmax(keep)  # the first sample of the window
        stats = {
            "max_roll_deg": jnp.max(jnp.where(keep, roll, 0.0)),
            "max_tension_kn": jnp.max(jnp.where(keep, tension, 0.0)),
            "p95_tension_kn": window_percentile(tension + low, keep, 95.0),
            "max_footprint_m": jnp.max(jnp.where(keep, footprint, 0.0)),
            "p95_footprint_m": window_percentile(footprint + low, keep, 95.0),
            "energy_kwh": (run.state.energy[-1] - run.state.energy[i0]) / 3.6e6,
            "min_tension_kn": jnp.min(jnp.where(keep, tension, jnp.inf)),
            "dynamic_amplification": jnp.max(jnp.where(keep, tension, 0.0)) * 1e3 / lines[0],
            # A fall through the line between two saves, inside the window.
            "slack_events": jnp.sum(
                keep[1:] & (tension[:-1] * 1e3 >= lines[1]) & (tension[1:] * 1e3 < lines[1])
            ).astype(float),
        }
        finite = jnp.all(jnp.isfinite(run.state.q))
        q = run.state.q
        series = {
            "north_m": q[:, 0],
            "east_m": q[:, 1],
            "down_m": q[:, 2],
            "roll_deg": jnp.rad2deg(q[:, 3]),
            "pitch_deg": jnp.rad2deg(q[:, 4]),
            "heading_deg": jnp.rad2deg(q[:, 5]),
            "top_tension_kn": tension,
        }
        # diffrax's result code: the member's own reason when it fails (`failure_reason`).
        return stats, run.num_steps, run.result._value, finite, series

    return jax.vmap(one)(envs)


_stored_chunk_stats = stored_program(_chunk_stats, "monte-carlo-chunk")
_jitted_chunk_stats = eqx.filter_jit(_chunk_stats)
# The program store's failure, once seen: the process then compiles in memory only.
_store_failed: list[OSError] = []


def chunk_stats(*args):
    """`_chunk_stats` compiled once per process, and kept across processes where a
    compilation cache is set (`vesselsim.programs`: a worker then skips tracing it as
    well). A store that cannot be written (a folder without write permission, a full disk)
    is a warning, once per process, and the members go on compiled in memory: a cache is
    never a member's failure."""
    if not _store_failed:
        try:
            return _stored_chunk_stats(*args)
        except OSError as err:
            _store_failed.append(err)
            where = f" {err.filename!r}" if err.filename else ""
            warn(
                f"the compiled-program cache{where} cannot be written ({err.strerror or err}); "
                "going on without it"
            )
    return _jitted_chunk_stats(*args)


def window_percentile(x, keep, p):
    """p-th percentile of x over the samples where keep (the others are -inf)."""
    n = jnp.sum(keep)
    ordered = jnp.sort(x)
    # The window's samples sit at the end of the sorted array.
    start = x.shape[0] - n
    pos = start + (p / 100.0) * (n - 1)
    lo = jnp.floor(pos).astype(int)
    hi = jnp.minimum(lo + 1, x.shape[0] - 1)
    frac = pos - lo
    return ordered[lo] * (1.0 - frac) + ordered[hi] * frac


def failure_reason(result_code: int, finite: bool) -> str:
    """Why a member did not solve ("" if it did)."""
    if int(result_code) != 0:
        return f"solver: {diffrax.RESULTS._index_to_message[int(result_code)]}"
    if not finite:
        return "the state became non-finite (NaN or inf)"
    return ""


_COMPILE_EVENTS = (
    "/jax/core/compile/jaxpr_trace_duration",
    "/jax/core/compile/jaxpr_to_mlir_module_duration",
    "/jax/core/compile/backend_compile_duration",
)
_compile_seconds = [0.0]


def _count_compile(event, duration, **_):
    if event in _COMPILE_EVENTS:
        _compile_seconds[0] += duration


jax.monitoring.register_event_duration_secs_listener(_count_compile)


def compile_seconds() -> float:
    """JAX's tracing, lowering and compile time in this process so far [s]."""
    return _compile_seconds[0]


def solve_members(config: StudyConfig, members: list[dict], prog: str | None = None) -> list[dict]:
    """Records of `members` (dicts with "index" and the GRID_COLUMNS), solved as one chunk
    of `config.chunk` (the last chunk of a study is padded to it with its last member).

    Each record: the member's index and grid values, STATS (NaN unless ok), steps, ok,
    reason, and wall_s, compile_s (the seconds this chunk took and spent in JAX's
    compiler, split evenly over its members), pid (the process that solved it) and
    backend; with `config.series`, "series": {name: (T,) array} of SERIES at the save
    times. prog: the command that sent them, whose name a warning here carries (a Dask
    worker has none of its own; `tuning.commands.prog`).
    """
    with running_as(prog):
        return _solve_members(config, members)


def _solve_members(config: StudyConfig, members: list[dict]) -> list[dict]:
    """`solve_members`."""
    import os

    tick, compiled = time.perf_counter(), compile_seconds()
    n = len(members)
    columns = {c: np.array([m[c] for m in members]) for c in GRID_COLUMNS}
    try:
        args, heading, solver, ts, lines = prepared(config)
        if n < config.chunk:  # pad to the compiled size
            columns = {
                c: np.concatenate([v, np.repeat(v[-1:], config.chunk - n)])
                for c, v in columns.items()
            }
        model, ctrl, state0, crane, winch = args
        stats, steps, result, finite, series = jax.device_get(
            chunk_stats(
                model,
                environments(config, columns, heading),
                ctrl,
                state0,
                crane,
                ts,
                config.settle,
                solver,
                float(config.scenario.solver.rtol),
                float(config.scenario.solver.atol),
                max(STEPS_MIN, int(STEPS_PER_SIMULATED_S * config.horizon)),
                winch,
                lines,
            )
        )
        reasons = [failure_reason(result[i], finite[i]) for i in range(n)]
    except Exception as err:  # noqa: BLE001 - a member's failure is its record, not a crash
        error = f"error: {type(err).__name__}: {err}"
        stats = {k: np.full(n, np.nan) for k in STATS}
        steps, reasons, series = np.zeros(n, dtype=int), [error] * n, None
    wall = (time.perf_counter() - tick) / n
    compiled = (compile_seconds() - compiled) / n
    records = []
    for i, member in enumerate(members):
        ok = not reasons[i]
        record = {"index": int(member["index"])}
        record.update({c: _plain(member[c]) for c in GRID_COLUMNS})
        record.update({k: float(stats[k][i]) if ok else float("nan") for k in STATS})
        record.update(steps=int(steps[i]), ok=ok, reason=reasons[i])
        record.update(
            wall_s=wall, compile_s=compiled, pid=os.getpid(), backend=jax.default_backend()
        )
        if config.series and series is not None:
            record["series"] = {k: np.asarray(series[k][i]) for k in SERIES}
        records.append(record)
    return records


def start_up(config: StudyConfig, member: dict, prog: str | None = None) -> dict:
    """Make this process ready for the study's chunks: build the case and compile (or
    load) the chunk's solve by solving `member` once, its result thrown away. Returns
    {"pid", "wall_s", "compile_s"}: the seconds it took and spent in JAX's compiler.
    prog: as `solve_members`'."""
    import os

    tick, compiled = time.perf_counter(), compile_seconds()
    solve_members(config, [member] * config.chunk, prog)
    return {
        "pid": os.getpid(),
        "wall_s": time.perf_counter() - tick,
        "compile_s": compile_seconds() - compiled,
    }


def series_dataset(record: dict, config: StudyConfig):
    """A record's time series as an xarray Dataset along `t_s` [s], with units, and the
    member's sea state and outcome as attributes."""
    import xarray as xr

    t = np.arange(0.0, config.horizon + config.dt / 2, config.dt)
    ds = xr.Dataset(
        {k: ("t_s", np.asarray(v)) for k, v in record["series"].items()}, coords={"t_s": t}
    )
    ds["t_s"].attrs["units"] = "s"
    for name, text in SERIES.items():
        ds[name].attrs.update(units=text.rsplit("[", 1)[1].rstrip("]"), long_name=text)
    ds.attrs.update({c: record[c] for c in (*GRID_COLUMNS, "index", "steps", "reason")})
    ds.attrs["ok"] = int(record["ok"])
    return ds


def _plain(value):
    """A grid value as a Python int or float (JSON- and CSV-exact)."""
    value = np.asarray(value).item()
    return int(value) if isinstance(value, (bool, int, np.integer)) else float(value)
