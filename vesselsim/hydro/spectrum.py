"""JONSWAP wave spectrum (MODEL.md §8).

One-sided spectral density of the wave elevation S(ω) in m²·s/rad, with ω in rad/s, so that
the zeroth moment m₀ = ∫₀^∞ S(ω) dω ≈ Hs²/16 (Hs = 4 √m₀).
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from ..validation import check_finite, check_in_range, check_nonnegative, check_positive

#: Allowed range of the peak-enhancement factor γ. Inside it the closed-form normalisation
#: (1 − 0.287 ln γ) keeps ∫S dω within 2 % of Hs²/16 (DNV-RP-C205 §3.5.5); it falls to
#: 0.93 at γ = 10 and reaches zero at γ ≈ 32.6.
GAMMA_RANGE = (1.0, 7.0)

# Spectral width parameters σ below and above the peak (standard JONSWAP values).
SIGMA_LOW = 0.07
SIGMA_HIGH = 0.09


def check_jonswap_parameters(hs, tp, gamma) -> None:
    """Raise ValueError for Hs < 0 m, Tp <= 0 s or γ outside `GAMMA_RANGE`.

    Only concrete values are checked: under `jit`, `grad` or `vmap` the arguments are
    tracers and the check is skipped (they were checked where the sea state was built).
    """
    for name, value in (("hs", hs), ("tp", tp), ("gamma", gamma)):
        check_finite(name, value)
    check_nonnegative("hs", hs)
    check_positive("tp", tp)
    check_in_range("gamma", gamma, *GAMMA_RANGE)


def jonswap_shape(omega: ArrayLike, tp: ArrayLike, gamma: ArrayLike) -> Float[Array, ...]:
    """JONSWAP spectrum for Hs = 1 m, S(ω; Hs) = Hs² · jonswap_shape(ω): [s/rad].

    Separate from `jonswap` so that amplitudes can be formed as Hs · √(2 S₁ Δω), which is
    differentiable in Hs at Hs = 0 (√(Hs²) is not). No argument checks: the powers of ωp
    overflow for a Tp far from any sea (below about 1e-77 s), which the sea's checks
    refuse; `jonswap_shape_numpy` is finite there too.
    """
    # The direct formula, not `_shape`'s logarithms: the simulated seas keep their bits.
    omega = jnp.asarray(omega, dtype=float)
    wp = 2.0 * jnp.pi / tp
    # ω⁻⁵ exp(−1.25 (ωp/ω)⁴) → 0 as ω → 0⁺, but evaluates to inf · 0 = NaN at ω = 0; the
    # double `where` keeps both the value and its gradient finite there.
    positive = omega > 0.0
    w = jnp.where(positive, omega, wp)
    sigma = jnp.where(w <= wp, SIGMA_LOW, SIGMA_HIGH)
    peak = jnp.exp(-((w - wp) ** 2) / (2.0 * sigma**2 * wp**2))
    normalisation = 1.0 - 0.287 * jnp.log(gamma)  # DNV-RP-C205 eq. 3.5.5.3
    pm = (5.0 / 16.0) * wp**4 * w**-5 * jnp.exp(-1.25 * (wp / w) ** 4)
    return jnp.where(positive, normalisation * pm * gamma**peak, 0.0)


def jonswap_shape_numpy(omega, tp, gamma) -> np.ndarray:
    """`jonswap_shape` in NumPy [s/rad], in logarithms so that it is finite for every
    positive finite ω and Tp: for the checks that run before anything is built, which must
    compile nothing and meet any Tp a user types (`vesselsim.hydro.sea.energy_outside_band`)."""
    with np.errstate(over="ignore", under="ignore"):
        return _shape(np, omega, tp, gamma)


def _shape(xp, omega, tp, gamma):
    """`jonswap_shape` in logarithms, in the array module `xp`."""
    omega = xp.asarray(omega, dtype=float)
    log_wp = xp.log(2.0 * np.pi) - xp.log(xp.asarray(tp, dtype=float))
    # ω⁻⁵ exp(−1.25 (ωp/ω)⁴) → 0 as ω → 0⁺, but evaluates to inf · 0 = NaN at ω = 0; the
    # double `where` keeps both the value and its gradient finite there.
    positive = omega > 0.0
    x = xp.where(positive, xp.log(xp.where(positive, omega, 1.0)), log_wp) - log_wp
    sigma = xp.where(x <= 0.0, SIGMA_LOW, SIGMA_HIGH)
    # ω/ωp − 1, its exponent clipped: past e^100 the peak enhancement γ^peak is 1 already.
    above = xp.exp(xp.minimum(x, 100.0)) - 1.0
    peak = xp.exp(-(above**2) / (2.0 * sigma**2))
    normalisation = 1.0 - 0.287 * xp.log(gamma)  # DNV-RP-C205 eq. 3.5.5.3
    log_s = _log_pierson_moskowitz(xp, x, log_wp) + peak * xp.log(gamma)
    return xp.where(positive, normalisation * xp.exp(log_s), 0.0)


def _log_pierson_moskowitz(xp, x, log_wp):
    """ln of (5/16) ωp⁴ ω⁻⁵ exp(−1.25 (ωp/ω)⁴) at x = ln(ω/ωp): as −ln ωp − 5 x − 1.25
    e^(−4x), whose powers of ωp and ω would overflow apart for a Tp far from any sea
    (1e-300 s); the exponent of (ωp/ω)⁴ is clipped at 700, past which the spectrum is 0."""
    ratio4 = xp.exp(xp.minimum(-4.0 * x, 700.0))
    return np.log(5.0 / 16.0) - log_wp - 5.0 * x - 1.25 * ratio4


def jonswap(omega: ArrayLike, hs: ArrayLike, tp: ArrayLike, gamma: ArrayLike) -> Float[Array, ...]:
    """JONSWAP spectral density S(ω) [m²·s/rad] (MODEL.md §8, DNV-RP-C205 §3.5.5).

        S(ω) = (1 − 0.287 ln γ) · (5/16) Hs² ωp⁴ ω⁻⁵ exp(−1.25 (ωp/ω)⁴) · γ^exp(−(ω−ωp)²/(2σ²ωp²))

    with ωp = 2π/Tp, σ = 0.07 for ω ≤ ωp and 0.09 above. For γ = 1 this is the
    Pierson–Moskowitz spectrum and ∫S dω = Hs²/16 exactly; for γ in `GAMMA_RANGE` the
    closed-form normalisation holds it within 2 %. S(ω ≤ 0) = 0.

    Args:
        omega: wave frequencies [rad/s], any shape.
        hs: significant wave height Hs >= 0 [m].
        tp: peak period Tp > 0 [s].
        gamma: peak-enhancement factor γ [-], in [1, 7].

    Returns:
        S(ω), the shape of `omega`.

    Raises:
        ValueError: for concrete hs < 0, tp <= 0 or gamma outside [1, 7] (skipped for
            tracers, so the function works under `jit`, `grad` and `vmap`).
    """
    check_jonswap_parameters(hs, tp, gamma)
    return jnp.asarray(hs, dtype=float) ** 2 * jonswap_shape(omega, tp, gamma)
