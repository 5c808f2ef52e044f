"""DP station keeping in a gusty beam wind: the wind feed-forward takes the position
error down, and the wind load it cancels is the one the vessel feels."""

import numpy as np
import pytest

from vesselsim.reference import reference_scenario
from vesselsim.scenario import WindSpec
from vesselsim.studies.dp_runs import run_station_keeping


@pytest.mark.slow  # two 1200 s runs of the vessel and crane
def test_the_feed_forward_lowers_the_position_error_in_a_gusty_beam_wind():
    # Heading −25°: from 65° the wind is on the starboard beam; 12 m/s the vessel holds.
    runs = {
        ff: run_station_keeping(
            reference_scenario(manoeuvre=False, wind=WindSpec(12.0, from_deg=65.0, feedforward=ff)),
            1200.0,
            after=400.0,
        )
        for ff in (True, False)
    }
    with_ff, without = runs[True][1], runs[False][1]
    assert with_ff["position_error_rms_m"] < 0.95 * without["position_error_rms_m"]
    # The same wind: the mean sway load is the same to within the gusts' effect of the
    # vessel's different motion (its speed relative to the air).
    y = [s["wind_force_mean_kn"][1] for s in (with_ff, without)]
    assert y[0] < 0 and abs(y[0] - y[1]) < 0.02 * abs(y[1])
    run = runs[True][0]
    load = np.asarray(run.signals.wind_force)[:, 1]
    fed = -np.asarray(run.signals.wind_feedforward)[:, 1]
    t = np.asarray(run.t)
    # The feed-forward is the hull's load of the anemometer's wind through its 5 s
    # low-pass filter: the load on hull and crane through the same filter (exact
    # exponential steps between the saves) follows it, less the crane's share.
    tau, smoothed = 5.0, np.empty_like(load)
    smoothed[0] = load[0]
    decay = np.exp(-np.diff(t) / tau)
    for k in range(1, load.shape[0]):
        smoothed[k] = decay[k - 1] * smoothed[k - 1] + (1.0 - decay[k - 1]) * load[k - 1]
    keep = t > 400.0
    assert np.corrcoef(smoothed[keep], fed[keep])[0, 1] > 0.95
    assert abs(np.mean(fed[keep]) / np.mean(load[keep]) - 1.0) < 0.05
