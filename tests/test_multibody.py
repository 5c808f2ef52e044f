"""B(q), f_p, the vessel-fixed crane model and ω̇ against Pinocchio (CRBA, RNEA, ABA) and
against the previous Jacobian-and-autodiff implementation (`oracles`), plus structure,
gradient and bad-input checks."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import vesselsim as vs
from vesselsim import multibody
from vesselsim.constants import GRAVITY
from vesselsim.control.crane import crane_dynamics
from vesselsim.kinematics import beta, rotation

from .chains import six_joint_arm, telescopic_crane
from .oracles import (
    aba,
    autodiff_crane_model,
    autodiff_momentum_rate,
    crane_crba,
    crane_gravity,
    crane_rnea,
    crba,
    jacobian_mass_matrix,
    momentum_rate,
    pinocchio_crane_model,
    pinocchio_model,
)

SUBJECTS = {
    "reference_crane": vs.reference_multibody,
    "telescopic_crane": telescopic_crane,
    "six_joint_arm": six_joint_arm,
}
#: The subjects of each oracle comparison: the six-joint arm, whose every comparison
#: compiles its own longer chain, runs with the slow checks.
NAMES = [
    "reference_crane",
    "telescopic_crane",
    pytest.param("six_joint_arm", marks=pytest.mark.slow),
]


def random_state(rng, mb):
    q = np.concatenate(
        [
            rng.uniform(-50, 50, 3),
            rng.uniform(-0.6, 0.6, 2),
            rng.uniform(-np.pi, np.pi, 1),
            rng.uniform(-np.pi, np.pi, mb.n_joints),
        ]
    )
    omega = np.concatenate(
        [rng.uniform(-2, 2, 3), rng.uniform(-0.3, 0.3, 3), rng.uniform(-1, 1, mb.n_joints)]
    )
    return q, omega


def random_tau(rng, mb):
    scale = np.diag(np.asarray(vs.mass_matrix(mb, np.zeros(mb.n))))
    return rng.normal(size=mb.n) * scale


def rel_err(a, b):
    return np.linalg.norm(np.asarray(a) - b) / np.linalg.norm(b)


def random_added_mass(rng, mb):
    """A diagonal B_A on the vessel block, of the order of the rigid vessel block."""
    scale = np.diag(np.asarray(vs.mass_matrix(mb, np.zeros(mb.n))))[0:6]
    return np.diag(np.concatenate([rng.uniform(0.1, 1.0, 6) * scale, np.zeros(mb.n_joints)]))


def chain_at(mb, q):
    return multibody.chain_in_frames(mb, multibody.link_frames(mb, jnp.asarray(q, dtype=float)))


@jax.jit
def recursive_momentum_rate(mb, q, omega, added_mass):
    return multibody.newton_euler_momentum_rate(chain_at(mb, q), omega, added_mass)


@pytest.mark.parametrize("name", NAMES)
def test_mass_matrix_matches_pinocchio_crba(name):
    """B(q) by the composite-rigid-body algorithm, against Pinocchio and Σ Jᵀ M J."""
    mb = SUBJECTS[name]()
    model = pinocchio_model(mb)
    rng = np.random.default_rng(1)
    mass_matrix = jax.jit(vs.mass_matrix)
    reference = jax.jit(jacobian_mass_matrix)
    for _ in range(12):
        q, _ = random_state(rng, mb)
        b = mass_matrix(mb, q)
        assert rel_err(b, crba(model, q)) <= 1e-9
        assert rel_err(b, reference(mb, q)) <= 1e-12


@pytest.mark.parametrize("name", NAMES)
def test_quasi_acceleration_matches_pinocchio_aba(name):
    mb = SUBJECTS[name]()
    model = pinocchio_model(mb)
    rng = np.random.default_rng(2)
    accel = jax.jit(vs.quasi_acceleration)
    for _ in range(12):
        q, omega = random_state(rng, mb)
        tau = random_tau(rng, mb)
        assert rel_err(accel(mb, q, omega, tau), aba(model, q, omega, tau)) <= 1e-9
        # Zero force isolates the velocity-product (Coriolis) terms.
        zero = np.zeros(mb.n)
        assert rel_err(accel(mb, q, omega, zero), aba(model, q, omega, zero)) <= 1e-9


@pytest.mark.parametrize("name", NAMES)
def test_momentum_rate_matches_pinocchio_and_autodiff(name):
    """The Newton–Euler f_p against Pinocchio (Ḃ ω − nle) and against the autodiff form of
    MODEL.md §4 on the Jacobian-built B, with and without added mass."""
    mb = SUBJECTS[name]()
    model = pinocchio_model(mb)
    rng = np.random.default_rng(6)
    reference = jax.jit(autodiff_momentum_rate)
    zero = np.zeros((mb.n, mb.n))
    for _ in range(12):
        q, omega = random_state(rng, mb)
        f_p = recursive_momentum_rate(mb, q, omega, zero)
        assert rel_err(f_p, momentum_rate(model, q, omega)) <= 1e-9
        assert rel_err(f_p, reference(mb, q, omega, zero)) <= 1e-12
        added = random_added_mass(rng, mb)
        f_p = recursive_momentum_rate(mb, q, omega, added)
        assert rel_err(f_p, reference(mb, q, omega, added)) <= 1e-12


@pytest.mark.parametrize("name", NAMES)
def test_crane_model_matches_pinocchio_rnea_and_autodiff(name):
    """B_c, C_c ω_c and g_c of the vessel-fixed chain: C_c ω_c + g_c is the fixed-base RNEA
    with gravity (zero joint accelerations), g_c its gravity part, B_c its CRBA."""
    mb = SUBJECTS[name]()
    model = pinocchio_crane_model(mb, GRAVITY)
    rng = np.random.default_rng(7)
    dynamics = jax.jit(crane_dynamics)
    reference = jax.jit(autodiff_crane_model)
    for _ in range(12):
        _, omega = random_state(rng, mb)
        q_c = rng.uniform(-np.pi, np.pi, mb.n_joints)
        b_c, c_omega, g_c = dynamics(mb, q_c, omega[6:], GRAVITY)
        assert rel_err(b_c, crane_crba(model, q_c)) <= 1e-9
        assert rel_err(c_omega + g_c, crane_rnea(model, q_c, omega[6:])) <= 1e-9
        assert rel_err(g_c, crane_gravity(model, q_c)) <= 1e-9
        c_ref, g_ref = reference(mb, q_c, omega[6:], GRAVITY)
        assert rel_err(c_omega, c_ref) <= 1e-12
        assert rel_err(g_c, g_ref) <= 1e-12


@pytest.mark.parametrize("name", NAMES)
def test_chain_point_jacobians_match_point_jacobian(name):
    """The vectorised port Jacobians of the chain against the per-link loop."""
    mb = SUBJECTS[name]()
    rng = np.random.default_rng(8)
    q, _ = random_state(rng, mb)
    chain = chain_at(mb, q)
    bodies = list(range(mb.n_joints + 1))
    jacobians = multibody.chain_point_jacobians(chain, bodies, chain.cg)
    offsets = rng.normal(size=(len(bodies), 3))
    points = [multibody.point_in_vessel_frame(mb, q, i, offsets[i]) for i in bodies]
    at_points = multibody.chain_point_jacobians(chain, bodies, jnp.stack(points))
    for i in bodies:
        np.testing.assert_allclose(
            chain.cg[i], multibody.point_in_vessel_frame(mb, q, i, mb.body(i).cg), atol=1e-12
        )
        expected = vs.point_jacobian(mb, q, i, mb.body(i).cg)
        np.testing.assert_allclose(jacobians[i], expected, rtol=1e-13, atol=1e-12)
        np.testing.assert_allclose(multibody.cg_jacobians(mb, q)[i], expected, atol=1e-12)
        expected = vs.point_jacobian(mb, q, i, offsets[i])
        np.testing.assert_allclose(at_points[i], expected, rtol=1e-13, atol=1e-12)


def test_recursive_derivatives_match_finite_differences():
    """Forward- and reverse-mode derivatives of B, f_p (with added mass) and the crane model
    in (q, ω) on the telescopic crane (revolute and prismatic joints): the two modes agree,
    and along random directions they match central differences."""
    mb = telescopic_crane()
    rng = np.random.default_rng(9)
    q, omega = random_state(rng, mb)
    added = random_added_mass(rng, mb)
    x = jnp.concatenate([jnp.asarray(q), jnp.asarray(omega)])
    n, k = mb.n, mb.n_joints

    def recursive(x):
        q, omega = x[:n], x[n:]
        chain = chain_at(mb, q)
        return jnp.concatenate(
            [
                multibody.composite_inertia(chain).ravel(),
                multibody.newton_euler_momentum_rate(chain, omega, added),
                *crane_dynamics(mb, q[6:], omega[6:], GRAVITY)[1:],
            ]
        )

    jac = np.asarray(jax.jit(jax.jacfwd(recursive))(x))
    reverse = np.asarray(jax.jit(jax.jacrev(recursive))(x))
    f = jax.jit(recursive)
    h = 1e-6
    blocks = np.cumsum([0, n * n, n, k, k])  # B, f_p, C_c ω_c, g_c
    for direction in rng.normal(size=(3, 2 * n)):
        fd = np.asarray(f(x + h * direction) - f(x - h * direction)) / (2 * h)
        for start, stop in zip(blocks[:-1], blocks[1:], strict=True):
            part = jac[start:stop]
            scale = np.abs(part).max()
            np.testing.assert_allclose(reverse[start:stop], part, atol=1e-12 * scale)
            along = part @ direction
            np.testing.assert_allclose(along, fd[start:stop], atol=1e-7 * np.abs(along).max())


def test_mass_matrix_is_full_spd_and_depends_only_on_joints():
    mb = vs.reference_multibody()
    rng = np.random.default_rng(3)
    q, _ = random_state(rng, mb)
    b = np.asarray(vs.mass_matrix(mb, q))
    np.testing.assert_allclose(b, b.T, rtol=0, atol=1e-9 * np.abs(b).max())
    assert np.all(np.linalg.eigvalsh(b) > 0)
    # The crane couples the vessel DOFs with each other and with the joints.
    assert abs(b[0, 6]) > 0 and abs(b[3, 5]) > 0 and abs(b[6, 7]) > 0
    q_moved = q.copy()
    q_moved[0:6] = rng.normal(size=6)
    np.testing.assert_allclose(vs.mass_matrix(mb, q_moved), b, rtol=1e-12, atol=1e-6)


def test_bare_vessel_reduces_to_kirchhoff():
    """k = 0: ṗ_lin = p_lin × ω_b, ṗ_ang = p_lin × v_b + p_ang × ω_b."""
    mb = vs.Multibody(vs.reference_multibody().vessel)
    rng = np.random.default_rng(4)
    q, omega = random_state(rng, mb)
    b = vs.mass_matrix(mb, q)
    p = b @ omega
    f_p = vs.momentum_rate(lambda qq: vs.mass_matrix(mb, qq), jnp.asarray(q), jnp.asarray(omega))
    expected = np.concatenate(
        [np.cross(p[0:3], omega[3:6]), np.cross(p[0:3], omega[0:3]) + np.cross(p[3:6], omega[3:6])]
    )
    np.testing.assert_allclose(f_p, expected, rtol=1e-12, atol=1e-12 * np.abs(expected).max())
    recursive = multibody.newton_euler_momentum_rate(chain_at(mb, q), jnp.asarray(omega))
    np.testing.assert_allclose(recursive, expected, rtol=1e-12, atol=1e-12 * np.abs(expected).max())


def test_point_kinematics_match_finite_differences():
    """J_P ω is the time derivative of the inertial point position, in body axes."""
    mb = telescopic_crane()
    rng = np.random.default_rng(5)
    q, omega = random_state(rng, mb)
    point = np.array([10.0, 0.5, -0.2])
    qdot = np.asarray(beta(jnp.asarray(q)) @ omega)
    h = 1e-6
    fd = (
        np.asarray(vs.point_position(mb, q + h * qdot, 4, point))
        - np.asarray(vs.point_position(mb, q - h * qdot, 4, point))
    ) / (2 * h)
    nu = np.asarray(vs.point_velocity(mb, q, omega, 4, point))
    np.testing.assert_allclose(np.asarray(rotation(q[3:6])) @ nu[0:3], fd, rtol=1e-7, atol=1e-7)


def test_reference_crane_tip_position():
    mb = vs.reference_multibody()
    q = jnp.zeros(9).at[6:].set(vs.reference_crane_angles())
    tip = vs.point_position(mb, q, 3, [10.0, 0.0, 0.0])
    # Slew 90° to port; boom 15 m at 30°, jib 10 m level; king 7 m on a deck 4.88 m up.
    freeboard = 10.0 - 12_350e3 / (1025.0 * 107.0 * 22.0)
    expected = [-35.0, -(15 * np.cos(np.pi / 6) + 10.0), -(freeboard + 7.0 + 7.5)]
    np.testing.assert_allclose(tip, expected, atol=1e-12)


def test_gravity_quasi_force_is_weight_through_ports():
    """Upright, the weight is Σm g down; its moment about the origin is r_cg × W."""
    mb = vs.reference_multibody()
    q = jnp.zeros(9).at[6:].set(vs.reference_crane_angles())
    tau = np.asarray(vs.gravity_quasi_force(mb, q, 9.81))
    bodies = [mb.vessel] + [link.body for link in mb.links]
    masses = np.array([float(b.mass) for b in bodies])
    np.testing.assert_allclose(tau[0:3], [0, 0, masses.sum() * 9.81], rtol=1e-12)
    cgs = [
        np.asarray(vs.multibody.point_in_vessel_frame(mb, q, i, b.cg)) for i, b in enumerate(bodies)
    ]
    moment = sum(np.cross(c, [0, 0, m * 9.81]) for c, m in zip(cgs, masses, strict=True))
    np.testing.assert_allclose(tau[3:6], moment, rtol=1e-12)
    # Joint torques: the luff joint must hold up boom and jib.
    assert tau[7] != 0.0


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(mass=0.0), r"link\.mass must be > 0, got 0\.0"),
        (dict(mass=-5.0), r"link\.mass must be > 0, got -5\.0"),
        (dict(mass=float("nan")), r"link\.mass contains NaN"),
        (dict(inertia=np.diag([1.0, -1.0, 1.0])), r"link\.inertia must be positive definite"),
        (
            dict(inertia=np.array([[1.0, 0.5, 0], [0, 1, 0], [0, 0, 1]])),
            r"link\.inertia must be symmetric",
        ),
        (
            dict(axis=[0.0, 0.0, 0.0]),
            r"link\.axis must be a non-zero vector, got \[0\.0, 0\.0, 0\.0\]",
        ),
        (
            dict(kind="spherical"),
            r"link\.kind must be one of \('revolute', 'prismatic'\), got 'spherical'",
        ),
        (dict(offset=[0.0, float("nan"), 0.0]), r"link\.offset contains NaN"),
        (dict(cg=[0.0, 0.0]), r"link\.cg must have shape \(3,\), got \(2,\)"),
    ],
)
def test_bad_link_parameters_are_named(kwargs, match):
    good = dict(kind="revolute", axis=[0, 0, 1], offset=[0, 0, 0], mass=1.0, cg=[0, 0, 0],
                inertia=np.eye(3))  # fmt: skip
    with pytest.raises(ValueError, match=match):
        vs.Link(**{**good, **kwargs})


def test_bad_vessel_and_shapes():
    with pytest.raises(ValueError, match=r"vessel\.mass must be > 0"):
        vs.RigidBody(-1.0, [0, 0, 0], np.eye(3), name="vessel")
    mb = vs.reference_multibody()
    with pytest.raises(ValueError, match=r"q must have shape \(9,\), got \(8,\)"):
        vs.mass_matrix(mb, np.zeros(8))
    with pytest.raises(ValueError, match=r"tau must have shape \(9,\), got \(9, 1\)"):
        vs.quasi_acceleration(mb, np.zeros(9), np.zeros(9), np.zeros((9, 1)))
    with pytest.raises(ValueError, match=r"body must be an int in \[0, 3\], got 4"):
        vs.point_jacobian(mb, np.zeros(9), 4, [0, 0, 0])
