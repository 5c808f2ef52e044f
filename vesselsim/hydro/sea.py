"""Long-crested irregular sea: a sum of N regular deep-water components (MODEL.md §8).

Frames and conventions (MODEL.md §1): inertial NED, z down, origin on the calm surface.
The sea propagates *towards* the direction β_w, measured in the NE plane from north
towards east: waves coming *from* the north travel towards β_w = π. Component i has the
phase

    χ_i(t, x, y) = ω_i t − k_i (x cos β_w + y sin β_w) + ε_i,

the surface elevation ζ(t, x, y) = Σ ζ_i sin χ_i (positive *up*, opposite to NED z), and
at depth d the dynamic pressure p_D = Σ ρ g ζ_i e^(−k_i d) sin χ_i, so that p_D = ρ g ζ at
the surface (linear theory, eq. 64–65).
"""

from __future__ import annotations

import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from ..constants import GRAVITY
from ..validation import check_finite, check_nonnegative, is_concrete
from .spectrum import check_jonswap_parameters, jonswap_shape, jonswap_shape_numpy

#: Default frequency range of the discretised spectrum [rad/s] (MODEL.md §12).
OMEGA_MIN = 2.0 * np.pi / 15.0
OMEGA_MAX = 2.0 * np.pi / 1.2


class SeaState(eqx.Module):
    """N regular wave components of a long-crested sea (MODEL.md §8).

    Every field is an array leaf, so `jax.grad` and `vmap` reach all of them; N is the
    static length of the arrays. A batch built by `vmap` has a leading batch axis.

    Attributes:
        omega: (N,) frequencies ω_i [rad/s].
        amplitude: (N,) amplitudes ζ_i >= 0 [m].
        phase: (N,) random phases ε_i [rad].
        wavenumber: (N,) wave numbers k_i [rad/m]; deep water, k = ω²/g.
        direction: () propagation direction β_w [rad], NED, *towards* (from north = π).
    """

    omega: Float[Array, " N"]
    amplitude: Float[Array, " N"]
    phase: Float[Array, " N"]
    wavenumber: Float[Array, " N"]
    direction: Float[Array, ""]

    def __check_init__(self):
        # Leading batch axes are allowed (a batch stacked by hand); vmap-built batches
        # skip this check anyway.
        n = np.shape(self.omega)
        if len(n) < 1 or n[-1] < 1:
            raise ValueError(f"omega must have shape (N,) with N >= 1, got {n}")
        for name in ("amplitude", "phase", "wavenumber"):
            got = np.shape(getattr(self, name))
            if got != n:
                raise ValueError(f"{name} must have the shape of omega {n}, got {got}")
        if np.shape(self.direction) != n[:-1]:
            raise ValueError(
                f"direction must have shape {n[:-1]} (a scalar per sea), "
                f"got {np.shape(self.direction)}"
            )

    @property
    def n_components(self) -> int:
        """Number of components N (static)."""
        return self.omega.shape[-1]


def _check_omega_range(omega_min, omega_max) -> None:
    check_finite("omega_min", omega_min)
    check_finite("omega_max", omega_max)
    if is_concrete((omega_min, omega_max)):
        if not float(omega_min) > 0.0:
            raise ValueError(f"omega_min must be > 0 rad/s, got {float(omega_min)}")
        if not float(omega_max) > float(omega_min):
            raise ValueError(
                f"omega_max must be > omega_min = {float(omega_min)} rad/s, got {float(omega_max)}"
            )


_BIN_QUADRATURE = 8  # Gauss–Legendre points per frequency bin


def sea_state(
    hs: ArrayLike,
    tp: ArrayLike,
    gamma: ArrayLike,
    n_components: int,
    direction: ArrayLike,
    key: Array,
    *,
    omega_min: ArrayLike = OMEGA_MIN,
    omega_max: ArrayLike = OMEGA_MAX,
    g: ArrayLike = GRAVITY,
) -> SeaState:
    """Random realisation of a JONSWAP sea (MODEL.md §8, eq. 63).

    [omega_min, omega_max] is cut into `n_components` bins of equal width Δω; ω_i is drawn
    uniformly inside bin i, because equally spaced frequencies would make the sea repeat
    every 2π/Δω (about a minute). Phases ε_i ~ U[0, 2π), wave numbers k_i = ω_i²/g (deep
    water). Amplitudes carry the energy of their whole bin, ζ_i = √(2 ∫_bin S dω) (Gauss–
    Legendre in each bin): with S(ω_i) Δω instead, a random ω_i on the narrow JONSWAP peak
    makes m₀ = Σ ζ_i²/2 wander by ±20 % between seeds at N = 50; this way m₀ is the
    spectrum's integral over the band for every seed.

    Args:
        hs: significant wave height [m], >= 0.
        tp: peak period [s], > 0.
        gamma: JONSWAP peak-enhancement factor, in [1, 7].
        n_components: N >= 1, a Python int (it fixes array shapes).
        direction: propagation direction β_w [rad], NED, towards (from north = π).
        key: JAX PRNG key; `vmap` over keys gives a batched `SeaState`.
        omega_min: lower end of the frequency range [rad/s], 0 < omega_min < omega_max.
        omega_max: upper end of the frequency range [rad/s].
        g: gravitational acceleration [m/s²].

    Raises:
        ValueError: bad n_components, frequency range, hs, tp or gamma (value checks are
            skipped for tracers).
    """
    if isinstance(n_components, bool) or not isinstance(n_components, (int, np.integer)):
        raise ValueError(f"n_components must be a Python int >= 1, got {n_components!r}")
    if n_components < 1:
        raise ValueError(f"n_components must be >= 1, got {n_components}")
    _check_omega_range(omega_min, omega_max)
    check_jonswap_parameters(hs, tp, gamma)
    check_finite("direction", direction)

    return _jonswap_components(
        hs, tp, gamma, int(n_components), direction, key, omega_min, omega_max, g
    )


# One compiled program (op by op it is a hundred small kernels, each looked up at start-up).
@functools.partial(jax.jit, static_argnums=3)
def _jonswap_components(hs, tp, gamma, n, direction, key, omega_min, omega_max, g) -> SeaState:
    """The arrays of `sea_state` (inputs already checked); n: the component count."""
    key_omega, key_phase = jax.random.split(key)
    d_omega = (omega_max - omega_min) / n
    lower = omega_min + d_omega * jnp.arange(n, dtype=float)
    omega = lower + d_omega * jax.random.uniform(key_omega, (n,), dtype=float)
    phase = 2.0 * jnp.pi * jax.random.uniform(key_phase, (n,), dtype=float)
    # ζ = Hs √(2 ∫S₁) rather than √(2 ∫S): finite d/dHs at Hs = 0; and a guarded root
    # because S₁ underflows to 0 far below the peak.
    nodes, weights = np.polynomial.legendre.leggauss(_BIN_QUADRATURE)
    points = lower[:, None] + 0.5 * d_omega * (1.0 + jnp.asarray(nodes))[None, :]
    power = 2.0 * (jonswap_shape(points, tp, gamma) @ jnp.asarray(weights)) * 0.5 * d_omega
    positive = power > 0.0
    root = jnp.where(positive, jnp.sqrt(jnp.where(positive, power, 1.0)), 0.0)
    return SeaState(
        omega=omega,
        amplitude=jnp.asarray(hs, dtype=float) * root,
        phase=phase,
        wavenumber=omega**2 / g,
        direction=jnp.asarray(direction, dtype=float),
    )


def sea_state_from_components(
    omega: ArrayLike,
    amplitude: ArrayLike,
    phase: ArrayLike,
    direction: ArrayLike,
    *,
    omega_range: tuple[float, float] | None = (OMEGA_MIN, OMEGA_MAX),
    g: ArrayLike = GRAVITY,
) -> SeaState:
    """Sea state from explicit components (regular waves, measured spectra, tests).

    Args:
        omega: (N,) frequencies [rad/s]; each must lie in `omega_range`.
        amplitude: (N,) amplitudes [m], >= 0.
        phase: (N,) phases ε_i [rad].
        direction: propagation direction β_w [rad], NED, towards.
        omega_range: allowed (omega_min, omega_max) [rad/s], inclusive; defaults to the
            discretised spectrum's range 2π/15 … 2π/1.2. `None` skips the check (e.g. very
            long waves in a test).
        g: gravitational acceleration [m/s²], for k = ω²/g.

    Raises:
        ValueError: shapes differ, negative amplitudes, or a frequency outside omega_range.
    """
    omega = jnp.atleast_1d(jnp.asarray(omega, dtype=float))
    amplitude = jnp.atleast_1d(jnp.asarray(amplitude, dtype=float))
    phase = jnp.atleast_1d(jnp.asarray(phase, dtype=float))
    check_finite("omega", omega)
    check_finite("phase", phase)
    check_finite("direction", direction)
    check_nonnegative("amplitude", amplitude)
    if omega_range is not None:
        lo, hi = omega_range
        _check_omega_range(lo, hi)
        if is_concrete(omega):
            w = np.asarray(omega)
            bad = (w < float(lo)) | (w > float(hi))
            if np.any(bad):
                raise ValueError(
                    f"omega must lie in the spectrum's range [{float(lo):.6g}, {float(hi):.6g}]"
                    f" rad/s, got {w[bad].tolist()} (pass omega_range to change it)"
                )
    return SeaState(
        omega=omega,
        amplitude=amplitude,
        phase=phase,
        wavenumber=omega**2 / g,
        direction=jnp.asarray(direction, dtype=float),
    )


def calm_sea(n_components: int = 1, direction: ArrayLike = np.pi) -> SeaState:
    """A sea with `n_components` zero-amplitude components: no wave loads, same shapes.

    Frequencies are spread over the default range so that a calm sea has the structure
    of a real one (a jitted model compiled for N components accepts either).
    """
    if isinstance(n_components, bool) or not isinstance(n_components, (int, np.integer)):
        raise ValueError(f"n_components must be a Python int >= 1, got {n_components!r}")
    if n_components < 1:
        raise ValueError(f"n_components must be >= 1, got {n_components}")
    omega = jnp.linspace(OMEGA_MIN, OMEGA_MAX, int(n_components))
    return SeaState(
        omega=omega,
        amplitude=jnp.zeros_like(omega),
        phase=jnp.zeros_like(omega),
        wavenumber=omega**2 / GRAVITY,
        direction=jnp.asarray(direction, dtype=float),
    )


def wave_phase(
    sea: SeaState, t: ArrayLike, x: Float[Array, " M"], y: Float[Array, " M"]
) -> Float[Array, "M N"]:
    """Phases χ_i = ω_i t − k_i (x cos β_w + y sin β_w) + ε_i at M inertial points [rad].

    x, y: (M,) north and east coordinates [m]. Returns (M, N).
    """
    along = x * jnp.cos(sea.direction) + y * jnp.sin(sea.direction)
    return (sea.omega * t + sea.phase)[None, :] - along[:, None] * sea.wavenumber[None, :]


def wave_elevation(sea: SeaState, t: ArrayLike, x: ArrayLike, y: ArrayLike) -> Float[Array, ...]:
    """Free-surface elevation ζ(t, x, y) = Σ ζ_i sin χ_i [m], positive up (MODEL.md §8).

    Args:
        sea: the sea state.
        t: time [s], scalar.
        x, y: inertial north / east coordinates [m], arrays of one common shape.

    Returns:
        ζ with the shape of x and y.
    """
    x = jnp.asarray(x, dtype=float)
    y = jnp.asarray(y, dtype=float)
    if x.shape != y.shape:
        raise ValueError(f"x and y must have one shape, got {x.shape} and {y.shape}")
    chi = wave_phase(sea, t, x.reshape(-1), y.reshape(-1))
    return (jnp.sin(chi) @ sea.amplitude).reshape(x.shape)


# --- Range of validity -------------------------------------------------------------------

#: Largest share of the spectrum's energy m₀ that may lie outside the discretised band.
BAND_ENERGY_LIMIT = 0.05


def steepness(hs: float, tp: float, g: float = GRAVITY) -> float:
    """The sea's significant steepness S_p = 2π Hs / (g Tp²) [-] (DNV-RP-C205 §3.5.5.4);
    inf where it overflows (Tp below about 1e-154 s), never an OverflowError."""
    with np.errstate(over="ignore", under="ignore", divide="ignore"):
        return float(2.0 * np.pi * float(hs) / (g * np.float64(tp) ** 2))


def steepness_limit(tp: float) -> float:
    """The steepest sea state that occurs, S_p = 2π Hs / (g Tp²) (DNV-RP-C205 §3.5.5.4):
    1/15 for Tp <= 8 s, 1/25 for Tp >= 15 s, linear in Tp between; steeper seas break."""
    return float(np.interp(tp, [8.0, 15.0], [1.0 / 15.0, 1.0 / 25.0]))


#: The grid of `energy_outside_band` in ω/ωp: the JONSWAP spectrum outside it holds less
#: than 1e-6 of m₀ (below, exp(−1.25 (ωp/ω)⁴) vanishes; above, the ω⁻⁵ tail).
_BAND_GRID = (1e-3, 4.0, 400.0)


def energy_outside_band(
    tp: float, gamma: float, omega_min: float = OMEGA_MIN, omega_max: float = OMEGA_MAX
) -> float:
    """The share of a JONSWAP spectrum's energy m₀ = ∫₀^∞ S dω outside [omega_min,
    omega_max] [rad/s] (independent of Hs), in [0, 1]: m₀ by the trapezoid rule on a grid
    of ω/ωp fine around the peak and geometric in the tail up to 400, the band's part on a
    grid of its own (so that its edges are grid points). In ω/ωp the share does not depend
    on ωp (S dω scales as a whole), so every positive finite Tp gives a finite share; the
    band's edges are clipped to the grid's range. NumPy throughout: it runs among a
    command's first checks, which compile nothing."""
    low, knee, high = _BAND_GRID
    x = np.concatenate([np.linspace(low, knee, 8000), np.geomspace(knee, high, 4000)[1:]])
    # Tp = 2π puts ωp at 1 rad/s, so that ω is ω/ωp.
    total = np.trapezoid(jonswap_shape_numpy(x, 2.0 * np.pi, gamma), x)
    with np.errstate(over="ignore", under="ignore"):
        per_wp = np.float64(tp) / (2.0 * np.pi)  # 1/ωp [s/rad]
        edges = np.clip(np.array([omega_min, omega_max], dtype=float) * per_wp, low, high)
    if not edges[1] > edges[0]:
        return 1.0
    band = np.geomspace(edges[0], edges[1], 8000)
    inside = np.trapezoid(jonswap_shape_numpy(band, 2.0 * np.pi, gamma), band)
    return float(min(max(1.0 - inside / total, 0.0), 1.0))


def sea_validity(
    hs: float,
    tp: float,
    gamma: float,
    *,
    omega_min: float = OMEGA_MIN,
    omega_max: float = OMEGA_MAX,
    g: float = GRAVITY,
) -> list[str]:
    """Where a JONSWAP sea (hs [m], tp [s], gamma) leaves the range of this model's linear,
    discretised waves; one sentence each, with its numbers (empty: inside).

    * Tp outside the band: the peak period lies outside [2π/ω_max, 2π/ω_min].
    * Energy outside the band: more than `BAND_ENERGY_LIMIT` of m₀ = ∫S dω lies outside
      [omega_min, omega_max], so the discretised sea is weaker than asked (its Hs smaller).
    * Too steep: S_p = 2π Hs/(g Tp²) above `steepness_limit` (breaking seas, where linear
      theory does not hold).
    """
    check_jonswap_parameters(hs, tp, gamma)
    hs, tp, gamma = float(hs), float(tp), float(gamma)
    issues = []
    t_short, t_long = 2.0 * np.pi / omega_max, 2.0 * np.pi / omega_min
    if not t_short <= tp <= t_long:
        issues.append(
            f"Tp {tp:g} s lies outside the discretised band of {t_short:.3g}–{t_long:.3g} s"
        )
    if hs > 0.0:
        outside = energy_outside_band(tp, gamma, omega_min, omega_max)
        if outside > BAND_ENERGY_LIMIT:
            hs_real = hs * np.sqrt(max(1.0 - outside, 0.0))
            issues.append(
                f"{outside:.0%} of the spectrum's energy lies outside the discretised band "
                f"{omega_min:.3g}–{omega_max:.3g} rad/s: the simulated sea has Hs ≈ "
                f"{hs_real:.3g} m, not {hs:g} m"
            )
        steep = steepness(hs, tp, g)
        limit = steepness_limit(tp)
        if steep > limit:
            issues.append(
                f"the sea is too steep for linear waves: S_p = 2π Hs/(g Tp²) = {steep:.3g} "
                f"> {limit:.3g}, the breaking limit at Tp {tp:g} s (DNV-RP-C205)"
            )
    return issues
