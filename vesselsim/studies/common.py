"""What the studies share: a scenario's wind and wetted surface as their records state them,
the wind's statistics over a run, and the DP that holds a scenario's station.

Every study (`case_study`, `dp_runs`, `lowering`) is a function of a `Scenario`
(`vesselsim.scenario`); these helpers read it, and decide nothing of what is simulated.
"""

from __future__ import annotations

import numpy as np

from ..hydro.waves import BottomGrid, WettedBox
from ..scenario import Scenario
from ..system import DPController, VesselModel
from ..user_input import compass


def wind_parameters(scenario: Scenario, dp: DPController) -> dict:
    """The wind of a run as its records state it: wind_speed_m_s (0.0 for none),
    wind_from_deg (compass, wrapped into [0, 360); the waves' where the wind names none;
    None without a wind), wind_feedforward (whether `dp` feeds the wind forward) and
    gusts."""
    wind = scenario.wind
    if wind is None:
        return dict(wind_speed_m_s=0.0, wind_from_deg=None, wind_feedforward=False, gusts=False)
    towards = scenario.sea.waves_from_deg if wind.from_deg is None else wind.from_deg
    return dict(
        wind_speed_m_s=float(wind.speed),
        wind_from_deg=compass(towards),
        wind_feedforward=dp.wind is not None,
        gusts=bool(wind.gusts),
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


def check_wind(scenario: Scenario) -> None:
    """The scenario's wind: speed [m/s] finite and >= 0, from_deg [deg] None or finite;
    ValueError naming the value."""
    wind = scenario.wind
    if wind is None:
        return
    if not 0 <= wind.speed < np.inf:
        raise ValueError(f"wind_speed must be >= 0 m/s and finite (or None), got {wind.speed}")
    if wind.from_deg is not None and not np.isfinite(wind.from_deg):
        raise ValueError(f"wind_from_deg must be finite (or None), got {wind.from_deg}")


def wetted_surface(model: VesselModel) -> str:
    """Where the model's wave pressure acts, as the records name it: "bottom" (a flat
    bottom grid, the paper's, MODEL.md §8), "hull" (the wetted box to the waterline) or
    "mesh" (any other panel mesh)."""
    panels = model.hydro.panels
    if isinstance(panels, BottomGrid):
        return "bottom"
    if isinstance(panels, WettedBox):
        return "hull"
    return "mesh"


def station_keeping_dp(scenario: Scenario) -> DPController:
    """The DP that holds the scenario's start: its `dp` as given, else the DP designed for
    it (`Scenario.dp_controller`) without the set-point steps of its schedule."""
    if scenario.dp is not None:
        return scenario.dp
    return scenario.replace(schedule=None).dp_controller()


def layout_names(names) -> list[str]:
    """The names of a layout as a figure's legend writes them (underscores as spaces)."""
    return [str(n).replace("_", " ") for n in names]
