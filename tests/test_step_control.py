"""`vesselsim.step_control.SaveTimeSteps` on problems with closed-form solutions.

- Every save time is a step end (no save is read from an interpolant), and no step
  straddles a jump of the vector field.
- The step proposal survives the landing: with a save interval near the natural step,
  it takes fewer steps than diffrax's `step_ts` clipping, for the same accuracy.
- Across a jump it is as accurate as away from one (a straddling step is not).
"""

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vesselsim.step_control import SaveTimeSteps

RATE, OMEGA = 0.3, 2.0


class _ScaledTsit5(diffrax.Tsit5):
    """Tsit5 whose error is already scaled by rtol = atol = TOL (as `WireIMEX`'s is)."""

    def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
        y1, err, dense, state, result = super().step(
            terms, t0, t1, y0, args, solver_state, made_jump
        )
        scaled = err / (TOL + TOL * jnp.maximum(jnp.abs(y0), jnp.abs(y1)))
        return y1, scaled, dense, state, result


TOL = 1e-8


def _oscillator(t, y, args):
    """A damped oscillator y'' + 2ζω y' + ω² y = 0 (ζ ω = RATE), forced by a unit step at
    `args` (jump time) on the velocity equation."""
    jump = args
    forcing = jnp.where(t >= jump, 1.0, 0.0)
    return jnp.stack([y[1], -(OMEGA**2) * y[0] - 2 * RATE * y[1] + forcing])


def _exact(t, jump):
    """Closed form of `_oscillator` from y(0) = (1, 0)."""
    wd = np.sqrt(OMEGA**2 - RATE**2)

    def free(t, y0, v0):
        a = y0
        b = (v0 + RATE * y0) / wd
        return np.exp(-RATE * t) * (a * np.cos(wd * t) + b * np.sin(wd * t))

    def free_velocity(t, y0, v0, dt=1e-6):
        return (free(t + dt, y0, v0) - free(t - dt, y0, v0)) / (2 * dt)

    t = np.asarray(t)
    before = free(t, 1.0, 0.0)
    y_j, v_j = free(jump, 1.0, 0.0), free_velocity(jump, 1.0, 0.0)
    static = 1.0 / OMEGA**2
    after = static + free(np.maximum(t - jump, 0.0), y_j - static, v_j)
    return np.where(t >= jump, after, before)


def _solve(controller, ts, jump):
    """(step ends, y at each end (·, 2), y at each save time (T, 2), steps taken)."""
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(_oscillator),
        _ScaledTsit5(),
        t0=ts[0],
        t1=ts[-1],
        dt0=0.05,
        y0=jnp.array([1.0, 0.0]),
        args=jump,
        saveat=diffrax.SaveAt(steps=True),
        stepsize_controller=controller,
        max_steps=100_000,
    )
    keep = np.isfinite(np.asarray(sol.ts))
    ends, ys = np.asarray(sol.ts)[keep], np.asarray(sol.ys)[keep]
    at = [np.flatnonzero(ends == t) for t in np.asarray(ts[1:])]
    assert all(a.size == 1 for a in at), "a save time is not a step end"
    saved = np.concatenate([[[1.0, 0.0]], ys[np.concatenate(at)]])
    return ends, ys, saved, int(sol.stats["num_steps"])


def test_every_save_time_is_a_step_end_and_no_step_straddles_a_jump():
    ts = jnp.linspace(0.0, 20.0, 41)
    jump = 7.3
    ends, *_ = _solve(SaveTimeSteps(ts, jnp.array([jump])), ts, jump)
    for t in np.asarray(ts[1:]):
        assert np.min(np.abs(ends - t)) == 0.0, f"save time {t} is not a step end"
    starts = np.concatenate([[0.0], ends[:-1]])
    straddle = (starts < jump) & (ends > jump)
    assert not straddle.any(), "a step straddles the jump"


def test_fewer_steps_than_clipping_at_the_same_accuracy():
    # A save interval (0.25 s) shorter than the natural step: clipping forgets the step.
    ts = jnp.linspace(0.0, 40.0, 161)
    jump = 1e9  # no jump in range
    exact = _exact(np.asarray(ts), jump)
    *_, ours, n_ours = _solve(SaveTimeSteps(ts, pcoeff=0.3, icoeff=0.3), ts, jump)
    clip = diffrax.PIDController(rtol=0.0, atol=1.0, pcoeff=0.3, icoeff=0.3, step_ts=ts)
    *_, theirs, n_theirs = _solve(clip, ts, jump)
    err_ours = np.max(np.abs(ours[:, 0] - exact))
    err_theirs = np.max(np.abs(theirs[:, 0] - exact))
    assert n_ours < 0.8 * n_theirs, (n_ours, n_theirs)
    assert err_ours < 1e-8 and err_theirs < 1e-8, (err_ours, err_theirs)


@pytest.mark.parametrize("jump", [7.3, 10.0])  # off and on a save time
def test_accurate_across_a_jump(jump):
    ts = jnp.linspace(0.0, 20.0, 41)
    exact = _exact(np.asarray(ts), jump)
    *_, got, _ = _solve(SaveTimeSteps(ts, jnp.array([jump])), ts, jump)
    err = np.max(np.abs(got[:, 0] - exact))
    assert err < 1e-8, err
    # Not told of the jump, the step that meets it is first order: much worse.
    *_, blind, _ = _solve(SaveTimeSteps(ts), ts, jump)
    err_blind = np.max(np.abs(blind[:, 0] - exact))
    assert err_blind > 10 * err, (err_blind, err)


def test_rejects_bad_save_times():
    with pytest.raises(ValueError, match="ts must be a 1-D"):
        SaveTimeSteps(jnp.zeros((2, 2)))


def test_jittable_and_differentiable_in_the_initial_state():
    ts = jnp.linspace(0.0, 5.0, 11)

    def final(y0):
        sol = diffrax.diffeqsolve(
            diffrax.ODETerm(_oscillator),
            _ScaledTsit5(),
            0.0,
            5.0,
            0.05,
            y0,
            args=1e9,
            saveat=diffrax.SaveAt(ts=ts),
            stepsize_controller=SaveTimeSteps(ts),
        )
        return sol.ys[-1, 0]

    y0 = jnp.array([1.0, 0.0])
    grad = jax.jit(jax.grad(final))(y0)
    eps = 1e-6
    fd = (final(y0 + jnp.array([eps, 0.0])) - final(y0 - jnp.array([eps, 0.0]))) / (2 * eps)
    np.testing.assert_allclose(grad[0], fd, rtol=1e-5)
