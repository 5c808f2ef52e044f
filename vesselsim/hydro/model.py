"""The hydrodynamic loads on the hull, collected into one vessel quasi-force (MODEL.md §5–8).

Everything here acts on the vessel body through its origin port: buoyancy, linear and
quadratic damping on the velocity relative to the current, the added-mass Coriolis
correction for current, first-order wave excitation and second-order drift. The added
mass itself is not a force: it joins the IC-field inertia (`added_mass_matrix`).
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from .. import _validation as check
from ..kinematics import rotation
from .damping import current_added_mass_correction, damping_force
from .drift import drift_force
from .hull import BoxHull
from .restoring import buoyancy_force
from .sea import SeaState, calm_sea
from .waves import BottomGrid, PanelMesh, wave_excitation


class Hydrodynamics(eqx.Module):
    """Hull and hydrodynamic coefficients; every number is an array leaf.

    added_mass: (6,) diagonal B_A [kg, kg, kg, kg·m², kg·m², kg·m²], positive.
    linear_damping: (6,) diagonal D_L [kg/s, …, kg·m²/s].
    drag_coefficient: C_D of the quadratic drag (surge, sway, heave).
    drift_coefficients: (c_surge, c_sway), reflection coefficients in [0, 1].
    """

    hull: BoxHull
    panels: BottomGrid | PanelMesh
    added_mass: Float[Array, "6"]
    linear_damping: Float[Array, "6"]
    drag_coefficient: Float[Array, ""]
    drift_coefficients: Float[Array, "2"]
    rho: Float[Array, ""]
    g: Float[Array, ""]

    def __init__(
        self,
        hull,
        panels,
        added_mass,
        linear_damping,
        drag_coefficient=1.0,
        drift_coefficients=(0.3, 0.5),
        rho=1025.0,
        g=9.81,
    ):
        self.hull, self.panels = hull, panels
        self.added_mass = jnp.asarray(added_mass, dtype=float)
        self.linear_damping = jnp.asarray(linear_damping, dtype=float)
        self.drag_coefficient = jnp.asarray(drag_coefficient, dtype=float)
        self.drift_coefficients = jnp.asarray(drift_coefficients, dtype=float)
        self.rho = jnp.asarray(rho, dtype=float)
        self.g = jnp.asarray(g, dtype=float)
        check.check_shape("added_mass", self.added_mass, (6,))
        check.check_nonnegative("added_mass", self.added_mass)
        check.check_shape("linear_damping", self.linear_damping, (6,))
        check.check_nonnegative("linear_damping", self.linear_damping)
        check.check_nonnegative("drag_coefficient", self.drag_coefficient)
        check.check_shape("drift_coefficients", self.drift_coefficients, (2,))
        check.check_in_range("drift_coefficients", self.drift_coefficients, 0.0, 1.0)
        check.check_positive("rho", self.rho)
        check.check_positive("g", self.g)

    @property
    def projected_area(self) -> Float[Array, "3"]:
        """A_p = (B·T₀, L·T₀, L·B) [m²] for surge, sway and heave drag (§7)."""
        h = self.hull
        return jnp.stack([h.beam * h.draught, h.length * h.draught, h.length * h.beam])

    def added_mass_matrix(self, n: int) -> Float[Array, "n n"]:
        """B_A as an (n, n) matrix, zero on the crane joints (§6, eq. 59)."""
        return jnp.diag(jnp.concatenate([self.added_mass, jnp.zeros(n - 6)]))


class Environment(eqx.Module):
    """The sea state and a uniform current `current` (3,) [m/s], NED, constant in time."""

    sea: SeaState
    current: Float[Array, "3"]

    def __init__(self, sea: SeaState | None = None, current=(0.0, 0.0, 0.0)):
        self.sea = calm_sea() if sea is None else sea
        self.current = jnp.asarray(current, dtype=float)
        check.check_shape("current", self.current, (3,))
        check.check_finite("current", self.current)


def vessel_hydro_force(
    hydro: Hydrodynamics, env: Environment, t, q: Float[Array, " n"], omega: Float[Array, " n"]
) -> Float[Array, "6"]:
    """Sum of the hydrodynamic loads on the vessel in body axes, about the body origin (6,)."""
    rot = rotation(q[3:6])
    nu = omega[0:6]
    nu_r = nu - jnp.concatenate([rot.T @ env.current, jnp.zeros(3)])
    c_surge, c_sway = hydro.drift_coefficients[0], hydro.drift_coefficients[1]
    return (
        buoyancy_force(hydro.hull, q, hydro.rho, hydro.g)
        + damping_force(
            hydro.linear_damping, hydro.drag_coefficient, hydro.projected_area, hydro.rho, nu_r
        )
        + current_added_mass_correction(hydro.added_mass, nu, nu_r)
        + wave_excitation(
            hydro.panels, env.sea, t, q[0:3], rot, hydro.added_mass[0:3], hydro.rho, hydro.g
        )
        + drift_force(
            env.sea,
            t,
            q[5],
            hydro.hull.length,
            hydro.hull.beam,
            c_surge,
            c_sway,
            hydro.rho,
            hydro.g,
        )  # fmt: skip
    )


def hydro_quasi_force(t, q, omega, args) -> Float[Array, " n"]:
    """`QuasiForce` for the multibody solve: args = (Hydrodynamics, Environment)."""
    hydro, env = args
    return jnp.zeros(q.shape[0]).at[0:6].set(vessel_hydro_force(hydro, env, t, q, omega))
