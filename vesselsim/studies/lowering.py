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

Every input is checked before a solve is compiled (`check_plan`): the depth, the payload
and the start height against this vessel's and winch's statics, each refusal a
`PlanError` naming the plan's field and its range. The summary holds no NaN: a statistic
without a value is None with a note (`summarise`), and its validity entries say whether
the winch did what was asked (`validity.lowering_entries`).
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
from ..winch import WinchParams, rating
from ..wire import SURFACE_WIDTH, WireState, hanging_initial_state, tip_loads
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
#: The shallowest depth [m]: twice the surface's smoothing width (`wire.SURFACE_WIDTH`), where
#: the wet fraction ½ (1 + tanh(2 z / w)) is 0.9997: the payload is under water, past the
#: splash zone, and a depth error in per cent has a depth to refer to.
MIN_DEPTH = 2.0 * SURFACE_WIDTH
#: The lowest start above the surface [m], for the same reason: a wet fraction of 0.0003,
#: the payload starts in air.
MIN_START_HEIGHT = 2.0 * SURFACE_WIDTH
#: The hold's range [s]: at least a second, one save interval at the longest (a statistic
#: over a hold too short for it is null with a note, `summarise`); at most a day, the
#: longest simulated time of the commands.
MIN_HOLD, MAX_HOLD = 1.0, 86_400.0
#: The slowest payout [m/s]: a centimetre a second pays out the drum's 300 m in under nine
#: hours, within the day the longest run may last; slower, the run outgrows it.
MIN_SPEED = 0.01
#: A statistic over a window (the hold, its last `DEPTH_WINDOW` s, the steady payout) needs
#: at least this many samples (fewer, and an RMS or a standard deviation is the samples'
#: more than the signal's); the hold's (the heave, its largest tension, the reached depth)
#: a span of one peak period of the sea too: a mean, a standard deviation or a maximum of
#: the waves' response over less than a wave cycle misses part of it. The steady payout's
#: speed error is the control's over that window, its samples alone (a payout of 15 m at
#: 1 m/s spends 7 samples of 0.5 s within 1 % of its set speed).
MIN_SAMPLES = 5
#: A crane tip whose heave's standard deviation is below this [m] is still: the payload's
#: over it would be a ratio of round-off, not a heave reduction.
STILL_TIP = 1e-6
#: The step [m] to which the allowed depth and start height are rounded down, so that the
#: range a message states is the range the checks allow.
RANGE_STEP = 0.1


class PlanError(ValueError):
    """A lowering the vessel and winch cannot carry out as planned, refused before any
    solve is compiled. `field`: the plan's field at fault ("depth", "speed", "hold",
    "start_height") or "payload_mass" (the model's payload).

    The message names fields as slots of `template` ("{depth}"): `str(err)` fills them
    with the field names, `named(names)` with other names for them, so that a command
    names its options instead (`vesselsim.cli`)."""

    def __init__(self, field: str, template: str):
        self.field = field
        self.template = template
        super().__init__(self.named({}))

    def named(self, names: dict) -> str:
        """The message with each slot as `names` names its field (the field's own name
        where `names` has none)."""
        return self.template.format_map(_Slots(names))

    def __reduce__(self):
        # A worker's error crosses processes (the Monte Carlo's cluster) by pickle.
        return (type(self), (self.field, self.template))


class _Slots(dict):
    def __missing__(self, key):
        return key


def _literal(text: str) -> str:
    """`text` as a literal part of a `PlanError` template (its braces doubled)."""
    return text.replace("{", "{{").replace("}", "}}")


def _round_down(x: float, step: float = RANGE_STEP) -> float:
    """`x` rounded down to a multiple of `step`, less a millimetre (a bound a check allows
    and a message states alike)."""
    return round(math.floor((x - 1e-3) / step) * step, 9)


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


def hanging(model: VesselModel, start, length: float) -> Hanging:
    """The vessel in static equilibrium with `length` [m] of the model's wire out carrying
    its payload, the wire hanging at rest below the tip, the vessel at the DP's start pose
    `start` ((3,): N [m], E [m], ψ [rad]; `DPController.start`) and the crane at the
    model's pose."""
    model = with_wire_length(model, length)
    guess = jnp.zeros(model.n).at[jnp.array([0, 1, 5])].set(jnp.asarray(start, dtype=float))
    q = static_equilibrium(model, guess.at[6:].set(model.crane_pose))
    tip = model.tip_position(q)
    pos, vel = hanging_initial_state(model.wire, tip, model.hydro.rho, model.hydro.g)
    wire = WireState(pos, vel)
    tension = float(tip_loads(model.wire, wire, tip, jnp.zeros(3))[1][0])
    return Hanging(float(length), q, tip, wire, tension)


def length_for(model: VesselModel, start, payload_z: float, guess: float) -> Hanging:
    """The statics (`hanging`, the DP's start pose `start`) at the wire length that puts
    the payload node at NED `payload_z` [m]: a fixed-point iteration l ← l + (z −
    z_payload(l)) from `guess` [m]. The payload moves one-for-one with the length but for
    the stretch and the tip's rise as the vessel's load eases (centimetres, most of it
    while the payload crosses the surface, where it moves at least 0.7 m a metre), so it
    converges in a few steps."""
    length = float(guess)
    for _ in range(8):
        rest = hanging(model, start, length)
        error = payload_z - rest.payload_z
        if abs(error) < LENGTH_TOLERANCE:
            return rest
        # A heavy payload heels the vessel and moves more than one-for-one: a first step
        # may overshoot below the least wire out.
        length = max(length + error, MIN_WIRE_OUT)
    raise RuntimeError(f"no wire length puts the payload at z = {payload_z:g} m (last {length})")


def start_pose(scenario: Scenario, dp: DPController | None = None):
    """The pose the DP holds (`station_keeping_dp`'s start, (3,): N [m], E [m], ψ [rad]),
    without designing the DP where `dp` is None and the scenario has none."""
    if dp is None:
        dp = scenario.dp
    return jnp.asarray(scenario.start if dp is None else dp.start, dtype=float)


def lowering_lengths(scenario: Scenario, dp: DPController | None = None) -> tuple[Hanging, Hanging]:
    """The statics at the start and at the end of the scenario's lowering (`plan_of`):
    the wire length that hangs the payload `start_height` [m] above the calm surface, and
    the one that puts it `depth` [m] below it at rest, with the vessel's heave and heel
    under its load (`length_for`), for the scenario's model at the pose `dp` holds
    (default: `start_pose`). The plan is checked against the statics on the way, in this
    order (`PlanError` naming the field and its range): the depth against the drum's
    wire, the payload against the drive at that depth, the start height against the
    crane tip."""
    plan = plan_of(scenario)
    model, start = scenario.model, start_pose(scenario, dp)
    depth, start_height = float(plan.depth), float(plan.start_height)
    winch = winch_of(plan)
    deepest = hanging(model, start, float(winch.capacity))
    _check_depth(depth, deepest, winch)
    guess = max(deepest.length + depth - deepest.payload_z, MIN_WIRE_OUT)
    _check_drive(model, start, plan, length_for(model, start, depth, guess), winch)
    highest = hanging(model, start, MIN_WIRE_OUT)
    _check_start(start_height, highest)
    guess = MIN_WIRE_OUT + (-start_height - highest.payload_z)
    first = length_for(model, start, -start_height, guess)
    # The target again, from the start's length: the fixed point converges to within its
    # tolerance of where it starts, and a run's initial state keeps its bits from this one.
    target = length_for(model, start, depth, first.length + start_height + depth)
    return first, target


def plan_of(scenario: Scenario) -> Lowering:
    """The scenario's lowering (`Scenario.lowering`; None: `Lowering()`'s defaults)."""
    return Lowering() if scenario.lowering is None else scenario.lowering


def winch_of(plan: Lowering) -> WinchParams:
    """The plan's winch (None: `WinchParams()`); ValueError for another object."""
    winch = WinchParams() if plan.winch is None else plan.winch
    if not isinstance(winch, WinchParams):
        raise ValueError(f"winch must be a WinchParams, got {type(winch).__name__}")
    return winch


def gains_of(plan: Lowering) -> WinchGains:
    """The plan's winch controller (None: `WinchGains()`); ValueError for another object."""
    gains = WinchGains() if plan.gains is None else plan.gains
    if not isinstance(gains, WinchGains):
        raise ValueError(f"gains must be a WinchGains, got {type(gains).__name__}")
    return gains


def _number(field: str, value, why: str = "", **bounds) -> float:
    """`ui.number` of a plan's field, its refusal a `PlanError` naming the field, `why`
    (a template's text) appended."""
    try:
        return ui.number(field, value, **bounds)
    except ValueError as err:
        text = "{" + field + "}" + _literal(str(err)[len(field) :])
        raise PlanError(field, text + why) from None


def check_numbers(plan: Lowering, payload_mass: float | None = None) -> None:
    """The plan's numbers as far as they need no statics (plain Python: nothing built or
    compiled), and the payload's dry mass [kg] where given: speed [m/s] in [`MIN_SPEED`,
    the winch's `max_line_speed`], hold [s] in [`MIN_HOLD`, `MAX_HOLD`], payload_mass > 0;
    depth and start_height [m] finite, at least `MIN_DEPTH` and `MIN_START_HEIGHT` and at
    most the drum's capacity (within it the statics set their ends: `lowering_lengths`);
    the winch and gains of the types they are. `PlanError` naming the field and its
    range."""
    if plan.winch is not None:
        winch_of(plan)
    if plan.gains is not None:
        gains_of(plan)
    top, capacity = rating("max_line_speed", plan.winch), rating("capacity", plan.winch)
    _number("speed", plan.speed, low=MIN_SPEED, high=top, unit="m/s")
    _number("hold", plan.hold, low=MIN_HOLD, high=MAX_HOLD, unit="s")
    # The wire runs from the crane tip, above the start, to the depth: neither can pass
    # the drum's wire.
    within = f"; the drum's capacity of {capacity:g} m of wire bounds it, and this vessel's "
    _number(
        "depth", plan.depth, within + "statics set the deepest depth within it",
        low=MIN_DEPTH, high=capacity, unit="m",
    )  # fmt: skip
    _number(
        "start_height", plan.start_height, within + "statics set the highest start within it",
        low=MIN_START_HEIGHT, high=capacity, unit="m",
    )  # fmt: skip
    if payload_mass is not None:
        _number("payload_mass", payload_mass, low=0.0, low_open=True, unit="kg")


def check_plan(scenario: Scenario, dp: DPController | None = None) -> tuple[Hanging, Hanging]:
    """Every check of the scenario's lowering, before any solve is compiled: its wire,
    the plan's numbers and the payload (`check_numbers`), the save interval, the wind and
    then the statics (`lowering_lengths`, whose (start, target) it returns). A
    `PlanError` names the field and its range for this vessel and winch; ValueError for
    the rest. Building the scenario and these statics takes a second or two once the
    static equilibrium's program is stored (`vesselsim.programs`)."""
    plan = plan_of(scenario)
    if scenario.model.wire is None:
        raise ValueError("a lowering needs the scenario's wire and payload (model.wire is None)")
    check_numbers(plan, float(scenario.model.wire.payload.mass))
    dt = scenario.solver.dt
    ui.number("dt (save interval)", dt, low=0.0, high=MAX_SAVE_INTERVAL, low_open=True, unit="s")
    check_wind(scenario)
    return lowering_lengths(scenario, dp)


def _check_depth(depth: float, deepest: Hanging, winch: WinchParams) -> None:
    """The depth [m] in [`MIN_DEPTH`, the depth at rest on the drum's whole wire
    (`deepest`, the statics at the drum's capacity), rounded down]."""
    capacity = float(winch.capacity)
    high = _round_down(deepest.payload_z)
    why = (
        f"the drum's capacity of {capacity:g} m of wire hangs the payload at most "
        f"{deepest.payload_z:.2f} m deep at rest, from the crane tip "
        f"{-float(deepest.tip[2]):.1f} m above the surface"
    )
    if high < MIN_DEPTH:
        raise PlanError("depth", f"no {{depth}} is possible: {why}, less than {MIN_DEPTH:g} m")
    if MIN_DEPTH <= depth <= high:
        return
    allowed = f"{{depth}} must be in [{MIN_DEPTH:g}, {high:g}] m"
    if math.isfinite(depth) and depth > high:
        # Past the drum's end the payload goes one-for-one with more wire (its stretch, a
        # few in a thousand, left out).
        needed = capacity + depth - deepest.payload_z
        raise PlanError(
            "depth",
            f"{{depth}} {depth:g} m needs {needed:.4g} m of wire, more than the drum's "
            f"capacity {capacity:g} m: {allowed}; {why}",
        )
    raise PlanError("depth", f"{allowed}: {why}; got {depth!r}")


def drive_pull(winch: WinchParams, speed: float) -> float:
    """The largest static pull [N] the drive holds on the drum at line speed `speed`
    [m/s]: min(max_torque / drum_radius, max_power / speed)."""
    radius = float(winch.drum_radius)
    return min(float(winch.max_torque) / radius, float(winch.max_power) / float(speed))


def _check_drive(model: VesselModel, start, plan: Lowering, target: Hanging, winch: WinchParams):
    """The heaviest static pull on the drum, the payload and all the wire out at depth in
    air, against `drive_pull` at the plan's speed; `PlanError` naming the payload's mass
    and the most the drive holds at this depth and speed (`heaviest_payload`)."""
    speed, depth = float(plan.speed), float(plan.depth)
    weight = air_weight(model, target.length)
    pull = drive_pull(winch, speed)
    if weight <= pull:
        return
    mass = float(model.wire.payload.mass)
    most = heaviest_payload(model, start, depth, pull, target.length)
    raise PlanError(
        "payload_mass",
        f"{{payload_mass}} {mass:g} kg: the payload and {target.length:.1f} m of wire weigh "
        f"{weight / 1e3:.0f} kN in air, more than the drive holds at {{speed}} {speed:g} m/s "
        f"({pull / 1e3:.0f} kN, min(max_torque / drum_radius, max_power / speed)); "
        f"{{payload_mass}} must be at most {most:g} kg at {{depth}} {depth:g} m and "
        f"{{speed}} {speed:g} m/s",
    )


def heaviest_payload(model: VesselModel, start, depth: float, pull: float, length: float):
    """The heaviest payload [kg], rounded down to 100 kg, whose weight in air with the wire
    out at `depth` [m] is within `pull` [N]: M = pull / g − μ l(M), by fixed-point steps
    from the wire out `length` [m]. The wire out l(M) grows as the payload lightens (the
    vessel rises and heels back, the tip with it: metres between 1000 and 100 t), but μ
    dl/dM is below 1e-3, so two or three steps hold it to a kilogram."""
    wire, g = model.wire, float(model.hydro.g)
    mu = float(wire.density * wire.area)
    mass = pull / g - mu * length
    for _ in range(4):
        if mass <= 0.0:
            return 0.0
        lighter = eqx.tree_at(lambda m: m.wire.payload.mass, model, jnp.asarray(mass))
        length = length_for(lighter, start, depth, length).length
        previous, mass = mass, pull / g - mu * length
        if abs(mass - previous) < 1.0:
            break
    return max(math.floor(mass / 100.0) * 100.0, 0.0)


def _check_start(start_height: float, highest: Hanging) -> None:
    """The start height [m] in [`MIN_START_HEIGHT`, the payload's height on `MIN_WIRE_OUT`
    of wire below the tip (`highest`: the statics at that length), rounded down]."""
    top = _round_down(-highest.payload_z)
    tip = -float(highest.tip[2])
    why = (
        f"the payload hangs on at least {MIN_WIRE_OUT:g} m of wire below the crane tip, "
        f"{tip:.1f} m above the surface, and starts clear of the water"
    )
    if top < MIN_START_HEIGHT:
        raise PlanError(
            "start_height",
            f"no {{start_height}} is possible: {why}, and on {MIN_WIRE_OUT:g} m it hangs "
            f"{-highest.payload_z:.2f} m above the surface, less than {MIN_START_HEIGHT:g} m",
        )
    if not MIN_START_HEIGHT <= start_height <= top:
        raise PlanError(
            "start_height",
            f"{{start_height}} must be at most {top:g} m and at least {MIN_START_HEIGHT:g} m: "
            f"{why}; got {start_height!r}",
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
    """The scenario's lowering (`plan_of`) set up: its checks first (`check_plan`:
    `PlanError` naming the field and its range, ValueError for the rest), with the statics
    of the start and target lengths (`lowering_lengths`), then the closed loop at the
    start.

    The DP holds the scenario's start (`station_keeping_dp`); the crane drives are the
    case study's, tuned on the unloaded vessel's static pose; the winch is the plan's
    (None: `WinchParams()`), its controller the plan's gains (None: `WinchGains()`), with
    the heave compensation off unless `ahc`.
    """
    plan = plan_of(scenario)
    start, target = check_plan(scenario)
    winch, gains = winch_of(plan), gains_of(plan)
    if not plan.ahc:
        gains = eqx.tree_at(lambda g: g.compensation, gains, jnp.zeros(()))
    dp = station_keeping_dp(scenario)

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

    The plan: depth, the payload's set depth below the calm surface [m] (in [`MIN_DEPTH`,
    the depth at rest on the drum's whole wire]); speed, the payout speed [m/s] (in
    [`MIN_SPEED`, the drive's `max_line_speed`]); ahc, heave compensation on (the gains'
    `compensation`, 1 by default) or off (0); hold [s] (in [`MIN_HOLD`, `MAX_HOLD`]), the
    time at depth after the settle; start_height [m] (in [`MIN_START_HEIGHT`, the height
    on `MIN_WIRE_OUT` of wire]), the payload's height above the calm surface at the start;
    winch and gains. The payload and wire are the scenario's model's (its length replaced
    by the plan's), the sea, current and wind its environment, the save interval (in (0,
    1] s) and tolerances its solver's. progress: a progress bar.

    The run lasts the payout (distance / speed), `SETTLE` s and `hold` s, rounded up to
    whole chunks of the solve. Every input is checked before the solve is compiled
    (`check_plan`): `PlanError` naming the field and its range, among them a depth that
    needs more wire than the drum holds and a payload heavier than the drive holds.

    The summary's "validity" holds the sea's and the run's checks (`validity.sea_entries`,
    `validity.run_entries`) and the winch's (`validity.lowering_entries`: drum, line
    speed, drive power, the payload's path and the depth reached); its "notes" say why a
    statistic is None (`summarise`).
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
        peak_period_s=float(scenario.sea.tp),
    )
    window = depth_window(duration, info["hold_start_s"], info["peak_period_s"])
    info.update(depth_window_s=window, depth_window_start_s=duration - window)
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
    summary["validity"] = (
        validity.sea_entries(sea.hs, sea.tp, sea.gamma)
        + validity.run_entries(run, case.model.hydro.hull)
        + validity.lowering_entries(run, winch, depth, info["depth_window_start_s"])
    )
    return LoweringResult(run, summary, info, scenario)


def depth_window(end: float, hold_start: float, period: float) -> float:
    """The span [s] of the window at the end of a run (`end` [s]) that the reached depth
    is the mean over: `DEPTH_WINDOW`, or one peak period `period` [s] where that is
    longer, and at most the hold (from `hold_start` [s])."""
    return min(max(DEPTH_WINDOW, period), end - hold_start)


def window_note(t, mask, period: float, what: str) -> str | None:
    """Why a statistic over the samples `mask` of the save times `t` [s] has no value:
    fewer than `MIN_SAMPLES` samples, or a span shorter than one peak period `period` [s]
    (0: no span asked); None where it has one. `what`: the window as the note names it
    ("the hold")."""
    count = int(np.count_nonzero(mask))
    span = float(np.ptp(np.asarray(t)[mask])) if count else 0.0
    if count >= MIN_SAMPLES and span >= period - 1e-9:
        return None
    samples = f"{count} sample{'' if count == 1 else 's'}"
    over = f" over one peak period (Tp {period:g} s)" if period > 0.0 else ""
    return (
        f"{what} spans {span:.3g} s in {samples}: a statistic over it needs at least "
        f"{MIN_SAMPLES} samples{over}"
    )


def summarise(run: ClosedLoopRun, depth: float, speed: float, info: dict) -> dict:
    """The summary figures of a lowering (`run` NumPy, leading axis time; `info` as
    `LoweringResult.info`). Tensions are the top element's [kN]; depths NED z [m];
    the hold window runs from `info["hold_start_s"]` to the end.

    payout_speed_error_rms: r ω − speed over the constant-speed part of the payout (where
    the plan's reference speed is within 1 % of the set speed): with heave compensation on
    it holds the compensating motion too. reached_depth_m: the payload's mean depth over
    the last `depth_window` s; depth_error_pct: 100 (reached − depth) / depth.
    dynamic_amplification: the run's maximum tension over the static tension at depth;
    hold_dynamic_amplification: the same of the hold's maximum.
    slack_events: how often the top tension falls below the slack line. With a wind, its
    mean and peak speed and mean force over the hold (`common.wind_statistics`).

    A statistic over a window too short for it (`window_note`: `MIN_SAMPLES`, and for the
    hold's the sea's peak period `info["peak_period_s"]`, default 0) is None, and
    `summary["notes"][key]` says why; so is the heave reduction where the crane tip did
    not heave. The summary holds no NaN.
    """
    t = np.asarray(run.t)
    tension = np.asarray(run.signals.tension)[:, 0]
    payload_z = np.asarray(run.state.wire.pos)[:, -1, 2]
    tip_z = np.asarray(run.signals.tip_position)[:, 2]
    winch = run.state.winch
    period = float(info.get("peak_period_s", 0.0))
    hold = t >= info["hold_start_s"] - 1e-9
    window = depth_window(float(t[-1]), info["hold_start_s"], period)
    late = t >= t[-1] - window - 1e-9
    reference_speed = np.asarray(run.state.winch_control.speed)
    steady = reference_speed >= 0.99 * speed
    payout_speed = info["drum_radius_m"] * np.asarray(winch.drum_speed)
    limit = info["slack_limit_n"]
    below = tension < limit
    static = info["static_tension_n"]
    notes = {}

    def over(key, what, mask, value, period=period):
        # value() over the window `mask`, or None with the window's note.
        note = window_note(t, mask, period, what)
        if note is None:
            return value()
        notes[key] = note
        return None

    on_hold = "the hold"
    at_end = f"the depth window (the hold's last {window:.3g} s)"
    reached = over("reached_depth_m", at_end, late, lambda: float(np.mean(payload_z[late])))
    payload_std = over("payload_heave_std_m", on_hold, hold, lambda: float(np.std(payload_z[hold])))
    tip_std = over("tip_heave_std_m", on_hold, hold, lambda: float(np.std(tip_z[hold])))
    hold_max = over("hold_max_tension_kn", on_hold, hold, lambda: float(np.max(tension[hold])))
    summary = {
        "max_tension_kn": float(np.max(tension)) / 1e3,
        "min_tension_kn": float(np.min(tension)) / 1e3,
        "static_tension_kn": static / 1e3,
        "dynamic_amplification": float(np.max(tension)) / static,
        # The run's maximum is mostly the start in air, heavier than at depth by the
        # payload's buoyancy: the hold's own maximum shows the dynamics at depth.
        "hold_max_tension_kn": None if hold_max is None else hold_max / 1e3,
        "hold_dynamic_amplification": None if hold_max is None else hold_max / static,
        "slack_limit_kn": limit / 1e3,
        # Downward crossings of the line (a run that starts below it counts one).
        "slack_events": int(np.count_nonzero(below[1:] & ~below[:-1])) + int(below[0]),
        "slack_sling_ok": bool(np.min(tension) >= limit),
        "reached_depth_m": reached,
        "depth_error_pct": None if reached is None else 100.0 * (reached - depth) / depth,
        "payout_speed_error_rms": over(
            "payout_speed_error_rms",
            "the steady payout (the reference speed within 1 % of the set speed)",
            steady,
            lambda: float(rms(payout_speed[steady] - speed)),
            period=0.0,
        ),
        "payload_heave_std_m": payload_std,
        "tip_heave_std_m": tip_std,
        "heave_reduction": _heave_reduction(payload_std, tip_std),
        "drum_power_rms_kw": float(rms(np.asarray(run.signals.drum_power))) / 1e3,
        "motor_energy_kwh": float(np.asarray(winch.motor_energy)[-1]) / 3.6e6,
        "regenerated_energy_kwh": float(np.asarray(winch.regenerated_energy)[-1]) / 3.6e6,
        **wind_statistics(run, hold),
    }
    # The figures derived from a statistic without a value have none either, for its reason.
    for key, derived in (
        ("hold_max_tension_kn", "hold_dynamic_amplification"),
        ("reached_depth_m", "depth_error_pct"),
    ):
        if key in notes:
            notes[derived] = notes[key]
    if summary["heave_reduction"] is None:
        notes["heave_reduction"] = notes.get(
            "tip_heave_std_m",
            f"the crane tip did not heave over the hold (standard deviation below "
            f"{STILL_TIP:g} m): there is no heave to reduce",
        )
    summary["notes"] = notes
    return summary


def _heave_reduction(payload_std: float | None, tip_std: float | None) -> float | None:
    """1 − payload / tip heave standard deviation; None without both, or a still tip
    (`STILL_TIP`)."""
    if payload_std is None or tip_std is None or not tip_std >= STILL_TIP:
        return None
    return 1.0 - payload_std / tip_std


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
