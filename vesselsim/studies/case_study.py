"""The case study of MODEL.md §13: the DP manoeuvre, loaded and unloaded.

Both cases use the same controllers (DP, observer, thrust control and crane drives), tuned
on the unloaded vessel. They differ only in the wire's `attached` leaf (1 loaded, 0
unloaded, `Scenario.case`) and in their initial static pose. Each case is its own solve,
one after the other (they share one compilation), with its own steps and real-time factor:
an adaptive solve of a vmap batch takes the smallest step of any member. What is simulated
is the `Scenario`'s (`vesselsim.reference.reference_scenario()` for the paper's): the
model with its wire and payload, the sea, current and wind, the DP and its schedule, the
crane design and the solver's settings.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np

from ..analysis import band_power, rms, wrap
from ..control.crane import CraneController, default_crane_controller
from ..programs import stored_program
from ..scenario import Layout, Scenario
from ..simulate import canonical, default_solver, solve_closed_loop, solver_name
from ..system import ClosedLoopRun, DPController, initial_closed_loop_state
from . import validity
from .common import check_wind, wetted_surface, wind_parameters, wind_statistics
from .timing import timed_chunks

CASES = ("loaded", "unloaded")
#: Analysis window of the summary statistics [s] (MODEL.md §13, Fig. 19).
WINDOW = (2500.0, 3000.0)
#: Frequency band of the roll-damping comparison [Hz].
ROLL_BAND = (0.1, 0.5)
#: The most chunks a case's solve is cut into, and the save intervals a chunk aims at
#: (50 s at 0.5 s): a chunk's dispatch and check cost about 0.1 s.
MAX_CHUNKS = 30
CHUNK_INTERVALS = 100


@dataclass
class CaseStudyResult:
    """Per-case runs (`ClosedLoopRun`, leading axis time) and the summary dict per case.

    `info` holds the run's parameters and timings (solver, steps, wall and compile time).
    layout: the names of the thrusters and crane joints (the scenario's; None: numbered
    from the runs' shapes). scenario: what was simulated.
    """

    runs: dict[str, ClosedLoopRun]
    summary: dict[str, dict]
    info: dict = field(default_factory=dict)
    controller: DPController | None = None
    crane: CraneController | None = None
    layout: Layout | None = None
    scenario: Scenario | None = None


def _check_inputs(cases, duration, dt):
    unknown = [c for c in cases if c not in CASES]
    if unknown or not cases:
        raise ValueError(f"cases must be a non-empty subset of {list(CASES)}, got {list(cases)}")
    if not duration > 0:
        raise ValueError(f"duration must be > 0 s, got {duration}")
    if not 0 < dt <= duration:
        raise ValueError(f"dt (save interval) must be in (0, duration], got {dt}")


def case_crane(scenario: Scenario, dp: DPController) -> CraneController:
    """The crane drives of the case study: `default_crane_controller` at the unloaded
    static pose (tuned on the unloaded vessel), with the scenario's `crane_design` applied
    where it has one."""
    unloaded = scenario.case(False)
    q_unloaded = initial_closed_loop_state(unloaded, dp).q
    crane = default_crane_controller(unloaded.multibody, q_unloaded[6:])
    if scenario.crane_design is not None:
        from ..control.crane import joint_inertia
        from ..control.design import apply_crane_design, check_crane_design

        check_crane_design(scenario.crane_design, crane.setpoint.shape[0])
        inertia = joint_inertia(unloaded.multibody, crane.setpoint)
        crane = apply_crane_design(scenario.crane_design, crane, inertia)
    return crane


def run_case_study(
    scenario: Scenario,
    cases=CASES,
    duration: float = 3000.0,
    progress: bool = True,
) -> CaseStudyResult:
    """Run the case study of `scenario`; returns the runs and the summary (see
    `summarise`).

    cases: any of "loaded", "unloaded" (`Scenario.case`). duration [s]. The DP is
    `scenario.dp_controller()`; the crane drives `case_crane`'s. The solver's tolerances
    and save interval are `scenario.solver`'s (`WireIMEX`: KenCarp5 IMEX, wire implicit).
    Its default 3e-4: on 600 s of the loaded case (benchmarks/accuracy_case_study.py) its
    steps are the save interval's halves, 0.25 s, as at 2e-4, with a roll error of
    1.6e-5° against a tight solve; at 5e-4 the roll error is 8 times that for 4 % fewer
    steps.
    """
    if isinstance(cases, str):
        cases = (cases,)
    cases = tuple(cases)
    rtol, atol, dt = scenario.solver.rtol, scenario.solver.atol, scenario.solver.dt
    _check_inputs(cases, duration, dt)
    check_wind(scenario)
    env = scenario.environment()
    dp = scenario.dp_controller()
    models = [scenario.case(c == "loaded") for c in cases]
    crane = case_crane(scenario, dp)
    # The feed-forward's anemometer filter starts on the reading at t = 0.
    states = [initial_closed_loop_state(m, dp, None, crane, env=env) for m in models]
    ts = jnp.arange(0.0, duration + dt / 2, dt)
    tol = jnp.asarray([rtol, atol])
    # The tolerances reach the solver inside the solve (`with_tolerances`, array leaves),
    # so every rtol and atol shares one compilation.
    solver = default_solver(models[0])

    # One case per solve: in a vmapped adaptive solve every case would take the smallest
    # step of any (the unloaded case needs a quarter of the loaded case's steps).
    per_case, steps, timing = {}, {}, {}
    start = time.perf_counter()
    for case, model, state in zip(cases, models, states, strict=True):
        model, env_c, dp_c, state, crane_c = canonical((model, env, dp, state, crane))

        def solve(s, t, model=model, env_c=env_c, dp_c=dp_c, crane_c=crane_c):
            return _solve_case(model, env_c, dp_c, s, t, crane_c, tol, solver)

        # Chunks of ≥ 100 saves (50 s) where the run allows, at least two.
        least = min(CHUNK_INTERVALS, (ts.shape[0] - 1) // 2)
        timed = timed_chunks(
            solve,
            state,
            ts,
            most=MAX_CHUNKS,
            least_length=least,
            progress=progress,
            label=f"the {case} case's solve",
        )
        per_case[case] = timed.run
        steps[case] = int(np.asarray(timed.run.num_steps))
        timing[case] = dict(
            wall_time_s=timed.wall_time_s,
            compile_time_s=timed.compile_time_s,
            stepping_time_s=timed.stepping_time_s,
            real_time_factor=float(duration) / timed.stepping_time_s,
        )
    wall = time.perf_counter() - start
    stepping_total = sum(t["stepping_time_s"] for t in timing.values())
    sea, wire = scenario.sea, scenario.model.wire
    info = dict(
        cases=list(cases),
        duration_s=float(duration),
        seed=int(sea.seed),
        hs_m=float(sea.hs),
        tp_s=float(sea.tp),
        waves_from_deg=float(sea.waves_from_deg),
        wetted=wetted_surface(scenario.model),
        **wind_parameters(scenario, dp),
        payload_mass_kg=None if wire is None else float(wire.payload.mass),
        wire_length_m=None if wire is None else float(wire.length),
        save_interval_s=float(dt),
        solver=solver_name(solver),
        rtol=float(rtol),
        atol=float(atol),
        wall_time_s=wall,
        compile_time_s=float(sum(t["compile_time_s"] for t in timing.values())),
        real_time_factor=float(duration) * len(cases) / stepping_total,
        steps=steps,
        per_case=timing,
        jax_version=jax.__version__,
        backend=jax.default_backend(),
    )
    summary = {c: summarise(per_case[c], loaded=(c == "loaded"), dt=dt) for c in cases}
    sea_checks = validity.sea_entries(sea.hs, sea.tp, sea.gamma)
    for c, model in zip(cases, models, strict=True):
        summary[c].update(timing[c], solver=info["solver"], steps=steps[c])
        summary[c]["validity"] = sea_checks + validity.run_entries(per_case[c], model.hydro.hull)
    return CaseStudyResult(per_case, summary, info, dp, crane, scenario.layout, scenario)


def _solve_one_case(model, env, dp, state, ts, crane, tol, solver):
    """`solve_closed_loop` of one case, tolerances as array leaves (one compilation for any)."""
    return solve_closed_loop(
        model, env, dp, state, ts, crane, solver=solver, rtol=tol[0], atol=tol[1]
    )


# Kept across processes with its tracing (`vesselsim.programs`) where the CLI's cache is on.
_solve_case = stored_program(_solve_one_case, "case_study_solve")


def summarise(run: ClosedLoopRun, loaded: bool, dt: float, window=WINDOW) -> dict:
    """The summary.json figures of one case (SI; `_deg` keys in degrees).

    Window statistics over `window` (clipped to the run); energy and peak power over the
    whole run; crane joint errors q_c − q_cd RMS over the whole run. A run with a wind
    adds the window's mean and peak wind speed at 10 m [m/s] and mean wind force on the
    vessel, body X, Y [kN] and N [kN·m].
    """
    t = np.asarray(run.t)
    keep = (t >= window[0]) & (t <= window[1])
    if keep.sum() < 16:  # a shortened run: use its last sixth
        keep = t >= t[-1] - (t[-1] - t[0]) / 6.0
    q = np.asarray(run.state.q)
    omega = np.asarray(run.signals.omega)
    eta_d = np.asarray(run.signals.eta_d)
    roll = q[keep, 3]
    power = np.sum(np.abs(np.asarray(run.signals.power)), axis=1)
    crane_error = q[:, 6:] - np.asarray(run.signals.crane_reference)
    out = {
        "roll_mean_deg": float(np.rad2deg(np.mean(roll))),
        "roll_std_deg": float(np.rad2deg(np.std(roll))),
        "yaw_error_std_deg": float(np.rad2deg(np.std(wrap(q[keep, 5] - eta_d[keep, 2])))),
        "yaw_rate_std_deg_s": float(np.rad2deg(np.std(omega[keep, 5]))),
        "north_error_rms_m": float(rms(q[keep, 0] - eta_d[keep, 0])),
        "east_error_rms_m": float(rms(q[keep, 1] - eta_d[keep, 1])),
        "energy_kwh": float(np.asarray(run.state.energy)[-1]) / 3.6e6,
        "peak_power_kw": float(np.max(power)) / 1e3,
        # Welch with 4 segments needs ≥ 4 samples per segment; short runs use one.
        "roll_band_power_0p1_0p5hz": band_power(roll, dt, ROLL_BAND, 4 if roll.size >= 64 else 1),
        "crane_joint_error_rms_deg": [float(v) for v in np.rad2deg(rms(crane_error))],
        "window_s": [float(t[keep][0]), float(t[keep][-1])],
    }
    out.update(wind_statistics(run, keep))
    if loaded:
        tension = np.linalg.norm(np.asarray(run.signals.tip_force), axis=1)[keep]
        out["tension_mean_kn"] = float(np.mean(tension)) / 1e3
        out["tension_std_kn"] = float(np.std(tension)) / 1e3
    return out
