"""First-order wave excitation on the hull bottom (MODEL.md §8, eq. 64–67).

The closed-form grid sum is checked against the general panel sum (an independent
evaluation of the same discrete sum), the Froude–Krylov force against hand integrals of
the pressure over the bottom, and gradients against finite differences.
"""

import itertools

import jax

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_rank_promotion", "raise")

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from vesselsim.hydro.sea import (  # noqa: E402
    calm_sea,
    sea_state,
    sea_state_from_components,
    wave_elevation,
)
from vesselsim.hydro.waves import (  # noqa: E402
    BottomGrid,
    PanelMesh,
    _dirichlet,
    _dirichlet_parts,
    box_bottom_grid,
    wave_excitation,
    wave_excitation_grid,
    wave_excitation_mesh,
)
from vesselsim.kinematics import rot_z, rotation  # noqa: E402

RHO, G = 1025.0, 9.81
L, B, T0 = 107.0, 22.0, 5.1184
MASS = 12_350e3
ADDED = jnp.array([0.05, 0.2, 1.0]) * MASS  # A11, A22, A33 of MODEL.md §12 [kg]
GRID = box_bottom_grid(L, B, T0, 100, 5)
MESH = GRID.to_mesh()

# One compile per static structure; cases vary numbers only.
excite_mesh = jax.jit(wave_excitation_mesh, static_argnames="diffraction")
excite_grid = jax.jit(wave_excitation_grid, static_argnames="diffraction")
make_sea = jax.jit(sea_state, static_argnums=3)  # argument checks: tests/hydro/test_spectrum.py


def _rel_err(got, ref):
    """Worst relative error of the force block and the torque block (norm-wise)."""
    got, ref = np.asarray(got), np.asarray(ref)
    return max(
        np.linalg.norm(got[:3] - ref[:3]) / np.linalg.norm(ref[:3]),
        np.linalg.norm(got[3:] - ref[3:]) / np.linalg.norm(ref[3:]),
    )


def _regular(omega, direction, amplitude=1.0, phase=0.4):
    return sea_state_from_components([omega], [amplitude], [phase], direction, omega_range=None)


# ------------------------------------------------- (a) closed form = panel sum


def test_grid_closed_form_matches_panel_sum_at_random_poses():
    rng = np.random.default_rng(42)
    for trial in range(12):
        direction = rng.uniform(-np.pi, np.pi)
        sea = make_sea(1.5, 8.0, 3.0, 50, direction, jax.random.PRNGKey(trial))
        theta = jnp.array(
            [rng.uniform(-0.15, 0.15), rng.uniform(-0.08, 0.08), rng.uniform(-np.pi, np.pi)]
        )
        position = jnp.array([*rng.uniform(-200.0, 200.0, 2), rng.uniform(-1.0, 1.0)])
        t = rng.uniform(0.0, 300.0)
        args = (sea, t, position, rotation(theta), ADDED, RHO, G)
        ref = excite_mesh(MESH, *args)
        got = excite_grid(GRID, *args)
        assert _rel_err(got, ref) <= 1e-10, (trial, got, ref)
        # Not a vacuous agreement: forces are of the size of real wave loads.
        assert np.linalg.norm(np.asarray(ref[:3])) > 1e4


@pytest.mark.parametrize("offset", [0.0, 1e-12, 1e-8, 1e-5, 1e-2])
@pytest.mark.parametrize("relative", [0.0, 0.5 * np.pi, np.pi, 1.5 * np.pi])
def test_grid_closed_form_near_singular_headings(relative, offset):
    # Waves exactly along or across a grid axis: r = e^a → 1 along the other axis.
    psi = 0.3
    sea = make_sea(1.5, 8.0, 3.0, 50, psi + relative + offset, jax.random.PRNGKey(7))
    args = (sea, 11.0, jnp.array([3.0, -4.0, 0.2]), rotation(jnp.array([0.0, 0.0, psi])))
    ref = excite_mesh(MESH, *args, ADDED, RHO, G)
    assert _rel_err(excite_grid(GRID, *args, ADDED, RHO, G), ref) <= 1e-10


@pytest.mark.parametrize(
    "omega, direction, theta",
    [
        (0.005, np.pi, [0.0, 0.0, 0.0]),  # λ ≈ 2.5e6 m: a, b → 0 on both axes
        (0.02, 1.0, [0.03, -0.02, 0.4]),
        (0.2141, np.pi, [0.0, 0.0, 0.0]),  # n_x |a| ≈ 0.5: where the Taylor branch hands over
        (0.2141, np.pi, [0.0, 1e-3, 0.0]),
    ],
)
def test_grid_closed_form_very_long_waves(omega, direction, theta):
    sea = _regular(omega, direction)
    args = (sea, 2.0, jnp.zeros(3), rotation(jnp.array(theta)), ADDED, RHO, G)
    assert _rel_err(excite_grid(GRID, *args), excite_mesh(MESH, *args)) <= 1e-10


@pytest.mark.parametrize("offset", [0.0, 1e-12, 1e-9, 1e-6, 1e-3])
@pytest.mark.parametrize("roll", [0.0, 0.01])
def test_grid_closed_form_when_panel_width_is_a_wavelength(offset, roll):
    # Beam sea whose wavelength equals the panel width Δy = 4.4 m: e^b = 1 again, at
    # b = −2πi rather than 0 (the other removable singularity of the geometric series).
    omega = np.sqrt(G * 2 * np.pi / (B / 5)) * (1.0 + offset)
    sea = _regular(omega, 0.5 * np.pi)
    args = (sea, 2.0, jnp.zeros(3), rotation(jnp.array([roll, 0.0, 0.0])), ADDED, RHO, G)
    assert _rel_err(excite_grid(GRID, *args), excite_mesh(MESH, *args)) <= 1e-10


@pytest.mark.parametrize("n_x, n_y", [(7, 4), (1, 3)])
def test_grid_closed_form_other_panel_counts(n_x, n_y):
    grid = box_bottom_grid(40.0, 12.0, 3.0, n_x, n_y, centre_x=-5.0, centre_y=1.5)
    sea = make_sea(2.0, 7.0, 2.0, 50, 2.2, jax.random.PRNGKey(5))
    rng = np.random.default_rng(n_x * 10 + n_y)
    for _ in range(3):
        theta = jnp.array([*rng.uniform(-0.1, 0.1, 2), rng.uniform(-np.pi, np.pi)])
        position = jnp.array([5.0, -7.0, 0.3])
        args = (sea, rng.uniform(0, 50), position, rotation(theta), ADDED, RHO, G)
        got = excite_grid(grid, *args)
        assert _rel_err(got, excite_mesh(grid.to_mesh(), *args)) <= 1e-10


@pytest.mark.skipif(
    np.finfo(np.longdouble).eps > 1e-18, reason="needs 80-bit long double for the reference"
)
def test_grid_closed_form_matches_extended_precision_sum():
    # Short head waves cancel strongly over the 107 m bottom, where the float64 panel sum
    # itself loses digits; an extended-precision panel sum settles which is right.
    ld = np.longdouble
    omega, direction = 5.3, np.pi
    sea = _regular(omega, direction)
    rot = rotation(jnp.array([0.0, 0.0, 0.0]))
    got = np.asarray(excite_grid(GRID, sea, 2.0, jnp.zeros(3), rot, ADDED, RHO, G))

    c = np.asarray(MESH.centres).astype(ld)
    k = ld(omega) ** 2 / ld(G)
    cb, sb = np.cos(ld(direction)), np.sin(ld(direction))
    chi = ld(omega) * ld(2.0) + ld(0.4) - (c[:, 0] * cb + c[:, 1] * sb) * k
    decay = np.exp(-c[:, 2] * k)
    area = ld(L / 100) * ld(B / 5)
    w2 = ld(omega) ** 2 / ld(500)  # ω² ζ / (n_x n_y), ζ = 1
    a_h, a_z = w2 * decay * np.cos(chi), w2 * decay * np.sin(chi)
    added = np.asarray(ADDED).astype(ld)
    fx, fy = a_h * cb * added[0], a_h * sb * added[1]
    fz = -ld(RHO) * ld(G) * decay * np.sin(chi) * area + a_z * added[2]
    forces = np.stack([fx, fy, fz], axis=1)
    ref = np.concatenate([forces.sum(axis=0), np.cross(c, forces).sum(axis=0)])
    assert _rel_err(got.astype(ld), ref) <= 1e-11


# ------------------------------------------------- (b) Froude–Krylov on the box


@pytest.mark.parametrize("omega", [0.6, 1.0, 1.5])
def test_froude_krylov_heave_and_pitch_in_head_waves(omega):
    # Regular wave towards β = π (from the north), vessel at rest heading north: head sea.
    # Hand integrals over the bottom −L/2 < x < L/2, −B/2 < y < B/2 at depth T₀, with
    # φ = ωt + ε and χ = φ + k x:
    #   F_z = −ρgζ e^(−kT₀) B ∫ sin(φ + kx) dx = −ρgζ e^(−kT₀) B (2/k) sin(kL/2) sin φ
    #   M_y = ∫∫ x p dx dy = ρgζ e^(−kT₀) B cos φ · 2 (sin(kL/2)/k² − (L/2) cos(kL/2)/k)
    zeta, eps = 1.2, 0.3
    k, h = omega**2 / G, L / 2
    sea = sea_state_from_components([omega], [zeta], [eps], np.pi)
    scale = RHO * G * zeta * np.exp(-k * T0) * B
    fz_amp = scale * 2 / k * abs(np.sin(k * h))
    my_amp = scale * 2 * abs(np.sin(k * h) / k**2 - h * np.cos(k * h) / k)
    for t in [0.0, 1.3, 2.9, 4.4, 7.0]:
        phi = omega * t + eps
        fz = -scale * 2 / k * np.sin(k * h) * np.sin(phi)
        my = scale * 2 * (np.sin(k * h) / k**2 - h * np.cos(k * h) / k) * np.cos(phi)
        for fn, hull in ((excite_grid, GRID), (excite_mesh, MESH)):
            f = fn(hull, sea, t, jnp.zeros(3), jnp.eye(3), None, RHO, G, diffraction=False)
            assert abs(float(f[2]) - fz) <= 5e-3 * fz_amp
            assert abs(float(f[4]) - my) <= 5e-3 * my_amp
            np.testing.assert_allclose(np.asarray(f)[[0, 1, 3, 5]], 0.0, atol=1e-9 * fz_amp)


def test_froude_krylov_roll_in_beam_waves():
    # Waves towards east (β = π/2) on a vessel heading north: they travel along body +y.
    # χ = φ − k y, so F_z = −ρgζ e^(−kT₀) L (2/k) sin(kB/2) sin φ and
    # M_x = −∫∫ y p = ρgζ e^(−kT₀) L cos φ · 2 (sin(kB/2)/k² − (B/2) cos(kB/2)/k).
    omega, zeta, eps = 1.1, 0.8, -0.7
    k, h = omega**2 / G, B / 2
    sea = sea_state_from_components([omega], [zeta], [eps], 0.5 * np.pi)
    grid = box_bottom_grid(L, B, T0, 5, 40)  # fine across the beam for the midpoint rule
    scale = RHO * G * zeta * np.exp(-k * T0) * L
    fz_amp = scale * 2 / k * abs(np.sin(k * h))
    mx_amp = scale * 2 * abs(np.sin(k * h) / k**2 - h * np.cos(k * h) / k)
    for t in [0.0, 2.0, 4.5]:
        phi = omega * t + eps
        f = excite_grid(grid, sea, t, jnp.zeros(3), jnp.eye(3), None, RHO, G, diffraction=False)
        assert abs(float(f[2]) + scale * 2 / k * np.sin(k * h) * np.sin(phi)) <= 5e-3 * fz_amp
        mx = scale * 2 * (np.sin(k * h) / k**2 - h * np.cos(k * h) / k) * np.cos(phi)
        assert abs(float(f[3]) - mx) <= 5e-3 * mx_amp


def test_pressure_at_the_surface_is_rho_g_zeta():
    # A single horizontal panel at the waterline sees p_D = ρ g ζ (MODEL.md §8, linear
    # theory), so its force is −ρ g ζ A along its normal.
    sea = make_sea(1.5, 8.0, 3.0, 50, 2.0, jax.random.PRNGKey(11))
    panel = PanelMesh([[4.0, -2.0, 0.0]], [3.0], [[0.0, 0.0, 1.0]])
    position = jnp.array([10.0, 20.0, 0.0])
    for t in [0.0, 5.0, 17.0]:
        f = excite_mesh(panel, sea, t, position, jnp.eye(3), None, RHO, G, diffraction=False)
        zeta = wave_elevation(sea, t, jnp.array([14.0]), jnp.array([18.0]))[0]
        np.testing.assert_allclose(f[2], -RHO * G * 3.0 * zeta, rtol=1e-12)


def test_calm_sea_gives_no_load():
    sea = calm_sea(50)
    f = excite_grid(GRID, sea, 3.0, jnp.zeros(3), jnp.eye(3), ADDED, RHO, G)
    assert np.all(np.asarray(f) == 0.0)


# ------------------------------------------------- (c) gradients


def test_gradient_wrt_sea_and_added_mass_matches_finite_differences():
    key = jax.random.PRNGKey(2)
    theta = jnp.array([0.05, -0.02, 0.7])
    weights = jnp.array([1.0, 1.0, 1.0, 1e-2, 1e-2, 1e-2])

    def load(hs, tp, a33, yaw, fn, hull):
        sea = make_sea(hs, tp, 3.0, 50, np.pi, key)
        added = jnp.array([ADDED[0], ADDED[1], a33])
        rot = rotation(theta.at[2].set(yaw))
        return jnp.dot(weights, fn(hull, sea, 4.0, jnp.array([1.0, 2.0, 0.1]), rot, added))

    x0 = (1.5, 8.0, float(ADDED[2]), 0.7)
    steps = (1e-4, 1e-4, 1e2, 1e-6)
    # The panel sum's gradients are compared with these in the singular-case test below.
    fn, hull = wave_excitation_grid, GRID
    # One compile serves the gradient and the finite-difference values.
    value_and_grad = jax.jit(jax.value_and_grad(load, argnums=(0, 1, 2, 3)), static_argnums=4)
    _, grads = value_and_grad(*x0, fn, hull)

    def f(*x):
        return value_and_grad(*x, fn, hull)[0]

    for i, (g, h) in enumerate(zip(grads, steps, strict=True)):
        up, dn = list(x0), list(x0)
        up[i] += h
        dn[i] -= h
        fd = (f(*up) - f(*dn)) / (2 * h)
        np.testing.assert_allclose(g, fd, rtol=1e-6, err_msg=f"argument {i}")
        assert abs(float(g)) > 0


# ------------------------------------------------- (d) heading covariance


def test_excitation_follows_heading():
    # Turning the vessel, its position and the wave direction together about the
    # inertial z axis leaves the body-frame load unchanged.
    rng = np.random.default_rng(9)
    theta = jnp.array([0.07, -0.03, 0.4])
    position = jnp.array([30.0, -12.0, 0.3])
    base = make_sea(1.5, 8.0, 3.0, 50, 2.5, jax.random.PRNGKey(4))
    for yaw in rng.uniform(-np.pi, np.pi, 4):
        turned = make_sea(1.5, 8.0, 3.0, 50, 2.5 + yaw, jax.random.PRNGKey(4))
        rz = rot_z(yaw)
        for fn, hull in ((excite_grid, GRID), (excite_mesh, MESH)):
            f0 = fn(hull, base, 6.0, position, rotation(theta), ADDED, RHO, G)
            f1 = fn(hull, turned, 6.0, rz @ position, rz @ rotation(theta), ADDED, RHO, G)
            assert _rel_err(f1, f0) <= 1e-10
    # And the load does depend on the relative heading (head vs beam sea differ).
    beam = make_sea(1.5, 8.0, 3.0, 50, 2.5 + 0.5 * np.pi, jax.random.PRNGKey(4))
    f_beam = excite_grid(GRID, beam, 6.0, position, rotation(theta), ADDED, RHO, G)
    assert _rel_err(f_beam, f0) > 0.1


# ------------------------------------------------- (e) the singular case


def test_singular_case_has_finite_gradients_equal_to_panel_sum():
    # β = 0 and ψ = 0 exactly: the step along body y has b = 0 exactly (sin 0 = 0), and
    # for the long wave a ≈ 0 too, so both Taylor branches are active.
    def load(angles, omega, fn, hull):
        sea = sea_state_from_components(
            jnp.atleast_1d(omega), jnp.ones(1), jnp.full(1, 0.4), 0.0, omega_range=None
        )
        f = fn(hull, sea, 2.0, jnp.zeros(3), rotation(angles), ADDED)
        return f, f

    # Reverse mode is the one that turns an unselected inf branch into NaN; the panel sum
    # (no singularity) is differentiated forward as the reference.
    jac_grid = jax.jit(jax.jacrev(load, argnums=(0, 1), has_aux=True), static_argnums=2)
    jac_mesh = jax.jit(jax.jacfwd(load, argnums=(0, 1), has_aux=True), static_argnums=2)
    for omega in [0.005, 1.0]:
        got, f = jac_grid(jnp.zeros(3), omega, wave_excitation_grid, GRID)
        ref, f_ref = jac_mesh(jnp.zeros(3), omega, wave_excitation_mesh, MESH)
        assert np.all(np.isfinite(np.asarray(f)))
        assert _rel_err(f, f_ref) <= 1e-10
        for j, r in zip(got, ref, strict=True):
            assert np.all(np.isfinite(np.asarray(j)))
            np.testing.assert_allclose(j, r, atol=1e-9 * np.abs(np.asarray(r)).max())


def test_dirichlet_sums_match_direct_sums():
    """D, D' and D'' (the derivative of D' that its custom JVP uses) against Σ m^j e^(m a)
    summed term by term, and the spans e^(±n a/2) against numpy's exp, in the Taylor and
    the closed-form branches, past a period of Im a, and with Re(n a/2) beyond ±37 (where
    e^x − 1 rounds to −1); with the spans from transcendentals of their own and as n-th
    powers of e^(±a/2) (the whole box's)."""
    rng = np.random.default_rng(5)
    cases = itertools.product((1, 2, 5, 100), (1e-4, 1e-2, 0.1, 1.0), (False, True))
    for n, scale, powers in cases:
        a = (rng.normal(size=8) + 3j * rng.normal(size=8)) * scale
        *got, spans = _dirichlet_parts(jnp.asarray(a)[None, :], (n,), powers=powers)
        for sign, span in zip((1.0, -1.0), np.asarray(spans)[:, 0], strict=True):
            ref = np.exp(sign * 0.5 * n * a)
            assert np.max(np.abs(span - ref) / np.abs(ref)) < 1e-13, (n, scale, sign, powers)
        m = np.arange(n) - 0.5 * (n - 1)
        terms = np.exp(m[:, None] * a[None, :])
        for j, value in enumerate(got):
            ref = np.sum(m[:, None] ** j * terms, axis=0)
            # The size of the sum's terms (with 1 + |m|^j: D' vanishes for n = 1).
            size = np.sum((1.0 + np.abs(m[:, None]) ** j) * np.abs(terms), axis=0)
            assert np.max(np.abs(np.asarray(value)[0] - ref) / size) < 1e-11, (n, scale, j)


def test_dirichlet_tangents_are_the_next_sums():
    """The custom JVP of (D, D', spans): forward and reverse mode against central
    differences of the sums themselves along a complex direction, on both branches, with
    the spans from their own transcendentals and as powers."""
    a0 = jnp.asarray([[0.3 + 0.2j, 1e-3 - 2e-3j, -1.5 + 2.8j, 0.02 + 3.1j]])
    da = jnp.asarray([[0.7 - 0.4j, 0.2 + 0.9j, -0.3 + 0.1j, 1.0 + 0.5j]])
    for n, powers in itertools.product((1, 3, 100), (False, True)):
        h = 1e-6 / n

        def sums(a, n=n, powers=powers):
            return _dirichlet(a, (n,), True, powers)

        (d, dd, spans), (td, tdd, tspans) = jax.jvp(sums, (a0,), (da,))
        plus, minus = sums(a0 + h * da), sums(a0 - h * da)
        for tangent, p, m in zip((td, tdd, tspans), plus, minus, strict=True):
            fd = (np.asarray(p) - np.asarray(m)) / (2 * h)
            np.testing.assert_allclose(np.asarray(tangent), fd, rtol=1e-6, atol=1e-6 * n**2)
        # Reverse mode is the transpose of the same linear map: <ct, J da> both ways.
        _, pullback = jax.vjp(sums, a0)
        ct = (jnp.ones_like(a0), 0.5j * jnp.ones_like(a0), (0.25 - 0.1j) * jnp.ones_like(spans))
        (ct_a,) = pullback(ct)
        lhs = np.sum(np.real(np.asarray(ct_a) * np.asarray(da)))
        rhs = sum(
            np.sum(np.real(np.asarray(c) * np.asarray(t)))
            for c, t in zip(ct, (td, tdd, tspans), strict=True)
        )
        assert abs(lhs - rhs) <= 1e-10 * max(1.0, abs(rhs))


def test_grid_gradients_match_panel_sum_at_random_poses():
    """Reverse mode of the closed form against forward mode of the panel sum, in time,
    position and attitude."""

    def load(x, fn, hull, sea):
        return fn(hull, sea, x[0], x[1:4], rotation(x[4:7]), ADDED)

    jac_grid = jax.jit(jax.jacrev(load), static_argnums=1)
    jac_mesh = jax.jit(jax.jacfwd(load), static_argnums=1)
    rng = np.random.default_rng(8)
    for trial in range(4):
        sea = make_sea(1.5, 8.0, 3.0, 50, rng.uniform(-np.pi, np.pi), jax.random.PRNGKey(trial))
        x = jnp.array(
            [
                rng.uniform(0.0, 300.0),
                *rng.uniform(-50.0, 50.0, 2),
                rng.uniform(-1.0, 1.0),
                rng.uniform(-0.15, 0.15),
                rng.uniform(-0.08, 0.08),
                rng.uniform(-np.pi, np.pi),
            ]
        )
        got = np.asarray(jac_grid(x, wave_excitation_grid, GRID, sea))
        ref = np.asarray(jac_mesh(x, wave_excitation_mesh, MESH, sea))
        for row in range(6):  # each load component against its own scale
            scale = np.abs(ref[row]).max()
            assert scale > 0
            np.testing.assert_allclose(got[row], ref[row], atol=1e-9 * scale)


def test_grid_derivatives_in_hull_dimensions_match_panel_sum_both_modes():
    """Forward and reverse mode of the closed form (its written-out derivative) in the
    bottom's length, beam, keel depth and centre, against forward mode of the panel sum
    on the same grid's mesh, at a rolled and pitched pose in oblique waves."""
    sea = make_sea(2.0, 7.0, 3.0, 40, 0.6, jax.random.PRNGKey(4))
    rot = rotation(jnp.array([0.08, -0.05, 0.3]))
    pos = jnp.array([3.0, -2.0, 0.4])

    def load(dims, fn, as_mesh):
        grid = box_bottom_grid(dims[0], dims[1], dims[2], 100, 5, centre_x=dims[3])
        hull = grid.to_mesh() if as_mesh else grid
        return fn(hull, sea, 12.0, pos, rot, ADDED)

    dims = jnp.array([L, B, T0, 1.5])
    ref = np.asarray(jax.jit(jax.jacfwd(load), static_argnums=(1, 2))(dims, excite_mesh, True))
    for mode in (jax.jacfwd, jax.jacrev):
        got = np.asarray(jax.jit(mode(load), static_argnums=(1, 2))(dims, excite_grid, False))
        for row in range(6):
            scale = np.abs(ref[row]).max()
            assert scale > 0
            np.testing.assert_allclose(got[row], ref[row], atol=1e-9 * scale, err_msg=str(mode))


# ------------------------------------------------- input checks


def test_dispatch_picks_the_closed_form_for_a_grid(monkeypatch):
    import vesselsim.hydro.waves as waves

    calls = []
    monkeypatch.setattr(waves, "wave_excitation_grid", lambda *a, **k: calls.append("grid"))
    monkeypatch.setattr(waves, "wave_excitation_mesh", lambda *a, **k: calls.append("mesh"))
    sea = calm_sea(3)
    waves.wave_excitation(GRID, sea, 0.0, jnp.zeros(3), jnp.eye(3), ADDED)
    waves.wave_excitation(MESH, sea, 0.0, jnp.zeros(3), jnp.eye(3), ADDED)
    assert calls == ["grid", "mesh"]


def test_bad_hull_input_is_rejected():
    with pytest.raises(ValueError, match="n_x"):
        box_bottom_grid(L, B, T0, 0, 5)
    with pytest.raises(ValueError, match="n_y"):
        box_bottom_grid(L, B, T0, 5, 2.5)
    with pytest.raises(ValueError, match="length"):
        box_bottom_grid(0.0, B, T0, 5, 5)
    with pytest.raises(ValueError, match="beam"):
        box_bottom_grid(L, -1.0, T0, 5, 5)
    with pytest.raises(ValueError, match="unit"):
        PanelMesh([[0.0, 0.0, 1.0]], [1.0], [[0.0, 0.0, 2.0]])
    with pytest.raises(ValueError, match="areas"):
        PanelMesh([[0.0, 0.0, 1.0]], [0.0], [[0.0, 0.0, 1.0]])
    sea = calm_sea(3)
    with pytest.raises(ValueError, match="added_mass_diag"):
        wave_excitation_grid(GRID, sea, 0.0, jnp.zeros(3), jnp.eye(3))
    with pytest.raises(ValueError, match="position"):
        wave_excitation_mesh(MESH, sea, 0.0, jnp.zeros(2), jnp.eye(3), ADDED)
    with pytest.raises(TypeError):
        wave_excitation(object(), sea, 0.0, jnp.zeros(3), jnp.eye(3), ADDED)
    assert isinstance(GRID, BottomGrid) and MESH.n_panels == 500
