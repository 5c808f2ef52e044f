"""The descent loop: it lowers a cost, and it survives a diverging step."""

import jax.numpy as jnp
import pytest

from tuning.descent import descend
from tuning.tune_dp import tune
from vesselsim.reference import reference_scenario


def _quadratic(limit=None):
    def value_and_grad(theta):
        x = theta["x"]
        cost = jnp.sum((x - 2.0) ** 2)
        if limit is not None and float(x[0]) > limit:  # the "unstable closed loop" region
            cost = jnp.nan
        aux = {"ok": jnp.array([True]), "terms": {"position": cost}}
        return (cost, aux), {"x": 2.0 * (x - 2.0)}

    return value_and_grad


def test_descend_lowers_the_cost():
    theta, history, rejected = descend(_quadratic(), {"x": jnp.zeros(2)}, 60, 0.2, False)
    assert not rejected
    assert history[-1]["cost"] < 1e-2 * history[0]["cost"]
    assert float(jnp.sum((theta["x"] - 2.0) ** 2)) == pytest.approx(min(h["cost"] for h in history))


def test_a_diverging_step_is_reported_and_the_last_good_gains_kept(capsys):
    theta, history, rejected = descend(_quadratic(limit=1.0), {"x": jnp.zeros(2)}, 40, 0.5, False)
    assert rejected, "the run never entered the NaN region"
    assert "the step diverged; keeping the last good gains" in capsys.readouterr().err
    assert float(theta["x"][0]) <= 1.0
    best = min(h["cost"] for h in history)
    assert float(jnp.sum((theta["x"] - 2.0) ** 2)) == pytest.approx(best)
    assert all(jnp.isfinite(h["cost"]) for h in history)


def test_bad_tuning_arguments():
    with pytest.raises(ValueError, match="mode must be one of"):
        tune(reference_scenario(), mode="loaded")
    with pytest.raises(ValueError, match="iterations must be an integer >= 1"):
        tune(reference_scenario(), iterations=0)
    with pytest.raises(ValueError, match="learning_rate must be > 0"):
        tune(reference_scenario(), learning_rate=-1.0)
