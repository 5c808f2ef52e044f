"""The hydrodynamic loads on the hull, collected into one vessel quasi-force (MODEL.md §5–8).

Everything here acts on the vessel body through its origin port: buoyancy, linear and
quadratic damping on the velocity relative to the current, the added-mass Coriolis
correction for current, first-order wave excitation and second-order drift. The added
mass itself is not a force: it joins the IC-field inertia (`added_mass_matrix`).
"""

from __future__ import annotations

from typing import NamedTuple

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from .. import validation as check
from ..constants import GRAVITY, RHO_WATER
from ..kinematics import rotation
from ..ports import vessel_wrench
from ..wind.field import Wind
from .damping import current_added_mass_correction, damping_force
from .drift import drift_force
from .hull import BoxHull
from .restoring import buoyancy_force
from .sea import SeaState, calm_sea
from .waves import BottomGrid, PanelMesh, WettedBox, wave_excitation

_HYDRO_CHECKS = {
    "added_mass": (check.shape(6), "nonnegative"),
    "linear_damping": (check.shape(6), "nonnegative"),
    "drag_coefficient": ("nonnegative",),
    "drift_coefficients": (check.shape(2), (0.0, 1.0)),
    "rho": ("positive",),
    "g": ("positive",),
}


class Hydrodynamics(eqx.Module):
    """Hull and hydrodynamic coefficients; every number is an array leaf.

    added_mass: (6,) diagonal B_A [kg, kg, kg, kg·m², kg·m², kg·m²], positive.
    linear_damping: (6,) diagonal D_L [kg/s, …, kg·m²/s].
    drag_coefficient: C_D of the quadratic drag (surge, sway, heave).
    drift_coefficients: (c_surge, c_sway), reflection coefficients in [0, 1].
    """

    hull: BoxHull
    panels: BottomGrid | WettedBox | PanelMesh
    added_mass: Float[Array, "6"] = eqx.field(converter=check.as_float)
    linear_damping: Float[Array, "6"] = eqx.field(converter=check.as_float)
    drag_coefficient: Float[Array, ""] = eqx.field(converter=check.as_float, default=1.0)
    drift_coefficients: Float[Array, "2"] = eqx.field(converter=check.as_float, default=(0.3, 0.5))
    rho: Float[Array, ""] = eqx.field(converter=check.as_float, default=RHO_WATER)
    g: Float[Array, ""] = eqx.field(converter=check.as_float, default=GRAVITY)

    def __check_init__(self):
        check.check_fields(self, _HYDRO_CHECKS)

    @property
    def projected_area(self) -> Float[Array, "3"]:
        """A_p = (B·T₀, L·T₀, L·B) [m²] for surge, sway and heave drag (§7)."""
        h = self.hull
        return jnp.stack([h.beam * h.draught, h.length * h.draught, h.length * h.beam])

    def added_mass_matrix(self, n: int) -> Float[Array, "n n"]:
        """B_A as an (n, n) matrix, zero on the crane joints (§6, eq. 59)."""
        return jnp.diag(jnp.concatenate([self.added_mass, jnp.zeros(n - 6)]))


_ENV_CHECKS = {"current": (check.shape(3), "finite")}


def _calm_if_none(sea: SeaState | None) -> SeaState:
    return calm_sea() if sea is None else sea


class Environment(eqx.Module):
    """The sea state, a uniform current `current` (3,) [m/s], NED, constant in time, and
    the wind (`vesselsim.wind.Wind`, or None for none)."""

    sea: SeaState = eqx.field(converter=_calm_if_none, default=None)
    current: Float[Array, "3"] = eqx.field(converter=check.as_float, default=(0.0, 0.0, 0.0))
    wind: Wind | None = None

    def __check_init__(self):
        check.check_fields(self, _ENV_CHECKS)
        if self.wind is not None and not isinstance(self.wind, Wind):
            raise ValueError(f"wind must be a vesselsim.wind.Wind or None, got {self.wind!r}")


class HullLoads(NamedTuple):
    """The hydrodynamic loads on the vessel-origin port, each (6,), body axes [N, N·m]."""

    restoring: Float[Array, "6"]  # buoyancy (§5)
    hydrodynamics: Float[Array, "6"]  # damping with current, added-mass current term (§6–7)
    waves: Float[Array, "6"]  # first-order excitation (§8)
    drift: Float[Array, "6"]  # second-order drift (§8)


def hull_loads(
    hydro: Hydrodynamics,
    env: Environment,
    t,
    q: Float[Array, " n"],
    omega: Float[Array, " n"],
    rot: Float[Array, "3 3"] | None = None,
) -> HullLoads:
    """Every hydrodynamic load on the hull at (t, q, ω), named (MODEL.md §5–8).

    rot: R(Θ) when the caller has it (the port step does).
    """
    rot = rotation(q[3:6]) if rot is None else rot
    nu = omega[0:6]
    nu_r = nu - jnp.concatenate([rot.T @ env.current, jnp.zeros(3)])
    c_surge, c_sway = hydro.drift_coefficients[0], hydro.drift_coefficients[1]
    damping = damping_force(
        hydro.linear_damping, hydro.drag_coefficient, hydro.projected_area, hydro.rho, nu_r
    )
    return HullLoads(
        restoring=buoyancy_force(hydro.hull, q, hydro.rho, hydro.g),
        hydrodynamics=damping + current_added_mass_correction(hydro.added_mass, nu, nu_r),
        waves=wave_excitation(
            hydro.panels, env.sea, t, q[0:3], rot, hydro.added_mass[0:3], hydro.rho, hydro.g
        ),
        drift=drift_force(
            env.sea,
            t,
            q[5],
            hydro.hull.length,
            hydro.hull.beam,
            c_surge,
            c_sway,
            hydro.rho,
            hydro.g,
        ),
    )


def vessel_hydro_force(
    hydro: Hydrodynamics, env: Environment, t, q: Float[Array, " n"], omega: Float[Array, " n"]
) -> Float[Array, "6"]:
    """Sum of the hydrodynamic loads on the vessel in body axes, about the body origin (6,)."""
    return sum(hull_loads(hydro, env, t, q, omega))


def hydro_quasi_force(t, q, omega, args) -> Float[Array, " n"]:
    """`QuasiForce` for the multibody solve: args = (Hydrodynamics, Environment)."""
    hydro, env = args
    return vessel_wrench(q.shape[0], vessel_hydro_force(hydro, env, t, q, omega))
