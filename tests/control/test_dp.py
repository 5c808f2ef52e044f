"""DP PID with anti-windup (MODEL.md §10, eq. 76–80)."""

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vesselsim.control.dp import DPParams, default_dp_gains, dp_derivative
from vesselsim.reference import reference_mass_damping3

# 3-DOF low-frequency vessel model of the tests (surge, sway, yaw), MODEL.md §12 numbers
# restated here: M = m(1 + 0.05, 1 + 0.2) and I_zz (1 + 0.2), I_zz = m (0.25 L)²; D = M/100 s.
_MASS = 12_350e3
_IZZ = _MASS * (0.25 * 107.0) ** 2
MASS3 = np.array([1.05 * _MASS, 1.2 * _MASS, 1.2 * _IZZ])
DAMP3 = MASS3 / 100.0
OMEGA_N = np.array([0.06, 0.06, 0.08])
ZETA = 0.9


def rot(psi):
    c, s = np.cos(psi), np.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def assert_same_roots(actual, expected, rtol):
    """Equal as multisets of complex numbers (repeated roots in any order)."""
    remaining = list(np.asarray(actual))
    assert len(remaining) == len(expected)
    for root in np.asarray(expected):
        i = int(np.argmin([abs(r - root) for r in remaining]))
        assert abs(remaining[i] - root) <= rtol * abs(root), (remaining[i], root)
        remaining.pop(i)


def closed_loop_field(params, eta_d, disturbance):
    """η̇ = Rz(ψ) ν, M ν̇ = −D ν + τ_c + Rz(ψ)ᵀ w (w a constant NED force); true state fed back."""
    mass, damp = jnp.asarray(MASS3), jnp.asarray(DAMP3)

    def field(t, state, args):
        eta, nu, e_int = state
        tau, d_e_int = dp_derivative(params, e_int, eta_d, jnp.zeros(3), eta, nu)
        c, s = jnp.cos(eta[2]), jnp.sin(eta[2])
        r = jnp.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        d_nu = (-damp * nu + tau + r.T @ disturbance) / mass
        return r @ nu, d_nu, d_e_int

    return field


@eqx.filter_jit
def simulate(params, eta0, eta_d, disturbance, ts):
    # The horizon is ts[-1], traced: a Python float would be static and recompile.
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(closed_loop_field(params, eta_d, disturbance)),
        diffrax.Tsit5(),
        0.0,
        ts[-1],
        1.0,
        (eta0, jnp.zeros(3), jnp.zeros(3)),
        saveat=diffrax.SaveAt(ts=ts),
        stepsize_controller=diffrax.PIDController(rtol=1e-9, atol=1e-9),
        max_steps=100_000,
    )
    return sol.ys


def test_reference_mass_damping_is_model_section_12():
    mass, damp = reference_mass_damping3()
    np.testing.assert_allclose(mass, MASS3, rtol=1e-12)
    np.testing.assert_allclose(damp, DAMP3, rtol=1e-12)


def test_default_gains_follow_pole_placement_recipe():
    g = default_dp_gains(MASS3, DAMP3)
    np.testing.assert_allclose(g.kp, MASS3 * OMEGA_N**2, rtol=1e-12)
    np.testing.assert_allclose(g.kd, 2 * ZETA * OMEGA_N * MASS3 - DAMP3, rtol=1e-12)
    np.testing.assert_allclose(g.ki, MASS3 * OMEGA_N**3 / 10, rtol=1e-12)
    # Natural damping above the design: K_D clips at 0, never negative.
    heavy = default_dp_gains(MASS3, 10 * 2 * ZETA * OMEGA_N * MASS3)
    np.testing.assert_array_equal(heavy.kd, 0.0)


def test_closed_loop_poles_match_design():
    g = default_dp_gains(MASS3, DAMP3)
    pd = DPParams(g.kp, g.kd, jnp.zeros(3))
    # State [x (3), ẋ (3)] at ψ = 0: M ẍ + D ẋ = −K_p x − K_D ẋ, assembled by hand.
    minv = np.diag(1.0 / MASS3)
    a = np.block(
        [
            [np.zeros((3, 3)), np.eye(3)],
            [-minv @ np.diag(g.kp), -minv @ np.diag(DAMP3 + np.asarray(g.kd))],
        ]
    )
    poles = np.linalg.eigvals(a)
    design = np.concatenate(
        [
            -ZETA * OMEGA_N + 1j * OMEGA_N * np.sqrt(1 - ZETA**2),
            -ZETA * OMEGA_N - 1j * OMEGA_N * np.sqrt(1 - ZETA**2),
        ]
    )
    assert_same_roots(poles, design, rtol=1e-10)
    # dp_derivative realises that matrix: the Jacobian of its closed loop at ψ = 0 is `a`.
    field = closed_loop_field(pd, jnp.zeros(3), jnp.zeros(3))

    def flat(x):
        d_eta, d_nu, _ = field(0.0, (x[:3], x[3:], jnp.zeros(3)), None)
        return jnp.concatenate([d_eta, d_nu])

    np.testing.assert_allclose(jax.jit(jax.jacfwd(flat))(jnp.zeros(6)), a, rtol=1e-12, atol=1e-15)


def test_closed_loop_poles_with_integral_action():
    # With K_I the characteristic polynomial per DOF is M s³ + (D + K_D) s² + K_p s + K_I.
    g = default_dp_gains(MASS3, DAMP3)
    field = closed_loop_field(g, jnp.zeros(3), jnp.zeros(3))

    def flat(x):
        out = field(0.0, (x[:3], x[3:6], x[6:]), None)
        return jnp.concatenate(out)

    poles = np.linalg.eigvals(np.asarray(jax.jit(jax.jacfwd(flat))(jnp.zeros(9))))
    expected = np.concatenate(
        [np.roots([MASS3[i], DAMP3[i] + g.kd[i], g.kp[i], g.ki[i]]) for i in range(3)]
    )
    assert_same_roots(poles, expected, rtol=1e-8)
    assert np.all(poles.real < 0)


def test_integral_action_rejects_constant_disturbance():
    g = default_dp_gains(MASS3, DAMP3)
    w = jnp.array([2e5, -1e5, 2e7])  # NED force [N, N, N·m]: current, wind, drift
    eta_d = jnp.array([10.0, -5.0, 0.3])
    ts = jnp.array([0.0, 4000.0])
    eta, nu, e_int = simulate(g, eta_d, eta_d, w, ts)
    # P-only offset would be w / K_p (several metres); the integral removes it.
    offset = np.abs(np.asarray(w) / np.asarray(g.kp))
    assert np.all(offset > [1.0, 1.0, 0.1])
    assert np.all(np.abs(np.asarray(eta[-1] - eta_d)) < 1e-4 * offset)
    np.testing.assert_allclose(nu[-1], 0.0, atol=1e-6)
    # At rest the integral force balances the disturbance, in NED axes.
    np.testing.assert_allclose(g.ki * e_int[-1], -w, rtol=1e-4)


def test_body_frame_rotation_signs():
    g = DPParams([1.0, 2.0, 3.0], [10.0, 20.0, 30.0], [0.0, 0.0, 0.0])
    zero = jnp.zeros(3)
    east = jnp.array([0.0, 0.0, np.pi / 2])
    # Heading east: a north error of 1 m pushes north, i.e. to port: body sway −K_p,N.
    tau, _ = dp_derivative(g, zero, jnp.array([1.0, 0.0, np.pi / 2]), zero, east, zero)
    np.testing.assert_allclose(tau, [0.0, -1.0, 0.0], atol=1e-15)
    # An east error pushes ahead: body surge +K_p,E.
    tau, _ = dp_derivative(g, zero, jnp.array([0.0, 1.0, np.pi / 2]), zero, east, zero)
    np.testing.assert_allclose(tau, [2.0, 0.0, 0.0], atol=1e-15)
    # Surging ahead at 1 m/s while heading east is an east velocity: e_D = −1 m/s east,
    # so the damping force −K_D,E points west = astern.
    tau, _ = dp_derivative(g, zero, east, zero, east, jnp.array([1.0, 0.0, 0.0]))
    np.testing.assert_allclose(tau, [-20.0, 0.0, 0.0], atol=1e-14)
    # General heading: τ_b = Rz(ψ)ᵀ τ_n with τ_n = K_p e, against numpy.
    psi = 0.7
    e = np.array([1.5, -2.0, 0.1])
    eta_hat = jnp.array([3.0, 4.0, psi])
    tau, d_e_int = dp_derivative(g, zero, eta_hat + e, zero, eta_hat, zero)
    np.testing.assert_allclose(tau, rot(psi).T @ (np.array([1.0, 2.0, 3.0]) * e), rtol=1e-12)
    np.testing.assert_allclose(d_e_int, e, rtol=1e-12)


def test_heading_error_is_wrapped():
    g = DPParams([0.0, 0.0, 1.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    zero = jnp.zeros(3)
    deg = np.pi / 180
    eta_d = jnp.array([0.0, 0.0, 179 * deg])
    eta_hat = jnp.array([0.0, 0.0, -179 * deg])
    tau, d_e_int = dp_derivative(g, zero, eta_d, zero, eta_hat, zero)
    np.testing.assert_allclose(tau[2], -2 * deg, rtol=1e-10)
    np.testing.assert_allclose(d_e_int[2], -2 * deg, rtol=1e-10)


def test_output_saturates_in_body_axes():
    limits = jnp.array([100.0, 50.0, 1e3])
    g = DPParams([1e3, 1e3, 1e5], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], tau_max=limits)
    zero = jnp.zeros(3)
    tau, _ = dp_derivative(g, zero, jnp.array([1.0, -2.0, 0.5]), zero, zero, zero)
    np.testing.assert_allclose(tau, [100.0, -50.0, 1e3])
    smooth = DPParams(g.kp, g.kd, g.ki, tau_max=limits, smooth=True)
    tau_s, _ = dp_derivative(smooth, zero, jnp.array([1.0, -2.0, 0.5]), zero, zero, zero)
    assert np.all(np.abs(np.asarray(tau_s)) <= np.asarray(limits))
    np.testing.assert_allclose(tau_s, tau, rtol=1e-3)


def test_anti_windup_reduces_overshoot():
    # A 40 m step with the command limited to 200 kN: the approach takes minutes at the
    # limit, during which a plain integrator winds up.
    ts = jnp.linspace(0.0, 2000.0, 2001)
    eta_d = jnp.array([40.0, 0.0, 0.0])
    limits = (2e5, 2e5, 2e7)
    overshoot = {}
    for aw in (True, False):
        g = default_dp_gains(MASS3, DAMP3, tau_max=limits, anti_windup=aw)
        eta, _, _ = simulate(g, jnp.zeros(3), eta_d, jnp.zeros(3), ts)
        overshoot[aw] = float(jnp.max(eta[:, 0]) - 40.0)
        np.testing.assert_allclose(eta[-1, 0], 40.0, atol=0.5)
    assert overshoot[False] > 5.0
    assert overshoot[True] < 0.2 * overshoot[False]
    # Without saturation the back-calculation never acts: identical responses.
    free = [
        simulate(
            default_dp_gains(MASS3, DAMP3, anti_windup=aw),
            jnp.zeros(3),
            eta_d,
            jnp.zeros(3),
            ts,
        )[0]
        for aw in (True, False)
    ]
    np.testing.assert_allclose(free[0], free[1], rtol=1e-12, atol=1e-12)


def rms_error(params):
    """RMS pose error of a saturated step manoeuvre (fixed steps: a smooth map of the gains)."""
    eta_d = jnp.array([20.0, -10.0, 0.4])
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(closed_loop_field(params, eta_d, jnp.array([1e4, 2e4, 0.0]))),
        diffrax.Tsit5(),
        0.0,
        600.0,
        2.0,
        (jnp.array([0.0, 0.0, 0.2]), jnp.zeros(3), jnp.zeros(3)),
        saveat=diffrax.SaveAt(ts=jnp.linspace(0.0, 600.0, 301)),
        stepsize_controller=diffrax.ConstantStepSize(),
        max_steps=300,
        # One checkpoint per step: no recursive scheme, half the compile time.
        adjoint=diffrax.RecursiveCheckpointAdjoint(checkpoints=300),
    )
    e = sol.ys[0] - eta_d[None, :]
    return jnp.sqrt(jnp.mean(e[:, 0] ** 2 + e[:, 1] ** 2 + (50.0 * e[:, 2]) ** 2))


def bumped(params, name, i, h):
    """`params` with entry i of the gain vector `name` moved by h."""
    value = getattr(params, name)
    return eqx.tree_at(lambda p: getattr(p, name), params, value.at[i].add(h))


def test_gradient_matches_finite_differences():
    g = default_dp_gains(MASS3, DAMP3, tau_max=(2e5, 2e5, 5e6), smooth=True)
    # One compiled function serves the gradient and the finite differences.
    value_and_grad = eqx.filter_jit(jax.value_and_grad(rms_error))
    grads = value_and_grad(g)[1]
    for name in ("kp", "kd", "ki"):
        value = np.asarray(getattr(g, name))
        analytic = np.asarray(getattr(grads, name))
        for i in range(3):
            h = 1e-4 * value[i]
            plus = bumped(g, name, i, h)
            minus = bumped(g, name, i, -h)
            fd = (value_and_grad(plus)[0] - value_and_grad(minus)[0]) / (2 * h)
            # Compare in the scale of the gain (the sensitivity per relative change).
            np.testing.assert_allclose(analytic[i] * value[i], fd * value[i], rtol=1e-4, atol=1e-9)
    assert np.all(np.abs(np.asarray(grads.kp) * np.asarray(g.kp)) > 1e-6)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(kp=[-1.0, 1.0, 1.0], kd=[1.0] * 3, ki=[0.0] * 3), "kp"),
        (dict(kp=[1.0] * 3, kd=[1.0, -1.0, 1.0], ki=[0.0] * 3), "kd"),
        (dict(kp=[1.0] * 3, kd=[1.0] * 3, ki=[0.0, 0.0, -1e-3]), "ki"),
        (dict(kp=[1.0] * 2, kd=[1.0] * 3, ki=[0.0] * 3), "kp"),
        (dict(kp=[1.0] * 3, kd=[1.0] * 3, ki=[0.0] * 3, tau_max=[1.0, 0.0, 1.0]), "tau_max"),
        (dict(kp=[1.0] * 3, kd=[1.0] * 3, ki=[0.0] * 3, k_aw=[1.0, 1.0, 0.0]), "k_aw"),
        (dict(kp=[1.0] * 3, kd=[1.0] * 3, ki=[0.0] * 3, sharpness=-1.0), "sharpness"),
    ],
)
def test_bad_params(kwargs, match):
    with pytest.raises(ValueError, match=match):
        DPParams(**kwargs)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(mass3=[1.0, -1.0, 1.0], damping3=[0.0] * 3), "mass3"),
        (dict(mass3=[1.0] * 3, damping3=[0.0, -1.0, 0.0]), "damping3"),
        (dict(mass3=[1.0] * 3, damping3=[0.0] * 3, omega_n=0.0), "omega_n"),
        (dict(mass3=[1.0] * 3, damping3=[0.0] * 3, zeta=-0.5), "zeta"),
        (dict(mass3=[1.0] * 3, damping3=[0.0] * 3, integral_ratio=-0.1), "integral_ratio"),
        (dict(mass3=[1.0] * 4, damping3=[0.0] * 3), "mass3"),
    ],
)
def test_bad_gain_design(kwargs, match):
    with pytest.raises(ValueError, match=match):
        default_dp_gains(**kwargs)
