"""First-order wave excitation on the wetted hull bottom (MODEL.md §8, eq. 64–67).

Only the bottom is wetted. It is cut into panels; on panel k, at its current inertial
position, the sea gives

* the Froude–Krylov pressure force −p_D,k A_k n_k (n_k the outward unit normal, body
  frame; for the flat bottom n = +z_b, so p_D > 0 pushes the hull up, along −z_b), with
  p_D = Σ ρ g ζ_i e^(−k_i d) sin χ_i;
* a diffraction / added-mass force (A_k / ΣA) diag(A11, A22, A33) Rᵀ a_k, with the particle
  acceleration in inertial axes a_k = [a_h cos β_w, a_h sin β_w, a_z],
  a_h = Σ ω_i² ζ_i e^(−k_i d) cos χ_i, a_z = Σ ω_i² ζ_i e^(−k_i d) sin χ_i (z down).

The panel depth d is the panel centre's inertial z (positive down), used as is: no
clipping, which keeps the grid sum a geometric series. χ_i is the phase of
`vesselsim.hydro.sea` (ω_i t − k_i (x cos β_w + y sin β_w) + ε_i).

All functions return the generalised force in the body frame, (6,) =
[F_x, F_y, F_z, M_x, M_y, M_z] in N and N·m, torques Σ r_k × F_k about the *body origin*
(midships, centre line, design waterline), ready to enter ṗ as a port force on the vessel.

Two evaluations of the same discrete sum:

* `wave_excitation_mesh`: any panel mesh, O(N·P) transcendentals.
* `wave_excitation_grid`: the flat rectangular bottom, whose panel centres form a uniform
  grid. Phase and depth of panel (i, j) are affine in i and j, so per component the sums
  Σ_ij e^(−k d_ij + i χ_ij) (and the first moments Σ i (…), Σ j (…) needed for the
  torques) are products of geometric series in closed form, O(N).
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .. import _validation as check
from ..constants import GRAVITY, RHO_WATER
from .sea import SeaState


def _unit_rows(name, value, obj) -> None:
    if check.is_concrete(value):
        norms = np.linalg.norm(np.asarray(value), axis=1)
        if not np.allclose(norms, 1.0, rtol=0.0, atol=1e-9):
            raise ValueError(
                f"{name} must be unit vectors, got lengths in "
                f"[{norms.min():.6g}, {norms.max():.6g}]"
            )


_MESH_CHECKS = {
    "areas": (check.shape("P", nonempty=True), "positive"),
    "centres": (check.shape("P", 3),),
    "normals": (check.shape("P", 3), _unit_rows),
}


class PanelMesh(eqx.Module):
    """A general panelled wetted surface, fixed in the body frame.

    Attributes:
        centres: (P, 3) panel centres, body frame [m].
        areas: (P,) panel areas [m²], > 0.
        normals: (P, 3) outward unit normals (out of the hull, into the water), body frame.
    """

    centres: Float[Array, "P 3"] = eqx.field(converter=check.as_float)
    areas: Float[Array, " P"] = eqx.field(converter=check.as_float)
    normals: Float[Array, "P 3"] = eqx.field(converter=check.as_float)

    def __check_init__(self):
        check.check_fields(self, _MESH_CHECKS)

    @property
    def n_panels(self) -> int:
        return self.areas.shape[0]


def _count(name, value, obj) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{name} must be an int >= 1, got {value!r}")


def _scalar(name, value, obj) -> None:
    if np.shape(value) != ():
        raise ValueError(f"{name} must be a scalar, got shape {np.shape(value)}")


_GRID_CHECKS = {
    "n_x": (_count,),
    "n_y": (_count,),
    "length": (_scalar, "positive"),
    "beam": (_scalar, "positive"),
    "keel_z": (_scalar,),
    "centre_x": (_scalar,),
    "centre_y": (_scalar,),
}


class BottomGrid(eqx.Module):
    """Flat rectangular bottom of a box hull, cut into n_x × n_y equal panels.

    The bottom lies in the body plane z = keel_z (the keel, at the design draught T₀ below
    the body origin), spans `length` along body x and `beam` along body y, and is centred
    at body (centre_x, centre_y). Panel (i, j) has its centre at
    x = centre_x + (i − (n_x − 1)/2) Δx, y = centre_y + (j − (n_y − 1)/2) Δy, with
    Δx = length / n_x, Δy = beam / n_y; its outward normal is +z_b (down).

    Attributes:
        length, beam: L, B [m], > 0 (array leaves: differentiable).
        keel_z: body z of the bottom [m] (T₀ for the design draught).
        centre_x, centre_y: body x, y of the bottom's centre [m].
        n_x, n_y: panel counts (static ints >= 1).
    """

    length: Float[Array, ""]
    beam: Float[Array, ""]
    keel_z: Float[Array, ""]
    centre_x: Float[Array, ""]
    centre_y: Float[Array, ""]
    n_x: int = eqx.field(static=True)
    n_y: int = eqx.field(static=True)

    def __check_init__(self):
        check.check_fields(self, _GRID_CHECKS)

    @property
    def dx(self) -> Float[Array, ""]:
        """Panel length Δx along body x [m]."""
        return self.length / self.n_x

    @property
    def dy(self) -> Float[Array, ""]:
        """Panel width Δy along body y [m]."""
        return self.beam / self.n_y

    @property
    def n_panels(self) -> int:
        return self.n_x * self.n_y

    def to_mesh(self) -> PanelMesh:
        """The same panels as a general `PanelMesh` (i-major order: x outer, y inner)."""
        ix = jnp.arange(self.n_x, dtype=float) - 0.5 * (self.n_x - 1)
        iy = jnp.arange(self.n_y, dtype=float) - 0.5 * (self.n_y - 1)
        x = jnp.repeat(self.centre_x + ix * self.dx, self.n_y)
        y = jnp.tile(self.centre_y + iy * self.dy, self.n_x)
        z = jnp.full((self.n_panels,), 1.0) * self.keel_z
        normals = jnp.zeros((self.n_panels, 3)).at[:, 2].set(1.0)
        areas = jnp.full((self.n_panels,), 1.0) * (self.dx * self.dy)
        return PanelMesh(jnp.stack([x, y, z], axis=1), areas, normals)


def box_bottom_grid(
    length: ArrayLike,
    beam: ArrayLike,
    keel_z: ArrayLike,
    n_x: int,
    n_y: int,
    *,
    centre_x: ArrayLike = 0.0,
    centre_y: ArrayLike = 0.0,
) -> BottomGrid:
    """Bottom grid of a box hull L × B with the keel at body z = keel_z (MODEL.md §8, §12).

    The reference hull is `box_bottom_grid(107.0, 22.0, 5.1184, 100, 5)`: panels of
    1.07 m × 4.4 m.

    Raises:
        ValueError: length or beam <= 0, or n_x, n_y not ints >= 1.
    """
    return BottomGrid(
        length=jnp.asarray(length, dtype=float),
        beam=jnp.asarray(beam, dtype=float),
        keel_z=jnp.asarray(keel_z, dtype=float),
        centre_x=jnp.asarray(centre_x, dtype=float),
        centre_y=jnp.asarray(centre_y, dtype=float),
        n_x=n_x,
        n_y=n_y,
    )


def _check_pose(position, rotation, added_mass_diag, diffraction: bool) -> None:
    if np.shape(position) != (3,):
        raise ValueError(f"position must have shape (3,), got {np.shape(position)}")
    if np.shape(rotation) != (3, 3):
        raise ValueError(f"rotation must have shape (3, 3), got {np.shape(rotation)}")
    if diffraction:
        if added_mass_diag is None:
            raise ValueError("added_mass_diag (A11, A22, A33) is required when diffraction=True")
        if np.shape(added_mass_diag) != (3,):
            raise ValueError(
                f"added_mass_diag must have shape (3,), got {np.shape(added_mass_diag)}"
            )


def wave_excitation_mesh(
    mesh: PanelMesh,
    sea: SeaState,
    t: ArrayLike,
    position: Float[Array, " 3"],
    rotation: Float[Array, "3 3"],
    added_mass_diag: Float[Array, " 3"] | None = None,
    rho: ArrayLike = RHO_WATER,
    g: ArrayLike = GRAVITY,
    *,
    diffraction: bool = True,
) -> Float[Array, " 6"]:
    """Wave excitation by the general panel sum, O(N·P) (MODEL.md §8, eq. 66–67).

    Args:
        mesh: wetted panels (body frame).
        sea: the sea state (N components).
        t: time [s].
        position: (3,) NED position of the body origin [m].
        rotation: (3, 3) R(Θ), body → inertial (c_n = R c_b).
        added_mass_diag: (3,) translational added masses (A11, A22, A33) [kg]; required
            when `diffraction` is on.
        rho: water density [kg/m³].
        g: gravitational acceleration [m/s²].
        diffraction: include the diffraction / added-mass term (off: Froude–Krylov only).

    Returns:
        (6,) body-frame force [N] and torque about the body origin [N·m].
    """
    _check_pose(position, rotation, added_mass_diag, diffraction)
    position = jnp.asarray(position, dtype=float)
    rotation = jnp.asarray(rotation, dtype=float)
    centres = mesh.centres
    points = position[None, :] + centres @ rotation.T  # (P, 3) inertial
    cb, sb = jnp.cos(sea.direction), jnp.sin(sea.direction)
    along = points[:, 0] * cb + points[:, 1] * sb
    k = sea.wavenumber[None, :]
    chi = (sea.omega * t + sea.phase)[None, :] - along[:, None] * k  # (P, N)
    decay = jnp.exp(-points[:, 2:3] * k)
    decay_sin = decay * jnp.sin(chi)

    pressure = rho * g * (decay_sin @ sea.amplitude)  # (P,) p_D [Pa]
    forces = -(pressure * mesh.areas)[:, None] * mesh.normals
    if diffraction:
        w = sea.omega**2 * sea.amplitude
        a_h = (decay * jnp.cos(chi)) @ w
        a_z = decay_sin @ w
        accel_n = jnp.stack([a_h * cb, a_h * sb, a_z], axis=1)  # (P, 3) inertial
        accel_b = accel_n @ rotation  # rows Rᵀ a_k
        weights = mesh.areas / jnp.sum(mesh.areas)
        added = jnp.asarray(added_mass_diag, dtype=float)
        forces = forces + weights[:, None] * accel_b * added[None, :]
    torque = jnp.sum(jnp.cross(centres, forces), axis=0)
    return jnp.concatenate([jnp.sum(forces, axis=0), torque])


# Taylor branch of the Dirichlet sums below for n |a| < _TAYLOR_RADIUS. The closed form of
# D' loses about 12 ε / (n|a|)² to cancellation (1e-14 at the switch); the Taylor series
# through a^10, truncated, errs by about 3 (n|a|/2)^10 / (13 · 11!) (1e-15 at the switch).
_TAYLOR_RADIUS = 0.5
_TAYLOR_ORDER = 5  # even powers a^0 … a^(2·order) in D


def _centred_power_sums(n: int) -> np.ndarray:
    """M_p = Σ_m m^p over m = −(n−1)/2 … (n−1)/2 for p = 0, 2, …, 2·_TAYLOR_ORDER."""
    m = np.arange(n, dtype=float) - 0.5 * (n - 1)
    return np.array([np.sum(m ** (2 * q)) for q in range(_TAYLOR_ORDER + 1)])


def _csinh_ccosh(z):
    """sinh z and cosh z for complex z from real functions, accurate for small z.

    Built on one `expm1` instead of `sinh` and `cosh`, which cost about four times as much
    on XLA's CPU backend; sinh x = (e^x − 1)(1 + e^−x)/2 keeps full relative accuracy as
    x → 0. Evaluated at |x| (sinh odd, cosh even): at x < −37, e^x − 1 rounds to −1 and
    e^−x = 1/(1 + (e^x − 1)) would divide by zero. Fine for |Re z| < 700 (no overflow).
    """
    x, y = jnp.real(z), jnp.imag(z)
    negative = x < 0
    em = jnp.expm1(jnp.where(negative, -x, x))
    inv = 1.0 / (1.0 + em)  # e^−|x|
    shx = 0.5 * em * (1.0 + inv) * jnp.where(negative, -1.0, 1.0)
    chx = 0.5 * (1.0 + em + inv)
    sy, cy = jnp.sin(y), jnp.cos(y)
    return jax.lax.complex(shx * cy, chx * sy), jax.lax.complex(chx * cy, shx * sy)


def _dirichlet(a, counts: tuple[int, ...]):
    """D(a) = Σ_m e^(m a) and D'(a) = Σ_m m e^(m a), m = −(n−1)/2 … (n−1)/2, complex a.

    `a` has shape (len(counts), N): row r uses n = counts[r] terms (both grid axes in one
    pass, which halves the compiled graph).

    The centred geometric series in closed form, D = sinh(n a/2) / sinh(a/2), with the
    removable singularity at r = e^a = 1 guarded. r = 1 happens at a = 0 (a grid axis
    perpendicular to the waves, or very long waves) and also at a = 2πi·T (T integer: the
    panel spacing is a whole number of wavelengths), so Im a is first reduced to [−π, π]:
    D(a_r + 2πiT) = (−1)^(T (n−1)) D(a_r). Near a_r = 0 a Taylor series in a_r replaces the
    closed form, selected with a double `where` so that gradients stay finite. n = 1 needs
    no special case: D = 1 and D' = 0 in both branches.
    """
    n = np.array(counts, dtype=float)[:, None]
    turns = jax.lax.stop_gradient(jnp.round(jnp.imag(a) / (2.0 * jnp.pi)))
    a = a - 2j * jnp.pi * turns
    sign = 1.0 - 2.0 * jnp.mod(turns * (n - 1.0), 2.0)

    small = (jnp.real(a) ** 2 + jnp.imag(a) ** 2) * n**2 < _TAYLOR_RADIUS**2
    a_big = jnp.where(small, 1.0 + 0.0j, a)  # n·|1| >= 0.5: the placeholder is never small
    sh, ch = _csinh_ccosh(0.5 * a_big)
    shn, chn = _csinh_ccosh(0.5 * n * a_big)
    # 1/sh as conj(sh)/|sh|²: one real division instead of XLA's overflow-guarded complex
    # division. Here |a/2| >= 1/(4n) with |Im a/2| <= π/2, where sinh has no zero, so
    # |sh| is bounded away from 0. (|sh|² overflows only for |Re a| > 700, a depth change
    # of 700/k metres from one panel to the next: not a ship.)
    inv_sh = jnp.conj(sh) / (jnp.real(sh) ** 2 + jnp.imag(sh) ** 2)
    d_big = shn * inv_sh
    dd_big = (0.5 * n * chn - 0.5 * d_big * ch) * inv_sh

    a_small = jnp.where(small, a, 0.0j)
    sums = np.stack([_centred_power_sums(c) for c in counts], axis=1)  # (order + 1, rows)
    a2 = a_small * a_small
    # Horner in a²: D = Σ_q M_2q a^2q/(2q)!, D' = Σ_{q>=1} M_2q a^(2q−1)/(2q−1)!.
    d_small = jnp.zeros_like(a_small)
    dd_small = jnp.zeros_like(a_small)
    for q in range(_TAYLOR_ORDER, -1, -1):
        d_small = d_small * a2 + sums[q][:, None] / math.factorial(2 * q)
    for q in range(_TAYLOR_ORDER, 0, -1):
        dd_small = dd_small * a2 + sums[q][:, None] / math.factorial(2 * q - 1)
    dd_small = dd_small * a_small

    d = jnp.where(small, d_small, d_big) * sign
    dd = jnp.where(small, dd_small, dd_big) * sign
    return d, dd


def wave_excitation_grid(
    grid: BottomGrid,
    sea: SeaState,
    t: ArrayLike,
    position: Float[Array, " 3"],
    rotation: Float[Array, "3 3"],
    added_mass_diag: Float[Array, " 3"] | None = None,
    rho: ArrayLike = RHO_WATER,
    g: ArrayLike = GRAVITY,
    *,
    diffraction: bool = True,
) -> Float[Array, " 6"]:
    """Wave excitation on a flat bottom grid in closed form, O(N) (MODEL.md §8, eq. 66–67).

    Exactly the panel sum of `wave_excitation_mesh` on `grid.to_mesh()` (to rounding), but
    with each component's sum over the n_x × n_y panels done as a product of two geometric
    series: with the panel index m_x, m_y centred on the grid,

        Σ e^(−k d + iχ) = e^(−k d_c + iχ_c) D(a) D(b),
        a = −k Δx (R₃₁ + i (R₁₁ cos β_w + R₂₁ sin β_w)),  b likewise with column 2 of R,

    where (d_c, χ_c) belong to the grid centre and D is the centred Dirichlet sum; the
    moment sums Σ m_x (…) and Σ m_y (…) replace D by D'. Panel weights for the diffraction
    term are 1/(n_x n_y) (equal areas).

    Arguments and return value as `wave_excitation_mesh`.
    """
    _check_pose(position, rotation, added_mass_diag, diffraction)
    position = jnp.asarray(position, dtype=float)
    rotation = jnp.asarray(rotation, dtype=float)
    dx, dy = grid.dx, grid.dy
    centre_b = jnp.stack([grid.centre_x, grid.centre_y, grid.keel_z])
    centre_n = position + rotation @ centre_b
    cb, sb = jnp.cos(sea.direction), jnp.sin(sea.direction)
    k = sea.wavenumber

    chi_c = sea.omega * t + sea.phase - k * (centre_n[0] * cb + centre_n[1] * sb)
    base = jnp.exp(-k * centre_n[2]) * jax.lax.complex(jnp.cos(chi_c), jnp.sin(chi_c))
    # Change of the exponent −k d + iχ per panel step along body x (column 0 of R) and y.
    ex, ey = rotation[:, 0], rotation[:, 1]
    a = -k * dx * jax.lax.complex(ex[2], ex[0] * cb + ex[1] * sb)
    b = -k * dy * jax.lax.complex(ey[2], ey[0] * cb + ey[1] * sb)
    (d_a, d_b), (dd_a, dd_b) = _dirichlet(jnp.stack([a, b]), (grid.n_x, grid.n_y))
    # Rows: Σ_ij e^(…), Σ_ij m_x e^(…), Σ_ij m_y e^(…), each (N,).
    sums = base[None, :] * jnp.stack([d_a * d_b, dd_a * d_b, d_a * dd_b])  # (3, N)
    re, im = jnp.real(sums), jnp.imag(sums)

    area = dx * dy
    p0, px, py = rho * g * area * (im @ sea.amplitude)  # Σ p A, Σ m_x p A, Σ m_y p A
    # Pressure forces −p A e_z: torque Σ r × F = (−Σ p A y, Σ p A x, 0).
    force = jnp.stack([0.0 * p0, 0.0 * p0, -p0])
    torque = jnp.stack([-(grid.centre_y * p0 + dy * py), grid.centre_x * p0 + dx * px, 0.0 * p0])
    if diffraction:
        w = sea.omega**2 * sea.amplitude
        c, s = re @ w, im @ w  # (3,) Σ a_h-like and Σ a_z-like sums
        accel_n = jnp.stack([c * cb, c * sb, s], axis=1)  # (3, 3) rows: inertial vectors
        added = jnp.asarray(added_mass_diag, dtype=float)
        f0, fx, fy = (accel_n @ rotation) * added[None, :] / grid.n_panels
        force = force + f0
        # Σ r_ij × F_ij = r_c × ΣF + Δx e_x × Σ m_x F + Δy e_y × Σ m_y F.
        torque = (
            torque
            + jnp.cross(centre_b, f0)
            + dx * jnp.stack([0.0 * fx[0], -fx[2], fx[1]])
            + dy * jnp.stack([fy[2], 0.0 * fy[0], -fy[0]])
        )
    return jnp.concatenate([force, torque])


def wave_excitation(
    hull: PanelMesh | BottomGrid,
    sea: SeaState,
    t: ArrayLike,
    position: Float[Array, " 3"],
    rotation: Float[Array, "3 3"],
    added_mass_diag: Float[Array, " 3"] | None = None,
    rho: ArrayLike = RHO_WATER,
    g: ArrayLike = GRAVITY,
    *,
    diffraction: bool = True,
) -> Float[Array, " 6"]:
    """Wave excitation on `hull`: closed form for a `BottomGrid`, panel sum for a mesh.

    The choice is made in Python at trace time. Arguments and return value as
    `wave_excitation_mesh`.
    """
    if isinstance(hull, BottomGrid):
        fn = wave_excitation_grid
    elif isinstance(hull, PanelMesh):
        fn = wave_excitation_mesh
    else:
        raise TypeError(f"hull must be a PanelMesh or a BottomGrid, got {type(hull).__name__}")
    return fn(hull, sea, t, position, rotation, added_mass_diag, rho, g, diffraction=diffraction)
