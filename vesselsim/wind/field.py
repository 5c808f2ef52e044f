"""The wind field: a mean wind with the NPD height profile and NPD gusts (`spectrum`).

Conventions: the wind comes *from* `direction` θ [rad], compass (0 from the north, π/2
from the east; degrees only at the user surface), so its velocity in NED is
−U [cos θ, sin θ, 0]. Heights are above the calm sea [m] (−z in NED).

The gusts are longitudinal (along the mean wind) and one time series for every height
(full spatial coherence, which for a vessel 100 m long under gusts of periods above a few
seconds errs on the safe side), a sum of K harmonics

    u(t) = Σ_k a_k cos(2π f_k t + φ_k),

drawn as the sea is (`vesselsim.hydro.sea.sea_state`): [f_min, f_max] cut into K bins of
equal width in log f (the spectrum spans three decades), f_k uniform inside bin k so that
the gusts do not repeat within a run, φ_k uniform, and a_k = √(2 ∫_bin S df) by
Gauss–Legendre in each bin, so Σ a_k²/2 is the spectrum's variance over the band for
every seed. Every field is an array leaf: `vmap` over keys batches gusts like sea states,
and `jax.grad` reaches the mean speed and the direction.
"""

from __future__ import annotations

import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from ..validation import check_finite, check_nonnegative, is_concrete
from .spectrum import REFERENCE_HEIGHT, npd_profile, npd_spectrum

#: Default gust band [Hz]: periods from an hour (the NPD mean's averaging time) down to 2 s.
GUST_FREQUENCY_MIN = 1.0 / 3600.0
GUST_FREQUENCY_MAX = 0.5
#: Default number of gust harmonics.
GUST_COMPONENTS = 100
_BIN_QUADRATURE = 8
#: Below this mean speed [m/s] the spectrum's frequency scale is held (the amplitudes are
#: U₀ times a shape, so they still vanish at U₀ = 0, with a finite derivative).
_SLOWEST = 1e-3


class Wind(eqx.Module):
    """A mean wind with NPD gusts (see the module docstring); leading batch axes allowed.

    speed: () U₀, the 1-hour mean at 10 m [m/s], >= 0.
    direction: () where the wind comes from, compass [rad] in [0, 2π).
    gust_frequency: (K,) f_k [Hz]; gust_amplitude: (K,) a_k [m/s]; gust_phase: (K,) φ_k.
    """

    speed: Float[Array, ""]
    direction: Float[Array, ""]
    gust_frequency: Float[Array, " K"]
    gust_amplitude: Float[Array, " K"]
    gust_phase: Float[Array, " K"]

    def __check_init__(self):
        shape = np.shape(self.gust_frequency)
        for name in ("gust_amplitude", "gust_phase"):
            if np.shape(getattr(self, name)) != shape:
                raise ValueError(
                    f"{name} must have the shape of gust_frequency {shape}, "
                    f"got {np.shape(getattr(self, name))}"
                )


def check_speed(name: str, speed) -> None:
    """ValueError naming `name` unless the wind speed is finite and >= 0 [m/s]."""
    check_finite(name, speed)
    check_nonnegative(name, speed)


def wrap_direction(direction: ArrayLike) -> Array:
    """A compass direction [rad] wrapped into [0, 2π) (so −π/2 is 3π/2: from the west)."""
    return jnp.mod(jnp.asarray(direction, dtype=float), 2.0 * jnp.pi)


def wind_field(
    speed: ArrayLike,
    direction: ArrayLike,
    key: Array,
    *,
    n_components: int = GUST_COMPONENTS,
    frequency_min: ArrayLike = GUST_FREQUENCY_MIN,
    frequency_max: ArrayLike = GUST_FREQUENCY_MAX,
    gusts: bool = True,
) -> Wind:
    """A random realisation of the NPD wind (module docstring).

    Args:
        speed: U₀, the 1-hour mean wind speed at 10 m [m/s], finite and >= 0.
        direction: where the wind comes from, compass [rad]; any finite angle, wrapped
            into [0, 2π).
        key: JAX PRNG key (frequencies and phases); `vmap` over keys batches gusts.
        n_components: K >= 1 gust harmonics, a Python int (it fixes shapes).
        frequency_min: the gust band's lower end [Hz], 0 < frequency_min < frequency_max.
        frequency_max: the gust band's upper end [Hz].
        gusts: False for a steady wind (the amplitudes are zero, the shapes the same).

    Raises:
        ValueError: naming the argument, for a negative or NaN speed, a NaN direction, a
            bad component count or band (values of tracers are not checked).
    """
    if isinstance(n_components, bool) or not isinstance(n_components, (int, np.integer)):
        raise ValueError(f"n_components must be a Python int >= 1, got {n_components!r}")
    if n_components < 1:
        raise ValueError(f"n_components must be >= 1, got {n_components}")
    check_speed("speed", speed)
    check_finite("direction", direction)
    check_finite("frequency_min", frequency_min)
    check_finite("frequency_max", frequency_max)
    if is_concrete((frequency_min, frequency_max)):
        if not float(frequency_min) > 0.0:
            raise ValueError(f"frequency_min must be > 0 Hz, got {float(frequency_min)}")
        if not float(frequency_max) > float(frequency_min):
            raise ValueError(
                f"frequency_max must be > frequency_min = {float(frequency_min)} Hz, "
                f"got {float(frequency_max)}"
            )
    wind = _npd_components(speed, direction, key, int(n_components), frequency_min, frequency_max)
    if not gusts:
        wind = eqx.tree_at(lambda w: w.gust_amplitude, wind, jnp.zeros_like(wind.gust_amplitude))
    return wind


@functools.partial(jax.jit, static_argnums=3)
def _npd_components(speed, direction, key, n, f_min, f_max) -> Wind:
    """The arrays of `wind_field` (inputs checked); n: the component count."""
    key_f, key_phase = jax.random.split(key)
    edges = jnp.exp(jnp.linspace(jnp.log(f_min), jnp.log(f_max), n + 1))
    lower, width = edges[:-1], jnp.diff(edges)
    frequency = lower + width * jax.random.uniform(key_f, (n,), dtype=float)
    phase = 2.0 * jnp.pi * jax.random.uniform(key_phase, (n,), dtype=float)
    speed = jnp.asarray(speed, dtype=float)
    nodes, weights = np.polynomial.legendre.leggauss(_BIN_QUADRATURE)
    points = lower[:, None] + 0.5 * width[:, None] * (1.0 + jnp.asarray(nodes))[None, :]
    # S is U₀² times a shape whose frequency scale is U₀^(3/4): a = U₀ √(2 ∫ S/U₀²).
    shape = npd_spectrum(points, jnp.maximum(speed, _SLOWEST)) / jnp.maximum(speed, _SLOWEST) ** 2
    power = 2.0 * (shape @ jnp.asarray(weights)) * 0.5 * width
    return Wind(
        speed=speed,
        direction=wrap_direction(direction),
        gust_frequency=frequency,
        gust_amplitude=speed * jnp.sqrt(power),
        gust_phase=phase,
    )


def gust(wind: Wind, t: ArrayLike) -> Float[Array, ""]:
    """u(t) = Σ a_k cos(2π f_k t + φ_k) [m/s], the gust on the mean speed at time t [s]."""
    chi = 2.0 * jnp.pi * wind.gust_frequency * t + wind.gust_phase
    return jnp.cos(chi) @ wind.gust_amplitude


def gust_variance(wind: Wind) -> Float[Array, ""]:
    """Σ a_k²/2 [m²/s²]: the discretised gusts' variance."""
    return 0.5 * jnp.sum(wind.gust_amplitude**2, axis=-1)


def wind_speed(wind: Wind, t: ArrayLike, height: ArrayLike = REFERENCE_HEIGHT) -> Array:
    """U(z) + u(t) [m/s] at `height` [m] above the sea (any shape) and time t [s]."""
    return npd_profile(wind.speed, height) + gust(wind, t)


def wind_velocity(
    wind: Wind, t: ArrayLike, height: ArrayLike = REFERENCE_HEIGHT
) -> Float[Array, "... 3"]:
    """The air's velocity in NED [m/s] at `height` [m] (shape (...) → (..., 3)): the wind
    blows *towards* θ + π."""
    speed = wind_speed(wind, t, height)
    d = wind.direction
    towards = -jnp.stack([jnp.cos(d), jnp.sin(d), jnp.zeros_like(d)], axis=-1)
    speed = jnp.asarray(speed)
    return speed[..., None] * jnp.expand_dims(towards, tuple(range(speed.ndim)))
