"""The two-state thruster model (MODEL.md §9) and the reference thrusters (§12)."""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import brentq

from vesselsim.reference import reference_thrusters
from vesselsim.thrusters import (
    ThrusterParams,
    bollard_point,
    thrust_to_body_wrench,
    thruster_axial_speed,
    thruster_forces,
    thruster_state_derivative,
)

RHO = 1025.0
T0 = 12_350e3 / (RHO * 107.0 * 22.0)  # design draught, MODEL.md §12


# --- An independent NumPy transcription of MODEL.md §9, used as the oracle ---------------


def healey_numpy(R, p, c_l, c_d, omega, u_a, rho=RHO):
    """(T, Q_h) straight from the formulas of §9, scalar NumPy."""
    area = math.pi * R * R
    u_p = 0.7 * R * omega
    v2 = u_p**2 + u_a**2
    theta = math.atan2(u_a, u_p)
    alpha = p - theta
    lift = 0.5 * rho * v2 * area * c_l * math.sin(2 * alpha)
    drag = 0.5 * rho * v2 * area * c_d * (1 - math.cos(2 * alpha))
    return (
        lift * math.cos(theta) - drag * math.sin(theta),
        0.7 * R * (lift * math.sin(theta) + drag * math.cos(theta)),
    )


def independent_bollard(R, p, c_l, c_d, d_p, power, rho=RHO):
    """(ω_p, u_a, T) of the bollard steady state, by brentq on the duct equation and the cubic.

    Steady duct: 2ρA u_a² = T(ω, u_a); at ω = 1 this gives u_a1; homogeneity gives
    T = c_T ω², Q_h = c_Q ω², and the shaft balance Q_m ω = P with Q_m = Q_h + d_p ω gives
    c_Q ω³ + d_p ω² − P = 0 (one positive real root).
    """
    area = math.pi * R * R
    u_a1 = brentq(
        lambda u: healey_numpy(R, p, c_l, c_d, 1.0, u, rho)[0] - 2 * rho * area * u * u,
        1e-12,
        0.7 * R * math.tan(p),
        xtol=1e-15,
        rtol=1e-15,
    )
    c_t, c_q = healey_numpy(R, p, c_l, c_d, 1.0, u_a1, rho)
    roots = np.roots([c_q, d_p, 0.0, -power])
    omega = float(max(r.real for r in roots if abs(r.imag) < 1e-9 and r.real > 0))
    return omega, u_a1 * omega, c_t * omega**2


def one(thrusters, i):
    """Thruster i of a set, as a set of one."""
    return jax.tree.map(lambda x: x[i : i + 1], thrusters)


@pytest.fixture(scope="module")
def ref():
    return reference_thrusters()


# --- Layout --------------------------------------------------------------------------


def test_reference_layout_is_the_spec(ref):
    z = T0 - 1.0  # 1 m above the keel; keel at body z = T₀
    np.testing.assert_allclose(
        ref.position, [[-50, 7, z], [-50, -7, z], [45, 0, z]], rtol=0, atol=1e-12
    )
    np.testing.assert_allclose(ref.direction, [[1, 0, 0], [1, 0, 0], [0, 1, 0]], atol=0)
    np.testing.assert_allclose(ref.radius, [1.5, 1.5, 1.0])
    np.testing.assert_allclose(ref.p_max, [3.5e6] * 3)
    assert abs(z - 4.1184) < 1e-4


def test_direction_is_normalised():
    th = ThrusterParams(
        [[0.0, 0.0, 0.0]], [[3.0, 4.0, 0.0]], 1.0, 0.5, 1.0, 0.8, 100.0, 1.0, 100.0, 1e6
    )
    np.testing.assert_allclose(th.direction, [[0.6, 0.8, 0.0]], rtol=1e-15)


# --- Forces against the formulas ------------------------------------------------------


def test_forces_match_the_formulas_in_all_quadrants(ref):
    rng = np.random.default_rng(0)
    omega = rng.uniform(-40, 40, 30)
    u_a = rng.uniform(-10, 10, 30)
    for i in (0, 2):
        th = one(ref, i)
        args = [float(x[0]) for x in (th.radius, th.pitch, th.lift_coefficient)]
        c_d = float(th.drag_coefficient[0])
        T, Q = jax.vmap(lambda w, u, th=th: thruster_forces(th, w[None], u[None], RHO))(
            jnp.asarray(omega), jnp.asarray(u_a)
        )
        want = np.array([healey_numpy(*args, c_d, w, u) for w, u in zip(omega, u_a, strict=True)])
        np.testing.assert_allclose(T[:, 0], want[:, 0], rtol=1e-12, atol=1e-6)
        np.testing.assert_allclose(Q[:, 0], want[:, 1], rtol=1e-12, atol=1e-6)


def test_forces_on_the_axes_closed_form(ref):
    """θ = 0 (no inflow) and θ = π/2 (no rotation): lift and drag reduce to one term each."""
    th = one(ref, 0)
    R, p = 1.5, float(th.pitch[0])
    c_l, c_d = float(th.lift_coefficient[0]), float(th.drag_coefficient[0])
    area = math.pi * R * R
    w = 10.0
    u_p = 0.7 * R * w
    T, Q = thruster_forces(th, jnp.array([w]), jnp.array([0.0]), RHO)
    np.testing.assert_allclose(T, [0.5 * RHO * u_p**2 * area * c_l * math.sin(2 * p)], rtol=1e-13)
    np.testing.assert_allclose(
        Q, [0.7 * R * 0.5 * RHO * u_p**2 * area * c_d * (1 - math.cos(2 * p))], rtol=1e-13
    )
    u = 3.0  # windmilling inflow at a stopped shaft: α = p − π/2
    T, Q = thruster_forces(th, jnp.array([0.0]), jnp.array([u]), RHO)
    q = 0.5 * RHO * u**2 * area
    np.testing.assert_allclose(T, [-q * c_d * (1 + math.cos(2 * p))], rtol=1e-13)
    np.testing.assert_allclose(Q, [-0.7 * R * q * c_l * math.sin(2 * p)], rtol=1e-13)


def test_forces_are_odd_so_reverse_thrust_is_symmetric(ref):
    rng = np.random.default_rng(1)
    w = jnp.asarray(rng.uniform(-30, 30, 3))
    u = jnp.asarray(rng.uniform(-8, 8, 3))
    T, Q = thruster_forces(ref, w, u, RHO)
    T_r, Q_r = thruster_forces(ref, -w, -u, RHO)
    np.testing.assert_allclose(T_r, -T, rtol=1e-12)
    np.testing.assert_allclose(Q_r, -Q, rtol=1e-12)


def test_gradients_finite_at_rest(ref):
    zero = jnp.zeros(3)

    def f(w, u):
        T, Q = thruster_forces(ref, w, u, RHO)
        return jnp.sum(T) + jnp.sum(Q)

    gw, gu = jax.grad(f, argnums=(0, 1))(zero, zero)
    # Forces are ∝ V²: their first derivatives vanish at V = 0.
    np.testing.assert_array_equal(gw, 0.0)
    np.testing.assert_array_equal(gu, 0.0)
    jac = jax.jacfwd(
        lambda w, u: jnp.concatenate(
            thruster_state_derivative(ref, w, u, zero, zero, RHO, abs_eps=1e-3)
        ),
        argnums=(0, 1),
    )(zero, zero)
    assert all(bool(jnp.all(jnp.isfinite(j))) for j in jac)
    # ∂ω̇/∂ω = −d_p/J_p is all that is left of the shaft at rest.
    np.testing.assert_allclose(jnp.diag(jac[0][0:3]), -ref.shaft_friction / ref.shaft_inertia)


def test_gradient_near_zero_matches_finite_differences(ref):
    th = one(ref, 0)
    f = lambda w: thruster_forces(th, w, jnp.array([1e-3]), RHO)[0][0]
    w0, h = jnp.array([2e-3]), 1e-7
    fd = (f(w0 + h) - f(w0 - h)) / (2 * h)
    np.testing.assert_allclose(jax.grad(f)(w0)[0], fd, rtol=1e-6)


# --- Duct and shaft equations ---------------------------------------------------------


def test_state_derivative_formula(ref):
    w, u = jnp.array([12.0, -5.0, 20.0]), jnp.array([3.0, -1.0, 2.5])
    q_m, u_t = jnp.array([1e5, -2e4, 5e4]), jnp.array([1.0, 0.5, -0.3])
    dw, du = thruster_state_derivative(ref, w, u, q_m, u_t, RHO)
    T, Q = thruster_forces(ref, w, u, RHO)
    area = np.pi * np.asarray(ref.radius) ** 2
    ur = np.asarray(u - u_t)
    np.testing.assert_allclose(dw, (q_m - ref.shaft_friction * w - Q) / ref.shaft_inertia)
    np.testing.assert_allclose(du, (T - 2 * RHO * area * np.abs(ur) * ur) / ref.duct_mass)
    # Smooth |·|: within 2ρA ε |ū_a| of the exact duct drag.
    eps = 1e-2
    _, du_s = thruster_state_derivative(ref, w, u, q_m, u_t, RHO, abs_eps=eps)
    bound = 2 * RHO * area * eps * np.abs(ur) / np.asarray(ref.duct_mass)
    assert np.all(np.abs(np.asarray(du_s - du)) <= bound * (1 + 1e-12))
    assert np.all(np.abs(np.asarray(du_s - du)) > 0)


def test_smooth_abs_has_continuous_curvature(ref):
    """The exact duct drag 2ρA|ū|ū jumps in curvature by 8ρA at ū = 0; the smooth one does not."""
    th = one(ref, 0)
    w, u_t = jnp.array([10.0]), jnp.array([1.0])  # ū = 0 at u_a = 1, where T is smooth

    def du(u, eps):
        return thruster_state_derivative(th, w, u[None], jnp.zeros(1), u_t, RHO, abs_eps=eps)[1][0]

    curv = lambda u, eps: jax.grad(jax.grad(du))(u, eps)
    h = 1e-9
    jump_exact = curv(1.0 + h, None) - curv(1.0 - h, None)
    jump_smooth = curv(1.0 + h, 1e-3) - curv(1.0 - h, 1e-3)
    k = 4 * RHO * float(th.area[0]) / float(th.duct_mass[0])  # d²(2ρA|u|u)/du² = ±4ρA
    np.testing.assert_allclose(jump_exact, -2 * k, rtol=1e-6)
    assert abs(float(jump_smooth)) < 1e-4 * k


# --- Bollard: T ∝ ω², the rated point ------------------------------------------------


def test_bollard_thrust_grows_with_omega_squared(ref):
    """At fixed ω, steady u_a from 2ρA u_a² = T; homogeneity ⇒ T/ω² and u_a/ω constant."""
    for i in (0, 2):
        th = one(ref, i)
        area = float(th.area[0])
        ratios, flows = [], []
        for w in (2.0, 5.0, 11.0, 20.0, 35.0):

            def residual(u, w=w, th=th, area=area):
                T = thruster_forces(th, jnp.array([w]), jnp.array([u]), RHO)[0][0]
                return float(T) - 2 * RHO * area * u * u

            u = brentq(residual, 1e-9, 0.7 * float(th.radius[0]) * w, xtol=1e-14, rtol=1e-15)
            T = float(thruster_forces(th, jnp.array([w]), jnp.array([u]), RHO)[0][0])
            ratios.append(T / w**2)
            flows.append(u / w)
        np.testing.assert_allclose(ratios, ratios[0], rtol=1e-10)
        np.testing.assert_allclose(flows, flows[0], rtol=1e-10)
        # The same constant from the library's closed-form bollard point.
        point = bollard_point(th, RHO)
        np.testing.assert_allclose(point.thrust / point.omega_p**2, ratios[0], rtol=1e-10)


def test_bollard_point_at_rated_power(ref):
    point = bollard_point(ref, RHO)
    for i in range(3):
        want = independent_bollard(
            float(ref.radius[i]),
            float(ref.pitch[i]),
            float(ref.lift_coefficient[i]),
            float(ref.drag_coefficient[i]),
            float(ref.shaft_friction[i]),
            float(ref.p_max[i]),
        )
        np.testing.assert_allclose(
            [point.omega_p[i], point.u_a[i], point.thrust[i]], want, rtol=1e-10
        )
    np.testing.assert_allclose(point.power, ref.p_max, rtol=1e-12)
    assert np.all((point.thrust[0:2] >= 350e3) & (point.thrust[0:2] <= 450e3))  # §12
    assert point.thrust[2] > 100e3  # the tunnel thruster is a real thruster too
    # It is a steady state of the full equations.
    dw, du = thruster_state_derivative(
        ref, point.omega_p, point.u_a, point.q_motor, jnp.zeros(3), RHO
    )
    np.testing.assert_allclose(dw * ref.shaft_inertia, 0.0, atol=1e-6)
    np.testing.assert_allclose(du * ref.duct_mass, 0.0, atol=1e-6)


def test_bollard_point_gradient_matches_finite_differences(ref):
    th = one(ref, 0)

    def thrust(c_l):
        return bollard_point(eqx.tree_at(lambda t: t.lift_coefficient, th, c_l), RHO).thrust[0]

    c0, h = th.lift_coefficient, 1e-5
    fd = (thrust(c0 + h) - thrust(c0 - h)) / (2 * h)
    np.testing.assert_allclose(jax.grad(thrust)(c0)[0], fd, rtol=1e-6)


# --- Ports: wrench and axial speed ---------------------------------------------------


def test_wrench_closed_form_reference(ref):
    z = T0 - 1.0
    T = jnp.array([1e5, 2e5, 3e4])
    wrench = thrust_to_body_wrench(ref, T)
    # Mains along +x at y = ±7, z; tunnel along +y at x = 45, z.
    want = [
        3e5,
        3e4,
        0.0,
        -z * 3e4,  # roll: (r × u)_x = r_y u_z − r_z u_y
        z * 3e5,  # pitch: (r × u)_y = r_z u_x − r_x u_z
        -7 * 1e5 + 7 * 2e5 + 45 * 3e4,  # yaw: x u_y − y u_x
    ]
    np.testing.assert_allclose(wrench, want, rtol=1e-13, atol=1e-8)


def test_port_power_balance():
    """Σ T_i u_T,i = νᵀ wrench for any layout, velocity and thrust."""
    rng = np.random.default_rng(2)
    m = 5
    th = ThrusterParams(
        rng.normal(size=(m, 3)) * 20,
        rng.normal(size=(m, 3)),
        1.0,
        0.5,
        1.0,
        0.8,
        100.0,
        1.0,
        100.0,
        1e6,
    )
    nu = jnp.asarray(rng.normal(size=6))
    T = jnp.asarray(rng.normal(size=m) * 1e5)
    u_t = thruster_axial_speed(th, nu)
    np.testing.assert_allclose(
        jnp.dot(T, u_t), jnp.dot(nu, thrust_to_body_wrench(th, T)), rtol=1e-12
    )
    # Independent: the point velocity v + ω × r projected on u.
    v0 = np.asarray(nu[0:3]) + np.cross(np.asarray(nu[3:6]), np.asarray(th.position[0]))
    np.testing.assert_allclose(u_t[0], v0 @ np.asarray(th.direction[0]), rtol=1e-12)


# --- Bad input -----------------------------------------------------------------------


def _make(**changes):
    kw = dict(
        position=[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]],
        direction=[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
        radius=1.0,
        pitch=0.5,
        lift_coefficient=1.0,
        drag_coefficient=0.8,
        shaft_inertia=100.0,
        shaft_friction=1.0,
        duct_mass=100.0,
        p_max=1e6,
    )
    kw.update(changes)
    return ThrusterParams(**kw)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"p_max": [1e6, 0.0]}, r"p_max must be > 0, got \[1000000.0, 0.0\]"),
        ({"p_max": -1.0}, r"p_max must be > 0"),
        ({"radius": [1.0, -0.5]}, r"radius must be > 0, got \[1.0, -0.5\]"),
        ({"shaft_inertia": 0.0}, r"shaft_inertia must be > 0"),
        ({"duct_mass": 0.0}, r"duct_mass must be > 0"),
        ({"shaft_friction": -1.0}, r"shaft_friction must be >= 0"),
        ({"pitch": 2.0}, r"pitch must lie in \[0.0, 1.57"),
        ({"drag_coefficient": -0.1}, r"drag_coefficient must be >= 0"),
        (
            {"direction": [[1.0, 0.0, 0.0], [0.0, 0.0, 0.0]]},
            r"direction must be non-zero vectors, got zero length for thrusters \[1\]",
        ),
        ({"direction": [[1.0, 0.0, 0.0]]}, r"direction must have shape \(2, 3\), got \(1, 3\)"),
        ({"position": [0.0, 0.0, 0.0]}, r"position must have shape \(m, 3\)"),
        ({"radius": [1.0, 1.0, 1.0]}, r"radius must have shape \(2,\), got \(3,\)"),
        ({"position": [[0.0, np.nan, 0.0], [1.0, 0.0, 0.0]]}, r"position contains NaN"),
    ],
)
def test_bad_input_raises(changes, message):
    with pytest.raises(ValueError, match=message):
        _make(**changes)


def test_valid_input_builds_and_jits():
    th = _make()
    f = eqx.filter_jit(lambda t: thruster_forces(t, jnp.ones(2), jnp.zeros(2), RHO)[0])
    assert f(th).shape == (2,)
    # A traced parameter set skips the value checks instead of failing.
    assert jax.vmap(lambda r: _make(radius=r).radius)(jnp.ones((3, 2))).shape == (3, 2)
