"""Added-mass Coriolis correction for current, and damping with current (MODEL.md §6–7)."""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, Float

from ..kinematics import skew


def added_mass_coriolis(added_mass: Float[Array, "6"], nu: Float[Array, "6"]) -> Array:
    """C_A(ν) ν for a diagonal added mass (MODEL.md §6, eq. 60); body axes, shape (6,)."""
    a_lin = added_mass[0:3] * nu[0:3]
    a_ang = added_mass[3:6] * nu[3:6]
    c = jnp.block([[jnp.zeros((3, 3)), -skew(a_lin)], [-skew(a_lin), -skew(a_ang)]])
    return c @ nu


def current_added_mass_correction(added_mass, nu, nu_r) -> Float[Array, "6"]:
    """C_A(ν)ν − C_A(ν_r)ν_r: moves the added-mass Coriolis term of f_p onto ν_r (§6)."""
    return added_mass_coriolis(added_mass, nu) - added_mass_coriolis(added_mass, nu_r)


def damping_force(
    linear: Float[Array, "6"],
    drag_coefficient,
    projected_area: Float[Array, "3"],
    rho,
    nu_r: Float[Array, "6"],
) -> Float[Array, "6"]:
    """Linear skin friction plus quadratic drag on the relative velocity (MODEL.md §7).

    −D_L ν_r − ½ ρ C_D A_p |v_r| v_r (elementwise in surge, sway, heave). Body axes;
    `linear` in [kg/s, kg/s, kg/s, kg·m²/s, …], `projected_area` [m²].
    """
    v_r = nu_r[0:3]
    quadratic = 0.5 * rho * drag_coefficient * projected_area * jnp.abs(v_r) * v_r
    return -linear * nu_r - jnp.concatenate([quadratic, jnp.zeros(3)])
