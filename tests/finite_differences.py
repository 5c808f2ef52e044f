"""Central differences as the independent check of derivatives through a solve."""

import jax
import jax.numpy as jnp


def assert_jvp_matches_central_differences(cost, theta, steps, rtol):
    """Each directional derivative of the scalar `cost` along a unit vector of θ (n,),
    by forward mode (`jax.jvp`), against the central difference of the cost with step
    `steps[i]` along it; within `rtol` of the difference, which must not vanish. One
    compiled jvp gives both (its primal output is the cost)."""
    jvp = jax.jit(lambda th, v: jax.jvp(cost, (th,), (v,)))
    for i, h in enumerate(steps):
        e = jnp.zeros(theta.shape[0]).at[i].set(1.0)
        derivative = float(jvp(theta, e)[1])
        fd = float((jvp(theta + h * e, e)[0] - jvp(theta - h * e, e)[0]) / (2 * h))
        assert fd != 0.0, i
        assert abs(derivative - fd) <= rtol * abs(fd), (i, derivative, fd)


def assert_grad_matches_central_differences(cost, theta, steps, rtol):
    """The same for reverse mode: each component of `jax.grad` of `cost` at θ (n,) against
    the central difference with step `steps[i]`; one compiled value_and_grad gives both."""
    value_and_grad = jax.jit(jax.value_and_grad(cost))
    grad = value_and_grad(theta)[1]
    for i, h in enumerate(steps):
        e = jnp.zeros(theta.shape[0]).at[i].set(h)
        fd = float((value_and_grad(theta + e)[0] - value_and_grad(theta - e)[0]) / (2 * h))
        assert fd != 0.0, i
        assert abs(float(grad[i]) - fd) <= rtol * abs(fd), (i, float(grad[i]), fd)
