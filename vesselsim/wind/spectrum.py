"""The NPD (Frøya) wind of ISO 19901-1 and DNV-RP-C205 §2.3: mean profile and gust spectrum.

U₀ is the 1-hour mean wind speed at 10 m above the sea [m/s]. The mean speed at height z
[m] is

    U(z) = U₀ (1 + C ln(z/10)),   C = 5.73·10⁻² √(1 + 0.148 U₀),

and the longitudinal gusts at z have the one-sided spectrum [m²/s² per Hz]

    S(f) = 320 (U₀/10)² (z/10)^0.45 / (1 + f̃ⁿ)^(5/(3n)),
    f̃ = 172 f (z/10)^(2/3) (U₀/10)^(−3/4),   n = 0.468,

with f in Hz. Over all frequencies its variance has a closed form (`npd_variance`).
"""

from __future__ import annotations

import jax.numpy as jnp
from jax.scipy.special import gammaln
from jaxtyping import Array, ArrayLike, Float

#: Reference height of the mean wind speed U₀ [m].
REFERENCE_HEIGHT = 10.0
#: The spectrum's shape exponent n.
NPD_EXPONENT = 0.468
#: Lowest height the profile is evaluated at [m]: ln(z/10) has no meaning at the surface.
LOWEST_HEIGHT = 1.0


def npd_profile(speed: ArrayLike, height: ArrayLike) -> Float[Array, "..."]:
    """U(z) [m/s]: the 1-hour mean wind at `height` z [m] above the sea (held at >= 1 m)
    for U₀ = `speed` [m/s] at 10 m."""
    speed = jnp.asarray(speed, dtype=float)
    z = jnp.maximum(jnp.asarray(height, dtype=float), LOWEST_HEIGHT)
    c = 5.73e-2 * jnp.sqrt(1.0 + 0.148 * speed)
    return speed * (1.0 + c * jnp.log(z / REFERENCE_HEIGHT))


def _scales(speed, height):
    """(S(0) [m²/s²/Hz], a [s]) with f̃ = a f."""
    u = jnp.asarray(speed, dtype=float) / 10.0
    z = jnp.asarray(height, dtype=float) / REFERENCE_HEIGHT
    return 320.0 * u**2 * z**0.45, 172.0 * z ** (2.0 / 3.0) * u ** (-0.75)


def npd_spectrum(
    frequency: ArrayLike, speed: ArrayLike, height: ArrayLike = REFERENCE_HEIGHT
) -> Float[Array, "..."]:
    """S(f) [m²/s² per Hz] of the longitudinal gusts at `height` [m] for U₀ = `speed` > 0
    [m/s], at `frequency` f >= 0 [Hz] (broadcast)."""
    s0, a = _scales(speed, height)
    n = NPD_EXPONENT
    x = a * jnp.asarray(frequency, dtype=float)
    return s0 / (1.0 + x**n) ** (5.0 / (3.0 * n))


def npd_variance(speed: ArrayLike, height: ArrayLike = REFERENCE_HEIGHT) -> Float[Array, "..."]:
    """σ² = ∫₀^∞ S(f) df [m²/s²] in closed form: with x = f̃,

        ∫₀^∞ (1 + xⁿ)^(−5/(3n)) dx = B(1/n, 2/(3n)) / n,

    so σ² = S(0) B(1/n, 2/(3n)) / (n a), f̃ = a f."""
    s0, a = _scales(speed, height)
    n = NPD_EXPONENT
    log_beta = gammaln(1.0 / n) + gammaln(2.0 / (3.0 * n)) - gammaln(5.0 / (3.0 * n))
    return s0 * jnp.exp(log_beta) / (n * a)
