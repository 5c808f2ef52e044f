"""Wave loads on the whole wetted box (bottom, sides, ends; issue: the whole wetted hull).

The closed form of each wall is checked against the general panel sum of the same panels,
and each wall's Froude–Krylov force and moment against the incident pressure integrated
over that wall by Gauss–Legendre quadrature (independent of the panel code), with the
force also against its closed-form integral.
"""

import functools as ft

import jax

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_rank_promotion", "raise")

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from vesselsim.hydro.sea import sea_state, sea_state_from_components  # noqa: E402
from vesselsim.hydro.waves import (  # noqa: E402
    WALLS,
    WettedBox,
    box_wall_loads,
    wave_excitation,
    wave_excitation_box,
    wave_excitation_mesh,
    wetted_box,
)
from vesselsim.kinematics import rotation  # noqa: E402
from vesselsim.reference import HULL_PANELS, reference_hydrodynamics  # noqa: E402

RHO, G = 1025.0, 9.81
L, B, T0 = 107.0, 22.0, 5.1184
ADDED = jnp.array([0.05, 0.2, 1.0]) * 12_350e3
BOX = wetted_box(L, B, T0, 100, 5, 4)
MESH = BOX.to_mesh()

excite_box = jax.jit(wave_excitation_box, static_argnames="diffraction")
# The box's diffraction forces act on the waterplane (DIFFRACTION_LEVERS); the same panels
# as a general mesh, with the same convention.
mesh_excitation = ft.partial(wave_excitation_mesh, diffraction_lever="waterplane")
excite_mesh = jax.jit(mesh_excitation, static_argnames="diffraction")
walls = jax.jit(box_wall_loads, static_argnames="diffraction")
make_sea = jax.jit(sea_state, static_argnums=3)


def _rel_err(got, ref):
    got, ref = np.asarray(got), np.asarray(ref)
    return max(
        np.linalg.norm(got[:3] - ref[:3]) / np.linalg.norm(ref[:3]),
        np.linalg.norm(got[3:] - ref[3:]) / np.linalg.norm(ref[3:]),
    )


def _regular(omega, direction, amplitude=1.0, phase=0.4):
    return sea_state_from_components([omega], [amplitude], [phase], direction, omega_range=None)


def test_the_box_mesh_is_its_five_walls():
    assert MESH.n_panels == BOX.n_panels == 100 * 5 + 2 * 4 * (100 + 5)
    assert float(jnp.sum(MESH.areas)) == pytest.approx(L * B + 2 * (L + B) * T0, rel=1e-12)
    # Outward normals: their area-weighted sum over a closed box (with the waterplane's
    # −z_b) vanishes.
    closing = jnp.sum(MESH.areas[:, None] * MESH.normals, axis=0) - jnp.array([0, 0, L * B])
    np.testing.assert_allclose(closing, 0.0, atol=1e-9)
    # The bottom at the keel, the walls between the design waterline (z = 0) and the keel.
    assert float(jnp.max(MESH.centres[:, 2])) == pytest.approx(T0)
    assert float(jnp.min(MESH.centres[:, 2])) == pytest.approx(T0 / 8)


def test_closed_form_matches_panel_sum_at_random_poses():
    rng = np.random.default_rng(11)
    for trial in range(6):
        sea = make_sea(
            2.0, rng.uniform(5, 14), 3.0, 50, rng.uniform(-np.pi, np.pi), jax.random.PRNGKey(trial)
        )
        pos = jnp.array([*rng.uniform(-60, 60, 2), rng.uniform(-1.5, 1.5)])
        rot = rotation(
            jnp.array([rng.uniform(-0.3, 0.3), rng.uniform(-0.1, 0.1), rng.uniform(-np.pi, np.pi)])
        )
        t = rng.uniform(0.0, 500.0)
        for diffraction in (True, False):
            got = excite_box(BOX, sea, t, pos, rot, ADDED, diffraction=diffraction)
            ref = excite_mesh(MESH, sea, t, pos, rot, ADDED, diffraction=diffraction)
            assert _rel_err(got, ref) <= 1e-10


@pytest.mark.parametrize("relative", [0.0, np.pi / 2, np.pi, -np.pi / 2])
@pytest.mark.parametrize("omega", [0.05, 0.6, 2.0])
def test_closed_form_near_singular_headings_and_long_waves(relative, omega):
    """Waves along a wall (a step exponent with zero phase change), very long waves (all
    steps near zero) and short ones, with a tiny attitude (near-singular sums)."""
    heading = 0.3
    rot = rotation(jnp.array([1e-9, -1e-9, heading]))
    sea = _regular(omega, heading + relative)
    got = excite_box(BOX, sea, 7.0, jnp.array([1.0, 2.0, 0.1]), rot, ADDED)
    ref = excite_mesh(MESH, sea, 7.0, jnp.array([1.0, 2.0, 0.1]), rot, ADDED)
    assert np.all(np.isfinite(np.asarray(got)))
    assert _rel_err(got, ref) <= 1e-9


def test_walls_sum_to_the_total_and_the_dispatch_picks_the_box():
    sea = make_sea(1.5, 8.0, 3.0, 50, 1.0, jax.random.PRNGKey(3))
    rot = rotation(jnp.array([0.05, 0.02, 0.4]))
    pos = jnp.array([3.0, -4.0, 0.2])
    each = walls(BOX, sea, 12.0, pos, rot, ADDED)
    assert each.shape == (len(WALLS), 6)
    total = wave_excitation(BOX, sea, 12.0, pos, rot, ADDED)
    np.testing.assert_allclose(np.sum(np.asarray(each), axis=0), total, rtol=1e-12, atol=1e-6)
    hydro = reference_hydrodynamics("hull")
    assert isinstance(hydro.panels, WettedBox)
    assert (hydro.panels.n_x, hydro.panels.n_y, hydro.panels.n_z) == HULL_PANELS
    assert hydro.panels.diffraction_lever == "waterplane"
    with pytest.raises(ValueError, match="wetted"):
        reference_hydrodynamics("sides")


# --- Froude–Krylov on each wall against the incident pressure's integral -------------------

# (wall, centre (3,), step directions u, v, normal, extents along u and v) of the fixed box
_GEOMETRY = {
    "bottom": ((0.0, 0.0, T0), (1, 0, 0), (0, 1, 0), (0, 0, 1), L, B),
    "starboard": ((0.0, B / 2, T0 / 2), (1, 0, 0), (0, 0, 1), (0, 1, 0), L, T0),
    "port": ((0.0, -B / 2, T0 / 2), (1, 0, 0), (0, 0, 1), (0, -1, 0), L, T0),
    "bow": ((L / 2, 0.0, T0 / 2), (0, 1, 0), (0, 0, 1), (1, 0, 0), B, T0),
    "stern": ((-L / 2, 0.0, T0 / 2), (0, 1, 0), (0, 0, 1), (-1, 0, 0), B, T0),
}


def _quadrature_load(wall, omega, direction, amplitude, phase, t, points=96):
    """−∫ p_D n dA and −∫ r × p_D n dA over the wall by Gauss–Legendre in both directions,
    with the incident pressure p_D = ρ g ζ e^(−k z) sin(ω t − k (x cos β + y sin β) + ε)."""
    centre, u, v, n, extent_u, extent_v = (np.asarray(x, dtype=float) for x in _GEOMETRY[wall])
    nodes, weights = np.polynomial.legendre.leggauss(points)
    su, sv = 0.5 * extent_u * nodes, 0.5 * extent_v * nodes
    r = centre + su[:, None, None] * u + sv[None, :, None] * v  # (P, P, 3)
    k = omega**2 / G
    chi = omega * t - k * (r[..., 0] * np.cos(direction) + r[..., 1] * np.sin(direction)) + phase
    p = RHO * G * amplitude * np.exp(-k * r[..., 2]) * np.sin(chi)
    w = np.outer(weights, weights) * 0.25 * extent_u * extent_v
    force = -np.sum(w * p) * n
    torque = -np.sum((w * p)[..., None] * np.cross(r, n), axis=(0, 1))
    return force, torque


def _closed_form_force(wall, omega, direction, amplitude, phase, t):
    """The same force from ∫ e^(−iκx) dx = L sinc(κL/2) and ∫₀^T e^(−kz) dz = (1 − e^(−kT))/k."""
    centre, u, v, n, extent_u, extent_v = (np.asarray(x, dtype=float) for x in _GEOMETRY[wall])
    k = omega**2 / G
    wave = np.array([np.cos(direction), np.sin(direction), 0.0])
    phase_c = omega * t + phase - k * centre[:2] @ wave[:2]

    def line(axis, extent):  # ∫ e^(−k z + iχ) along one direction, relative to the centre
        if axis[2] != 0.0:  # depth: e^(−k z) over the wall's span of z, no phase change
            return (np.exp(k * extent / 2) - np.exp(-k * extent / 2)) / k
        kappa = k * axis @ wave
        return extent * np.sinc(kappa * extent / (2 * np.pi))

    value = np.exp(-k * centre[2] + 1j * phase_c) * line(u, extent_u) * line(v, extent_v)
    return -RHO * G * amplitude * np.imag(value) * n


@pytest.mark.parametrize("wall", WALLS)
@pytest.mark.parametrize("omega, direction", [(0.785, 0.0), (0.5, np.pi / 2), (0.9, 2.2)])
def test_froude_krylov_on_each_wall_matches_the_integral_of_the_incident_pressure(
    wall, omega, direction
):
    """Fine panels (the midpoint rule's error falls as the panel size squared): within
    0.5 % of the quadrature, force and moment, and the force within 0.5 % of its closed
    form."""
    fine = wetted_box(L, B, T0, 200, 20, 20)
    amplitude, phase, t = 1.3, 0.4, 3.0
    sea = _regular(omega, direction, amplitude, phase)
    got = np.asarray(walls(fine, sea, t, jnp.zeros(3), jnp.eye(3), None, RHO, G, diffraction=False))
    got = got[WALLS.index(wall)]
    force, torque = _quadrature_load(wall, omega, direction, amplitude, phase, t)
    np.testing.assert_allclose(
        _closed_form_force(wall, omega, direction, amplitude, phase, t),
        force,
        rtol=1e-9,
        atol=1e-6 * np.abs(force).max(),
    )
    assert np.linalg.norm(got[:3] - force) <= 5e-3 * np.linalg.norm(force)
    assert np.linalg.norm(got[3:] - torque) <= 5e-3 * np.linalg.norm(torque)


def test_side_walls_give_the_long_wave_sway_force_rho_volume_times_acceleration():
    """In a wave much longer than the box the walls' Froude–Krylov sway force is ρ∇ times
    the particle acceleration at mid-draught (the long-wave limit the bottom alone misses:
    its pressure force is vertical)."""
    omega = 0.2  # λ = 1541 m: kB = 0.09, kT = 0.02
    sea = _regular(omega, np.pi / 2, 1.0, 0.0)
    k = omega**2 / G
    t = 0.0  # χ = −k y: the horizontal acceleration a_y = ω² ζ e^(−kz) cos χ is largest
    each = np.asarray(walls(BOX, sea, t, jnp.zeros(3), jnp.eye(3), None, RHO, G, diffraction=False))
    sway = each[WALLS.index("starboard"), 1] + each[WALLS.index("port"), 1]
    accel = omega**2 * 1.0 * np.exp(-k * T0 / 2)
    assert sway == pytest.approx(RHO * L * B * T0 * accel, rel=0.01)
    assert abs(each[WALLS.index("bottom"), 1]) < 1e-9 * abs(sway)


def test_gradients_of_the_closed_form_match_the_panel_sum():
    def load(x, fn, hull, sea):
        return fn(hull, sea, x[0], x[1:4], rotation(x[4:7]), ADDED)

    sea = make_sea(1.5, 9.0, 3.0, 30, 0.7, jax.random.PRNGKey(6))
    x = jnp.array([40.0, 3.0, -2.0, 0.3, 0.1, -0.04, 0.5])
    got = np.asarray(jax.jit(jax.jacrev(load), static_argnums=1)(x, wave_excitation_box, BOX, sea))
    ref = np.asarray(jax.jit(jax.jacfwd(load), static_argnums=1)(x, mesh_excitation, MESH, sea))
    for row in range(6):
        scale = np.abs(ref[row]).max()
        np.testing.assert_allclose(got[row], ref[row], atol=1e-9 * scale)


def test_diffraction_at_the_panels_matches_the_mesh_too():
    """The paper's convention (forces at their panels) on the box, against the mesh."""
    box = wetted_box(L, B, T0, 100, 5, 4, diffraction_lever="panel")
    sea = make_sea(1.5, 9.0, 3.0, 30, 0.7, jax.random.PRNGKey(2))
    rot = rotation(jnp.array([0.05, -0.02, 0.7]))
    pos = jnp.array([3.0, -1.0, 0.2])
    got = excite_box(box, sea, 11.0, pos, rot, ADDED)
    ref = wave_excitation_mesh(box.to_mesh(), sea, 11.0, pos, rot, ADDED)
    assert _rel_err(got, ref) <= 1e-10
    # The conventions differ in the torque alone, by the moment of the forces' depth,
    other = excite_box(BOX, sea, 11.0, pos, rot, ADDED)
    np.testing.assert_allclose(np.asarray(other)[:3], np.asarray(got)[:3], rtol=1e-12)
    # Most in roll: the sway force's depth below the waterplane.
    assert abs(float(other[3]) - float(got[3])) > 0.1 * abs(float(got[3]))


def test_bad_box_input_is_rejected():
    with pytest.raises(ValueError, match="n_z"):
        wetted_box(L, B, T0, 5, 5, 0)
    with pytest.raises(ValueError, match="keel_z"):
        wetted_box(L, B, 0.0, 5, 5, 2)
    with pytest.raises(ValueError, match="diffraction_lever"):
        wetted_box(L, B, T0, 5, 5, 2, diffraction_lever="keel")
    with pytest.raises(ValueError, match="beam"):
        wetted_box(L, -1.0, T0, 5, 5, 2)
