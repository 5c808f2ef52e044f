"""Nonlinear passive observer with wave filter and bias (MODEL.md §10, eq. 86–87)."""

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.flatten_util import ravel_pytree

from vesselsim.control.observer import (
    ObserverParams,
    ObserverState,
    default_observer_gains,
    measurement_noise,
    observer_derivative,
    observer_initial_state,
)

# The reference vessel's 3-DOF model (MODEL.md §12), restated: M = rigid + added, D = M/100 s.
_MASS = 12_350e3
_IZZ = _MASS * (0.25 * 107.0) ** 2
MASS3 = np.array([1.05 * _MASS, 1.2 * _MASS, 1.2 * _IZZ])
DAMP3 = MASS3 / 100.0
TP = 8.0
OMEGA0 = 2 * np.pi / TP  # 0.785 rad/s, f = 0.125 Hz
F_LF = 0.005  # Hz
DT_SAVE = 0.5
T_END, T_SKIP = 1200.0, 200.0  # analyse 1000 s: 5 LF periods and 125 wave periods


def params(**kw):
    kw.setdefault("tp", TP)
    return default_observer_gains(MASS3, DAMP3, **kw)


def rot(psi):
    c, s = np.cos(psi), np.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rot_jnp(psi):
    c, s = jnp.cos(psi), jnp.sin(psi)
    return jnp.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def linear_observer(p, psi):
    """The observer of MODEL.md §10 at a fixed heading ψ, assembled by hand in numpy.

    State [ξ₁, ξ₂, η, b, ν] (15,); ẋ = A x + B_y y + B_τ τ.
    """
    o = np.asarray
    om, lam = o(p.omega0), o(p.lam)
    k11, k12 = np.diag(o(p.k1)[:3]), np.diag(o(p.k1)[3:])
    k2, k3, k4 = np.diag(o(p.k2)), np.diag(o(p.k3)), np.diag(o(p.k4))
    minv, d = np.diag(1.0 / o(p.mass)), np.diag(o(p.damping))
    r, z, i = rot(psi), np.zeros((3, 3)), np.eye(3)
    tb = np.diag(1.0 / o(p.t_b))
    # ỹ = y − η − ξ₂: the innovation's matrix on the state and on y.
    c_tilde = np.hstack([z, -i, -i, z, z])
    gains = np.vstack([k11, k12, k2, k3, minv @ k4 @ r.T])
    a = (
        np.block(
            [
                [z, i, z, z, z],
                [-np.diag(om**2), -np.diag(2 * lam * om), z, z, z],
                [z, z, z, z, r],
                [z, z, z, -tb, z],
                [z, z, z, minv @ r.T, -minv @ d],
            ]
        )
        + gains @ c_tilde
    )
    b_y = gains
    b_tau = np.vstack([z, z, z, z, minv])
    return a, b_y, b_tau


def lf_motion(t, lf_amp, psi0):
    """Slow sinusoid at 0.005 Hz: η_LF = (a_N sin Ωt, a_E sin(Ωt + 0.5), ψ₀ + a_ψ sin Ωt)."""
    w = 2 * jnp.pi * F_LF
    return jnp.array(
        [
            lf_amp[0] * jnp.sin(w * t),
            lf_amp[1] * jnp.sin(w * t + 0.5),
            psi0 + lf_amp[2] * jnp.sin(w * t),
        ]
    )


def true_velocity_and_control(t, lf_amp, psi0):
    """ν = Rz(ψ)ᵀ η̇ and the control that makes η_LF a solution of M ν̇ + D ν = τ."""

    def nu(t):
        eta, eta_dot = jax.jvp(lambda s: lf_motion(s, lf_amp, psi0), (t,), (1.0,))
        c, s = jnp.cos(eta[2]), jnp.sin(eta[2])
        return jnp.array(
            [c * eta_dot[0] + s * eta_dot[1], -s * eta_dot[0] + c * eta_dot[1], eta_dot[2]]
        )

    v, v_dot = jax.jvp(nu, (t,), (1.0,))
    return v, jnp.asarray(MASS3) * v_dot + jnp.asarray(DAMP3) * v


@eqx.filter_jit
def simulate(p, lf_amp, wave_amp, psi0, t_end=T_END, dt=0.25):
    """Observer fed y = η_LF + wave sinusoid at ω₀ and the true control; fixed steps."""

    def measurement(t):
        return lf_motion(t, lf_amp, psi0) + wave_amp * jnp.sin(OMEGA0 * t)

    def field(t, state, args):
        _, tau = true_velocity_and_control(t, lf_amp, psi0)
        return observer_derivative(p, state, measurement(t), tau)[1]

    nu0, _ = true_velocity_and_control(0.0, lf_amp, psi0)
    n = int(round(t_end / dt))
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(field),
        diffrax.Tsit5(),
        0.0,
        t_end,
        dt,
        observer_initial_state(lf_motion(0.0, lf_amp, psi0), nu0),
        saveat=diffrax.SaveAt(ts=jnp.arange(0.0, t_end + 1e-9, DT_SAVE)),
        stepsize_controller=diffrax.ConstantStepSize(),
        max_steps=n,
        adjoint=diffrax.RecursiveCheckpointAdjoint(checkpoints=n),
    )
    ts = sol.ts
    y = jax.vmap(measurement)(ts)
    eta_lf = jax.vmap(lambda t: lf_motion(t, lf_amp, psi0))(ts)
    return ts, y, eta_lf, sol.ys


def band_power(x, lo, hi):
    """Power of the columns of x (n, 3), sampled at DT_SAVE, between lo and hi Hz."""
    spec = np.fft.rfft(x - x.mean(axis=0), axis=0)
    f = np.fft.rfftfreq(x.shape[0], DT_SAVE)
    band = (f >= lo) & (f <= hi)
    return (np.abs(spec[band]) ** 2).sum(axis=0), spec, f


def frequency_response(p, psi, omega):
    """η̂ / y at frequency ω from the hand-assembled linear observer: (3, 3) complex."""
    a, b_y, _ = linear_observer(p, psi)
    h = np.linalg.solve(1j * omega * np.eye(15) - a, b_y)
    return h[6:9]


@pytest.fixture(scope="module")
def surge_sway_run():
    # N/E: LF sinusoids of 5 m and 3 m plus a 1 m wave at ω₀; constant heading 0.3 rad,
    # so the observer is exactly linear and time-invariant.
    return simulate(params(), jnp.array([5.0, 3.0, 0.0]), jnp.array([1.0, 1.0, 0.0]), 0.3)


@pytest.fixture(scope="module")
def yaw_run():
    # Yaw: 0.1 rad LF sinusoid plus a 0.02 rad wave at ω₀; ν̂ surge/sway stay ≈ 0, so the
    # heading-dependent Rz(y_ψ) does not couple into N/E and yaw stays linear.
    return simulate(params(), jnp.array([0.0, 0.0, 0.1]), jnp.array([0.0, 0.0, 0.02]), 0.3)


def _window(run):
    ts, y, eta_lf, ys = run
    keep = np.asarray(ts) >= T_SKIP - 1e-9
    keep[-1] = False  # 2000 samples = exactly 1000 s: integer periods, no leakage
    return np.asarray(y)[keep], np.asarray(eta_lf)[keep], np.asarray(ys.eta)[keep]


@pytest.mark.parametrize(
    "run_name, dofs, wave_amp",
    [("surge_sway_run", [0, 1], [1.0, 1.0, 0.0]), ("yaw_run", [2], [0.0, 0.0, 0.02])],
)
def test_wave_filtering(request, run_name, dofs, wave_amp):
    y, eta_lf, eta_hat = _window(request.getfixturevalue(run_name))
    p_meas, spec_y, f = band_power(y, 0.1, 0.15)
    p_est, spec_e, _ = band_power(eta_hat, 0.1, 0.15)
    ratio = p_est[dofs] / p_meas[dofs]
    print(f"wave-band power ratio (estimate / measurement), DOFs {dofs}: {ratio}")
    assert np.all(ratio < 0.1)
    # The residual agrees with linear theory: |η̂/y| at ω₀ of the hand-built observer.
    k = int(np.argmin(np.abs(f - OMEGA0 / (2 * np.pi))))
    gain = np.abs(spec_e[k, dofs] / spec_y[k, dofs])
    h = frequency_response(params(), 0.3, OMEGA0)
    # Only one input is active per DOF pair; the complex transfer sums the N/E inputs.
    theory = np.abs((h @ np.asarray(spec_y[k]))[dofs] / spec_y[k, dofs])
    np.testing.assert_allclose(gain, theory, rtol=1e-3)
    # The low-frequency motion passes: the LF error is a small part of the LF amplitude.
    amp = np.abs(eta_lf - eta_lf.mean(axis=0)).max(axis=0)
    rms = np.sqrt(np.mean((eta_hat - eta_lf) ** 2, axis=0))
    # Nearly all of the error is the wave residual, RMS |H(jω₀) a_w| / √2: the LF part of
    # the motion itself is tracked (the observer has the true control and model).
    residual = np.abs(h @ np.asarray(wave_amp)) / np.sqrt(2)
    assert np.all(rms[dofs] < 0.05 * amp[dofs])
    assert np.all(rms[dofs] < 1.01 * residual[dofs])


def plant_rate(p, x, psi, tau):
    """The plant the observer assumes (eq. 86–87 without injection), at the true heading ψ."""
    r = rot_jnp(psi)
    d_xi = jnp.concatenate(
        [x.xi[3:6], -(p.omega0**2) * x.xi[:3] - 2 * p.lam * p.omega0 * x.xi[3:6]]
    )
    d_nu = (-p.damping * x.nu + r.T @ x.bias + tau) / p.mass
    return ObserverState(d_xi, r @ x.nu, -x.bias / p.t_b, d_nu)


def error_rate(p, psi, err_flat):
    """d(x − x̂)/dt for the true state x below and the estimate x̂ = x − err."""
    truth = ObserverState(
        # No wave yaw: the observer rotates by the measured heading, which must then be
        # the true low-frequency heading for zero error to be an equilibrium.
        jnp.array([3.0, -1.0, 0.1, 0.5, -0.2, 0.0]),
        jnp.array([10.0, -4.0, psi]),
        jnp.array([1e5, -2e5, 1e6]),
        jnp.array([0.3, -0.1, 0.002]),
    )
    y = truth.eta + truth.xi[3:6]
    tau = jnp.array([1e5, 0.0, -1e7])
    flat_truth, unravel = ravel_pytree(truth)
    estimate = unravel(flat_truth - err_flat)
    d_true = ravel_pytree(plant_rate(p, truth, psi, tau))[0]
    d_obs = ravel_pytree(observer_derivative(p, estimate, y, tau)[1])[0]
    return d_true - d_obs


def test_error_dynamics_stable_and_match_model():
    p = params()
    rate = jax.jit(error_rate)
    jacobian = jax.jit(jax.jacfwd(error_rate, argnums=2))
    for psi in (0.0, 0.7, 2.5, -1.9):
        np.testing.assert_allclose(rate(p, psi, jnp.zeros(15)), 0.0, atol=1e-12)
        jac = np.asarray(jacobian(p, psi, jnp.zeros(15)))
        eig = np.linalg.eigvals(jac)
        assert np.all(eig.real < 0), (psi, eig.real.max())
        # The error matrix is the hand-assembled observer matrix (same state order
        # [ξ₁, ξ₂, η, b, ν] as the ravelled ObserverState).
        a, _, _ = linear_observer(p, psi)
        np.testing.assert_allclose(jac, a, rtol=1e-10, atol=1e-14)
    print(f"slowest error eigenvalue real part: {eig.real.max():.4f} 1/s")


def test_bias_converges_to_constant_disturbance():
    p = params()
    psi = 0.4
    b_true = jnp.array([2e5, -1e5, 5e6])  # NED [N, N, N·m]
    eta0 = jnp.array([1.0, 2.0, psi])
    tau = jnp.asarray(-rot(psi).T @ np.asarray(b_true))  # holds the true vessel at rest

    def field(t, state, args):
        return observer_derivative(p, state, eta0, tau)[1]

    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(field),
        diffrax.Tsit5(),
        0.0,
        1500.0,
        1.0,
        observer_initial_state(eta0),
        saveat=diffrax.SaveAt(ts=jnp.array([300.0, 1500.0])),
        stepsize_controller=diffrax.PIDController(rtol=1e-9, atol=1e-9),
    )
    # Steady state of the hand-built linear observer: 0 = A x + B_y y + B_τ τ.
    a, b_y, b_tau = linear_observer(p, psi)
    steady = -np.linalg.solve(a, b_y @ np.asarray(eta0) + b_tau @ np.asarray(tau))
    np.testing.assert_allclose(sol.ys.bias[-1], steady[9:12], rtol=1e-6)
    np.testing.assert_allclose(sol.ys.eta[-1], steady[6:9], rtol=1e-6, atol=1e-9)
    # With T_b = 1000 s the leak costs ≈ 1 %: b̂ = b / (1 + (D K₂ + K₄)/(T_b K₃)) at ψ = 0.
    np.testing.assert_allclose(sol.ys.bias[-1], b_true, rtol=0.02)
    # A random-walk bias (T_b = ∞) converges to the disturbance exactly.
    p_rw = params(t_b=np.inf)

    def field_rw(t, state, args):
        return observer_derivative(p_rw, state, eta0, tau)[1]

    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(field_rw),
        diffrax.Tsit5(),
        0.0,
        1500.0,
        1.0,
        observer_initial_state(eta0),
        saveat=diffrax.SaveAt(ts=jnp.array([1500.0])),
        stepsize_controller=diffrax.PIDController(rtol=1e-9, atol=1e-9),
    )
    np.testing.assert_allclose(sol.ys.bias[-1], b_true, rtol=1e-6)
    np.testing.assert_allclose(sol.ys.eta[-1], eta0, atol=1e-8)


def test_default_gains_are_the_recipe():
    p = params()
    w0 = 2 * np.pi / TP
    wc = 1.2 * w0
    np.testing.assert_allclose(p.omega0, [w0] * 3)
    np.testing.assert_allclose(p.lam, [0.1] * 3)
    np.testing.assert_allclose(p.k1, [-2 * 0.9 * wc / w0] * 3 + [2 * w0 * 0.9] * 3)
    np.testing.assert_allclose(p.k2, [wc] * 3)
    np.testing.assert_allclose(p.k4, 0.1 * MASS3)
    np.testing.assert_allclose(p.k3, 0.01 * MASS3)
    np.testing.assert_allclose(p.t_b, [1000.0] * 3)
    # With K₃ = K₄ = 0 the wave filter is Fossen's notch:
    # η̂/y = ω_c (s² + 2λω₀s + ω₀²) / ((s + ω_c)(s² + 2ζω₀s + ω₀²)).
    bare = ObserverParams(
        p.omega0, p.lam, p.k1, p.k2, jnp.zeros(3), jnp.zeros(3), p.t_b, p.mass, p.damping
    )
    for w in (0.05, w0, 2.0):
        s = 1j * w
        notch = wc * (s**2 + 0.2 * w0 * s + w0**2) / ((s + wc) * (s**2 + 2 * w0 * s + w0**2))
        h = frequency_response(bare, 0.0, w)
        np.testing.assert_allclose(np.diag(h), [notch] * 3, rtol=1e-10)


def test_measurement_noise_reproducible():
    ts = jnp.linspace(0.0, 1000.0, 10001)
    sigma = jnp.array([0.5, 0.2, 0.01])
    a = measurement_noise(jax.random.key(1), ts, sigma)
    b = measurement_noise(jax.random.key(1), ts, sigma)
    c = measurement_noise(jax.random.key(2), ts, sigma)
    t = jnp.array([3.3, 512.05, 999.0])
    va = jax.vmap(a.evaluate)(t)
    np.testing.assert_array_equal(va, jax.vmap(b.evaluate)(t))
    assert np.all(np.abs(np.asarray(va - jax.vmap(c.evaluate)(t))) > 0)
    # The grid samples have the requested spread (10 001 samples: ±2 % at 1.4 σ).
    np.testing.assert_allclose(np.std(np.asarray(a.ys), axis=0), sigma, rtol=0.03)
    np.testing.assert_allclose(np.mean(np.asarray(a.ys), axis=0), 0.0, atol=0.03 * float(sigma[0]))
    # Between grid points the noise is the linear interpolation of the samples.
    np.testing.assert_allclose(a.evaluate(0.05), 0.5 * (a.ys[0] + a.ys[1]), rtol=1e-12)
    np.testing.assert_allclose(a.evaluate(0.1), a.ys[1], rtol=1e-12)
    # Zero sigma: zero noise.
    zero = measurement_noise(jax.random.key(1), ts, jnp.zeros(3))
    np.testing.assert_array_equal(zero.evaluate(5.55), 0.0)


def test_noise_enters_the_observer():
    # Noise drives the estimate, and the same key reproduces the same estimate.
    p = params()
    noise_ts = jnp.linspace(0.0, 100.0, 1001)

    @eqx.filter_jit
    def final_estimate(key):
        noise = measurement_noise(key, noise_ts, jnp.array([0.5, 0.5, 0.01]))

        def field(t, state, args):
            return observer_derivative(p, state, noise.evaluate(t), jnp.zeros(3))[1]

        sol = diffrax.diffeqsolve(
            diffrax.ODETerm(field),
            diffrax.Tsit5(),
            0.0,
            100.0,
            0.1,
            observer_initial_state(jnp.zeros(3)),
            stepsize_controller=diffrax.ConstantStepSize(),
        )
        return sol.ys.eta[-1]

    e1, e1b, e2 = (
        final_estimate(jax.random.key(7)),
        final_estimate(jax.random.key(7)),
        final_estimate(jax.random.key(8)),
    )
    np.testing.assert_array_equal(e1, e1b)
    assert np.all(np.abs(np.asarray(e1 - e2)) > 1e-6)


def test_yaw_innovation_is_wrapped():
    p = params()
    state = observer_initial_state(jnp.array([0.0, 0.0, np.deg2rad(179.0)]))
    out, _ = observer_derivative(p, state, jnp.array([0.0, 0.0, np.deg2rad(-179.0)]), jnp.zeros(3))
    np.testing.assert_allclose(out.y_tilde, [0.0, 0.0, np.deg2rad(2.0)], atol=1e-12)


def test_gradient_matches_finite_differences():
    base = params()
    lf_amp, wave_amp = jnp.array([5.0, 3.0, 0.05]), jnp.array([1.0, 1.0, 0.01])

    def cost(scales):
        p = eqx.tree_at(lambda q: (q.k2, q.k4), base, (base.k2 * scales[0], base.k4 * scales[1]))
        ts, y, eta_lf, ys = simulate(p, lf_amp, wave_amp, 0.3, t_end=150.0, dt=0.5)
        err = ys.eta - eta_lf
        return jnp.mean(err[:, 0] ** 2 + err[:, 1] ** 2 + (50.0 * err[:, 2]) ** 2)

    x = jnp.array([1.0, 1.0])
    # One compiled function serves the gradient and the finite differences.
    value_and_grad = eqx.filter_jit(jax.value_and_grad(cost))
    _, grad = value_and_grad(x)
    h = 1e-4
    for i in range(2):
        e = jnp.zeros(2).at[i].set(h)
        fd = (value_and_grad(x + e)[0] - value_and_grad(x - e)[0]) / (2 * h)
        np.testing.assert_allclose(grad[i], fd, rtol=1e-4)
    assert np.all(np.abs(np.asarray(grad)) > 1e-6)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(omega0=0.0), "omega0"),
        (dict(omega0=[0.8, -0.8, 0.8]), "omega0"),
        (dict(tp=0.0), "tp"),
        (dict(lam=-0.1), "lam"),
        (dict(omega_c=0.0), "omega_c"),
        (dict(omega_c=[1.0, 1.0, -1.0]), "omega_c"),
        (dict(zeta_n=0.05), "zeta_n"),
        (dict(k4_rate=-0.1), "k4_rate"),
        (dict(k3_ratio=-0.1), "k3_ratio"),
        (dict(t_b=0.0), "t_b"),
        (dict(t_b=[1000.0, -1.0, 1000.0]), "t_b"),
    ],
)
def test_bad_gain_design(kwargs, match):
    with pytest.raises(ValueError, match=match):
        params(**kwargs)


@pytest.mark.parametrize(
    "field, value, match",
    [
        ("omega0", [0.8, 0.0, 0.8], "omega0"),
        ("lam", [0.1, -0.1, 0.1], "lam"),
        ("k1", [-1.0, -1.0, -1.0, 1.0, 1.0, -1.0], r"k1\[3:\]"),
        ("k1", [1.0, -1.0, -1.0, 1.0, 1.0, 1.0], r"k1\[:3\]"),
        ("k2", [1.0, -1.0, 1.0], "k2"),
        ("k3", [1.0, 1.0, -1.0], "k3"),
        ("k4", [-1.0, 1.0, 1.0], "k4"),
        ("t_b", [1000.0, 0.0, 1000.0], "t_b"),
        ("mass", [1.0, 0.0, 1.0], "mass"),
        ("damping", [1.0, -1.0, 1.0], "damping"),
        ("k2", [1.0, 1.0], "k2"),
    ],
)
def test_bad_params(field, value, match):
    p = params()
    fields = dict(
        omega0=p.omega0,
        lam=p.lam,
        k1=p.k1,
        k2=p.k2,
        k3=p.k3,
        k4=p.k4,
        t_b=p.t_b,
        mass=p.mass,
        damping=p.damping,
    )
    fields[field] = value
    with pytest.raises(ValueError, match=match):
        ObserverParams(**fields)


def test_bad_noise_input():
    ts = jnp.linspace(0.0, 1.0, 11)
    with pytest.raises(ValueError, match="sigma"):
        measurement_noise(jax.random.key(0), ts, jnp.array([0.1, -0.1, 0.1]))
    with pytest.raises(ValueError, match="sigma"):
        measurement_noise(jax.random.key(0), ts, jnp.array([0.1, 0.1]))
    with pytest.raises(ValueError, match="ts"):
        measurement_noise(jax.random.key(0), ts[::-1], jnp.array([0.1, 0.1, 0.1]))
    with pytest.raises(ValueError, match="ts"):
        measurement_noise(jax.random.key(0), ts[:1], jnp.array([0.1, 0.1, 0.1]))
