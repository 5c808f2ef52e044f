"""Local thrust control (MODEL.md §10, eq. 82–85) closed around the thruster model (§9)."""

import diffrax as dfx
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vesselsim.control.saturation import saturate_rational as saturate
from vesselsim.control.thrust_control import (
    ThrustControlGains,
    default_thrust_gains,
    thrust_controller_derivative,
    torque_limit,
)
from vesselsim.reference import reference_thrusters
from vesselsim.thrusters import thruster_forces, thruster_state_derivative

from ..test_thrusters import independent_bollard, one

RHO = 1025.0
T_END, T_STEP = 60.0, 30.0
TS = np.linspace(0.0, T_END, 601)


def cmd(values):
    """A (3,) float64 command (strongly typed, so every call shares one trace)."""
    return jnp.asarray(np.broadcast_to(np.asarray(values, dtype=float), (3,)))


def _vector_field(t, y, args):
    thrusters, gains, tc_before, tc_after, t_step, smooth = args
    omega, u_a, z = y
    thrust, _ = thruster_forces(thrusters, omega, u_a, RHO)
    t_c = jnp.where(t < t_step, tc_before, tc_after)
    q_m, dz = thrust_controller_derivative(
        gains, z, t_c, thrust, omega, thrusters.p_max, smooth=smooth
    )
    u_t = jnp.zeros_like(omega)  # bollard: the vessel is held still
    d_omega, d_u = thruster_state_derivative(thrusters, omega, u_a, q_m, u_t, RHO)
    return d_omega, d_u, dz


@eqx.filter_jit
@eqx.debug.assert_max_traces(max_traces=1)
def closed_loop(thrusters, gains, tc_before, tc_after, t_step):
    """Adaptive solve from rest; thrust command steps at t_step. Returns states, T, Q_m."""
    y0 = (jnp.zeros_like(tc_before),) * 3
    sol = dfx.diffeqsolve(
        dfx.ODETerm(_vector_field),
        dfx.Tsit5(),
        0.0,
        T_END,
        0.01,
        y0,
        args=(thrusters, gains, tc_before, tc_after, t_step, False),
        saveat=dfx.SaveAt(ts=jnp.asarray(TS)),
        stepsize_controller=dfx.PIDController(rtol=1e-9, atol=1e-7),
        max_steps=20_000,
    )
    omega, u_a, z = sol.ys
    thrust = jax.vmap(lambda w, u: thruster_forces(thrusters, w, u, RHO)[0])(omega, u_a)
    t_c = jnp.where(jnp.asarray(TS)[:, None] < t_step, tc_before[None], tc_after[None])
    q_m = jax.vmap(
        lambda z_, tc, T, w: thrust_controller_derivative(gains, z_, tc, T, w, thrusters.p_max)[0]
    )(z, t_c, thrust, omega)
    return omega, u_a, z, thrust, q_m


@pytest.fixture(scope="module")
def ref():
    return reference_thrusters()


@pytest.fixture(scope="module")
def gains(ref):
    return default_thrust_gains(ref, RHO)


@pytest.fixture(scope="module")
def bollard(ref, gains):
    """All three reference thrusters, a thrust command far above capacity, 60 s from rest."""
    big = cmd(1e6)
    return closed_loop(ref, gains, big, big, jnp.asarray(T_STEP))


def _expected(ref, i):
    return independent_bollard(
        *(float(getattr(ref, f)[i]) for f in ("radius", "pitch", "lift_coefficient")),
        float(ref.drag_coefficient[i]),
        float(ref.shaft_friction[i]),
        float(ref.p_max[i]),
    )


def test_bollard_settles_at_rated_power(ref, bollard):
    omega, u_a, _, thrust, q_m = (np.asarray(x) for x in bollard)
    power = q_m * omega
    assert np.all(np.abs(thrust[-1] - thrust[-101]) <= 1e-6 * thrust[-1])  # settled (50 → 60 s)
    assert np.all(np.abs(omega[-1] - omega[-101]) <= 1e-6 * omega[-1])
    np.testing.assert_allclose(power[-1], ref.p_max, rtol=1e-6)
    assert np.all(np.abs(power) <= ref.p_max[None] * (1 + 1e-9))  # never above the limit
    assert np.all((thrust[-1, 0:2] >= 350e3) & (thrust[-1, 0:2] <= 450e3))  # MODEL.md §12
    for i in range(3):
        w, u, T = _expected(ref, i)
        np.testing.assert_allclose([omega[-1, i], u_a[-1, i], thrust[-1, i]], [w, u, T], rtol=1e-6)
        np.testing.assert_allclose(q_m[-1, i], ref.p_max[i] / w, rtol=1e-6)


def test_reverse_bollard_is_symmetric(ref, gains, bollard):
    big = cmd(-1e6)
    omega, _, _, thrust, _ = closed_loop(ref, gains, big, big, jnp.asarray(T_STEP))
    assert np.all(np.asarray(thrust[-1]) < 0)
    np.testing.assert_allclose(thrust[-1], -bollard[3][-1], rtol=1e-6)
    np.testing.assert_allclose(omega[-1], -bollard[0][-1], rtol=1e-6)


def test_thrust_tracks_a_feasible_command(ref, gains):
    tc = cmd([2e5, -1.5e5, 1e5])
    *_, thrust, _ = closed_loop(ref, gains, tc, 0.5 * tc, jnp.asarray(T_STEP))
    np.testing.assert_allclose(thrust[290], tc, rtol=1e-6)  # t = 29 s
    np.testing.assert_allclose(thrust[-1], 0.5 * tc, rtol=1e-6)


def test_anti_windup_bounds_integrator_and_overshoot(ref, gains):
    before, after = cmd(1e6), cmd(2e5)
    no_aw = eqx.tree_at(lambda g: g.k_aw, gains, jnp.zeros(3))
    runs = {
        name: closed_loop(ref, g, before, after, jnp.asarray(T_STEP))
        for name, g in (("aw", gains), ("plain", no_aw))
    }
    k_i, q_max = np.asarray(gains.k_i), np.asarray(gains.q_max)
    z_aw, z_plain = np.asarray(runs["aw"][2]), np.asarray(runs["plain"][2])
    # Saturated, back-calculation holds K_i z at the saturated torque, below Q_max.
    assert np.all(k_i * z_aw <= q_max * (1 + 1e-6))
    assert np.all(k_i * z_plain[300] > 10 * q_max)  # the plain PI winds up
    after_step = TS >= T_STEP
    dt = TS[1] - TS[0]
    excess = {
        k: np.sum(np.maximum(np.asarray(r[3])[after_step] - 2e5, 0.0), axis=0) * dt
        for k, r in runs.items()
    }
    assert np.all(excess["aw"] < 0.1 * excess["plain"])
    i5 = np.searchsorted(TS, T_STEP + 5.0)
    np.testing.assert_allclose(runs["aw"][3][i5], after, rtol=1e-3)
    assert np.all(np.asarray(runs["plain"][3][i5]) > 1.5 * after)  # still unwinding


# --- The controller as a function -----------------------------------------------------


def test_power_limit_and_finite_torque_at_rest(gains, ref):
    p_max, q_max = ref.p_max, gains.q_max
    for smooth in (False, True):
        np.testing.assert_allclose(
            torque_limit(jnp.zeros(3), p_max, q_max, smooth=smooth), q_max, rtol=1e-14
        )
    rng = np.random.default_rng(0)
    omega = jnp.asarray(np.concatenate([[0.0, 1e-9, -1e-9], rng.uniform(-60, 60, 297)]))
    omega = omega.reshape(100, 3)
    q_d = jnp.asarray(rng.choice([-1.0, 1.0], (100, 3)) * 10 ** rng.uniform(3, 8, (100, 3)))
    for smooth in (False, True):
        q_lim = jax.vmap(lambda w, s=smooth: torque_limit(w, p_max, q_max, smooth=s))(omega)
        q_m = jax.vmap(lambda q, lim, s=smooth: saturate(q, lim, smooth=s))(q_d, q_lim)
        assert np.all(np.abs(np.asarray(q_m * omega)) <= np.asarray(p_max)[None] * (1 + 1e-12))
        assert np.all(np.abs(np.asarray(q_m)) <= np.asarray(q_max)[None] * (1 + 1e-12))
    # Exact: above ω_min = P/Q_max a saturated command delivers exactly P_max.
    omega_min = p_max / q_max
    w = 3.0 * omega_min
    q_m = saturate(jnp.full(3, 1e9), torque_limit(w, p_max, q_max))
    np.testing.assert_allclose(q_m * w, p_max, rtol=1e-14)
    # Smooth: within 0.1 % of the exact limit for |ω| > 2 ω_min and of the clip for |x| < lim/2.
    for factor in (2.0, 3.0, 10.0):
        exact = torque_limit(factor * omega_min, p_max, q_max)
        smooth = torque_limit(factor * omega_min, p_max, q_max, smooth=True)
        assert np.all(np.abs(np.asarray(smooth / exact) - 1) < 1e-3)
    x = jnp.linspace(-0.5, 0.5, 11)
    assert np.all(np.abs(np.asarray(saturate(x, jnp.ones(11), smooth=True) - x)) < 1e-3 * 0.5)


def test_pi_law_and_back_calculation(gains, ref):
    z = jnp.array([1e3, -2e3, 5e2])
    t_c, t_m, w = jnp.array([1e5, 0.0, 5e4]), jnp.array([9.9e4, 1e3, 5.01e4]), jnp.full(3, 10.0)
    q_m, dz = thrust_controller_derivative(gains, z, t_c, t_m, w, ref.p_max)
    q_d = gains.k_p * (t_c - t_m) + gains.k_i * z
    np.testing.assert_allclose(q_m, q_d, rtol=1e-14)  # inside the limits: plain PI
    np.testing.assert_allclose(dz, t_c - t_m, rtol=1e-14)
    t_c = jnp.full(3, 1e7)  # saturated: back-calculation term
    q_m, dz = thrust_controller_derivative(gains, z, t_c, t_m, w, ref.p_max)
    q_d = gains.k_p * (t_c - t_m) + gains.k_i * z
    np.testing.assert_allclose(q_m, np.minimum(ref.p_max / 10.0, gains.q_max), rtol=1e-14)
    np.testing.assert_allclose(dz, t_c - t_m + gains.k_aw * (q_m - q_d), rtol=1e-12)


def test_default_gains_recipe(ref, gains):
    for i in range(3):
        w, _, T = _expected(ref, i)
        q_r = float(ref.p_max[i]) / w
        np.testing.assert_allclose(gains.k_p[i], 0.5 * q_r / T, rtol=1e-9)
        np.testing.assert_allclose(gains.k_i[i], gains.k_p[i] / 0.25, rtol=1e-12)
        np.testing.assert_allclose(gains.k_aw[i] * gains.k_p[i], 1.0, rtol=1e-12)
        np.testing.assert_allclose(gains.q_max[i], 2.0 * q_r, rtol=1e-9)


# --- Gradients through a short simulation (smooth variant) ---------------------------


def test_gradient_through_simulation_matches_finite_differences(ref):
    main = one(ref, 0)
    base = default_thrust_gains(main, RHO)
    ts = jnp.linspace(0.0, 3.0, 31)

    @eqx.filter_jit
    def loss(k_p, c_l):
        gains = eqx.tree_at(lambda g: g.k_p, base, k_p)
        th = eqx.tree_at(lambda t: t.lift_coefficient, main, c_l)
        tc = jnp.array([3.8e5])  # near capacity: the smooth limits are active
        sol = dfx.diffeqsolve(
            dfx.ODETerm(_vector_field),
            dfx.Tsit5(),
            0.0,
            3.0,
            0.01,
            (jnp.zeros(1),) * 3,
            args=(th, gains, tc, tc, jnp.asarray(10.0), True),
            saveat=dfx.SaveAt(ts=ts),
            stepsize_controller=dfx.ConstantStepSize(),
            max_steps=400,
        )
        thrust = jax.vmap(lambda w, u: thruster_forces(th, w, u, RHO)[0])(sol.ys[0], sol.ys[1])
        return jnp.mean(thrust) / 1e5

    k0, c0 = base.k_p, main.lift_coefficient
    grads = eqx.filter_jit(jax.grad(loss, argnums=(0, 1)))(k0, c0)
    for arg, g in ((0, grads[0]), (1, grads[1])):
        x0 = (k0, c0)[arg]
        h = 1e-4 * x0
        up = [k0, c0]
        dn = [k0, c0]
        up[arg], dn[arg] = x0 + h, x0 - h
        fd = (loss(*up) - loss(*dn)) / (2 * h)
        assert abs(float(fd[0])) > 1e-3 * abs(float(loss(k0, c0))) / float(x0[0])  # not flat
        np.testing.assert_allclose(g, fd, rtol=1e-5)


# --- Bad input -----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"k_p": -1.0}, r"k_p must be >= 0, got \[-1.0\]"),
        ({"k_i": -0.1}, r"k_i must be >= 0"),
        ({"k_aw": -2.0}, r"k_aw must be >= 0"),
        ({"q_max": 0.0}, r"q_max must be > 0"),
        ({"k_i": [1.0, 2.0]}, r"k_i must have shape \(1,\), got \(2,\)"),
    ],
)
def test_bad_gains_raise(kwargs, message):
    args = dict(k_p=1.0, k_i=1.0, k_aw=1.0, q_max=1e5) | kwargs
    with pytest.raises(ValueError, match=message):
        ThrustControlGains(**args)


def test_bad_power_raises():
    g = ThrustControlGains(1.0, 1.0, 1.0, 1e5)
    one_ = jnp.ones(1)
    with pytest.raises(ValueError, match=r"p_max must be > 0, got \[0.0\]"):
        thrust_controller_derivative(g, one_, one_, one_, one_, jnp.zeros(1))
    with pytest.raises(ValueError, match=r"p_max must be > 0"):
        thrust_controller_derivative(g, one_, one_, one_, one_, -1e6)
