"""Reference model with rate limits and set-point schedules (MODEL.md §10, §12, §13)."""

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vesselsim.control.reference_filter import (
    ReferenceFilterParams,
    StepSchedule,
    crane_reference_filter,
    reference_filter_derivative,
    reference_initial_state,
    schedule_value,
    vessel_reference_filter,
    wrap_angle,
)
from vesselsim.control.saturation import saturate
from vesselsim.reference import case_study_initial, case_study_schedule

N_SAVE = 301  # one save-grid shape for all tests: one compile per static layout


@eqx.filter_jit
def simulate_step(params, x0, x_r, ts):
    """Reference model from rest at x0 towards the constant set-point x_r; saved at ts.

    The horizon is ts[-1], a traced value (a Python float would be static for filter_jit
    and recompile the solve for every horizon).
    """

    def field(t, state, args):
        return reference_filter_derivative(params, state, x_r)[1]

    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(field),
        diffrax.Tsit5(),
        t0=0.0,
        t1=ts[-1],
        dt0=0.5,
        y0=reference_initial_state(x0),
        saveat=diffrax.SaveAt(ts=ts),
        stepsize_controller=diffrax.PIDController(rtol=1e-10, atol=1e-12),
        max_steps=100_000,
    )
    return sol.ys


def critically_damped(x_r, omega, t):
    """Closed-form step response of ẍ + 2ωẋ + ω²x = ω² x_r from rest at 0 (ζ = 1)."""
    wt = omega * t[:, None]
    x = x_r * (1.0 - (1.0 + wt) * np.exp(-wt))
    dx = x_r * omega**2 * t[:, None] * np.exp(-wt)
    return x, dx


def test_defaults_are_model_section_12():
    p = vessel_reference_filter()
    np.testing.assert_allclose(p.omega, [0.05, 0.05, 0.05])
    np.testing.assert_allclose(p.zeta, [1.0, 1.0, 1.0])
    np.testing.assert_allclose(p.v_max, [0.1, 0.1, 0.003])
    assert p.angular == (False, False, True)
    assert crane_reference_filter(rate_limits=[0.1, 0.2, 0.3]).angular == (False,) * 3


def test_linear_regime_matches_closed_form():
    # Small steps: |v_c| = ω|x_r|/2 stays below v_max, so no saturation (1 m, 0.5 m,
    # 0.02 rad gives 0.025, 0.0125 m/s and 5e-4 rad/s).
    p = vessel_reference_filter()
    x_r = np.array([1.0, -0.5, 0.02])
    ts = np.linspace(0.0, 300.0, N_SAVE)
    ys = simulate_step(p, jnp.zeros(3), jnp.asarray(x_r), jnp.asarray(ts))
    x, dx = critically_damped(x_r, 0.05, ts)
    np.testing.assert_allclose(ys.x, x, atol=1e-6)
    np.testing.assert_allclose(ys.dx, dx, atol=1e-8)


def test_linear_regime_underdamped_closed_form():
    # ζ enters the velocity-command form twice; an underdamped case checks it.
    zeta, omega = 0.4, 0.08
    # Same static layout as the vessel filter: one compiled solve serves every test.
    p = ReferenceFilterParams(omega, zeta, [1.0, 1.0, 1.0], angular=(False, False, True))
    x_r = np.array([1.0, 2.0, -1.5])
    ts = np.linspace(0.0, 200.0, N_SAVE)
    ys = simulate_step(p, jnp.zeros(3), jnp.asarray(x_r), jnp.asarray(ts))
    wd = omega * np.sqrt(1.0 - zeta**2)
    envelope = np.exp(-zeta * omega * ts)
    shape = 1.0 - envelope * (np.cos(wd * ts) + zeta / np.sqrt(1 - zeta**2) * np.sin(wd * ts))
    np.testing.assert_allclose(ys.x, shape[:, None] * x_r, atol=1e-6)


def test_large_step_respects_rate_limit_and_arrives():
    p = vessel_reference_filter()
    x_r = np.array([80.0, -40.0, 1.0])
    ts = np.linspace(0.0, 1500.0, N_SAVE)
    ys = simulate_step(p, jnp.zeros(3), jnp.asarray(x_r), jnp.asarray(ts))
    v_max = np.array([0.1, 0.1, 0.003])
    speed = np.abs(np.asarray(ys.dx))
    # The exact ODE never exceeds the limit; 1e-8 is the solver's error at the kinks.
    assert np.all(speed <= v_max * (1.0 + 1e-8))
    # The limit is actually reached (otherwise the test would prove nothing) and held:
    # at 300 s every DOF is cruising at its limit, 80 m at 0.1 m/s takes ≈ 800 s.
    np.testing.assert_allclose(speed.max(axis=0), v_max, rtol=1e-6)
    np.testing.assert_allclose(speed[np.isclose(ts, 300.0)][0], v_max, rtol=1e-6)
    # ζ = 1: no overshoot, and the target is reached at rest.
    progress = np.asarray(ys.x) / x_r
    assert np.all(progress <= 1.0 + 1e-9)
    np.testing.assert_allclose(ys.x[-1], x_r, atol=1e-3)
    np.testing.assert_allclose(ys.dx[-1], 0.0, atol=1e-5)


def test_heading_error_is_wrapped():
    # From 3.0 rad to −3.0 rad the short way is +0.283 rad, through ±π.
    p = vessel_reference_filter()
    x0 = jnp.array([0.0, 0.0, 3.0])
    x_r = jnp.array([0.0, 0.0, -3.0])
    ts = jnp.linspace(0.0, 1000.0, N_SAVE)
    ys = simulate_step(p, x0, x_r, ts)
    # It turns up through +π (never down through 0) while it moves.
    assert np.all(np.asarray(ys.dx[1:50, 2]) > 0.0)
    assert np.all(np.asarray(ys.x[:, 2]) >= 3.0 - 1e-12)
    np.testing.assert_allclose(wrap_angle(ys.x[-1, 2] - x_r[2]), 0.0, atol=1e-6)
    np.testing.assert_allclose(ys.x[-1, 2], 3.0 + (2 * np.pi - 6.0), atol=1e-6)


def test_smooth_variant_approaches_exact():
    x_r = jnp.array([30.0, -10.0, 0.5])
    ts = jnp.linspace(0.0, 800.0, N_SAVE)
    exact = simulate_step(vessel_reference_filter(), jnp.zeros(3), x_r, ts)
    errors = []
    for k in (5.0, 20.0, 100.0):
        p = vessel_reference_filter(smooth=True, sharpness=k)
        ys = simulate_step(p, jnp.zeros(3), x_r, ts)
        assert np.all(np.abs(np.asarray(ys.dx)) < np.array([0.1, 0.1, 0.003]))
        errors.append(float(jnp.max(jnp.abs(ys.x - exact.x) / jnp.abs(x_r)[None, :])))
    assert errors[0] > errors[1] > errors[2]
    assert errors[2] < errors[0] / 10


def test_saturate_exact_and_smooth():
    x = jnp.linspace(-5.0, 5.0, 201)
    limit = jnp.full(201, 2.0)
    np.testing.assert_array_equal(saturate(x, limit), np.clip(np.asarray(x), -2.0, 2.0))
    soft_fn = jax.jit(saturate, static_argnames="smooth")
    prev = np.inf
    for k in (2.0, 10.0, 50.0, 250.0):
        soft = np.asarray(soft_fn(x, limit, k, smooth=True))
        # Strictly inside in exact arithmetic; at |x| ≫ a it rounds to a.
        assert np.all(np.abs(soft) <= 2.0)
        assert np.all(np.diff(soft) >= -1e-14)  # monotone up to rounding
        assert np.all(np.abs(soft[np.abs(np.asarray(x)) <= 2.0]) < 2.0)
        err = np.max(np.abs(soft - np.clip(np.asarray(x), -2.0, 2.0)))
        # The largest gap is at |x| = a: a ln2 / (2k).
        np.testing.assert_allclose(err, 2.0 * np.log(2.0) / (2.0 * k), rtol=1e-3)
        assert err < prev
        prev = err
    # An infinite limit passes x through, with a finite gradient.
    inf = jnp.array([jnp.inf, 1.0])
    grad = jax.grad(lambda v: saturate(v, inf, 10.0, smooth=True).sum())(jnp.array([3.0, 0.0]))
    np.testing.assert_allclose(saturate(jnp.array([3.0, 0.0]), inf, 10.0, True)[0], 3.0)
    assert np.all(np.isfinite(np.asarray(grad)))
    np.testing.assert_allclose(grad[0], 1.0)


def test_wrap_angle_range():
    a = jnp.array([np.pi, -np.pi, 3 * np.pi, 0.1, -0.1 - 4 * np.pi, 7.0])
    w = np.asarray(wrap_angle(a))
    assert np.all((w > -np.pi) & (w <= np.pi))
    np.testing.assert_allclose(w[:2], [np.pi, np.pi])
    np.testing.assert_allclose(np.cos(w), np.cos(np.asarray(a)), atol=1e-12)
    np.testing.assert_allclose(np.sin(w), np.sin(np.asarray(a)), atol=1e-12)


def test_case_study_schedule_values():
    sched, x0 = case_study_schedule(), case_study_initial()
    deg = np.pi / 180.0
    expected = {
        0.0: [0.0, 0.0, -25 * deg],
        99.9: [0.0, 0.0, -25 * deg],
        100.0: [80.0, 0.0, -25 * deg],
        1099.0: [80.0, 0.0, -25 * deg],
        1100.0: [80.0, 20.0, -25 * deg],
        1599.0: [80.0, 20.0, -25 * deg],
        1600.0: [80.0, 20.0, 25 * deg],
        3000.0: [80.0, 20.0, 25 * deg],
    }
    for t, value in expected.items():
        np.testing.assert_allclose(schedule_value(sched, t, x0), value, atol=1e-12)
    # Smooth: halfway at a switch, equal to the exact schedule far from the switches.
    np.testing.assert_allclose(
        schedule_value(sched, 100.0, x0, smooth=True, width=2.0), [40.0, 0.0, -25 * deg]
    )
    for t in (0.0, 500.0, 1300.0, 2000.0):
        np.testing.assert_allclose(
            schedule_value(sched, t, x0, smooth=True, width=2.0),
            schedule_value(sched, t, x0),
            atol=1e-12,
        )
    # Differentiable in t for the smooth variant: d/dt at a switch = jump / (2 width).
    slope = jax.jacfwd(lambda t: schedule_value(sched, t, x0, smooth=True, width=2.0))(1100.0)
    np.testing.assert_allclose(slope, [0.0, 20.0 / 4.0, 0.0], atol=1e-12)


def test_schedule_drives_filter_under_jit():
    # The schedule and the filter compose into one vector field.
    sched, x0 = case_study_schedule(), case_study_initial()
    p = vessel_reference_filter()

    def field(t, state, args):
        return reference_filter_derivative(p, state, schedule_value(sched, t, x0))[1]

    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(field),
        diffrax.Tsit5(),
        0.0,
        1100.0,
        1.0,
        reference_initial_state(x0),
        saveat=diffrax.SaveAt(ts=jnp.array([100.0, 1100.0])),
        stepsize_controller=diffrax.PIDController(rtol=1e-8, atol=1e-10, jump_ts=sched.times),
        max_steps=100_000,
    )
    np.testing.assert_allclose(sol.ys.x[0], x0, atol=1e-9)  # nothing moves before 100 s
    # 1000 s after the north step: ≈ 800 s of cruising plus the approach; arrived.
    np.testing.assert_allclose(sol.ys.x[1], [80.0, 0.0, x0[2]], atol=1e-2)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(omega=0.0, zeta=1.0, v_max=[0.1, 0.1]), "omega"),
        (dict(omega=-0.05, zeta=1.0, v_max=[0.1, 0.1]), "omega"),
        (dict(omega=0.05, zeta=0.0, v_max=[0.1, 0.1]), "zeta"),
        (dict(omega=0.05, zeta=1.0, v_max=[0.1, 0.0]), "v_max"),
        (dict(omega=0.05, zeta=1.0, v_max=[0.1, -1.0]), "v_max"),
        (dict(omega=0.05, zeta=1.0, v_max=0.1), "v_max"),
        (dict(omega=0.05, zeta=1.0, v_max=[0.1], sharpness=0.0), "sharpness"),
        (dict(omega=[0.1, 0.1, 0.1], zeta=1.0, v_max=[0.1, 0.1]), "broadcast|shape"),
        (dict(omega=0.05, zeta=1.0, v_max=[0.1, 0.1], angular=(True,)), "angular"),
    ],
)
def test_bad_filter_input(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ReferenceFilterParams(**kwargs)


@pytest.mark.parametrize(
    "times, targets, match",
    [
        ([100.0, 100.0], [[1.0], [2.0]], "strictly increasing"),
        ([200.0, 100.0], [[1.0], [2.0]], "strictly increasing"),
        ([100.0, 200.0], [[1.0], [2.0], [3.0]], "targets"),
        ([[100.0]], [[1.0]], "times"),
        ([100.0, np.nan], [[1.0], [2.0]], "times"),
    ],
)
def test_bad_schedule_input(times, targets, match):
    with pytest.raises(ValueError, match=match):
        StepSchedule(times, targets)


def test_bad_schedule_use():
    sched = case_study_schedule()
    with pytest.raises(ValueError, match="initial"):
        schedule_value(sched, 0.0, jnp.zeros(2))
    with pytest.raises(ValueError, match="width"):
        schedule_value(sched, 0.0, jnp.zeros(3), smooth=True, width=0.0)
