"""B(q) and ω̇ against Pinocchio (CRBA, ABA), plus structure and bad-input checks."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import vesselsim as vs
from vesselsim.kinematics import beta, rotation

from .chains import six_joint_arm, telescopic_crane
from .oracles import aba, crba, pinocchio_model

SUBJECTS = {
    "reference_crane": vs.reference_multibody,
    "telescopic_crane": telescopic_crane,
    "six_joint_arm": six_joint_arm,
}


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


@pytest.mark.parametrize("name", SUBJECTS)
def test_mass_matrix_matches_pinocchio_crba(name):
    mb = SUBJECTS[name]()
    model = pinocchio_model(mb)
    rng = np.random.default_rng(1)
    mass_matrix = jax.jit(vs.mass_matrix)
    for _ in range(12):
        q, _ = random_state(rng, mb)
        assert rel_err(mass_matrix(mb, q), crba(model, q)) <= 1e-9


@pytest.mark.parametrize("name", SUBJECTS)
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
