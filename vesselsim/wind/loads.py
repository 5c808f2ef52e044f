"""Wind loads: the hull and superstructure by a coefficient table, the crane links by cross-flow.

**Hull.** From the air's velocity relative to the vessel in body axes, w = (w_x, w_y)
[m/s] (the wind's less the vessel's), the relative speed V = |w| and the angle the relative
wind comes *from*, γ = atan2(−w_y, −w_x) (0 on the bow, π/2 on the starboard beam), give
with q = ½ ρ_a V²

    X = q A_F C_X(γ),  Y = q A_L C_Y(γ),  K = q A_L H C_K(γ),  N = q A_L L C_N(γ)

on the vessel-origin port (body axes, about the origin on the waterline): A_F and A_L the
frontal and lateral projected areas above water, L the length overall, H the roll arm.
The coefficients are a table at K equally spaced γ (`WindCoefficients`), interpolated
periodically by a Catmull–Rom spline: it passes through the table and has a continuous
slope, so gradients with respect to γ exist everywhere. `blendermann_coefficients` fills
the table with Blendermann's (1994) formulas.

Signs: a wind from starboard pushes to port (Y < 0), heels to port (K < 0) and, coming
from forward of the beam, turns the bow away from it (N < 0).

**Crane.** Each link is a slender member of projected area A_i, drag coefficient C_D,i
and axis e_i: the cross-flow principle gives F_i = ½ ρ_a C_D,i A_i |w_n| w_n at its
centre, with w_n the relative air velocity normal to the axis, so a boom pointing into
the wind catches little and one across it the most. The forces enter through the links'
ports (`vesselsim.ports`), so they load the slew and luff drives as well as the hull.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .. import validation as check

#: Air density [kg/m³] at 15 °C (DNV-RP-C205 §2.3.5).
RHO_AIR = 1.226
#: Columns of a coefficient table.
COEFFICIENT_NAMES = ("C_X", "C_Y", "C_K", "C_N")


def _table_shape(name, value, obj) -> None:
    got = np.shape(value)
    if len(got) != 2 or got[1] != 4 or got[0] < 4:
        raise ValueError(
            f"{name} must have shape (K, 4) with K >= 4 equally spaced angles "
            f"0, 2π/K, … and columns {', '.join(COEFFICIENT_NAMES)}, got {got}"
        )


class WindCoefficients(eqx.Module):
    """Wind-load coefficients at K relative-wind angles γ_j = 2π j / K (j = 0 … K − 1).

    table: (K, 4) [C_X, C_Y, C_K, C_N] per angle (dimensionless, the module's forms),
        K >= 4. An array leaf: `jax.grad` reaches every coefficient.
    """

    table: Float[Array, "K 4"] = eqx.field(converter=check.as_float)

    def __check_init__(self):
        check.check_fields(self, {"table": (_table_shape, "finite")})

    @property
    def angles(self) -> Float[Array, " K"]:
        """γ_j [rad] of the table's rows."""
        k = self.table.shape[-2]
        return 2.0 * jnp.pi * jnp.arange(k) / k

    def __call__(self, gamma: ArrayLike) -> Float[Array, "4"]:
        """[C_X, C_Y, C_K, C_N] at γ [rad] (any angle; periodic Catmull–Rom)."""
        table = self.table
        k = table.shape[0]
        s = jnp.mod(jnp.asarray(gamma, dtype=float) * k / (2.0 * jnp.pi), k)
        i = jnp.floor(s)
        u = s - i
        i = i.astype(int)
        p0, p1, p2, p3 = (table[(i + j) % k] for j in (-1, 0, 1, 2))
        return 0.5 * (
            2.0 * p1
            + (p2 - p0) * u
            + (2.0 * p0 - 5.0 * p1 + 4.0 * p2 - p3) * u**2
            + (3.0 * (p1 - p2) + p3 - p0) * u**3
        )


class BlendermannType(eqx.Module):
    """Blendermann's (1994) parameters of a vessel type: transverse drag C_Dt, longitudinal
    drag on the frontal area with the wind from the bow and the stern, cross-force
    parameter δ and rolling-moment factor κ."""

    transverse: float = 0.90
    longitudinal_bow: float = 0.55
    longitudinal_stern: float = 0.80
    delta: float = 0.55
    kappa: float = 1.2


#: Blendermann's offshore supply vessel (Fossen 2021, Table 10.2).
OFFSHORE_SUPPLY_VESSEL = BlendermannType()


def blendermann_coefficients(
    kind: BlendermannType,
    frontal_area: float,
    lateral_area: float,
    length: float,
    centroid_forward: float,
    centroid_height: float,
    n_angles: int = 36,
) -> WindCoefficients:
    """The coefficient table of Blendermann's formulas at `n_angles` angles (every 10°).

    For γ in [0, π] (starboard side; port mirrors it: C_X even, the others odd in γ),
    with C_Dl = C_DlAF A_F / A_L (C_DlAF of the bow up to the beam, of the stern after it)
    and D = 1 − (δ/2)(1 − C_Dl/C_Dt) sin² 2γ:

        C_X = −C_DlAF cos γ / D,   C_Y = −C_Dt sin γ / D,
        C_K = κ (s_H / H) C_Y,     C_N = (s_L / L − 0.18 (γ − π/2)) C_Y,

    H = A_L / L the mean height, s_L the lateral area's centroid forward of midships and
    s_H its height above the waterline [m]; the roll arm of `HullWindage` is then H.
    """
    gamma = 2.0 * np.pi * np.arange(n_angles) / n_angles
    side = np.where(gamma <= np.pi, 1.0, -1.0)
    g = np.where(gamma <= np.pi, gamma, 2.0 * np.pi - gamma)
    c_long = np.where(g <= np.pi / 2, kind.longitudinal_bow, kind.longitudinal_stern)
    c_dl = c_long * frontal_area / lateral_area
    den = 1.0 - 0.5 * kind.delta * (1.0 - c_dl / kind.transverse) * np.sin(2.0 * g) ** 2
    c_x = -c_long * np.cos(g) / den
    c_y = -side * kind.transverse * np.sin(g) / den
    mean_height = lateral_area / length
    c_k = kind.kappa * (centroid_height / mean_height) * c_y
    c_n = (centroid_forward / length - 0.18 * (g - np.pi / 2)) * c_y
    return WindCoefficients(np.stack([c_x, c_y, c_k, c_n], axis=1))


_HULL_CHECKS = {
    "frontal_area": (check.shape(), "positive", "finite"),
    "lateral_area": (check.shape(), "positive", "finite"),
    "length": (check.shape(), "positive", "finite"),
    "roll_arm": (check.shape(), "finite"),
    "air_density": (check.shape(), "positive", "finite"),
}


class HullWindage(eqx.Module):
    """The hull and superstructure in the wind (module docstring); array leaves.

    frontal_area A_F, lateral_area A_L [m²]: projected areas above water.
    length: L, length overall [m]; roll_arm: H [m] (Blendermann's A_L / L).
    coefficients: the `WindCoefficients` table. air_density: ρ_a [kg/m³].
    """

    frontal_area: Float[Array, ""] = eqx.field(converter=check.as_float)
    lateral_area: Float[Array, ""] = eqx.field(converter=check.as_float)
    length: Float[Array, ""] = eqx.field(converter=check.as_float)
    roll_arm: Float[Array, ""] = eqx.field(converter=check.as_float)
    coefficients: WindCoefficients
    air_density: Float[Array, ""] = eqx.field(converter=check.as_float, default=RHO_AIR)

    def __check_init__(self):
        check.check_fields(self, _HULL_CHECKS)
        if not isinstance(self.coefficients, WindCoefficients):
            raise ValueError(
                f"coefficients must be a WindCoefficients, got {type(self.coefficients).__name__}"
            )


def relative_wind(air_velocity: Float[Array, "2"]) -> tuple[Array, Array]:
    """(V² [m²/s²], γ [rad]) of the relative air velocity (w_x, w_y), body axes [m/s]: γ
    the angle it comes from. At V = 0 the angle is 0 with a finite derivative (the loads,
    ∝ V², vanish there anyway)."""
    wx, wy = air_velocity[0], air_velocity[1]
    v2 = wx**2 + wy**2
    calm = v2 < 1e-24
    gamma = jnp.arctan2(-jnp.where(calm, 0.0, wy), -jnp.where(calm, -1.0, wx))
    return v2, gamma


def hull_wind_load(windage: HullWindage, air_velocity: Float[Array, "2"]) -> Float[Array, "6"]:
    """[X, Y, 0, K, 0, N] [N, N·m] on the vessel-origin port, body axes, from the air's
    velocity relative to the vessel (w_x, w_y) [m/s] in body axes."""
    v2, gamma = relative_wind(air_velocity)
    c = windage.coefficients(gamma)
    q = 0.5 * windage.air_density * v2
    a_l = windage.lateral_area
    zero = jnp.zeros_like(q)
    return jnp.stack(
        [
            q * windage.frontal_area * c[0],
            q * a_l * c[1],
            zero,
            q * a_l * windage.roll_arm * c[2],
            zero,
            q * a_l * windage.length * c[3],
        ]
    )


def _unit_rows(name, value, obj) -> None:
    v = check._array(name, value)
    if v is not None and not np.allclose(np.linalg.norm(v, axis=-1), 1.0, atol=1e-9):
        raise ValueError(f"{name} must hold unit vectors (one per link), got {v.tolist()}")


_CRANE_CHECKS = {
    "area": (check.shape("k"), "nonnegative", "finite"),
    "drag_coefficient": (check.shape("k"), "nonnegative", "finite"),
    "center": (check.shape("k", 3), "finite"),
    "axis": (check.shape("k", 3), "finite", _unit_rows),
}


class CraneWindage(eqx.Module):
    """The crane links in the wind, one slender member per link (module docstring).

    area: (k,) projected areas A_i [m²] (length × width); drag_coefficient: (k,) C_D,i.
    center: (k, 3) each member's centre in its own link's frame [m].
    axis: (k, 3) each member's unit axis in its own link's frame.
    """

    area: Float[Array, " k"] = eqx.field(converter=check.as_float)
    drag_coefficient: Float[Array, " k"] = eqx.field(converter=check.as_float)
    center: Float[Array, "k 3"] = eqx.field(converter=check.as_float)
    axis: Float[Array, "k 3"] = eqx.field(converter=check.as_float)

    def __check_init__(self):
        check.check_fields(self, _CRANE_CHECKS)


def crane_wind_forces(
    windage: CraneWindage,
    air_velocity: Float[Array, "k 3"],
    axes: Float[Array, "k 3"],
    air_density: ArrayLike = RHO_AIR,
) -> Float[Array, "k 3"]:
    """F_i = ½ ρ_a C_D,i A_i |w_n| w_n (k, 3) [N] at the links' centres, from the relative
    air velocities w (k, 3) [m/s] and the members' unit axes (k, 3), all in one frame."""
    along = jnp.sum(air_velocity * axes, axis=-1, keepdims=True)
    normal = air_velocity - along * axes
    # A smooth |w_n|: its derivative is finite where the normal flow vanishes.
    speed = jnp.sqrt(jnp.sum(normal**2, axis=-1, keepdims=True) + 1e-12)
    scale = 0.5 * air_density * windage.drag_coefficient * windage.area
    return scale[:, None] * speed * normal


class Windage(eqx.Module):
    """What the wind acts on: the hull (`HullWindage`) and the crane links
    (`CraneWindage`, or None)."""

    hull: HullWindage
    crane: CraneWindage | None = None
