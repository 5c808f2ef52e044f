"""Metrics: the statistics window of a DP run."""

import numpy as np

from vesselsim.analysis import settled


def test_statistics_start_after_the_transient_or_at_half_a_short_run():
    t = np.arange(0.0, 1000.5, 0.5)
    np.testing.assert_array_equal(settled(t, 200.0), t >= 200.0)
    short = np.arange(0.0, 60.25, 0.25)  # shorter than 2 × 200 s: its second half
    mask = settled(short, 200.0)
    assert mask.sum() == np.sum(short >= 30.0) and mask[-1] and not mask[0]


def test_a_step_the_run_does_not_reach_has_no_metrics():
    from vesselsim.analysis import step_metrics

    t = np.linspace(0.0, 60.0, 121)
    assert all(np.isnan(step_metrics(t, np.zeros_like(t), 20.0, 1100.0, 0.5)))
    # A first-order step to 1 from t = 10 s: no overshoot, settles within 0.05 at 10 + τ ln 20.
    x = np.where(t < 10.0, 0.0, 1.0 - np.exp(-(t - 10.0) / 5.0))
    overshoot, settling = step_metrics(t, x, 1.0, 10.0, 0.05)
    assert overshoot == 0.0 and abs(settling - 5.0 * np.log(20.0)) < 0.5
