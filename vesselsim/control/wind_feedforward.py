"""Wind feed-forward in DP: the estimated wind load of a measured wind, subtracted from the
thrust command.

The anemometer gives the true wind at 10 m (its relative reading corrected by the
vessel's own motion and the height profile, as DP systems do), in NED: w_m(t) = w(t) +
n(t), with n an optional interpolated Gaussian noise (`anemometer_noise`). A first-order
low-pass filter of time constant T_f,

    ṁ = (w_m − m) / T_f,   m (2,) NED [m/s],

smooths it (the controller's state `wind_filter`), and the feed-forward is the controller's
model of the hull's wind load (`vesselsim.wind.HullWindage`) at m seen from the measured
heading ψ:

    τ_ff = −s k [X, Y, N](Rz(ψ)ᵀ m)   [N, N, N·m] body axes,

with the switch s (1 on, 0 off) and the gain k both array leaves, so `jax.grad` reaches
them and a vmap batch holds runs with and without it. The vessel's own velocity is left
out of the estimate: it is small next to the wind and would feed the vessel's motion back.
"""

from __future__ import annotations

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .. import validation as check
from ..wind.field import Wind, wind_velocity
from ..wind.loads import HullWindage, hull_wind_load

#: Default time constant of the anemometer's low-pass filter [s].
FILTER_TIME_CONSTANT = 5.0

_CHECKS = {
    "gain": (check.shape(), "finite"),
    "enabled": (check.shape(), (0.0, 1.0)),
    "time_constant": (check.shape(), "positive", "finite"),
}


class WindFeedforward(eqx.Module):
    """The DP's wind feed-forward (module docstring); every number an array leaf.

    model: the controller's `HullWindage` (the plant's own by default, `reference`).
    gain: () k (1: the full estimated load). enabled: () s in [0, 1] (1 on, 0 off).
    time_constant: () T_f [s] > 0 of the anemometer's low-pass filter.
    noise: the anemometer's noise on (north, east) [m/s] (`anemometer_noise`), or None.
    """

    model: HullWindage
    gain: Float[Array, ""] = eqx.field(converter=check.as_float, default=1.0)
    enabled: Float[Array, ""] = eqx.field(converter=check.as_float, default=1.0)
    time_constant: Float[Array, ""] = eqx.field(
        converter=check.as_float, default=FILTER_TIME_CONSTANT
    )
    noise: diffrax.LinearInterpolation | None = None

    def __check_init__(self):
        check.check_fields(self, _CHECKS)
        if not isinstance(self.model, HullWindage):
            raise ValueError(f"model must be a HullWindage, got {type(self.model).__name__}")


def anemometer_noise(
    key: Array, ts: Float[Array, " T"], sigma: ArrayLike
) -> diffrax.LinearInterpolation:
    """Gaussian noise N(0, σ²) [m/s] on each of (north, east), drawn at the strictly
    increasing times `ts` (T,) [s], T >= 2, and linearly interpolated; sigma >= 0 [m/s]."""
    ts = jnp.asarray(ts, dtype=float)
    if ts.ndim != 1 or ts.shape[0] < 2:
        raise ValueError(f"ts must have shape (T,) with T >= 2, got {ts.shape}")
    check.check_nonnegative("sigma", sigma)
    check.check_finite("sigma", sigma)
    if check.is_concrete(ts) and not np.all(np.diff(np.asarray(ts)) > 0):
        raise ValueError("ts must be strictly increasing")
    samples = jax.random.normal(key, (ts.shape[0], 2), dtype=float) * jnp.asarray(sigma, float)
    return diffrax.LinearInterpolation(ts=ts, ys=samples)


def measured_wind(ff: WindFeedforward, wind: Wind | None, t) -> Float[Array, "2"]:
    """w_m (2,) [m/s]: the anemometer's true wind at 10 m, north and east (calm air where
    `wind` is None), with its noise."""
    w = jnp.zeros(2) if wind is None else wind_velocity(wind, t)[0:2]
    return w if ff.noise is None else w + ff.noise.evaluate(t)


def filter_rate(ff: WindFeedforward, filtered: Array, measured: Array) -> Float[Array, "2"]:
    """ṁ = (w_m − m) / T_f (2,) [m/s²]."""
    return (measured - filtered) / ff.time_constant


def feedforward_force(ff: WindFeedforward, filtered: Array, heading) -> Float[Array, "3"]:
    """τ_ff (3,) [N, N, N·m], body axes (surge, sway, yaw): minus s k times the modelled
    hull wind load of the filtered wind m (2,) NED [m/s] at heading ψ [rad]."""
    c, s = jnp.cos(heading), jnp.sin(heading)
    body = jnp.stack([c * filtered[0] + s * filtered[1], -s * filtered[0] + c * filtered[1]])
    load = hull_wind_load(ff.model, body)
    return -ff.enabled * ff.gain * load[jnp.array([0, 1, 5])]
