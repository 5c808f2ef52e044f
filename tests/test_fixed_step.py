"""The fixed-step closed-loop solve (a scan over diffrax's steps) against diffeqsolve."""

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tuning.cost import steps_per_save
from vesselsim.reference import default_dp_controller, reference_environment, reference_model
from vesselsim.simulate import solve_closed_loop, solve_closed_loop_fixed
from vesselsim.system import default_joint_hold, initial_closed_loop_state

from .finite_differences import assert_grad_matches_central_differences

TS = jnp.arange(0.0, 20.5, 1.0)  # 20 s saved every second; 20 steps of 0.05 s between


@pytest.fixture(scope="module")
def loop():
    model = reference_model(wire=False)
    ctrl = default_dp_controller(smooth=True)
    state0 = initial_closed_loop_state(model, ctrl)
    # A disturbed start, so that the controller and the observer have work to do.
    state0 = eqx.tree_at(lambda s: s.q, state0, state0.q.at[0:2].add(jnp.array([1.5, -1.0])))
    hold = default_joint_hold(model, state0.q[6:])
    return model, reference_environment(seed=2), ctrl, state0, hold


@pytest.mark.slow  # two compiled 400-step solves, about a minute
def test_fixed_steps_save_the_states_of_diffeqsolve_with_a_constant_step(loop):
    model, env, ctrl, state0, hold = loop
    fixed = solve_closed_loop_fixed(model, env, ctrl, state0, TS, hold, steps_per_save=20)
    ref = solve_closed_loop(
        model, env, ctrl, state0, TS, hold, solver=diffrax.Tsit5(), dt=0.05, max_steps=1000
    )
    assert ref.result == diffrax.RESULTS.successful
    assert fixed.result == diffrax.RESULTS.successful
    assert int(fixed.num_steps) == int(ref.num_steps) == 400
    moved = float(jnp.max(jnp.abs(fixed.state.q[:, 0] - state0.q[0])))
    assert moved > 0.1  # the check below compares a trajectory, not a resting state
    for got, want in zip(jax.tree.leaves(fixed.state), jax.tree.leaves(ref.state), strict=True):
        scale = max(float(jnp.max(jnp.abs(want))), 1e-12)
        assert float(jnp.max(jnp.abs(got - want))) <= 1e-9 * scale
    np.testing.assert_allclose(fixed.signals.thrust, ref.signals.thrust, rtol=1e-8, atol=1e-3)


def test_a_non_finite_state_is_reported_not_hidden(loop):
    model, env, ctrl, state0, hold = loop
    bad = eqx.tree_at(lambda s: s.p, state0, state0.p.at[0].set(jnp.nan))
    run = solve_closed_loop_fixed(model, env, ctrl, bad, TS[:3], hold, steps_per_save=4)
    assert run.result == diffrax.RESULTS.nonfinite


def test_gradient_through_fixed_steps_matches_central_differences(loop):
    """Reverse mode through both scans, in two DP gains, against central differences."""
    model, env, ctrl, state0, hold = loop

    def cost(gains):
        c = eqx.tree_at(
            lambda c: (c.dp.kp, c.dp.kd), ctrl, (ctrl.dp.kp * gains[0], ctrl.dp.kd * gains[1])
        )
        run = solve_closed_loop_fixed(model, env, c, state0, TS[:11], hold, steps_per_save=20)
        return jnp.mean(jnp.sum(run.state.q[:, 0:2] ** 2, axis=1))

    assert_grad_matches_central_differences(cost, jnp.ones(2), steps=(1e-4, 1e-4), rtol=1e-5)


@pytest.mark.parametrize(
    "span, n, dt, steps",
    [((0.0, 300.0), 301, 0.05, 20), ((0.0, 300.0), 301, 0.03, 34), ((0.0, 10.0), 3, 9.0, 1)],
)
def test_steps_per_save_is_the_fewest_steps_no_longer_than_dt(span, n, dt, steps):
    assert steps_per_save(span, n, dt) == steps
    save = (span[1] - span[0]) / (n - 1)
    assert save / steps <= dt + 1e-12 and (steps == 1 or save / (steps - 1) > dt)
