"""Buoyancy of the box hull as a heave compliance plus the metacentric moments (MODEL.md §5).

Weights are not here: every body's weight enters through its own CG port
(`vesselsim.gravity_quasi_force`), which supplies the +W·KG part of the righting moment.
"""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, Float

from ..kinematics import rotation
from .hull import BoxHull


def buoyancy_force(hull: BoxHull, q, rho, g) -> Float[Array, "6"]:
    """Buoyancy on the vessel, body axes: [force (3) N; moment about the origin (3) N·m].

    Force [0, 0, −ρ g ∇] (inertial, up) with ∇ = A_w (T₀ + z_n); moments
    roll −ρ g ∇ (KM_T − T₀) sin φ cos θ, pitch −ρ g ∇ (KM_L − T₀) sin θ and
    yaw ρ g ∇ (KM_L − KM_T) sin θ tan φ.

    The three moments are those of the one vertical force acting at the point
    r_B = [−(KM_L − KM_T) tan θ / cos φ, 0, −(KM_T − T₀)] (body axes): the transverse
    metacentre, shifted aft as the hull trims. A single vertical force has no moment about
    the vertical, so weights and buoyancy cannot spin the vessel; roll and pitch moments
    from two different points (M_T, M_L) would leave a spurious body-yaw moment
    −x W sin φ from every off-centre weight of a heeled, trimmed vessel (a 100 t load
    35 m aft at 2° heel: ~1 MN·m, which DP would fight with thrust).
    """
    heave, phi, theta = q[2], q[3], q[4]
    weight_of_water = rho * g * hull.displacement(heave)
    force_b = rotation(q[3:6]).T @ jnp.array([0.0, 0.0, -1.0]) * weight_of_water
    km_t, km_l = hull.metacentre_heights(heave)
    roll = -weight_of_water * (km_t - hull.draught) * jnp.sin(phi) * jnp.cos(theta)
    pitch = -weight_of_water * (km_l - hull.draught) * jnp.sin(theta)
    yaw = weight_of_water * (km_l - km_t) * jnp.sin(theta) * jnp.tan(phi)
    return jnp.concatenate([force_b, jnp.stack([roll, pitch, yaw])])
