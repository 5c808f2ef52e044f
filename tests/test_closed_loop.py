"""The DP closed loop: station keeping, observer, saturation, anti-windup, gradients."""

import diffrax
import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest

from vesselsim.control.reference_filter import StepSchedule
from vesselsim.hydro.model import Environment
from vesselsim.hydro.sea import calm_sea
from vesselsim.reference import default_dp_controller, reference_model, reference_scenario
from vesselsim.simulate import simulate_dp, solve_closed_loop
from vesselsim.studies import dp_runs
from vesselsim.system import initial_closed_loop_state

from .finite_differences import (
    assert_grad_matches_central_differences,
    assert_jvp_matches_central_differences,
)

DURATION, DT = 400.0, 0.25  # every run here shares one compiled solve (same shapes)
TS = jnp.arange(0.0, DURATION + DT / 2, DT)


@pytest.fixture(scope="module")
def station_keeping():
    return dp_runs.run_station_keeping(reference_scenario().with_sea(seed=3), DURATION)


def test_station_keeping_in_the_reference_sea(station_keeping):
    run, summary = station_keeping
    assert np.all(np.isfinite(np.asarray(run.state.q)))
    assert summary["north_error_rms_m"] < 1.0 and summary["east_error_rms_m"] < 1.0
    assert summary["north_error_max_m"] < 3.0 and summary["east_error_max_m"] < 3.0
    assert summary["yaw_error_rms_deg"] < 0.5
    # The thrusters do work: energy equals the integral of the absolute shaft power.
    t = np.asarray(run.t)
    power = np.sum(np.abs(np.asarray(run.signals.power)), axis=1)
    integral = np.sum(0.5 * (power[1:] + power[:-1]) * np.diff(t))
    np.testing.assert_allclose(float(run.state.energy[-1]), integral, rtol=0.02)


def test_observer_removes_wave_motion_and_tracks_the_low_frequency(station_keeping):
    run, summary = station_keeping
    ratios = summary["observer_wave_band_ratio"]
    # Wave band 0.1–0.3 Hz (Tp = 8 s peaks at 0.125 Hz); 200 s of data here.
    assert all(r < 0.2 for r in ratios), ratios
    t = np.asarray(run.t)
    keep = t >= 200.0
    # Low-frequency truth: a 40 s moving average (5 wave periods) of the true north.
    north = np.asarray(run.state.q)[:, 0]
    window = int(40.0 / DT)
    low = np.convolve(north, np.ones(window) / window, mode="same")
    inner = keep & (t < t[-1] - 20.0)
    est = np.asarray(run.signals.eta_hat)[:, 0]
    wave_motion = np.std((north - low)[inner])
    assert np.sqrt(np.mean((est - low)[inner] ** 2)) < 0.5 * wave_motion + 0.05


def test_saturated_thrusters_degrade_gracefully():
    """A 2.5 m/s current needs more thrust than the vessel has: finite run, time reported."""
    model = reference_model()
    env = Environment(calm_sea(50), current=[-2.5, 0.0, 0.0])  # 50 components: same shapes
    run = simulate_dp(model, env, default_dp_controller(), TS)
    assert np.all(np.isfinite(np.asarray(run.state.q)))
    assert np.max(np.asarray(run.state.saturated_time)[-1]) > 50.0
    # Allocation never asks for more than each thruster's limit.
    limit = np.asarray(default_dp_controller().allocation.t_max)
    assert np.all(np.abs(np.asarray(run.signals.thrust_command)) <= limit * (1 + 1e-9))


def test_anti_windup_reduces_overshoot_after_a_large_step():
    model = reference_model()
    env = Environment(calm_sea(50), current=[-0.2, 0.0, 0.0])
    base = default_dp_controller()
    start = np.asarray(base.start)
    step = StepSchedule([10.0], [start + np.array([40.0, 0.0, 0.0])])
    ctrl = eqx.tree_at(
        lambda c: (c.schedule, c.reference.v_max, c.dp.tau_max),
        base,
        (step, jnp.array([2.0, 2.0, 0.003]), jnp.array([150e3, 300e3, 1e7])),
    )
    # Same structure, back-calculation made negligible: a plain integrator.
    no_aw = eqx.tree_at(lambda c: c.dp.k_aw, ctrl, jnp.full(3, 1e30))
    overshoot = []
    for c in (ctrl, no_aw):
        run = simulate_dp(model, env, c, TS)
        north = np.asarray(run.state.q)[:, 0]
        assert np.max(np.abs(np.asarray(run.signals.tau_command)[:, 0])) <= 150e3 * (1 + 1e-9)
        overshoot.append(np.max(north) - 40.0)
    assert overshoot[0] < overshoot[1] - 0.5, overshoot


def _gain_cost(adjoint):
    """RMS tracking error after a set-point step as a function of θ, the factors on K_p,
    K_D, K_I north and the observer's K₂ (smooth variant, fixed step)."""
    model = reference_model(crane=False)
    env = Environment(current=[-0.2, 0.0, 0.0])
    base = default_dp_controller(smooth=True)
    start = np.asarray(base.start)
    base = eqx.tree_at(
        lambda c: c.schedule, base, StepSchedule([5.0], [start + np.array([5.0, 2.0, 0.05])])
    )
    state0 = initial_closed_loop_state(model, base)
    ts = jnp.linspace(0.0, 60.0, 61)  # 60 s: the step at 5 s and most of its transient

    def cost(theta):
        ctrl = eqx.tree_at(
            lambda c: (c.dp.kp, c.dp.kd, c.dp.ki, c.observer.k2),
            base,
            (
                base.dp.kp.at[0].multiply(theta[0]),
                base.dp.kd.at[0].multiply(theta[1]),
                base.dp.ki.at[0].multiply(theta[2]),
                base.observer.k2 * theta[3],
            ),
        )
        # Fixed steps keep the cost smooth in θ; 0.1 s is inside the thruster loop's
        # explicit stability limit (0.2 s is not).
        run = solve_closed_loop(model, env, ctrl, state0, ts, dt=0.1, adjoint=adjoint)
        err = run.state.q[:, jnp.array([0, 1, 5])] - run.signals.eta_d
        return jnp.sqrt(jnp.mean(err[:, 0] ** 2 + err[:, 1] ** 2 + (100 * err[:, 2]) ** 2))

    return cost


def test_closed_loop_gradients_match_finite_differences():
    """Forward mode through the closed-loop solve: each directional derivative of the cost
    against central differences."""
    cost = _gain_cost(diffrax.ForwardMode())
    assert_jvp_matches_central_differences(cost, jnp.ones(4), [1e-4] * 4, rtol=1e-3)


@pytest.mark.slow  # ~2.5 min on one core: compiling reverse mode through the solve
def test_closed_loop_reverse_mode_gradient_matches_finite_differences():
    """jax.grad (diffrax's checkpointed adjoint, as the tuners use) against central
    differences."""
    cost = _gain_cost(None)
    assert_grad_matches_central_differences(cost, jnp.ones(4), [1e-4] * 4, rtol=1e-3)
