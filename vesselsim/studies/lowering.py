"""The lowering operation: the winch lowers the payload from air through the splash zone to
a set depth, with or without active heave compensation, and holds it there.

The payload (the wire's last node) starts hanging at rest `start_height` above the calm
surface; the winch pays out at a set speed to the length that puts it `depth` below the
surface once at rest (the wire's static stretch and the vessel's new heave and heel
included), the loop settles for `SETTLE` s and holds the depth for `hold` s. The vessel
holds its station on DP; the crane drives hold their joints. Depths and heights are NED:
z down, the calm surface at z = 0, so the depth below the surface is the payload node's
z [m].

`run_lowering` runs it and returns the run (NumPy arrays, leading axis time) and its
summary (`summarise`); `write_lowering` (`studies.lowering_io`) writes results.nc,
summary.json, the figures and report.md.
"""

from __future__ import annotations

import dataclasses
import math
import platform
from dataclasses import dataclass, field

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .. import user_input as ui
from ..analysis import rms
from ..control.crane import CraneController, default_crane_controller
from ..control.winch import PayoutPlan, WinchGains
from ..hydro.model import Environment
from ..programs import stored_program
from ..scenario import Lowering, Scenario
from ..simulate import canonical, default_solver, solve_closed_loop, solver_name
from ..system import (
    ClosedLoopRun,
    ClosedLoopState,
    DPController,
    VesselModel,
    WinchLoop,
    initial_closed_loop_state,
    static_equilibrium,
    with_winch_at_rest,
)
from ..winch import WinchParams
from ..wire import WireState, hanging_initial_state, tip_loads
from . import validity
from .common import check_wind, station_keeping_dp, wind_parameters, wind_statistics
from .lowering_io import write_lowering  # noqa: F401  (the study's writer, re-exported)
from .timing import timed_chunks

#: Time the loop gets after the nominal end of the payout before the hold [s]: the
#: reference speed's lag and the payout's approach end within a few of their time constants.
SETTLE = 30.0
#: The reached depth is the mean over the last this many seconds of the hold [s].
DEPTH_WINDOW = 30.0
#: DNV-RP-H103's slack-sling line: the top tension stays above this share of the static
#: weight (here the weight in air of the payload and the wire out).
SLACK_FRACTION = 0.1
#: The least wire out at the start [m]: the elements' stiffness E A N_e / l grows without
#: bound as l → 0.
MIN_WIRE_OUT = 1.0
#: The largest save interval [s]: the heave statistics need several samples a wave period.
MAX_SAVE_INTERVAL = 1.0
#: Save intervals a chunk of the solve aims at (50 s at 0.5 s): a chunk's dispatch and check
#: cost about 0.1 s.
CHUNK_INTERVALS = 100
MAX_CHUNKS = 30
#: Static positions are solved to this [m].
LENGTH_TOLERANCE = 1e-5


@dataclass
class LoweringResult:
    """The run (`ClosedLoopRun`, NumPy leaves, leading axis time T), its summary dict and
    `info`: the plan's lengths [m], its times [s] (lowered, hold start, end) and the
    windows the summary uses; scenario: what was simulated."""

    run: ClosedLoopRun
    summary: dict
    info: dict = field(default_factory=dict)
    scenario: Scenario | None = None


@dataclass
class Hanging:
    """The payload and wire hanging at rest at one wire length, from statics.

    length: unstretched wire out l [m]. q: the vessel's static pose (n,) [m, rad].
    tip: the crane tip (3,), NED [m]. wire: nodes 1..N_e at rest (`WireState`, (N_e, 3)).
    tension: the top element's tension [N] (the wet weight below it).
    """

    length: float
    q: jax.Array
    tip: jax.Array
    wire: WireState
    tension: float

    @property
    def payload_z(self) -> float:
        """The payload node's z [m], NED (its depth below the calm surface)."""
        return float(self.wire.pos[-1, 2])


def with_wire_length(model: VesselModel, length: float) -> VesselModel:
    """The model with `length` [m] of its wire out, the waves' water motion on the wire
    and payload (`WireParams.wave_kinematics`): through the splash zone it acts on them."""
    wire = dataclasses.replace(model.wire, length=length, wave_kinematics=True)
    return eqx.tree_at(lambda m: m.wire, model, wire)


def hanging(model: VesselModel, dp: DPController, length: float) -> Hanging:
    """The vessel in static equilibrium with `length` [m] of the model's wire out carrying
    its payload, the wire hanging at rest below the tip, the vessel at the DP's start pose
    and the crane at the model's pose."""
    model = with_wire_length(model, length)
    guess = jnp.zeros(model.n).at[jnp.array([0, 1, 5])].set(dp.start)
    q = static_equilibrium(model, guess.at[6:].set(model.crane_pose))
    tip = model.tip_position(q)
    pos, vel = hanging_initial_state(model.wire, tip, model.hydro.rho, model.hydro.g)
    wire = WireState(pos, vel)
    tension = float(tip_loads(model.wire, wire, tip, jnp.zeros(3))[1][0])
    return Hanging(float(length), q, tip, wire, tension)


def length_for(model: VesselModel, dp: DPController, payload_z: float, guess: float) -> Hanging:
    """The statics (`hanging`) at the wire length that puts the payload node at NED
    `payload_z` [m]: a fixed-point iteration l ← l + (z − z_payload(l)) from `guess` [m].
    The payload moves one-for-one with the length but for the stretch and the tip's rise
    as the vessel's load eases (centimetres, most of it while the payload crosses the
    surface, where it moves at least 0.7 m a metre), so it converges in a few steps."""
    length = float(guess)
    for _ in range(8):
        rest = hanging(model, dp, length)
        error = payload_z - rest.payload_z
        if abs(error) < LENGTH_TOLERANCE:
            return rest
        length += error
    raise RuntimeError(f"no wire length puts the payload at z = {payload_z:g} m (last {length})")


def lowering_lengths(scenario: Scenario, dp: DPController | None = None) -> tuple[Hanging, Hanging]:
    """The statics at the start and at the end of the scenario's lowering (`plan_of`):
    the wire length that hangs the payload `start_height` [m] above the calm surface, and
    the one that puts it `depth` [m] below it at rest, with the vessel's heave and heel
    under its load (`length_for`), for the scenario's model and `dp` (default
    `station_keeping_dp`). ValueError (naming start_height) where the start leaves less
    than `MIN_WIRE_OUT` out."""
    plan = plan_of(scenario)
    dp = station_keeping_dp(scenario) if dp is None else dp
    model = scenario.model
    depth, start_height = float(plan.depth), float(plan.start_height)
    highest = hanging(model, dp, MIN_WIRE_OUT)
    _check_start(start_height, highest)
    guess = MIN_WIRE_OUT + (-start_height - highest.payload_z)
    start = length_for(model, dp, -start_height, guess)
    target = length_for(model, dp, depth, start.length + start_height + depth)
    return start, target


def plan_of(scenario: Scenario) -> Lowering:
    """The scenario's lowering (`Scenario.lowering`; None: `Lowering()`'s defaults)."""
    return Lowering() if scenario.lowering is None else scenario.lowering


def _check_inputs(plan: Lowering, payload_mass: float, dt: float) -> None:
    """The plan's numbers that need no statics, the payload's mass and the save interval;
    ValueError naming the value and its range."""
    for name in ("depth", "hold", "start_height"):
        unit = "s" if name == "hold" else "m"
        ui.number(name, getattr(plan, name), low=0.0, low_open=True, unit=unit)
    ui.number("payload_mass", payload_mass, low=0.0, low_open=True, unit="kg")
    ui.number("dt (save interval)", dt, low=0.0, high=MAX_SAVE_INTERVAL, low_open=True, unit="s")


def _check_winch(winch, gains, speed):
    if not isinstance(winch, WinchParams):
        raise ValueError(f"winch must be a WinchParams, got {type(winch).__name__}")
    if not isinstance(gains, WinchGains):
        raise ValueError(f"gains must be a WinchGains, got {type(gains).__name__}")
    limit = float(winch.max_line_speed)
    ui.number("speed", speed, low=0.0, high=limit, low_open=True, unit="m/s")


def _check_start(start_height, highest: Hanging):
    """The payload must hang below the tip on at least `MIN_WIRE_OUT` of wire (`highest`:
    the statics at that length)."""
    if -start_height < highest.payload_z:
        raise ValueError(
            f"start_height must be at most {-highest.payload_z:.2f} m: the payload hangs on at "
            f"least {MIN_WIRE_OUT:g} m of wire below the crane tip, "
            f"{-float(highest.tip[2]):.1f} m above the surface; got {start_height:g}"
        )


def _check_lengths(model: VesselModel, depth, speed, target: Hanging, winch):
    """The plan's target length against the drum and drive; ValueError naming the value."""
    capacity = float(winch.capacity)
    if target.length > capacity:
        raise ValueError(
            f"depth {depth:g} m needs {target.length:.1f} m of wire, more than the drum's "
            f"capacity {capacity:g} m"
        )
    # The heaviest static pull on the drum: payload and all the wire out, in air.
    weight = air_weight(model, target.length)
    radius = float(winch.drum_radius)
    pull = min(float(winch.max_torque) / radius, float(winch.max_power) / speed)
    if weight > pull:
        payload_mass = float(model.wire.payload.mass)
        raise ValueError(
            f"payload_mass {payload_mass:g} kg: the payload and {target.length:.1f} m of wire "
            f"weigh {weight / 1e3:.0f} kN in air, more than the drive holds at {speed:g} m/s "
            f"({pull / 1e3:.0f} kN, min(max_torque / drum_radius, max_power / speed))"
        )


def air_weight(model: VesselModel, length: float | None = None) -> float:
    """The static weight in air [N] of the model's payload and `length` [m] of its wire
    (default: the wire's own length), in the model's gravity."""
    wire = model.wire
    length = float(wire.length) if length is None else length
    mass = float(wire.payload.mass) + float(wire.density * wire.area) * length
    return mass * float(model.hydro.g)


def _solve_one(model, env, dp, state, ts, crane, tol, solver, winch):
    """`solve_closed_loop` with the winch; tolerances as array leaves (one compilation)."""
    return solve_closed_loop(
        model, env, dp, state, ts, crane, solver=solver, rtol=tol[0], atol=tol[1], winch=winch
    )


# Kept across processes with its tracing (`vesselsim.programs`) where the CLI's cache is on.
# Every array (the plan's lengths and speed, the compensation, the sea) is an argument: all
# lowerings with the same chunk length share one program.
_solve = stored_program(_solve_one, "lowering_solve")


def _time_grid(duration: float, dt: float) -> tuple[jax.Array, int]:
    """Save times 0..≥ duration [s] at `dt`, rounded up to whole, equal chunks (they share
    one compilation), and the chunk count."""
    intervals = math.ceil(duration / dt - 1e-9)
    count = min(max(round(intervals / CHUNK_INTERVALS), 1), MAX_CHUNKS)
    intervals = count * math.ceil(intervals / count)
    return jnp.arange(intervals + 1) * dt, count


@dataclass
class LoweringCase:
    """A lowering ready to solve (`lowering_case`): the model with the start's wire out
    (wave kinematics on), the environment, the DP, the crane drives, the winch's loop
    (drum, drive, controller and payout plan), the initial state (the winch at rest), the
    statics at the start and at depth, and the slack-sling line [N]."""

    plan: Lowering
    model: VesselModel
    environment: Environment
    dp: DPController
    crane: CraneController
    loop: WinchLoop
    state: ClosedLoopState
    start: Hanging
    target: Hanging
    slack_limit_n: float


def lowering_case(scenario: Scenario) -> LoweringCase:
    """The scenario's lowering (`plan_of`) set up: its checks first (ValueError naming the
    value), then the statics of the start and target lengths (`lowering_lengths`) and the
    closed loop at the start.

    The DP holds the scenario's start (`station_keeping_dp`); the crane drives are the
    case study's, tuned on the unloaded vessel's static pose; the winch is the plan's
    (None: `WinchParams()`), its controller the plan's gains (None: `WinchGains()`), with
    the heave compensation off unless `ahc`.
    """
    plan = plan_of(scenario)
    if scenario.model.wire is None:
        raise ValueError("a lowering needs the scenario's wire and payload (model.wire is None)")
    _check_inputs(plan, float(scenario.model.wire.payload.mass), scenario.solver.dt)
    check_wind(scenario)
    winch = WinchParams() if plan.winch is None else plan.winch
    gains = WinchGains() if plan.gains is None else plan.gains
    _check_winch(winch, gains, plan.speed)
    if not plan.ahc:
        gains = eqx.tree_at(lambda g: g.compensation, gains, jnp.zeros(()))
    dp = station_keeping_dp(scenario)
    start, target = lowering_lengths(scenario, dp)
    _check_lengths(scenario.model, float(plan.depth), float(plan.speed), target, winch)

    model = with_wire_length(scenario.model, start.length)
    # The crane gains as the case study's: tuned on the unloaded vessel's static pose.
    q_unloaded = initial_closed_loop_state(scenario.case(False), dp).q
    crane = default_crane_controller(model.multibody, q_unloaded[6:])
    loop = WinchLoop(winch, gains, PayoutPlan(target.length, float(plan.speed)))
    env = scenario.environment()
    # The feed-forward's anemometer filter starts on the reading at t = 0.
    state = initial_closed_loop_state(model, dp, None, crane, env=env)
    state = with_winch_at_rest(model, state, loop)
    slack = SLACK_FRACTION * air_weight(model, target.length)
    return LoweringCase(plan, model, env, dp, crane, loop, state, start, target, slack)


def run_lowering(scenario: Scenario, progress: bool = True) -> LoweringResult:
    """Lower the scenario's payload to its plan's depth and hold it (`scenario.lowering`,
    a `vesselsim.scenario.Lowering`; set up by `lowering_case`); returns the run and
    summary.

    The plan: depth, the payload's set depth below the calm surface [m] (> 0); speed, the
    payout speed [m/s] (0 < speed ≤ the drive's `max_line_speed`); ahc, heave compensation
    on (the gains' `compensation`, 1 by default) or off (0); hold [s] (> 0), the time at
    depth after the settle; start_height [m] (> 0), the payload's height above the calm
    surface at the start; winch and gains. The payload and wire are the scenario's model's
    (its length replaced by the plan's), the sea, current and wind its environment, the
    save interval (in (0, 1] s) and tolerances its solver's. progress: a progress bar.

    The run lasts the payout (distance / speed), `SETTLE` s and `hold` s, rounded up to
    whole chunks of the solve. ValueError naming the value for a bad input, among them a
    depth that needs more wire than the drum holds.
    """
    case = lowering_case(scenario)
    plan, start, target = case.plan, case.start, case.target
    depth, speed, hold = float(plan.depth), float(plan.speed), float(plan.hold)
    rtol, atol, dt = scenario.solver.rtol, scenario.solver.atol, scenario.solver.dt

    lowered = (target.length - start.length) / speed
    ts, count = _time_grid(lowered + SETTLE + hold, dt)
    duration = float(ts[-1])
    tol = jnp.asarray([rtol, atol])
    solver = default_solver(case.model)
    model, env, dp, state, crane, loop = canonical(
        (case.model, case.environment, case.dp, case.state, case.crane, case.loop)
    )

    def solve(s, t):
        return _solve(model, env, dp, s, t, crane, tol, solver, loop)

    length = (ts.shape[0] - 1) // count
    timed = timed_chunks(
        solve, state, ts, most=count, least_length=length, progress=progress,
        label="the lowering's solve",
    )  # fmt: skip
    run, compile_time, stepping = timed.run, timed.compile_time_s, timed.stepping_time_s

    winch = case.loop.params
    info = dict(
        initial_length_m=start.length,
        target_length_m=target.length,
        lowered_time_s=lowered,
        hold_start_s=lowered + SETTLE,
        duration_s=duration,
        save_interval_s=float(dt),
        start_height_m=float(plan.start_height),
        drum_radius_m=float(winch.drum_radius),
        static_tension_n=target.tension,
        slack_limit_n=case.slack_limit_n,
    )
    wind = wind_parameters(scenario, case.dp)
    info.update(wind)
    summary = summarise(run, depth, speed, info)
    sea = scenario.sea
    summary.update(
        depth_m=depth,
        speed_m_s=speed,
        ahc=bool(plan.ahc),
        hs_m=float(sea.hs),
        tp_s=float(sea.tp),
        heading_deg=float(sea.waves_from_deg),
        **wind,
        payload_mass_kg=float(case.model.wire.payload.mass),
        seed=int(sea.seed),
        hold_s=hold,
        start_height_m=float(plan.start_height),
        initial_length_m=start.length,
        target_length_m=target.length,
        duration_s=duration,
        solver=solver_name(solver),
        real_time_factor=duration / stepping,
        compile_time_s=compile_time,
        stepping_time_s=stepping,
        steps=int(np.asarray(run.num_steps)),
        jax_version=jax.__version__,
        backend=jax.default_backend(),
        cpu=cpu_name(),
    )
    summary["validity"] = validity.sea_entries(sea.hs, sea.tp, sea.gamma) + validity.run_entries(
        run, case.model.hydro.hull
    )
    return LoweringResult(run, summary, info, scenario)


def summarise(run: ClosedLoopRun, depth: float, speed: float, info: dict) -> dict:
    """The summary figures of a lowering (`run` NumPy, leading axis time; `info` as
    `LoweringResult.info`). Tensions are the top element's [kN]; depths NED z [m];
    the hold window runs from `info["hold_start_s"]` to the end.

    payout_speed_error_rms: r ω − speed over the constant-speed part of the payout (where
    the plan's reference speed is within 1 % of the set speed): with heave compensation on
    it holds the compensating motion too. depth_error_pct: 100 (reached − depth) / depth.
    dynamic_amplification: the run's maximum tension over the static tension at depth;
    hold_dynamic_amplification: the same of the hold's maximum.
    slack_events: how often the top tension falls below the slack line. With a wind, its
    mean and peak speed and mean force over the hold (`common.wind_statistics`).
    """
    t = np.asarray(run.t)
    tension = np.asarray(run.signals.tension)[:, 0]
    payload_z = np.asarray(run.state.wire.pos)[:, -1, 2]
    tip_z = np.asarray(run.signals.tip_position)[:, 2]
    winch = run.state.winch
    hold = t >= info["hold_start_s"] - 1e-9
    late = t >= t[-1] - min(DEPTH_WINDOW, t[-1] - info["hold_start_s"]) - 1e-9
    reference_speed = np.asarray(run.state.winch_control.speed)
    steady = reference_speed >= 0.99 * speed
    payout_speed = info["drum_radius_m"] * np.asarray(winch.drum_speed)
    limit = info["slack_limit_n"]
    below = tension < limit
    static = info["static_tension_n"]
    reached = float(np.mean(payload_z[late]))
    payload_std = float(np.std(payload_z[hold]))
    tip_std = float(np.std(tip_z[hold]))
    return {
        "max_tension_kn": float(np.max(tension)) / 1e3,
        "min_tension_kn": float(np.min(tension)) / 1e3,
        "static_tension_kn": static / 1e3,
        "dynamic_amplification": float(np.max(tension)) / static,
        # The run's maximum is mostly the start in air, heavier than at depth by the
        # payload's buoyancy: the hold's own maximum shows the dynamics at depth.
        "hold_max_tension_kn": float(np.max(tension[hold])) / 1e3,
        "hold_dynamic_amplification": float(np.max(tension[hold])) / static,
        "slack_limit_kn": limit / 1e3,
        # Downward crossings of the line (a run that starts below it counts one).
        "slack_events": int(np.count_nonzero(below[1:] & ~below[:-1])) + int(below[0]),
        "slack_sling_ok": bool(np.min(tension) >= limit),
        "reached_depth_m": reached,
        "depth_error_pct": 100.0 * (reached - depth) / depth,
        "payout_speed_error_rms": (
            float(rms(payout_speed[steady] - speed)) if steady.any() else float("nan")
        ),
        "payload_heave_std_m": payload_std,
        "tip_heave_std_m": tip_std,
        "heave_reduction": 1.0 - payload_std / tip_std if tip_std > 0 else float("nan"),
        "drum_power_rms_kw": float(rms(np.asarray(run.signals.drum_power))) / 1e3,
        "motor_energy_kwh": float(np.asarray(winch.motor_energy)[-1]) / 3.6e6,
        "regenerated_energy_kwh": float(np.asarray(winch.regenerated_energy)[-1]) / 3.6e6,
        **wind_statistics(run, hold),
    }


def cpu_name() -> str:
    """The machine's CPU: /proc/cpuinfo's model name where there is one, else
    `platform.processor()` (or the machine type)."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"
