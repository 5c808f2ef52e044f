"""Saturations: the exact clip and two smooth variants, for simulation and for gradients.

- `saturate`: the clip, or the integral of a tanh-smoothed unit box (reference models, DP,
  crane drives): its slope is a smooth box, so conditional anti-windup can use it.
- `saturate_rational`: the clip, or x / (1 + (x/limit)ⁿ)^(1/n) (the motor-torque limit of
  the thrust control, and allocation's thrust limit): cheaper, and exact near zero.
"""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, Float

#: Default dimensionless sharpness of the smooth saturation (see `saturate`).
DEFAULT_SHARPNESS = 20.0
SMOOTH_ORDER = 8


def _logcosh(x: Array) -> Array:
    # log cosh x + log 2, overflow-free for large |x|; the constant cancels where used.
    return jnp.logaddexp(x, -x)


def saturate(
    x: Float[Array, " d"],
    limit: Float[Array, " d"],
    sharpness: Float[Array, ""] | float = DEFAULT_SHARPNESS,
    smooth: bool = False,
) -> Float[Array, " d"]:
    """Clip `x` to [−limit, limit] elementwise; `limit` may be +inf (no limit).

    Exact (`smooth=False`): `clip(x, −limit, limit)`.

    Smooth (`smooth=True`): the integral of a tanh-smoothed unit box,

        sat_k(x) = [log cosh(s (x + a)) − log cosh(s (x − a))] / (2 s),   s = k / a,

    whose slope is (tanh(s(x + a)) − tanh(s(x − a))) / 2. It is odd, increasing and
    strictly inside (−a, a), so it keeps every invariance the clip has; it differs from
    the clip by at most a·ln2/(2k) (at |x| = a) and converges to it as the dimensionless
    sharpness k grows. `smooth` is static (Python bool); `sharpness` is an array leaf.
    """
    x = jnp.asarray(x)
    limit = jnp.asarray(limit)
    if not smooth:
        return jnp.clip(x, -limit, limit)
    finite = jnp.isfinite(limit)
    # Double `where` keeps the gradient finite on the unlimited entries.
    a = jnp.where(finite, limit, 1.0)
    s = sharpness / a
    soft = (_logcosh(s * (x + a)) - _logcosh(s * (x - a))) / (2.0 * s)
    # The difference of two large log-cosh values can round an ulp past ±a far outside
    # the limit, where the slope is 0 anyway; the clip keeps the bound exact.
    soft = jnp.clip(soft, -a, a)
    return jnp.where(finite, soft, x)


def saturate_rational(
    x: Float[Array, " m"],
    limit: Float[Array, " m"],
    *,
    smooth: bool = False,
    order: int = SMOOTH_ORDER,
):
    """sat(x, ±limit): an exact clip, or x / (1 + (x/limit)ⁿ)^(1/n) with |result| < limit.

    order: static even exponent n of the smooth variant; larger is closer to the clip.
    """
    if smooth:
        return x / (1.0 + (x / limit) ** order) ** (1.0 / order)
    return jnp.clip(x, -limit, limit)
