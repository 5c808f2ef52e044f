"""The case study of MODEL.md §13: the DP manoeuvre, loaded and unloaded, in one batch.

Both cases use the same controllers (DP, observer, thrust control and crane drives), tuned
on the unloaded vessel. They differ only in the wire's `attached` leaf (1 loaded, 0
unloaded) and in their initial static pose, so they run as one `vmap` batch: one compiled
IMEX solve advancing both.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from .analysis import band_power, rms, wrap
from .closed_loop import (
    ClosedLoopRun,
    DPController,
    _chunks,
    _join,
    _progress_bar,
    check_run,
    default_dp_controller,
    default_solver,
    initial_closed_loop_state,
    solve_closed_loop,
)
from .control.reference_filter import case_study_initial, case_study_schedule
from .crane_wire import CraneController, default_crane_controller
from .dp_runs import reference_environment
from .reference import SEA_HS, SEA_TP
from .simulate import _canonical
from .system import reference_model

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


def _check_inputs(cases, duration, hs, tp, dt):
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


def run_case_study(
    cases=CASES,
    duration: float = 3000.0,
    seed: int = 0,
    hs: float = SEA_HS,
    tp: float = SEA_TP,
    heading_deg: float = 0.0,
    dt: float = 0.5,
    progress: bool = True,
    dp: DPController | None = None,
    rtol: float = 1e-4,
    atol: float = 1e-4,
    crane_design=None,
) -> CaseStudyResult:
    """Run the case study; returns the runs and the summary (see `summarise`).

    cases: any of "loaded", "unloaded". duration [s], seed (sea-state phases), hs [m],
    tp [s], heading_deg: waves from [deg, compass], dt: save interval [s]. dp: the DP
    controller (default: `default_dp_controller` with the §13 schedule). rtol, atol: the
    solver tolerances (KenCarp4 IMEX, wire implicit). crane_design: a
    `vesselsim.crane_gains.CraneDesign` for the crane drives and reference model (default:
    `default_crane_controller`'s gains).
    """
    cases = tuple(cases)
    _check_inputs(cases, duration, hs, tp, dt)
    env = reference_environment(seed, hs, tp, heading_deg)
    if dp is None:
        dp = default_dp_controller(
            tp=tp, schedule=case_study_schedule(), start=case_study_initial()
        )
    models = [reference_model(wire=1.0 if c == "loaded" else 0.0) for c in cases]
    # Tuned on the unloaded case: the crane gains come from the unloaded static pose.
    q_unloaded = initial_closed_loop_state(reference_model(wire=0.0), dp).q
    crane = default_crane_controller(models[0].multibody, q_unloaded[6:])
    if crane_design is not None:
        from .crane_gains import apply_crane_design, check_crane_design, joint_inertia

        check_crane_design(crane_design, crane.setpoint.shape[0])
        inertia = joint_inertia(models[0].multibody, crane.setpoint)
        crane = apply_crane_design(crane_design, crane, inertia)
    states = [initial_closed_loop_state(m, dp, None, crane) for m in models]
    stack = lambda *xs: jnp.stack(xs)  # noqa: E731
    model_b = jax.tree_util.tree_map(stack, *models)
    state_b = jax.tree_util.tree_map(stack, *states)
    model_b, env, dp, state_b, crane = _canonical((model_b, env, dp, state_b, crane))

    ts = jnp.arange(0.0, duration + dt / 2, dt)
    tol = jnp.asarray([rtol, atol])
    # Chosen here from the concrete rtol: inside the solve it is an array leaf.
    solver = default_solver(models[0], rtol)

    def solve(m, s, t):
        return _solve_batch(m, env, dp, s, t, crane, tol, solver)

    count = _chunks(ts.shape[0] - 1, most=30)
    length = (ts.shape[0] - 1) // count
    bar = _progress_bar(float(ts[-1])) if progress else None
    runs, times = [], []
    start = time.perf_counter()
    state = state_b
    for i in range(count):
        chunk = ts[i * length : (i + 1) * length + 1]
        tick = time.perf_counter()
        run = jax.block_until_ready(solve(model_b, state, chunk))
        times.append(time.perf_counter() - tick)
        check_run(run, float(chunk[0]))
        state = jax.tree_util.tree_map(lambda x: x[:, -1], run.state)
        runs.append(run)
        if bar is not None:
            bar.update(float(chunk[-1] - chunk[0]))
    if bar is not None:
        bar.close()
    wall = time.perf_counter() - start
    # Equal chunks share one compilation: the first chunk's extra time is the compile.
    compile_time = times[0] - float(np.median(times[1:])) if count > 1 else float("nan")
    joined = _join(runs, axis=1)
    per_case = {
        c: jax.tree_util.tree_map(lambda x, i=i: np.asarray(x[i]), joined)
        for i, c in enumerate(cases)
    }
    steps = {
        c: int(np.sum([np.asarray(r.num_steps)[i] for r in runs])) for i, c in enumerate(cases)
    }
    info = dict(
        cases=list(cases),
        duration_s=float(duration),
        seed=int(seed),
        hs_m=float(hs),
        tp_s=float(tp),
        heading_deg=float(heading_deg),
        save_interval_s=float(dt),
        solver=_solver_name(solver),
        rtol=float(rtol),
        atol=float(atol),
        wall_time_s=wall,
        compile_time_s=compile_time,
        real_time_factor=float(duration) * len(cases) / (wall - max(compile_time, 0.0)),
        steps=steps,
        jax_version=jax.__version__,
        backend=jax.default_backend(),
    )
    summary = {c: summarise(per_case[c], loaded=(c == "loaded"), dt=dt) for c in cases}
    for c in cases:
        summary[c].update(
            wall_time_s=wall,
            compile_time_s=compile_time,
            real_time_factor=info["real_time_factor"],
            solver=info["solver"],
            steps=steps[c],
        )
    return CaseStudyResult(per_case, summary, info, dp, crane)


def _solver_name(solver) -> str:
    finder = getattr(solver, "root_finder", None)
    kind = "Newton" if isinstance(finder, optx.Newton) else "chord"
    return f"{type(solver).__name__} IMEX (wire implicit, {kind})"


@eqx.filter_jit
def _solve_batch(models, env, dp, states, ts, crane, tol, solver):
    """`solve_closed_loop` vmapped over the cases (models and initial states)."""

    def one(model, state):
        return solve_closed_loop(
            model, env, dp, state, ts, crane, solver=solver, rtol=tol[0], atol=tol[1]
        )

    return jax.vmap(one)(models, states)


def summarise(run: ClosedLoopRun, loaded: bool, dt: float, window=WINDOW) -> dict:
    """The summary.json figures of one case (SI; `_deg` keys in degrees).

    Window statistics over `window` (clipped to the run); energy and peak power over the
    whole run; crane joint errors q_c − q_cd RMS over the whole run.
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
    if loaded:
        tension = np.linalg.norm(np.asarray(run.signals.tip_force), axis=1)[keep]
        out["tension_mean_kn"] = float(np.mean(tension)) / 1e3
        out["tension_std_kn"] = float(np.std(tension)) / 1e3
    return out
