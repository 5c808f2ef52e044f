"""Ready-made DP runs of a scenario's vessel: station keeping and its manoeuvre.

Each returns the `ClosedLoopRun` and a summary dict (SI units, degrees where the key says).
The vessel and crane are the scenario's, by default without the wire and payload (the
DP runs of the reference carry no load); its sea, current and wind, and its DP: designed
for it unless it gives one (`Scenario.dp_controller`). Both solve with the tight default
tolerances of `solve_closed_loop` and save at their own intervals (`STATION_KEEPING_DT`,
`MANOEUVRE_DT`).
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from ..analysis import band_power, settled, station_keeping_summary, step_metrics, wrap
from ..scenario import Scenario
from ..simulate import simulate_dp
from ..system import VesselModel
from .common import check_wind, station_keeping_dp, wind_statistics

#: Save intervals [s]: the station keeping's resolves the observer's wave band.
STATION_KEEPING_DT = 0.25
MANOEUVRE_DT = 0.5
#: The manoeuvre's settling bands: position [m] and heading [rad].
POSITION_TOLERANCE = 0.5
HEADING_TOLERANCE = float(np.deg2rad(0.5))
#: The set-point's components (N, E, ψ): their names in the summary, and their columns of q.
AXES = (("north", 0), ("east", 1), ("heading", 5))


def observer_wave_ratio(run, dt: float, band=(0.1, 0.3), after: float = 200.0) -> list:
    """Wave-band power of the estimate η̂ over that of the measurement y, for N, E, ψ.

    None for every axis where the settled window (`settled`) is too short to resolve the
    band: shorter than the four Welch segments of 2 / f_low each (80 s for 0.1 Hz), or with
    no measured power in the band.
    """
    t = np.asarray(run.t)
    keep = settled(t, after)
    if t[keep][-1] - t[keep][0] < 4 * 2.0 / band[0]:
        return [None, None, None]
    y = np.asarray(run.signals.measurement)[keep]
    eta = np.asarray(run.signals.eta_hat)[keep]
    ratios = []
    for i in range(3):
        measured = band_power(y[:, i], dt, band)
        ratios.append(band_power(eta[:, i], dt, band) / measured if measured > 0 else None)
    return ratios


def wind_summary(run, after: float = 200.0) -> dict:
    """The wind's figures of a run after `after` s (`common.wind_statistics`: mean and
    peak wind speed at 10 m, mean wind force) and the peak thrust of any thruster [kN]."""
    keep = settled(np.asarray(run.t), after)
    out = wind_statistics(run, keep)
    thrust = np.abs(np.asarray(run.signals.thrust))[keep]
    out["peak_thrust_kn"] = float(np.max(thrust)) / 1e3
    return out


def position_error_rms(run, start, after: float = 200.0) -> float:
    """√(mean(e_N² + e_E²)) [m] of the true position after `after` s."""
    t = np.asarray(run.t)
    err = np.asarray(run.state.q)[settled(t, after)][:, 0:2] - np.asarray(start)[0:2]
    return float(np.sqrt(np.mean(np.sum(err**2, axis=1))))


def without_load(model: VesselModel) -> VesselModel:
    """The model's vessel and crane without its wire and payload."""
    return VesselModel(
        model.multibody, model.hydro, None, model.tip, model.crane_pose, model.windage
    )


def _dp_run(scenario: Scenario, ctrl, duration, dt, progress, load):
    """The run of `scenario`'s vessel (with its wire only if `load`) under `ctrl` in its
    sea, current and wind, saved every dt [s]."""
    if not duration > 0:
        raise ValueError(f"duration must be > 0 s, got {duration}")
    check_wind(scenario)
    model = scenario.model if load else without_load(scenario.model)
    ts = jnp.arange(0.0, duration + dt / 2, dt)
    return simulate_dp(model, scenario.environment(), ctrl, ts, progress=progress)


def run_station_keeping(
    scenario: Scenario,
    duration: float = 1000.0,
    progress: bool = False,
    after: float = 200.0,
    load: bool = False,
):
    """The scenario's vessel (crane; its wire and payload only with `load`) holding the
    scenario's start (`station_keeping_dp`: its schedule's steps left out) in its sea,
    current and wind, for `duration` [s]. `after`: the start of the summary window [s]."""
    dt = STATION_KEEPING_DT
    ctrl = station_keeping_dp(scenario)
    run = _dp_run(scenario, ctrl, duration, dt, progress, load)
    summary = station_keeping_summary(run, ctrl.start, after)
    summary["position_error_rms_m"] = position_error_rms(run, ctrl.start, after)
    summary.update(wind_summary(run, after))
    summary["observer_wave_band_ratio"] = observer_wave_ratio(run, dt, after=after)
    return run, summary


def manoeuvre_steps(ctrl, duration: float) -> list[tuple[str, int, float, float, float]]:
    """The set-point steps of the DP's schedule, one per component a step moves: (name,
    column of q, target [m or rad], start [s], end [s]: the next step's time, or
    `duration`). A component that steps again is named with its count (north_2, …)."""
    times = [float(x) for x in np.asarray(ctrl.schedule.times)]
    targets = np.asarray(ctrl.schedule.targets, dtype=float)
    previous = np.asarray(ctrl.start, dtype=float)
    steps, seen = [], {}
    for k, (start, target) in enumerate(zip(times, targets, strict=True)):
        end = times[k + 1] if k + 1 < len(times) else duration
        for i, (name, column) in enumerate(AXES):
            moved = wrap(target[i] - previous[i]) if name == "heading" else target[i] - previous[i]
            if moved == 0.0:
                continue
            seen[name] = seen.get(name, 0) + 1
            label = name if seen[name] == 1 else f"{name}_{seen[name]}"
            steps.append((label, column, float(target[i]), start, end))
        previous = target
    return steps


def run_manoeuvre(
    scenario: Scenario,
    duration: float = 2500.0,
    progress: bool = False,
    load: bool = False,
):
    """The scenario's DP manoeuvre (its schedule's set-point steps; the reference's is
    MODEL.md §13's: +80 m N, +20 m E, heading −25° → +25°) in its sea, current and wind.

    The summary has each step's overshoot and settling time (`manoeuvre_steps`: over its
    time until the next step; settled within `POSITION_TOLERANCE` or
    `HEADING_TOLERANCE`), the energy, and with a wind its figures (`wind_summary`) over
    the whole run. ValueError for a scenario without a schedule."""
    if scenario.dp is None and scenario.schedule is None:
        raise ValueError("the manoeuvre needs the scenario's schedule (scenario.schedule is None)")
    dt = MANOEUVRE_DT
    ctrl = scenario.dp_controller()
    run = _dp_run(scenario, ctrl, duration, dt, progress, load)
    t = np.asarray(run.t)
    q = np.asarray(run.state.q)
    summary = {}
    for name, column, target, start, end in manoeuvre_steps(ctrl, duration):
        heading = column == 5
        keep = t < end
        x = wrap(q[keep, column]) if heading else q[keep, column]
        tol = HEADING_TOLERANCE if heading else POSITION_TOLERANCE
        overshoot, settling = step_metrics(t[keep], x, target, start, tol)
        scale = np.rad2deg(1.0) if heading else 1.0
        unit = "deg" if heading else "m"
        summary[f"{name}_overshoot_{unit}"] = overshoot * scale
        summary[f"{name}_settling_s"] = settling
    summary["energy_kwh"] = float(np.asarray(run.state.energy)[-1]) / 3.6e6
    if scenario.wind is not None:
        # The manoeuvre has no settled window: the wind's figures are of the whole run.
        summary.update(wind_summary(run, after=0.0))
    return run, summary
