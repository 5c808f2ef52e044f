"""The fixed-step count that sizes the tuning cost's checkpoints, against diffrax's own."""

import diffrax
import jax.numpy as jnp
import pytest

from tuning.cost import fixed_step_count


@pytest.mark.parametrize("span, dt", [((0.0, 300.0), 0.05), ((0.0, 1.03), 0.05), ((2.0, 3.0), 0.3)])
def test_count_covers_the_steps_diffrax_takes(span, dt):
    """ConstantStepSize over span: diffrax's num_steps fits in the count, with at most the
    one step of slack the count adds for rounding (so no checkpoint is short)."""
    count = fixed_step_count(span, dt)
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(lambda t, y, args: -y),
        diffrax.Tsit5(),
        t0=span[0],
        t1=span[1],
        dt0=dt,
        y0=jnp.ones(2),
        stepsize_controller=diffrax.ConstantStepSize(),
        max_steps=count,
    )
    steps = int(sol.stats["num_steps"])
    assert sol.result == diffrax.RESULTS.successful
    assert count - 1 <= steps <= count
