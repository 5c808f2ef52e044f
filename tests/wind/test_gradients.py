"""The DP cost in a gusty beam wind is differentiable in the wind feed-forward's gain and
in a wind-load coefficient of the plant: jax.grad against central differences."""

import equinox as eqx
import jax
import jax.numpy as jnp
import pytest

from vesselsim.hydro.model import Environment
from vesselsim.reference import (
    CURRENT,
    default_dp_controller,
    reference_model,
    reference_sea_state,
    reference_wind,
)
from vesselsim.simulate import solve_closed_loop_fixed
from vesselsim.system import default_joint_hold, initial_closed_loop_state

from ..finite_differences import assert_grad_matches_central_differences

TS = jnp.arange(0.0, 30.5, 1.0)  # 30 s saved every second, 20 steps of 0.05 s between
BEAM_ROW = 9  # γ = 90° in the 10° table: the wind on the starboard beam


@pytest.fixture(scope="module")
def problem():
    model = reference_model(wire=False)
    ctrl = default_dp_controller(smooth=True, wind_feedforward=True)
    # Heading −25°: a wind from 65° is on the starboard beam.
    wind = reference_wind(15.0, 65.0, seed=3)
    env = Environment(reference_sea_state(jax.random.key(3)), CURRENT, wind)
    state0 = initial_closed_loop_state(model, ctrl, env=env)
    hold = default_joint_hold(model, state0.q[6:])
    return model, env, ctrl, state0, hold


def dp_cost(theta, problem):
    """Mean squared position error [m²] plus the heading's in (10 m/rad)², over 30 s, for
    θ = (feed-forward gain, the plant's sway coefficient C_Y on the beam)."""
    model, env, ctrl, state0, hold = problem
    ctrl = eqx.tree_at(lambda c: c.wind.gain, ctrl, theta[0])
    model = eqx.tree_at(
        lambda m: m.windage.hull.coefficients.table,
        model,
        model.windage.hull.coefficients.table.at[BEAM_ROW, 1].set(theta[1]),
    )
    run = solve_closed_loop_fixed(model, env, ctrl, state0, TS, hold, steps_per_save=20)
    q = run.state.q
    err = q[:, jnp.array([0, 1, 5])] - ctrl.start[None, :]
    return jnp.mean(err[:, 0] ** 2 + err[:, 1] ** 2 + (10.0 * err[:, 2]) ** 2)


@pytest.mark.slow  # about a minute of compiling the reverse pass on one core
def test_the_dp_cost_gradient_in_the_feed_forward_gain_and_a_coefficient(problem):
    c_y = problem[0].windage.hull.coefficients.table[BEAM_ROW, 1]
    theta = jnp.array([0.8, c_y])
    assert_grad_matches_central_differences(
        lambda th: dp_cost(th, problem), theta, steps=[1e-4, 1e-4 * abs(float(c_y))], rtol=1e-4
    )
