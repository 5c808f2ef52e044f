"""The case study of MODEL.md §13: the DP manoeuvre, loaded and unloaded.

Both cases use the same controllers (DP, observer, thrust control and crane drives), tuned
on the unloaded vessel. They differ only in the wire's `attached` leaf (1 loaded, 0
unloaded) and in their initial static pose. Each case is its own solve, one after the
other (they share one compilation), with its own steps and real-time factor: an adaptive
solve of a vmap batch takes the smallest step of any member. The payload and wire are
parameters (`PayloadParams`, `WireParams`): `run_case_study(payload=..., wire_length=...)`.
A wind (`run_case_study(wind_speed=...)`) blows on both cases alike.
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
from ..reference import (
    SEA_FROM_DEG,
    SEA_GAMMA,
    SEA_HS,
    SEA_TP,
    WETTED,
    WIRE_LENGTH,
    case_study_initial,
    case_study_schedule,
    default_dp_controller,
    reference_environment,
    reference_model,
    reference_payload,
    reference_wire,
)
from ..simulate import (
    canonical,
    default_solver,
    run_in_chunks,
    solve_closed_loop,
    solver_name,
)
from ..system import ClosedLoopRun, DPController, initial_closed_loop_state
from ..user_input import compass
from ..wire import PayloadParams
from . import validity

CASES = ("loaded", "unloaded")
#: Analysis window of the summary statistics [s] (MODEL.md §13, Fig. 19).
WINDOW = (2500.0, 3000.0)
#: Frequency band of the roll-damping comparison [Hz].
ROLL_BAND = (0.1, 0.5)


@dataclass
class CaseStudyResult:
    """Per-case runs (`ClosedLoopRun`, leading axis time) and the summary dict per case.

    `info` holds the run's parameters and timings (solver, steps, wall and compile time).
    """

    runs: dict[str, ClosedLoopRun]
    summary: dict[str, dict]
    info: dict = field(default_factory=dict)
    controller: DPController | None = None
    crane: CraneController | None = None


def wind_parameters(wind_speed, wind_from_deg, waves_from_deg, dp, gusts) -> dict:
    """The wind of a run as its `info` records it: wind_speed_m_s (0.0 for none),
    wind_from_deg (compass, wrapped into [0, 360); the waves' where not given; None
    without a wind), wind_feedforward (whether `dp` feeds the wind forward) and gusts."""
    if wind_speed is None:
        return dict(wind_speed_m_s=0.0, wind_from_deg=None, wind_feedforward=False, gusts=False)
    return dict(
        wind_speed_m_s=float(wind_speed),
        wind_from_deg=compass(waves_from_deg if wind_from_deg is None else wind_from_deg),
        wind_feedforward=dp.wind is not None,
        gusts=bool(gusts),
    )


def wind_statistics(run, keep) -> dict:
    """The wind over the samples `keep` (a mask of the run's times): mean and peak speed at
    10 m [m/s] and the mean wind force on the vessel, body X, Y [kN] and N [kN·m]; empty
    for a run without a wind."""
    if getattr(run.signals, "wind_speed", None) is None:
        return {}
    speed = np.asarray(run.signals.wind_speed)[keep]
    force = np.mean(np.asarray(run.signals.wind_force)[keep], axis=0)
    return {
        "wind_speed_mean_m_s": float(np.mean(speed)),
        "wind_speed_max_m_s": float(np.max(speed)),
        "wind_force_mean_kn": [float(x) / 1e3 for x in force],
    }


def check_wind(wind_speed, wind_from_deg) -> None:
    """wind_speed [m/s] None or finite and >= 0, wind_from_deg [deg] None or finite;
    ValueError naming the argument."""
    if wind_speed is not None and not 0 <= wind_speed < np.inf:
        raise ValueError(f"wind_speed must be >= 0 m/s and finite (or None), got {wind_speed}")
    if wind_from_deg is not None and not np.isfinite(wind_from_deg):
        raise ValueError(f"wind_from_deg must be finite (or None), got {wind_from_deg}")


def _check_inputs(cases, duration, hs, tp, dt, wire_length, wetted):
    if wetted not in WETTED:
        raise ValueError(f"wetted must be one of {list(WETTED)}, got {wetted!r}")
    unknown = [c for c in cases if c not in CASES]
    if unknown or not cases:
        raise ValueError(f"cases must be a non-empty subset of {list(CASES)}, got {list(cases)}")
    if not duration > 0:
        raise ValueError(f"duration must be > 0 s, got {duration}")
    if not hs >= 0:
        raise ValueError(f"hs (significant wave height) must be >= 0 m, got {hs}")
    if not tp > 0:
        raise ValueError(f"tp (peak period) must be > 0 s, got {tp}")
    if not 0 < dt <= duration:
        raise ValueError(f"dt (save interval) must be in (0, duration], got {dt}")
    if not 0 < wire_length < np.inf:
        raise ValueError(f"wire_length must be > 0 m and finite, got {wire_length}")


def run_case_study(
    cases=CASES,
    duration: float = 3000.0,
    seed: int = 0,
    hs: float = SEA_HS,
    tp: float = SEA_TP,
    waves_from_deg: float = SEA_FROM_DEG,
    dt: float = 0.5,
    progress: bool = True,
    dp: DPController | None = None,
    rtol: float = 3e-4,
    atol: float = 3e-4,
    crane_design=None,
    payload: PayloadParams | None = None,
    wire_length: float = WIRE_LENGTH,
    wetted: str = "bottom",
    wind_speed: float | None = None,
    wind_from_deg: float | None = None,
    wind_feedforward: bool = True,
    gusts: bool = True,
) -> CaseStudyResult:
    """Run the case study; returns the runs and the summary (see `summarise`).

    cases: any of "loaded", "unloaded". duration [s], seed (sea-state phases), hs [m],
    tp [s], waves_from_deg: waves from [deg, compass], dt: save interval [s]. dp: the DP
    controller (default: `default_dp_controller` with the §13 schedule). rtol, atol: the
    solver tolerances (`WireIMEX`: KenCarp5 IMEX, wire implicit). The default 3e-4: on
    600 s of the loaded case (benchmarks/accuracy_case_study.py) its steps are the save
    interval's halves, 0.25 s, as at 2e-4, with a roll error of 1.6e-5° against a tight
    solve; at 5e-4 the roll error is 8 times that for 4 % fewer steps. crane_design: a
    `vesselsim.CraneDesign` for the crane drives and reference model (default:
    `default_crane_controller`'s gains). payload: the load on the wire (default:
    `reference_payload()`, 100 t of steel); wire_length: the wire's unstretched length [m].
    wetted: where the wave pressure acts, "bottom" (the paper's, MODEL.md §8) or "hull"
    (the whole wetted box; `vesselsim.reference.WETTED`). wind_speed: the NPD wind's mean
    speed at 10 m [m/s] (None: no wind), from `wind_from_deg` (compass; default where the
    waves come from), with its gusts unless `gusts` is False; wind_feedforward: the
    default DP feeds the anemometer's wind forward (a `dp` given is used as it is).
    """
    if isinstance(cases, str):
        cases = (cases,)
    cases = tuple(cases)
    _check_inputs(cases, duration, hs, tp, dt, wire_length, wetted)
    check_wind(wind_speed, wind_from_deg)
    payload = reference_payload() if payload is None else payload
    if not isinstance(payload, PayloadParams):
        raise ValueError(f"payload must be a PayloadParams, got {type(payload).__name__}")
    env = reference_environment(seed, hs, tp, waves_from_deg, wind_speed, wind_from_deg, gusts)
    if dp is None:
        dp = default_dp_controller(
            tp=tp,
            schedule=case_study_schedule(),
            start=case_study_initial(),
            wind_feedforward=wind_feedforward and wind_speed is not None,
        )

    def wire(attached):
        return reference_wire(attached=attached, payload=payload, length=wire_length)

    models = [
        reference_model(wire=wire(1.0 if c == "loaded" else 0.0), wetted=wetted) for c in cases
    ]
    # Tuned on the unloaded case: the crane gains come from the unloaded static pose.
    q_unloaded = initial_closed_loop_state(reference_model(wire=wire(0.0), wetted=wetted), dp).q
    crane = default_crane_controller(models[0].multibody, q_unloaded[6:])
    if crane_design is not None:
        from ..control.crane import joint_inertia
        from ..control.design import apply_crane_design, check_crane_design

        check_crane_design(crane_design, crane.setpoint.shape[0])
        inertia = joint_inertia(models[0].multibody, crane.setpoint)
        crane = apply_crane_design(crane_design, crane, inertia)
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

        times = []
        tick = time.perf_counter()
        # Chunks of ≥ 100 saves (50 s) where the run allows, at least two: a chunk's
        # dispatch and check cost ~0.1 s, and the second chunk's time separates the compile.
        least = min(100, (ts.shape[0] - 1) // 2)
        run = run_in_chunks(
            solve, state, ts, progress=progress, most=30, least_length=least, timings=times
        )
        wall = time.perf_counter() - tick
        # Equal chunks share one compilation: the first chunk's extra time is the compile.
        # A case that reuses an earlier case's program has none (its first chunk can even be
        # the quicker one: the spread of chunk times is not a negative compile).
        extra = times[0] - float(np.median(times[1:])) if len(times) > 1 else float("nan")
        compile_time = max(extra, 0.0) if np.isfinite(extra) else extra
        stepping = wall - compile_time if np.isfinite(compile_time) else wall
        per_case[case] = jax.tree_util.tree_map(np.asarray, run)
        steps[case] = int(np.asarray(run.num_steps))
        timing[case] = dict(
            wall_time_s=wall,
            compile_time_s=compile_time,
            stepping_time_s=stepping,
            real_time_factor=float(duration) / stepping,
        )
    wall = time.perf_counter() - start
    stepping_total = sum(t["stepping_time_s"] for t in timing.values())
    info = dict(
        cases=list(cases),
        duration_s=float(duration),
        seed=int(seed),
        hs_m=float(hs),
        tp_s=float(tp),
        waves_from_deg=float(waves_from_deg),
        wetted=wetted,
        **wind_parameters(wind_speed, wind_from_deg, waves_from_deg, dp, gusts),
        payload_mass_kg=float(payload.mass),
        wire_length_m=float(wire_length),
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
    sea = validity.sea_entries(hs, tp, SEA_GAMMA)
    for c, model in zip(cases, models, strict=True):
        summary[c].update(timing[c], solver=info["solver"], steps=steps[c])
        summary[c]["validity"] = sea + validity.run_entries(per_case[c], model.hydro.hull)
    return CaseStudyResult(per_case, summary, info, dp, crane)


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
