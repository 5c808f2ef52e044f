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

import functools as ft
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .. import validation as check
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


DIFFRACTION_LEVERS = ("panel", "waterplane")
"""Where a panel's diffraction (added-mass) force acts. The radiation force −A ν̇ of the
constant, diagonal added mass acts at the body origin, on the waterplane. A body that
moves with the water feels no net diffraction and radiation force, and it must feel no
net moment either: so the distributed diffraction forces of the whole wetted hull act on
the waterplane ("waterplane"), above their panels. At their panels ("panel", the paper's
bottom) the sway term A22 a acting at depth against −A22 ÿ at the origin would leave a
spurious roll couple: on the reference box (`vesselsim.reference.HULL_PANELS`) in 30 s
beam waves of 0.05 m, a roll excitation of 1.10e5 N·m instead of 1.32e5 N·m (17 % less)."""
_WATERPLANE = np.array([1.0, 1.0, 0.0])


def _check_lever(diffraction_lever: str) -> None:
    if diffraction_lever not in DIFFRACTION_LEVERS:
        raise ValueError(
            f"diffraction_lever must be one of {DIFFRACTION_LEVERS}, got {diffraction_lever!r}"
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
    diffraction_lever: str = "panel",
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
        diffraction_lever: where each panel's diffraction force acts: "panel", at the
            panel (MODEL.md §8, the paper's bottom), or "waterplane", at the panel's
            point (x, y, 0) on the waterplane (`DIFFRACTION_LEVERS`).

    Returns:
        (6,) body-frame force [N] and torque about the body origin [N·m].
    """
    _check_pose(position, rotation, added_mass_diag, diffraction)
    _check_lever(diffraction_lever)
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
    torque = jnp.sum(jnp.cross(centres, forces), axis=0)
    if diffraction:
        w = sea.omega**2 * sea.amplitude
        a_h = (decay * jnp.cos(chi)) @ w
        a_z = decay_sin @ w
        accel_n = jnp.stack([a_h * cb, a_h * sb, a_z], axis=1)  # (P, 3) inertial
        accel_b = accel_n @ rotation  # rows Rᵀ a_k
        weights = mesh.areas / jnp.sum(mesh.areas)
        added = jnp.asarray(added_mass_diag, dtype=float)
        inertial = weights[:, None] * accel_b * added[None, :]
        levers = centres if diffraction_lever == "panel" else centres * _WATERPLANE[None, :]
        forces = forces + inertial
        torque = torque + jnp.sum(jnp.cross(levers, inertial), axis=0)
    return jnp.concatenate([jnp.sum(forces, axis=0), torque])


# Taylor branch of the Dirichlet sums below for n |a| < _TAYLOR_RADIUS. The closed form of
# D' loses about 12 ε / (n|a|)² to cancellation (1e-14 at the switch); the Taylor series
# through a^10, truncated, errs by about 3 (n|a|/2)^10 / (13 · 11!) (1e-15 at the switch).
_TAYLOR_RADIUS = 0.5
_TAYLOR_ORDER = 5  # even powers a^0 … a^(2·order) in D


def _centred_power_sums(n: int) -> np.ndarray:
    """M_p = Σ_m m^p over m = −(n−1)/2 … (n−1)/2 for p = 0, 2, …, 2·(_TAYLOR_ORDER + 1)."""
    m = np.arange(n, dtype=float) - 0.5 * (n - 1)
    return np.array([np.sum(m ** (2 * q)) for q in range(_TAYLOR_ORDER + 2)])


def _computed_once(values, live):
    """`values` (a pytree of arrays), each evaluated once.

    XLA's CPU fusion copies an elementwise producer into every fusion that consumes it, and
    counts f64 sin, cos and exp as cheap enough to copy: in the bottom grid's kernel the
    sines of its two (2, N) arguments were evaluated in 3 fusions forward and in 13 in the
    reverse pass (an `optimization_barrier` is dropped before fusion). The outputs of a
    conditional are buffers, so passing the transcendentals through one evaluates each
    once (`benchmarks/bench_waves.py` times the kernel and its pose gradient; the measured
    figures are on the documentation's benchmarks page).

    live: the predicate, `t` finite (the other branch is NaN, which is what a non-finite
    time gives anyway). It must be traced, or XLA folds the conditional away, and
    unbatched, or vmap makes the conditional a select (exact, but copied again). The time
    is both: traced inside a solve, and shared by the members of a fixed-step batch.
    """
    return jax.lax.cond(
        live, lambda v: v, lambda v: jax.tree.map(lambda x: jnp.full_like(x, jnp.nan), v), values
    )


def _csinh_ccosh(z, live=True):
    """(sinh z, cosh z, e^z, e^−z) for complex z from real functions, accurate for small z.

    Built on one `expm1` instead of `sinh` and `cosh`, which cost about four times as much
    on XLA's CPU backend; sinh x = (e^x − 1)(1 + e^−x)/2 keeps full relative accuracy as
    x → 0. Evaluated at |x| (sinh odd, cosh even): at x < −37, e^x − 1 rounds to −1 and
    e^−x = 1/(1 + (e^x − 1)) would divide by zero. Fine for |Re z| < 700 (no overflow).
    live: as `_computed_once`.
    """
    x, y = jnp.real(z), jnp.imag(z)
    negative = x < 0
    em, sy, cy = _computed_once(
        (jnp.expm1(jnp.where(negative, -x, x)), jnp.sin(y), jnp.cos(y)), live
    )
    inv = 1.0 / (1.0 + em)  # e^−|x|
    shx = 0.5 * em * (1.0 + inv) * jnp.where(negative, -1.0, 1.0)
    chx = 0.5 * (1.0 + em + inv)
    ex, e_x = jnp.where(negative, inv, 1.0 + em), jnp.where(negative, 1.0 + em, inv)
    return (
        jax.lax.complex(shx * cy, chx * sy),
        jax.lax.complex(chx * cy, shx * sy),
        jax.lax.complex(ex * cy, ex * sy),
        jax.lax.complex(e_x * cy, -e_x * sy),
    )


def _horner(a_small, coefficients):
    """Σ_j c_j a^(2j) for the (terms, rows) coefficients c, by Horner's rule in a²."""
    a2 = a_small * a_small
    total = jnp.zeros_like(a_small)
    for c in coefficients[::-1]:
        total = total * a2 + c[:, None]
    return total


def _integer_powers(z, counts: tuple[int, ...]) -> Array:
    """z[r] ** counts[r] for each row r of z (rows, N), by repeated squaring: about
    2 log2(n) complex products, with a relative rounding error of about n ε."""
    rows = []
    for r, count in enumerate(counts):
        base, result = z[r], None
        while count:
            if count & 1:
                result = base if result is None else result * base
            count >>= 1
            if count:
                base = base * base
        rows.append(result)
    return jnp.stack(rows)


def _dirichlet_parts(a, counts: tuple[int, ...], live=True, powers=False):
    """(D, D', D'', spans) of `_dirichlet`, D'' = Σ_m m² e^(m a) = dD'/da. powers: as
    `_dirichlet`."""
    n = np.array(counts, dtype=float)[:, None]
    turns = jax.lax.stop_gradient(jnp.round(jnp.imag(a) / (2.0 * jnp.pi)))
    a = a - 2j * jnp.pi * turns
    sign = 1.0 - 2.0 * jnp.mod(turns * (n - 1.0), 2.0)

    small = (jnp.real(a) ** 2 + jnp.imag(a) ** 2) * n**2 < _TAYLOR_RADIUS**2
    if powers:
        # e^(±n a/2) as the n-th powers of e^(±a/2): one set of transcendentals, not two.
        sh, ch, up, down = _csinh_ccosh(0.5 * a, live)
        up, down = _integer_powers(up, counts), _integer_powers(down, counts)
        shn, chn = 0.5 * (up - down), 0.5 * (up + down)
        # The closed form is selected away where small; keep its division finite there.
        sh = jnp.where(small, 1.0 + 0.0j, sh)
    else:
        a_big = jnp.where(small, 1.0 + 0.0j, a)  # n·|1| >= 0.5: the placeholder is never small
        # Only 1/sinh(a/2) needs the placeholder; sinh, cosh and e^(±z) at z = n a/2 are
        # entire.
        (sh, shn), (ch, chn), (_, up), (_, down) = _csinh_ccosh(
            jnp.stack([0.5 * a_big, 0.5 * n * a]), live
        )
    # 1/sh as conj(sh)/|sh|²: one real division instead of XLA's overflow-guarded complex
    # division. Here |a/2| >= 1/(4n) with |Im a/2| <= π/2, where sinh has no zero, so
    # |sh| is bounded away from 0. (|sh|² overflows only for |Re a| > 700, a depth change
    # of 700/k metres from one panel to the next: not a ship.)
    inv_sh = jnp.conj(sh) / (jnp.real(sh) ** 2 + jnp.imag(sh) ** 2)
    d_big = shn * inv_sh
    dd_big = (0.5 * n * chn - 0.5 * d_big * ch) * inv_sh
    # Differentiating D' = (n/2 cosh(na/2) − D/2 cosh(a/2)) / sinh(a/2) once more:
    # D'' = (n² − 1)/4 · D − D' coth(a/2).
    ddd_big = 0.25 * (n**2 - 1.0) * d_big - dd_big * ch * inv_sh

    a_small = jnp.where(small, a, 0.0j)
    sums = np.stack([_centred_power_sums(c) for c in counts], axis=1)  # (order + 2, rows)
    q = np.arange(_TAYLOR_ORDER + 2)
    # D = Σ_q M_2q a^2q/(2q)!, D' = Σ_{q>=1} M_2q a^(2q−1)/(2q−1)!,
    # D'' = Σ_{q>=1} M_2q a^(2q−2)/(2q−2)! (one term more, for the same truncation error).
    fact = np.array([float(math.factorial(k)) for k in range(2 * _TAYLOR_ORDER + 3)])
    d_small = _horner(a_small, sums[: _TAYLOR_ORDER + 1] / fact[2 * q[: _TAYLOR_ORDER + 1], None])
    dd_small = a_small * _horner(
        a_small, sums[1 : _TAYLOR_ORDER + 1] / fact[2 * q[1 : _TAYLOR_ORDER + 1] - 1, None]
    )
    ddd_small = _horner(a_small, sums[1:] / fact[2 * q[1:] - 2, None])

    d = jnp.where(small, d_small, d_big) * sign
    dd = jnp.where(small, dd_small, dd_big) * sign
    ddd = jnp.where(small, ddd_small, ddd_big) * sign
    # e^(n a/2) = (−1)^(n T) e^(n a_r/2): the reduction of Im a, undone.
    span_sign = 1.0 - 2.0 * jnp.mod(turns * n, 2.0)
    return d, dd, ddd, jnp.stack([up, down]) * span_sign[None]


@ft.partial(jax.custom_jvp, nondiff_argnums=(1, 3))
def _dirichlet(a, counts: tuple[int, ...], live=True, powers=False):
    """D(a) = Σ_m e^(m a), D'(a) = Σ_m m e^(m a), m = −(n−1)/2 … (n−1)/2, and the spans
    e^(±n a/2), complex a: (D, D', spans) with spans (2, rows, N) = [e^(n a/2), e^(−n a/2)].

    `a` has shape (len(counts), N): row r uses n = counts[r] terms (both grid axes in one
    pass, which halves the compiled graph).

    The centred geometric series in closed form, D = sinh(n a/2) / sinh(a/2), with the
    removable singularity at r = e^a = 1 guarded. r = 1 happens at a = 0 (a grid axis
    perpendicular to the waves, or very long waves) and also at a = 2πi·T (T integer: the
    panel spacing is a whole number of wavelengths), so Im a is first reduced to [−π, π]:
    D(a_r + 2πiT) = (−1)^(T (n−1)) D(a_r). Near a_r = 0 a Taylor series in a_r replaces the
    closed form, selected with a double `where` so that gradients stay finite. n = 1 needs
    no special case: D = 1 and D' = 0 in both branches.

    Derivatives: D and D' are holomorphic with dD/da = D' and dD'/da = D'' (`_dirichlet_jvp`), so
    a tangent costs two complex products. Differentiating the closed form itself
    (through expm1, sin, cos, the complex divisions and both branches of each `where`)
    made the pose's reverse-mode pass through the wave load cost more than twice the load
    itself in the tuning gradient.

    The spans carry a quantity from a grid's centre to its edge, n/2 steps away: the box's
    walls take their centre exponents from the bottom's through them, with no
    transcendental of their own (`box_wall_loads`).

    live: as `_computed_once`. powers (static): e^(±n a/2) as the n-th powers of e^(±a/2)
    instead of from transcendentals of their own, for half the transcendentals (the
    whole box's three rows; a relative rounding error of about n ε).
    """
    d, dd, _, spans = _dirichlet_parts(a, counts, live, powers)
    return d, dd, spans


def _dirichlet_jvp(counts, powers, primals, tangents):
    (a, live), (da, _) = primals, tangents
    d, dd, ddd, spans = _dirichlet_parts(a, counts, live, powers)
    rate = 0.5 * np.array([1.0, -1.0])[:, None, None] * np.array(counts, dtype=float)[:, None]
    return (d, dd, spans), (dd * da, ddd * da, rate * spans * da[None])


_dirichlet.defjvp(_dirichlet_jvp)


def _step_exponents(sea: SeaState, rotation, column: int, step) -> Array:
    """Change of the exponent −k d + iχ per panel step of length `step` [m] along body axis
    `column` (0 x, 1 y, 2 z): (N,) complex."""
    axis = rotation[:, column]
    cb, sb = jnp.cos(sea.direction), jnp.sin(sea.direction)
    return -sea.wavenumber * step * jax.lax.complex(axis[2], axis[0] * cb + axis[1] * sb)


def _centre_exponent(sea: SeaState, t, position, rotation, centre_b) -> Array:
    """e^(−k d + iχ) at the body point `centre_b` (3,): (N,) complex."""
    centre_n = position + rotation @ centre_b
    cb, sb = jnp.cos(sea.direction), jnp.sin(sea.direction)
    k = sea.wavenumber
    chi = sea.omega * t + sea.phase - k * (centre_n[0] * cb + centre_n[1] * sb)
    decay, cos, sin = _computed_once(
        (jnp.exp(-k * centre_n[2]), jnp.cos(chi), jnp.sin(chi)), jnp.isfinite(t)
    )
    return decay * jax.lax.complex(cos, sin)


_EX, _EY, _EZ = np.eye(3)


def _skew(r) -> Array:
    """[r]×, the (3, 3) matrix of r × ·."""
    zero = jnp.zeros_like(r[0])
    return jnp.stack(
        [
            jnp.stack([zero, -r[2], r[1]]),
            jnp.stack([r[2], zero, -r[0]]),
            jnp.stack([-r[1], r[0], zero]),
        ]
    )


def _plane_load(sums, plane, sea, rotation, added, rho, g, diffraction, lever="panel"):
    """Force and torque (3,), (3,) body frame, about the body origin, of one planar grid of
    panels from its sums (3, N) complex: Σ e^(−k d + iχ), Σ m_u (…), Σ m_v (…).

    plane = (centre, u, v, normal, du, dv, panel_area, weight): the grid's centre (3,),
    its unit step directions u, v (3,) and outward unit normal (3,) in the body frame, its
    steps du, dv [m], the area of one panel [m²] and the diffraction weight of one panel
    (its share of the whole wetted area). lever: where the diffraction forces act
    (`DIFFRACTION_LEVERS`).

    The three sums act at the levers r_c, Δu u and Δv v (Σ r_ij × F_ij = r_c × ΣF +
    Δu u × Σ m_u F + Δv v × Σ m_v F), so both terms are written as (3, 3) products over
    the rows, not as nine cross products: a third of the operations, forward and reverse.
    """
    centre, u, v, normal, du, dv, panel_area, weight = plane
    re, im = jnp.real(sums), jnp.imag(sums)
    levers = jnp.stack([centre, du * u, dv * v])  # (3 rows, 3)
    skews = jax.vmap(_skew)(levers)  # (rows, 3, 3)
    # Σ p A, Σ m_u p A, Σ m_v p A; the pressure force on a panel is −p A n.
    pressure = rho * g * panel_area * (im @ sea.amplitude)  # (rows,)
    force = -pressure[0] * normal
    torque = -(skews @ normal).T @ pressure
    if diffraction:
        w = sea.omega**2 * sea.amplitude
        horizontal, vertical = re @ w, im @ w  # (rows,) Σ a_h-like and Σ a_z-like sums
        heading = jnp.stack([jnp.cos(sea.direction), jnp.sin(sea.direction), 0.0])
        # Rows: the inertial particle-acceleration vector of each sum, [a_h cb, a_h sb, a_z].
        accel_n = jnp.outer(horizontal, heading) + jnp.outer(vertical, _EZ)
        inertial = (accel_n @ rotation) * (weight * added)[None, :]  # (rows, 3) body frame
        force = force + inertial[0]
        if lever == "waterplane":
            skews = jax.vmap(_skew)(levers * _WATERPLANE[None, :])
        torque = torque + jnp.einsum("rij,rj->i", skews, inertial)
    return force, torque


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
    base = _centre_exponent(sea, t, position, rotation, centre_b)
    steps = jnp.stack(
        [_step_exponents(sea, rotation, 0, dx), _step_exponents(sea, rotation, 1, dy)]
    )
    (d_a, d_b), (dd_a, dd_b), _ = _dirichlet(steps, (grid.n_x, grid.n_y), jnp.isfinite(t))
    # Rows: Σ_ij e^(…), Σ_ij m_x e^(…), Σ_ij m_y e^(…), each (N,).
    sums = base[None, :] * jnp.stack([d_a * d_b, dd_a * d_b, d_a * dd_b])  # (3, N)
    added = None if added_mass_diag is None else jnp.asarray(added_mass_diag, dtype=float)
    plane = (centre_b, _EX, _EY, _EZ, dx, dy, dx * dy, 1.0 / grid.n_panels)
    force, torque = _plane_load(sums, plane, sea, rotation, added, rho, g, diffraction)
    return jnp.concatenate([force, torque])


# --- The whole wetted box ---------------------------------------------------------------

_BOX_CHECKS = {**_GRID_CHECKS, "n_z": (_count,), "keel_z": (_scalar, "positive")}


class WettedBox(eqx.Module):
    """The wetted surface of a box hull up to its design waterline: the flat bottom, the
    two side walls and the bow and stern walls, each cut into equal panels.

    The bottom lies at body z = keel_z (the design draught T₀, > 0) and the walls span
    body z from 0 (the design waterline, at the body origin) down to keel_z; the box spans
    `length` along body x and `beam` along body y, centred at (centre_x, centre_y). Panels:
    n_x × n_y on the bottom, n_x × n_z on each side, n_y × n_z on each end. Outward
    normals: +z_b (bottom), ±y_b (starboard, port), ±x_b (bow, stern).

    Attributes as `BottomGrid`, plus n_z: the panel count over the draught (static int)
    and diffraction_lever (static): where the diffraction forces act, "waterplane" by
    default (`DIFFRACTION_LEVERS`, which says why).
    """

    length: Float[Array, ""]
    beam: Float[Array, ""]
    keel_z: Float[Array, ""]
    centre_x: Float[Array, ""]
    centre_y: Float[Array, ""]
    n_x: int = eqx.field(static=True)
    n_y: int = eqx.field(static=True)
    n_z: int = eqx.field(static=True)
    diffraction_lever: str = eqx.field(static=True, default="waterplane")

    def __check_init__(self):
        check.check_fields(self, _BOX_CHECKS)
        _check_lever(self.diffraction_lever)

    @property
    def n_panels(self) -> int:
        return self.n_x * self.n_y + 2 * self.n_z * (self.n_x + self.n_y)

    @property
    def area(self) -> Float[Array, ""]:
        """The wetted area L B + 2 (L + B) T₀ [m²]."""
        return self.length * self.beam + 2.0 * (self.length + self.beam) * self.keel_z

    def planes(self) -> list[tuple]:
        """The five walls as (centre, u, v, normal, du, dv, panel_area, weight, (n_u, n_v),
        (axis_u, axis_v)): `_plane_load`'s plane, the panel counts and the body axes
        (0 x, 1 y, 2 z) of the step directions."""
        dx, dy, dz = self.length / self.n_x, self.beam / self.n_y, self.keel_z / self.n_z
        cx, cy, t0 = self.centre_x, self.centre_y, self.keel_z
        half_l, half_b, mid = 0.5 * self.length, 0.5 * self.beam, 0.5 * self.keel_z
        area = self.area
        out = [
            (jnp.stack([cx, cy, t0]), _EX, _EY, _EZ, dx, dy, dx * dy, (0, 1)),
            (jnp.stack([cx, cy + half_b, mid]), _EX, _EZ, _EY, dx, dz, dx * dz, (0, 2)),
            (jnp.stack([cx, cy - half_b, mid]), _EX, _EZ, -_EY, dx, dz, dx * dz, (0, 2)),
            (jnp.stack([cx + half_l, cy, mid]), _EY, _EZ, _EX, dy, dz, dy * dz, (1, 2)),
            (jnp.stack([cx - half_l, cy, mid]), _EY, _EZ, -_EX, dy, dz, dy * dz, (1, 2)),
        ]
        counts = {0: self.n_x, 1: self.n_y, 2: self.n_z}
        return [
            (c, u, v, n, du, dv, a, a / area, (counts[ax[0]], counts[ax[1]]), ax)
            for c, u, v, n, du, dv, a, ax in out
        ]

    def to_mesh(self) -> PanelMesh:
        """The same panels as a general `PanelMesh` (bottom, starboard, port, bow, stern)."""
        centres, areas, normals = [], [], []
        for c, u, v, n, du, dv, a, _, (n_u, n_v), _ in self.planes():
            iu = jnp.arange(n_u, dtype=float) - 0.5 * (n_u - 1)
            iv = jnp.arange(n_v, dtype=float) - 0.5 * (n_v - 1)
            mu, mv = jnp.repeat(iu, n_v), jnp.tile(iv, n_u)
            centres.append(
                c[None, :] + (mu * du)[:, None] * u[None, :] + (mv * dv)[:, None] * v[None, :]
            )
            areas.append(jnp.full((n_u * n_v,), 1.0) * a)
            normals.append(jnp.broadcast_to(jnp.asarray(n, dtype=float), (n_u * n_v, 3)))
        return PanelMesh(jnp.concatenate(centres), jnp.concatenate(areas), jnp.concatenate(normals))


def wetted_box(
    length: ArrayLike,
    beam: ArrayLike,
    draught: ArrayLike,
    n_x: int,
    n_y: int,
    n_z: int,
    *,
    centre_x: ArrayLike = 0.0,
    centre_y: ArrayLike = 0.0,
    diffraction_lever: str = "waterplane",
) -> WettedBox:
    """The wetted box L × B to the draught T₀ (bottom at body z = T₀), with n_x × n_y
    bottom panels and n_z panels over the draught on each wall; diffraction_lever as in
    `DIFFRACTION_LEVERS`.

    Raises:
        ValueError: length, beam or draught <= 0, or a count not an int >= 1.
    """
    return WettedBox(
        length=jnp.asarray(length, dtype=float),
        beam=jnp.asarray(beam, dtype=float),
        keel_z=jnp.asarray(draught, dtype=float),
        centre_x=jnp.asarray(centre_x, dtype=float),
        centre_y=jnp.asarray(centre_y, dtype=float),
        n_x=n_x,
        n_y=n_y,
        n_z=n_z,
        diffraction_lever=diffraction_lever,
    )


#: The walls of a `WettedBox`, in the order of `WettedBox.planes` and `box_wall_loads`.
WALLS = ("bottom", "starboard", "port", "bow", "stern")


def box_wall_loads(
    box: WettedBox,
    sea: SeaState,
    t: ArrayLike,
    position: Float[Array, " 3"],
    rotation: Float[Array, "3 3"],
    added_mass_diag: Float[Array, " 3"] | None = None,
    rho: ArrayLike = RHO_WATER,
    g: ArrayLike = GRAVITY,
    *,
    diffraction: bool = True,
) -> Float[Array, "5 6"]:
    """Wave excitation of each wall of the wetted box (rows in the order of `WALLS`), in
    closed form, O(N): the bottom grid's geometric series (`wave_excitation_grid`) on each.

    Every wall is a planar grid whose panel phases and depths are affine in its two panel
    indices, so its sums are e^(−k d_c + iχ_c) D(a_u) D(a_v) (and D' for the moments), with
    a_u, a_v the exponent's change per step along the wall's body axes. The walls share
    their steps along x (bottom, sides), y (bottom, ends) and z (sides, ends): three
    Dirichlet sums serve all five. Each wall's centre lies half the box (n/2 steps) along
    one or two of those axes from the bottom's centre, so its e^(−k d_c + iχ_c) is the
    bottom's times the spans e^(±n a/2) that the sums already hold, here the n-th powers
    of e^(±a/2) (`_dirichlet`'s `powers`): one set of transcendentals, on the three rows'
    half steps and the bottom's centre, for the whole box. The diffraction term weighs
    each panel by its share of the whole wetted area. Each row is [force (3) N, torque
    about the body origin (3) N·m], body frame. Other arguments as `wave_excitation_mesh`.
    """
    _check_pose(position, rotation, added_mass_diag, diffraction)
    position = jnp.asarray(position, dtype=float)
    rotation = jnp.asarray(rotation, dtype=float)
    steps = (box.length / box.n_x, box.beam / box.n_y, box.keel_z / box.n_z)
    rows = jnp.stack([_step_exponents(sea, rotation, i, steps[i]) for i in range(3)])
    # powers=True (positional: custom_jvp's static arguments are not keywords).
    d, dd, (up, down) = _dirichlet(rows, (box.n_x, box.n_y, box.n_z), jnp.isfinite(t), True)
    planes = box.planes()
    bottom = _centre_exponent(sea, t, position, rotation, planes[0][0])
    # From the bottom's centre: up (down) half the box along y to starboard (port), along
    # x to the bow (stern), and always up half the draught to mid-depth.
    bases = jnp.stack(
        [bottom, bottom * up[1] * down[2], bottom * down[1] * down[2]]
        + [bottom * up[0] * down[2], bottom * down[0] * down[2]]
    )  # (walls, N), in the order of `WALLS`
    axis_u = np.array([plane[9][0] for plane in planes])
    axis_v = np.array([plane[9][1] for plane in planes])
    sums = bases[:, None, :] * jnp.stack(
        [d[axis_u] * d[axis_v], dd[axis_u] * d[axis_v], d[axis_u] * dd[axis_v]], axis=1
    )  # (walls, 3, N)
    stacked = tuple(
        jnp.stack([jnp.asarray(plane[i], dtype=float) for plane in planes]) for i in range(8)
    )
    added = None if added_mass_diag is None else jnp.asarray(added_mass_diag, dtype=float)

    def one_wall(wall_sums, plane):
        force, torque = _plane_load(
            wall_sums, plane, sea, rotation, added, rho, g, diffraction, box.diffraction_lever
        )
        return jnp.concatenate([force, torque])

    # One batched evaluation for the five walls rather than five of one.
    return jax.vmap(one_wall)(sums, stacked)


def wave_excitation_box(
    box: WettedBox,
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
    """Wave excitation on the whole wetted box: the sum of `box_wall_loads` (6,). Exactly
    the panel sum of `wave_excitation_mesh` on `box.to_mesh()` (to rounding). Arguments
    and return value as `wave_excitation_mesh`."""
    walls = box_wall_loads(
        box, sea, t, position, rotation, added_mass_diag, rho, g, diffraction=diffraction
    )
    return jnp.sum(walls, axis=0)


def wave_excitation(
    hull: PanelMesh | BottomGrid | WettedBox,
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
    """Wave excitation on `hull`: closed form for a `BottomGrid` or a `WettedBox`, panel sum
    for a mesh.

    The choice is made in Python at trace time. Arguments and return value as
    `wave_excitation_mesh`.
    """
    if isinstance(hull, BottomGrid):
        fn = wave_excitation_grid
    elif isinstance(hull, WettedBox):
        fn = wave_excitation_box
    elif isinstance(hull, PanelMesh):
        fn = wave_excitation_mesh
    else:
        raise TypeError(
            f"hull must be a PanelMesh, a BottomGrid or a WettedBox, got {type(hull).__name__}"
        )
    return fn(hull, sea, t, position, rotation, added_mass_diag, rho, g, diffraction=diffraction)
