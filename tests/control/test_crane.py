"""Crane computed-torque + PI controller on the vessel-fixed crane (MODEL.md §10, eq. 99–110).

The closed-loop plant here is NOT `crane_dynamics`: it is an independent Euler–Lagrange
model of the vessel-fixed crane, built from `kinetic_energy` (T = ½ ωᵀ B ω) and the
potential energy V = Σ m_i g (−z_i) of the link CGs (`point_position`, NED z down), so the
tests check that the controller's B_c, C_c ω_c and g_c cancel the true dynamics.
All closed loops share one jitted fixed-step RK4 solve (`simulate`): one compile.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.scipy.linalg import expm

from vesselsim.constants import GRAVITY
from vesselsim.control.crane import (
    CraneControlParams,
    check_crane_reference,
    crane_acceleration,
    crane_control_derivative,
    crane_control_torque,
    crane_dynamics,
    default_crane_gains,
)
from vesselsim.control.reference_filter import (
    ReferenceOutput,
    ReferenceState,
    crane_reference_filter,
    reference_filter_derivative,
)
from vesselsim.multibody import Link, Multibody, kinetic_energy, mass_matrix, point_position
from vesselsim.reference import (
    CRANE_BASE,
    reference_crane_angles,
    reference_crane_links,
    reference_multibody,
    reference_vessel,
)

MB = reference_multibody()
K = MB.n_joints
Q_START = reference_crane_angles()  # 90°, 30°, 30°
Q_TARGET = jnp.deg2rad(jnp.array([60.0, 40.0, 20.0]))
N_STEPS = 500  # one scan length for every closed loop: dt (traced) sets the horizon


def full(x_c):
    return jnp.concatenate([jnp.zeros(6), x_c])


def potential(q_c):
    """V = Σ m_i g (−z_i) [J] over the links, NED z down (V grows as a CG rises)."""
    total = 0.0
    for i in range(1, K + 1):
        body = MB.body(i)
        z = point_position(MB, full(q_c), i, body.cg)[2]
        total = total + body.mass * GRAVITY * (-z)
    return total


def lagrange_acceleration(q_c, w_c, tau):
    """ω̇_c from d/dt ∂T/∂ω − ∂T/∂q + ∂V/∂q = τ, vessel fixed (q = ω = 0 on the vessel).

    ∂T/∂ω = B_c ω, so d/dt ∂T/∂ω = B_c ω̇ + Ḃ_c ω (Ḃ_c along q̇ = ω).
    """
    b_c, b_dot = jax.jvp(lambda qc: mass_matrix(MB, full(qc))[6:, 6:], (q_c,), (w_c,))
    grad_t = jax.grad(lambda qc: kinetic_energy(MB, full(qc), full(w_c)))(q_c)
    rhs = tau - b_dot @ w_c + grad_t - jax.grad(potential)(q_c)
    return jnp.linalg.solve(b_c, rhs)


#: XLA CPU at optimisation level 0: these graphs compile ~3× faster and run about as fast.
FAST_COMPILE = {"xla_backend_optimization_level": 0, "xla_llvm_disable_expensive_passes": True}


def aot(fn, *example):
    """`fn` jitted and compiled ahead of time for the shapes of `example`, at FAST_COMPILE."""
    return jax.jit(fn).lower(*example).compile(compiler_options=FAST_COMPILE)


def closed_loop(
    mb, q_start, q_target, params, q0, w0, disturbance, dt, independent_plant=True, n_steps=None
):
    """Closed loop from (q0, w0), reference from rest at q_start towards q_target.

    Fixed-step RK4, N_STEPS steps of dt [s]. The plant gets τ_c + disturbance (unknown to
    the controller): the Euler–Lagrange model above (`independent_plant`, reference crane
    only) or B_c ω̇ = τ − C_c ω_c − g_c with the controller's own `crane_dynamics`
    (evaluated once per stage and shared). Returns per step (at its start): t, q, ω, e_I,
    (x_d, ẋ_d, ẍ_d), τ_c and the plant's ω̇.
    """
    ref_params = crane_reference_filter(jnp.full(mb.n_joints, 0.05))

    def field(state):
        q, w, e_int, xd, dxd = state
        ref, d_ref = reference_filter_derivative(ref_params, ReferenceState(xd, dxd), q_target)
        if independent_plant:
            tau, d_e_int = crane_control_derivative(params, mb, q, w, e_int, ref, GRAVITY)
            w_dot = lagrange_acceleration(q, w, tau + disturbance)
        else:
            b_c, c_w, g_c = dyn = crane_dynamics(mb, q, w, GRAVITY)
            tau, d_e_int = crane_control_torque(params, dyn, q, w, e_int, ref)
            w_dot = jnp.linalg.solve(b_c, tau + disturbance - c_w - g_c)
        return (w, w_dot, d_e_int, d_ref.x, d_ref.dx), (ref, tau, w_dot)

    def step(state, _):
        # Classic RK4; the four stages run in a scan so `field` is traced once.
        def stage(k_prev, c):
            k, out = field(jax.tree.map(lambda x, kp: x + c * dt * kp, state, k_prev))
            return k, (k, out)

        k0 = jax.tree.map(jnp.zeros_like, state)
        _, (ks, outs) = jax.lax.scan(stage, k0, jnp.array([0.0, 0.5, 0.5, 1.0]))
        weights = jnp.array([1.0, 2.0, 2.0, 1.0]) / 6.0
        new = jax.tree.map(lambda x, k: x + dt * jnp.tensordot(weights, k, axes=1), state, ks)
        return new, (state, jax.tree.map(lambda o: o[0], outs))

    zero = jnp.zeros(mb.n_joints)
    state0 = (q0, w0, zero, q_start, zero)
    n_steps = N_STEPS if n_steps is None else n_steps
    _, (states, (ref, tau, w_dot)) = jax.lax.scan(step, state0, None, length=n_steps)
    t = dt * jnp.arange(n_steps)
    q, w, e_int, _, _ = states
    return t, q, w, e_int, ref, tau, w_dot


_SIMULATE = []


def simulate(params, q0, w0, disturbance, dt):
    """The reference crane from Q_START towards Q_TARGET (one compile for every call)."""
    args = (
        params,
        jnp.asarray(q0),
        jnp.asarray(w0),
        jnp.asarray(disturbance),
        jnp.asarray(dt, dtype=float),
    )
    if not _SIMULATE:
        _SIMULATE.append(aot(lambda *a: closed_loop(MB, Q_START, Q_TARGET, *a), *args))
    return _SIMULATE[0](*args)


@jax.jit
def dynamics(q_c, w_c):
    return crane_dynamics(MB, q_c, w_c, GRAVITY)


@jax.jit
def crane_block(q_c):
    return mass_matrix(MB, full(q_c))[6:, 6:]


@pytest.fixture(scope="module")
def gains():
    return default_crane_gains(MB, Q_START)


# --- (a) the isolated crane dynamics -----------------------------------------------------


def test_mass_block_is_joint_block_of_mass_matrix_and_spd():
    rng = np.random.default_rng(0)
    for _ in range(3):
        q_c = jnp.asarray(rng.uniform(-1.5, 1.5, K))
        b_c, _, _ = dynamics(q_c, jnp.zeros(K))
        expected = crane_block(q_c)
        np.testing.assert_allclose(b_c, expected, rtol=1e-13, atol=1e-9)
        np.testing.assert_allclose(b_c, b_c.T, rtol=0, atol=1e-9)
        assert np.all(np.linalg.eigvalsh(np.asarray(b_c)) > 0)


def test_gravity_torque_is_finite_difference_gradient_of_potential():
    q_c = Q_START + jnp.array([0.1, -0.2, 0.3])
    _, _, g_c = dynamics(q_c, jnp.zeros(K))
    h = 1e-6
    v = jax.jit(potential)
    fd = np.array([(v(q_c + h * e) - v(q_c - h * e)) / (2 * h) for e in jnp.eye(K)])
    np.testing.assert_allclose(g_c, fd, rtol=1e-7, atol=1e-3)
    # Raising the boom (q2 > 0 raises) lifts its CG: V increases, g_c[1] > 0.
    assert g_c[1] > 0


def test_coriolis_vanishes_at_rest_is_quadratic_and_matches_lagrangian():
    q_c = Q_START + jnp.array([0.3, 0.1, -0.2])
    w_c = jnp.array([0.2, -0.1, 0.3])
    _, c0, _ = dynamics(q_c, jnp.zeros(K))
    b_c, c1, _ = dynamics(q_c, w_c)
    _, c2, _ = dynamics(q_c, 2.5 * w_c)
    np.testing.assert_allclose(c0, 0.0, atol=1e-12)
    np.testing.assert_allclose(c2, 2.5**2 * c1, rtol=1e-12, atol=1e-9)
    assert np.max(np.abs(c1)) > 1e2  # not trivially zero

    # Independent form: C ω = Ḃ_c ω − ∂T/∂q_c, T = ½ ωᵀ B_c ω.
    @jax.jit
    def lagrangian_terms(qc, wc):
        _, b_dot = jax.jvp(crane_block, (qc,), (wc,))
        return b_dot, jax.grad(lambda x: 0.5 * wc @ crane_block(x) @ wc)(qc)

    b_dot, grad_t = lagrangian_terms(q_c, w_c)
    np.testing.assert_allclose(c1, b_dot @ w_c - grad_t, rtol=1e-10, atol=1e-8)
    # Passivity: ωᵀ (Ḃ − 2C) ω = 0.
    np.testing.assert_allclose(w_c @ (b_dot @ w_c) - 2 * w_c @ c1, 0.0, atol=1e-8)


def test_crane_acceleration_is_the_euler_lagrange_plant():
    """ω̇_c of `crane_acceleration` (Newton–Euler model, Cholesky solve) against the
    Euler–Lagrange plant above, at rest and moving, under a joint torque."""
    accel = jax.jit(lambda q, w, tau: crane_acceleration(MB, q, w, tau, GRAVITY))
    plant = jax.jit(lagrange_acceleration)
    q_c = Q_START + jnp.array([0.3, 0.1, -0.2])
    tau = jnp.array([2e4, 6e5, 1e5])
    for w_c in (jnp.zeros(K), jnp.array([0.2, -0.1, 0.3])):
        expected = plant(q_c, w_c, tau)
        np.testing.assert_allclose(accel(q_c, w_c, tau), expected, rtol=1e-10, atol=1e-12)


# --- (b) closed loop with exact model knowledge --------------------------------------------

E0 = jnp.deg2rad(jnp.array([2.0, -2.0, 1.5]))  # initial tracking error


@pytest.fixture(scope="module")
def pd_run(gains):
    pd = CraneControlParams(gains.kp, gains.kd, jnp.zeros(K))
    return pd, simulate(pd, Q_START + E0, jnp.zeros(K), jnp.zeros(K), 0.02)


def test_closed_loop_error_dynamics_are_exact(gains):
    """B_c(q) ë₁ + K_d ė₁ + K_p e₁ + K_I ∫e₁ = 0 along the run (computed torque cancels)."""
    t, q, w, e_int, ref, tau, w_dot = simulate(
        gains, Q_START + E0, jnp.zeros(K), jnp.zeros(K), 0.02
    )
    b_c = jax.vmap(crane_block)(q)
    e1, e2 = q - ref.x, w - ref.dx
    residual = (
        jnp.einsum("tij,tj->ti", b_c, w_dot - ref.ddx)
        + gains.kd[None, :] * e2
        + gains.kp[None, :] * e1
        + gains.ki[None, :] * e_int
    )
    scale = np.max(np.abs(gains.kp * E0))
    assert np.max(np.abs(residual)) < 1e-9 * scale
    assert np.max(np.abs(ref.dx[:, 0])) > 0.02  # the reference really moves


def test_pd_tracking_error_decays_at_the_designed_rate(pd_run, gains):
    pd, (t, q, w, e_int, ref, tau, w_dot) = pd_run
    e1 = np.asarray(q - ref.x)
    omega_n = 1.0
    # Slew (joint 1) is decoupled from luff/jib in B_c: critically damped at ω_n up to the
    # slow change of B_11 along the motion.
    closed = (1 + omega_n * t) * np.exp(-omega_n * t) * E0[0]
    np.testing.assert_allclose(e1[:, 0], closed, rtol=0, atol=0.02 * abs(float(E0[0])))
    # All joints against the linear error dynamics with B_c frozen at the start pose:
    # ẍ = [[0, I], [−B⁻¹K_p, −B⁻¹K_d]] x.
    b0 = crane_block(Q_START + E0)
    a = jnp.block(
        [
            [jnp.zeros((K, K)), jnp.eye(K)],
            [-jnp.linalg.solve(b0, jnp.diag(pd.kp)), -jnp.linalg.solve(b0, jnp.diag(pd.kd))],
        ]
    )
    x0 = jnp.concatenate([E0, jnp.zeros(K)])
    linear = np.asarray(jax.vmap(lambda s: (expm(a * s) @ x0)[:K])(t))
    assert np.max(np.abs(e1 - linear)) < 0.05 * np.max(np.abs(E0))
    # Exponential decay over the 10 s run: the slew as (1 + ω_n t) e^{-ω_n t}; luff and jib
    # slower, because pole placement on the diagonal of the coupled B_c leaves one slow
    # mode (the eigenvalues of B_c⁻¹ diag(B_c) are not all 1).
    assert abs(e1[-1, 0]) < 2e-3 * abs(float(E0[0]))
    assert np.max(np.abs(e1[-1])) < 0.1 * np.max(np.abs(E0))


# --- (c) a constant unknown torque disturbance ----------------------------------------------


def test_integral_removes_steady_error_of_constant_disturbance():
    params = default_crane_gains(MB, Q_START, omega_n=2.0)
    pd = CraneControlParams(params.kp, params.kd, jnp.zeros(K))
    dist = jnp.array([2e5, -3e5, 2e4])  # N·m, unknown to the controller
    dt = 0.1  # 50 s
    _, q_pd, *_, ref_pd, _, _ = simulate(pd, Q_START, jnp.zeros(K), dist, dt)
    _, q_pi, *_, ref_pi, _, _ = simulate(params, Q_START, jnp.zeros(K), dist, dt)
    e_pd = np.asarray(q_pd[-1] - ref_pd.x[-1])
    e_pi = np.asarray(q_pi[-1] - ref_pi.x[-1])
    np.testing.assert_allclose(ref_pi.x[-1], Q_TARGET, atol=1e-4)  # reference has arrived
    # PD: the static offset K_p e = d (gravity is compensated exactly).
    np.testing.assert_allclose(e_pd, dist / pd.kp, rtol=1e-3)
    assert np.max(np.abs(e_pi)) < 1e-3 * np.max(np.abs(e_pd))


# --- (d) validation -----------------------------------------------------------------------


def test_reference_outside_joint_limits_raises():
    lower = jnp.deg2rad(jnp.array([-180.0, 0.0, -10.0]))
    upper = jnp.deg2rad(jnp.array([180.0, 80.0, 90.0]))
    params = CraneControlParams(jnp.ones(K), jnp.ones(K), jnp.ones(K), lower=lower, upper=upper)
    check_crane_reference(params, Q_TARGET)  # inside: no error
    bad = jnp.deg2rad(jnp.array([60.0, 85.0, 20.0]))
    with pytest.raises(
        ValueError, match=r"unreachable crane reference .*joint 2.*\(85°\).*\(\[0°, 80°\]\)"
    ):
        check_crane_reference(params, bad)
    with pytest.raises(ValueError, match="unreachable crane reference"):
        check_crane_reference(params, jnp.stack([Q_TARGET, bad]))
    ref = ReferenceOutput(bad, jnp.zeros(K), jnp.zeros(K))
    with pytest.raises(ValueError, match="unreachable crane reference ref.x: joint 2"):
        crane_control_derivative(params, MB, Q_START, jnp.zeros(K), jnp.zeros(K), ref)
    with pytest.raises(ValueError, match="unreachable crane reference q_ref: joint 2"):
        default_crane_gains(MB, bad, lower=lower, upper=upper)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"kp": -1.0}, "kp must be >= 0"),
        ({"kd": -1.0}, "kd must be >= 0"),
        ({"ki": -1.0}, "ki must be >= 0"),
        ({"tau_max": 0.0}, "tau_max must be > 0"),
        ({"lower": 1.0, "upper": 0.0}, "lower <= upper"),
    ],
)
def test_bad_parameters_raise(kwargs, match):
    args = {"kp": 1.0, "kd": 1.0, "ki": 1.0}
    args.update(kwargs)
    for name in ("kp", "kd", "ki"):
        args[name] = jnp.full(K, args[name])
    with pytest.raises(ValueError, match=match):
        CraneControlParams(**args)


def test_bad_shapes_and_design_inputs_raise():
    with pytest.raises(ValueError, match="kd must have shape"):
        CraneControlParams(jnp.ones(K), jnp.ones(2), jnp.ones(K))
    with pytest.raises(ValueError, match="omega_n must be > 0"):
        default_crane_gains(MB, Q_START, omega_n=-1.0)
    with pytest.raises(ValueError, match="q_ref must have shape"):
        default_crane_gains(MB, jnp.zeros(2))


def test_default_gains_pole_placement(gains):
    b_jj = np.diag(np.asarray(crane_block(Q_START)))
    p = default_crane_gains(MB, Q_START, omega_n=2.0, zeta=0.7)
    np.testing.assert_allclose(p.kp, b_jj * 4.0, rtol=1e-14)
    np.testing.assert_allclose(p.kd, 2 * 0.7 * 2.0 * b_jj, rtol=1e-14)
    np.testing.assert_allclose(p.ki, b_jj * 4.0 * 2.0 / 10, rtol=1e-14)
    np.testing.assert_allclose(gains.kp, b_jj, rtol=1e-14)


# --- saturation and anti-windup --------------------------------------------------------------


@pytest.mark.parametrize("smooth", [False, True])
def test_saturation_and_anti_windup(gains, smooth):
    ref = ReferenceOutput(Q_START, jnp.zeros(K), jnp.zeros(K))
    q = Q_START + jnp.array([0.0, 0.001, 0.1])  # small luff error, jib error 0.1 rad
    _, _, g_c = dynamics(q, jnp.zeros(K))
    tau_max = jnp.abs(g_c) + jnp.array([1.0, 1e6, 10.0])  # slew, luff far inside; jib near
    params = CraneControlParams(
        gains.kp, gains.kd, gains.ki, tau_max=tau_max, smooth=smooth, sharpness=200.0
    )
    dyn = dynamics(q, jnp.zeros(K))
    tau, d_e_int = crane_control_torque(params, dyn, q, jnp.zeros(K), jnp.zeros(K), ref)
    e1 = q - ref.x
    unclipped, _ = crane_control_torque(gains, dyn, q, jnp.zeros(K), jnp.zeros(K), ref)
    assert abs(float(unclipped[2])) > float(tau_max[2])  # the jib command is past its limit
    np.testing.assert_allclose(tau[:2], unclipped[:2], rtol=1e-6)
    np.testing.assert_allclose(abs(float(tau[2])), float(tau_max[2]), rtol=1e-2)
    np.testing.assert_allclose(d_e_int[:2], e1[:2], rtol=1e-6, atol=1e-12)
    assert abs(float(d_e_int[2])) < 1e-6 * abs(float(e1[2]))  # integration stopped
    if not smooth:
        assert abs(float(tau[2])) == float(tau_max[2])
        assert float(d_e_int[2]) == 0.0


# --- (e) gradients of the tracking error w.r.t. the gains --------------------------------


def test_gradient_of_tracking_rms_matches_finite_differences():
    """jax.grad of the RMS tracking error w.r.t. K_p and K_I against central differences.

    On the luff + jib part of the reference crane (k = 2): reverse mode through the
    3-joint loop costs ~50 s of compilation on two CPU cores, this one a fraction.
    """
    _, boom, jib = reference_crane_links()
    boom = Link(
        "revolute",
        boom.axis,
        boom.offset + jnp.array(CRANE_BASE),
        boom.body.mass,
        boom.body.cg,
        boom.body.inertia,
    )
    mb = Multibody(reference_vessel(), (boom, jib))
    q_start, q_target = Q_START[1:], Q_TARGET[1:]
    gains = default_crane_gains(mb, q_start)
    e0 = E0[1:]
    zero = jnp.zeros(2)

    def rms(kp, ki):
        params = CraneControlParams(kp, gains.kd, ki)
        out = closed_loop(mb, q_start, q_target, params, q_start + e0, zero, zero, 0.01, False, 200)
        _, q, _, _, ref, _, _ = out
        return jnp.sqrt(jnp.mean((q - ref.x) ** 2))

    grad_kp, grad_ki = aot(jax.grad(rms, argnums=(0, 1)), gains.kp, gains.ki)(gains.kp, gains.ki)
    f = aot(rms, gains.kp, gains.ki)
    rel = 1e-4
    fd_kp = [
        (f(gains.kp * (1 + rel * e), gains.ki) - f(gains.kp * (1 - rel * e), gains.ki))
        / (2 * rel * gains.kp[j])
        for j, e in enumerate(jnp.eye(2))
    ]
    fd_ki = [
        (f(gains.kp, gains.ki * (1 + rel * e)) - f(gains.kp, gains.ki * (1 - rel * e)))
        / (2 * rel * gains.ki[j])
        for j, e in enumerate(jnp.eye(2))
    ]
    for grad, fd in ((grad_kp, np.array(fd_kp)), (grad_ki, np.array(fd_ki))):
        assert np.all(np.abs(np.asarray(grad)) > 0)
        np.testing.assert_allclose(grad, fd, rtol=1e-4)
