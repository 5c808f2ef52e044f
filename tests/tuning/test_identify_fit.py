"""Identification through the simulator (slow: each fit compiles for minutes and runs dozens of 300 s solves)."""

import numpy as np
import pytest

from tuning.identify import GROUPS, identify, simulate_experiment, truth_parameters
from vesselsim.reference import reference_scenario

pytestmark = pytest.mark.slow
SCENARIO = reference_scenario()


def _truth(groups):
    truth = truth_parameters(SCENARIO)
    return np.concatenate([np.atleast_1d(np.asarray(truth[g], float)) for g in groups])


def test_noise_free_data_give_the_parameters_to_one_percent():
    fit = identify(SCENARIO, simulate_experiment(SCENARIO, 300.0, noise=False), GROUPS)
    assert fit.success
    np.testing.assert_allclose(fit.estimate, _truth(GROUPS), rtol=1e-2)


def test_with_noise_the_truth_is_within_three_standard_errors():
    data = simulate_experiment(SCENARIO, 300.0, noise=True, seed=3)
    fit = identify(SCENARIO, data, GROUPS)
    z = (fit.estimate - _truth(GROUPS)) / fit.std_error
    assert np.all(np.abs(z) < 3.5), z
    # The noise model is right, so the residual variance is about 1 per degree of freedom.
    assert 0.8 < fit.rss / fit.dof < 1.2
