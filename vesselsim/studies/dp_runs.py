"""Ready-made DP runs of the reference vessel: station keeping and the case-study manoeuvre.

Each returns the `ClosedLoopRun` and a summary dict (SI units, degrees where the key says).
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from ..analysis import band_power, settled, station_keeping_summary, step_metrics, wrap
from ..reference import (
    SEA_FROM_DEG,
    SEA_HS,
    SEA_TP,
    case_study_schedule,
    default_dp_controller,
    reference_environment,
    reference_model,
)
from ..simulate import simulate_dp
from .case_study import wind_statistics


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
    """The wind's figures of a run after `after` s (`case_study.wind_statistics`: mean and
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


def _dp_run(
    duration, dt, seed, hs, tp, waves_from_deg, wind_speed, wind_from_deg, wind_feedforward,
    gusts, progress, schedule,
):  # fmt: skip
    """(DP controller, run) of the reference vessel in the reference sea and current, with
    the wind and the controller's `schedule` (None: station keeping), saved every dt [s]."""
    model = reference_model()
    env = reference_environment(seed, hs, tp, waves_from_deg, wind_speed, wind_from_deg, gusts)
    ctrl = default_dp_controller(
        tp=tp, schedule=schedule, wind_feedforward=wind_feedforward and wind_speed is not None
    )
    ts = jnp.arange(0.0, duration + dt / 2, dt)
    return ctrl, simulate_dp(model, env, ctrl, ts, progress=progress)


def run_station_keeping(
    duration=1000.0,
    seed=0,
    hs=SEA_HS,
    tp=SEA_TP,
    waves_from_deg=SEA_FROM_DEG,
    progress=False,
    wind_speed=None,
    wind_from_deg=None,
    wind_feedforward=True,
    after=200.0,
    gusts=True,
):
    """The reference vessel (crane, no load) holding N = 0, E = 0, ψ = −25°, in a JONSWAP
    sea (hs [m], tp [s], waves from `waves_from_deg`, compass) and the reference current.

    wind_speed: the NPD wind's mean speed at 10 m [m/s] (None: no wind), from
    `wind_from_deg` (compass; default where the waves come from), with its gusts unless
    `gusts` is False; `wind_feedforward` switches the DP's wind feed-forward. `after`: the
    start of the summary window [s].
    """
    dt = 0.25
    ctrl, run = _dp_run(
        duration, dt, seed, hs, tp, waves_from_deg, wind_speed, wind_from_deg, wind_feedforward,
        gusts, progress, schedule=None,
    )  # fmt: skip
    summary = station_keeping_summary(run, ctrl.start, after)
    summary["position_error_rms_m"] = position_error_rms(run, ctrl.start, after)
    summary.update(wind_summary(run, after))
    summary["observer_wave_band_ratio"] = observer_wave_ratio(run, dt, after=after)
    return run, summary


def run_manoeuvre(
    duration=2500.0,
    seed=0,
    hs=SEA_HS,
    tp=SEA_TP,
    waves_from_deg=SEA_FROM_DEG,
    progress=False,
    wind_speed=None,
    wind_from_deg=None,
    wind_feedforward=True,
    gusts=True,
):
    """The case-study manoeuvre of MODEL.md §13: +80 m N, +20 m E, heading −25° → +25°,
    in the sea state and wind given as for `run_station_keeping`. With a wind the summary
    has its figures (`wind_summary`) over the whole run."""
    dt = 0.5
    ctrl, run = _dp_run(
        duration, dt, seed, hs, tp, waves_from_deg, wind_speed, wind_from_deg, wind_feedforward,
        gusts, progress, schedule=case_study_schedule(),
    )  # fmt: skip
    t = np.asarray(run.t)
    q = np.asarray(run.state.q)
    steps = {
        "north": (0, 80.0, 100.0, 0.5),
        "east": (1, 20.0, 1100.0, 0.5),
        "heading": (5, np.deg2rad(25.0), 1600.0, np.deg2rad(0.5)),
    }
    summary = {}
    for name, (i, target, start, tol) in steps.items():
        end = {"north": 1100.0, "east": 1600.0, "heading": duration}[name]
        keep = t < end
        x = q[keep, i] if name != "heading" else wrap(q[keep, i])
        overshoot, settling = step_metrics(t[keep], x, target, start, tol)
        scale = np.rad2deg(1.0) if name == "heading" else 1.0
        unit = "deg" if name == "heading" else "m"
        summary[f"{name}_overshoot_{unit}"] = overshoot * scale
        summary[f"{name}_settling_s"] = settling
    summary["energy_kwh"] = float(np.asarray(run.state.energy)[-1]) / 3.6e6
    if wind_speed is not None:
        # The manoeuvre has no settled window: the wind's figures are of the whole run.
        summary.update(wind_summary(run, after=0.0))
    return run, summary
