"""Second-order slowly varying wave drift, Newman's approximation (MODEL.md §8, eq. 68–69).

Only the in-phase (difference-frequency, cosine) terms are kept:

    F₂(t) = Σ_i Σ_j ζ_i ζ_j cos((ω_i − ω_j) t + ε_i − ε_j) = |Σ_i ζ_i e^(i(ω_i t + ε_i))|²  [m²]

The double sum is O(N²) per step; the squared modulus is the same number in O(N). The
drift force pushes along the propagation direction β_w and is split into body surge and
sway by the relative wave angle β_w − ψ:

    X = ½ ρ g c_surge B · F₂ · cos(β_w − ψ),    Y = ½ ρ g c_sway L · F₂ · sin(β_w − ψ),

with reflection coefficients c in [0, 1] (the exposed length is the beam B for surge and
the length L for sway). For a single regular wave of amplitude ζ this is the classical
mean drift on a reflecting wall, ½ ρ g c ζ² per metre of wall.
"""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from ..constants import GRAVITY, RHO_WATER
from ..validation import check_in_range, check_positive
from .sea import SeaState


def drift_envelope(sea: SeaState, t: ArrayLike) -> Float[Array, ""]:
    """F₂(t) = |Σ ζ_i e^(i(ω_i t + ε_i))|² [m²], O(N) (MODEL.md §8, eq. 68)."""
    theta = sea.omega * t + sea.phase
    re = jnp.sum(sea.amplitude * jnp.cos(theta))
    im = jnp.sum(sea.amplitude * jnp.sin(theta))
    return re * re + im * im


def drift_envelope_double_sum(sea: SeaState, t: ArrayLike) -> Float[Array, ""]:
    """F₂(t) = Σ_i Σ_j ζ_i ζ_j cos((ω_i − ω_j) t + ε_i − ε_j) [m²], the O(N²) reference."""
    theta = sea.omega * t + sea.phase
    diff = theta[:, None] - theta[None, :]
    return jnp.sum(sea.amplitude[:, None] * sea.amplitude[None, :] * jnp.cos(diff))


def _check_drift_parameters(length, beam, c_surge, c_sway) -> None:
    check_positive("length", length)
    check_positive("beam", beam)
    check_in_range("c_surge", c_surge, 0.0, 1.0)
    check_in_range("c_sway", c_sway, 0.0, 1.0)


def _project(envelope, sea, psi, length, beam, c_surge, c_sway, rho, g) -> Float[Array, " 6"]:
    relative = sea.direction - psi
    surge = 0.5 * rho * g * c_surge * beam * envelope * jnp.cos(relative)
    sway = 0.5 * rho * g * c_sway * length * envelope * jnp.sin(relative)
    zero = 0.0 * envelope
    # Applied at the body origin: Newman's approximation gives no point of action, and the
    # paper's model (eq. 69) has no drift moments.
    return jnp.stack([surge, sway, zero, zero, zero, zero])


def drift_force(
    sea: SeaState,
    t: ArrayLike,
    psi: ArrayLike,
    length: ArrayLike,
    beam: ArrayLike,
    c_surge: ArrayLike,
    c_sway: ArrayLike,
    rho: ArrayLike = RHO_WATER,
    g: ArrayLike = GRAVITY,
) -> Float[Array, " 6"]:
    """Slowly varying drift force on the hull, O(N) (MODEL.md §8, eq. 68–69).

    Args:
        sea: the sea state (propagation direction β_w, towards, NED).
        t: time [s].
        psi: vessel heading ψ [rad] (yaw of R(Θ), NED).
        length, beam: hull L, B [m], > 0.
        c_surge, c_sway: reflection coefficients in [0, 1] (reference: 0.3, 0.5).
        rho: water density [kg/m³].
        g: gravitational acceleration [m/s²].

    Returns:
        (6,) body-frame generalised force [X, Y, 0, 0, 0, 0] in N (torques about the body
        origin are zero). X, Y >= 0 along the body projection of β_w: the sea pushes the
        vessel the way the waves travel.

    Raises:
        ValueError: for concrete length or beam <= 0, or c outside [0, 1].
    """
    _check_drift_parameters(length, beam, c_surge, c_sway)
    return _project(drift_envelope(sea, t), sea, psi, length, beam, c_surge, c_sway, rho, g)


def drift_force_double_sum(
    sea: SeaState,
    t: ArrayLike,
    psi: ArrayLike,
    length: ArrayLike,
    beam: ArrayLike,
    c_surge: ArrayLike,
    c_sway: ArrayLike,
    rho: ArrayLike = RHO_WATER,
    g: ArrayLike = GRAVITY,
) -> Float[Array, " 6"]:
    """`drift_force` by the literal O(N²) double sum of eq. 68: a reference for tests."""
    _check_drift_parameters(length, beam, c_surge, c_sway)
    envelope = drift_envelope_double_sum(sea, t)
    return _project(envelope, sea, psi, length, beam, c_surge, c_sway, rho, g)
