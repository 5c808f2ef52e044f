"""The fixed-step closed-loop solve (a scan over the solver's steps) against diffeqsolve, with
an explicit solver and with `WireIMEX` and the winch."""

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tuning.cost import steps_per_save
from vesselsim.control.crane import default_crane_controller
from vesselsim.control.winch import PayoutPlan, WinchGains
from vesselsim.reference import (
    default_dp_controller,
    reference_environment,
    reference_model,
    reference_wire,
)
from vesselsim.simulate import canonical, solve_closed_loop, solve_closed_loop_fixed
from vesselsim.solver import WireIMEX
from vesselsim.system import (
    WinchLoop,
    default_joint_hold,
    initial_closed_loop_state,
    with_winch_at_rest,
)
from vesselsim.winch import WinchParams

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


@pytest.fixture(scope="module")
def winch_loop():
    """The loaded vessel with its winch paying out 20 → 24 m at 0.5 m/s in the reference
    sea, from rest (`with_winch_at_rest`)."""
    dp = default_dp_controller()
    model = reference_model(wire=reference_wire(length=20.0))
    q0 = initial_closed_loop_state(model, dp).q
    crane = default_crane_controller(model.multibody, q0[6:])
    winch = WinchLoop(WinchParams(), WinchGains(), PayoutPlan(24.0, 0.5))
    state = with_winch_at_rest(model, initial_closed_loop_state(model, dp, None, crane), winch)
    return canonical((model, reference_environment(0), dp, state, crane, winch))


@pytest.mark.slow  # two compiled solves of the loaded loop with its winch, about a minute
def test_fixed_imex_steps_with_the_winch_match_the_adaptive_solve(winch_loop):
    """`WireIMEX` (KenCarp5) in fixed steps of 0.05 s (tuning.tune_ahc's) against the
    adaptive solve at rtol = atol = 1e-8, over 10 s of payout (3.7 m) in the reference sea.

    The bounds are 3-5 times the errors measured: 3.9e-8 on the vessel's pose, 5.5e-8 rad
    on the joints, 6.3e-6 m on the payout, 2.1e-4 rad/s on the drum, 1.5e-5 m on the wire
    nodes and 270 N (3e-4) on the tensions. Halving the step divides the pose, payout and
    drum errors by 31-40, the fifth order of the tableau: they are the fixed step's
    truncation error, not a difference between the two solves' models.
    """
    model, env, dp, state, crane, winch = winch_loop
    ts = jnp.arange(0.0, 10.25, 0.5)
    ref = solve_closed_loop(model, env, dp, state, ts, crane, rtol=1e-8, atol=1e-8, winch=winch)
    fixed = solve_closed_loop_fixed(
        model, env, dp, state, ts, crane, steps_per_save=10, solver=WireIMEX(), winch=winch
    )
    assert ref.result == diffrax.RESULTS.successful
    assert fixed.result == diffrax.RESULTS.successful
    assert int(fixed.num_steps) == 200
    paid = float(ref.state.winch.length[-1] - ref.state.winch.length[0])
    assert paid > 3.0  # the winch pays out: the comparison covers its states moving

    def error(get):
        return float(jnp.max(jnp.abs(get(fixed) - get(ref))))

    assert error(lambda r: r.state.q[:, :6]) < 2e-7
    assert error(lambda r: r.state.q[:, 6:]) < 2e-7
    assert error(lambda r: r.state.winch.length) < 3e-5
    assert error(lambda r: r.state.winch.drum_speed) < 1e-3
    assert error(lambda r: r.state.wire.pos) < 1e-4
    assert error(lambda r: r.signals.tension) < 1.5e-3 * float(jnp.max(ref.signals.tension))


@pytest.mark.parametrize(
    "span, n, dt, steps",
    [((0.0, 300.0), 301, 0.05, 20), ((0.0, 300.0), 301, 0.03, 34), ((0.0, 10.0), 3, 9.0, 1)],
)
def test_steps_per_save_is_the_fewest_steps_no_longer_than_dt(span, n, dt, steps):
    assert steps_per_save(span, n, dt) == steps
    save = (span[1] - span[0]) / (n - 1)
    assert save / steps <= dt + 1e-12 and (steps == 1 or save / (steps - 1) > dt)
