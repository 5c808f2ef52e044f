"""JONSWAP spectrum and the discretised sea state (MODEL.md §8)."""

import jax

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_rank_promotion", "raise")

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from vesselsim.hydro.sea import (  # noqa: E402
    OMEGA_MAX,
    OMEGA_MIN,
    SeaState,
    calm_sea,
    sea_state,
    sea_state_from_components,
    wave_elevation,
)
from vesselsim.hydro.spectrum import jonswap  # noqa: E402

G = 9.81
W_FINE = np.linspace(1e-3, 60.0, 400_001)  # wide enough that the ω⁻⁵ tail is < 1e-6
# One compiled spectrum for the value tests (argument checks are tested eagerly below).
spectrum = jax.jit(jonswap)
make_sea = jax.jit(sea_state, static_argnums=3)
elevation = jax.jit(wave_elevation)


def _m0(hs, tp, gamma):
    return np.trapezoid(np.asarray(spectrum(W_FINE, hs, tp, gamma)), W_FINE)


# ---------------------------------------------------------------- spectrum


def test_pierson_moskowitz_integral_is_exact():
    # γ = 1 is Pierson–Moskowitz, whose zeroth moment is Hs²/16 analytically.
    for hs, tp in [(1.5, 8.0), (4.0, 12.0), (0.5, 4.0)]:
        assert _m0(hs, tp, 1.0) == pytest.approx(hs**2 / 16.0, rel=1e-6)


@pytest.mark.parametrize("gamma", [2.0, 3.0, 3.3, 5.0, 7.0])
def test_jonswap_normalisation_holds_across_gamma_range(gamma):
    # The closed form (1 − 0.287 ln γ) is an approximation: DNV quotes a few per cent.
    assert _m0(1.5, 8.0, gamma) == pytest.approx(1.5**2 / 16.0, rel=0.02)


@pytest.mark.parametrize("gamma", [1.0, 3.3])
def test_peak_at_peak_frequency(gamma):
    tp = 8.0
    wp = 2 * np.pi / tp
    w = np.linspace(0.5 * wp, 2.0 * wp, 400_001)
    s = np.asarray(spectrum(w, 1.5, tp, gamma))
    assert w[np.argmax(s)] == pytest.approx(wp, abs=2 * (w[1] - w[0]))
    # At ω = ωp the peak factor is exactly γ and exp(−1.25) the PM shape.
    expected = (1 - 0.287 * np.log(gamma)) * 5 / 16 * 1.5**2 / wp * np.exp(-1.25) * gamma
    assert float(spectrum(wp, 1.5, tp, gamma)) == pytest.approx(expected, rel=1e-12)


def test_scales_with_hs_squared_and_vanishes_at_zero_frequency():
    w = jnp.array([0.0, -1.0, 0.3, 0.8, 2.0])
    s1, s3 = spectrum(w, 1.0, 8.0, 3.0), spectrum(w, 3.0, 8.0, 3.0)
    np.testing.assert_allclose(s3, 9.0 * s1, rtol=1e-14)
    assert float(s1[0]) == 0.0 and float(s1[1]) == 0.0 and float(s1[2]) > 0.0
    grad0 = jax.jit(jax.grad(lambda x: jonswap(x, 1.5, 8.0, 3.0)))(0.0)
    assert np.isfinite(grad0)


def test_gradients_under_jit_and_vmap():
    def f(hs, tp):
        return jonswap(0.9, hs, tp, 3.0)

    g_hs, g_tp = jax.jit(jax.grad(f, argnums=(0, 1)))(1.5, 8.0)
    f = jax.jit(f)
    h = 1e-6
    np.testing.assert_allclose(g_hs, (f(1.5 + h, 8.0) - f(1.5 - h, 8.0)) / (2 * h), rtol=1e-7)
    np.testing.assert_allclose(g_tp, (f(1.5, 8.0 + h) - f(1.5, 8.0 - h)) / (2 * h), rtol=1e-6)
    batch = jax.jit(jax.vmap(lambda hs: jonswap(0.9, hs, 8.0, 3.0)))(jnp.array([1.0, 2.0]))
    np.testing.assert_allclose(batch[1], 4.0 * batch[0], rtol=1e-14)
    # Eagerly, with concrete numbers, the same value (and the argument checks pass).
    np.testing.assert_allclose(jonswap(0.9, 1.5, 8.0, 3.0), f(1.5, 8.0), rtol=1e-14)


@pytest.mark.parametrize(
    "args, name, text",
    [
        ((-0.1, 8.0, 3.0), "hs", "-0.1"),
        ((1.5, 0.0, 3.0), "tp", "> 0"),
        ((1.5, -2.0, 3.0), "tp", "-2.0"),
        ((1.5, 8.0, 0.5), "gamma", "[1.0, 7.0]"),
        ((1.5, 8.0, 9.0), "gamma", "9.0"),
    ],
)
def test_bad_spectrum_parameters_are_rejected(args, name, text):
    with pytest.raises(ValueError, match=name) as err:
        jonswap(1.0, *args)
    assert text in str(err.value)


# ---------------------------------------------------------------- sea state


def test_sea_state_discretisation():
    n = 2000
    sea = make_sea(1.5, 8.0, 3.0, n, np.pi, jax.random.PRNGKey(0))
    omega = np.asarray(sea.omega)
    edges = np.linspace(OMEGA_MIN, OMEGA_MAX, n + 1)
    # One frequency strictly inside each equal-width bin, not at the bin centres.
    assert np.all((omega > edges[:-1]) & (omega < edges[1:]))
    assert np.std((omega - edges[:-1]) / (edges[1] - edges[0])) > 0.2
    np.testing.assert_allclose(sea.wavenumber, omega**2 / G, rtol=1e-15)
    assert np.all((np.asarray(sea.phase) >= 0) & (np.asarray(sea.phase) < 2 * np.pi))
    # Σ ζ²/2 is the variance of the sea: the spectrum's integral over the band, and
    # 4 √m₀ is close to Hs (the band misses only the tails of the spectrum).
    band = (W_FINE >= OMEGA_MIN) & (W_FINE <= OMEGA_MAX)
    s_band = np.where(band, np.asarray(spectrum(W_FINE, 1.5, 8.0, 3.0)), 0.0)
    m0_band = np.trapezoid(s_band, W_FINE)
    m0 = 0.5 * float(jnp.sum(sea.amplitude**2))
    assert m0 == pytest.approx(m0_band, rel=2e-3)
    assert 4 * np.sqrt(m0) == pytest.approx(1.5, rel=0.02)


def test_reference_discretisation_keeps_m0_for_every_seed():
    """N = 50 (the reference sea): Σ ζ²/2 = Hs²/16 within 2 % whatever the random ω_i."""
    seas = jax.vmap(lambda k: make_sea(1.5, 8.0, 3.0, 50, np.pi, k))(
        jax.random.split(jax.random.PRNGKey(1), 64)
    )
    m0 = 0.5 * np.sum(np.asarray(seas.amplitude) ** 2, axis=1)
    assert np.all(np.abs(m0 / (1.5**2 / 16) - 1) < 0.02), (m0.min(), m0.max())


def test_sea_state_keys_and_vmap():
    keys = jax.random.split(jax.random.PRNGKey(3), 4)
    batch = jax.jit(jax.vmap(lambda k: sea_state(1.5, 8.0, 3.0, 50, np.pi, k)))(keys)
    assert isinstance(batch, SeaState)
    assert batch.omega.shape == (4, 50) and batch.direction.shape == (4,)
    for i in range(4):
        single = make_sea(1.5, 8.0, 3.0, 50, np.pi, keys[i])
        np.testing.assert_allclose(batch.phase[i], single.phase, rtol=1e-15)
        np.testing.assert_allclose(batch.amplitude[i], single.amplitude, rtol=1e-14)
    assert not np.allclose(batch.phase[0], batch.phase[1])


def test_amplitude_gradient_in_hs_is_finite_at_calm():
    def total(hs):
        return jnp.sum(sea_state(hs, 8.0, 3.0, 20, 0.0, jax.random.PRNGKey(1)).amplitude)

    value_and_grad = jax.jit(jax.value_and_grad(total))
    (_, g0), (v1, g1) = value_and_grad(0.0), value_and_grad(1.5)
    assert np.isfinite(g0) and g0 > 0
    np.testing.assert_allclose(g0, g1, rtol=1e-14)  # ζ is linear in Hs
    np.testing.assert_allclose(1.5 * g1, v1, rtol=1e-14)


@pytest.mark.parametrize(
    "kwargs, text",
    [
        (dict(n_components=0), "n_components"),
        (dict(omega_min=0.0), "omega_min"),
        (dict(omega_min=2.0, omega_max=1.0), "omega_max"),
        (dict(hs=-1.0), "hs"),
        (dict(tp=0.0), "tp"),
        (dict(gamma=0.9), "gamma"),
    ],
)
def test_bad_sea_state_input_is_rejected(kwargs, text):
    args = dict(hs=1.5, tp=8.0, gamma=3.0, n_components=10, direction=0.0)
    args.update(kwargs)
    with pytest.raises(ValueError, match=text):
        sea_state(key=jax.random.PRNGKey(0), **args)


def test_explicit_frequencies_outside_range_are_rejected():
    with pytest.raises(ValueError, match=r"omega must lie in .*0\.418879.*5\.23599") as err:
        sea_state_from_components([0.1, 1.0], [1.0, 1.0], [0.0, 0.0], 0.0)
    assert "0.1" in str(err.value)
    with pytest.raises(ValueError, match=r"\[0\.5, 2\]"):
        sea_state_from_components([3.0], [1.0], [0.0], 0.0, omega_range=(0.5, 2.0))
    with pytest.raises(ValueError, match="amplitude"):
        sea_state_from_components([1.0], [-1.0], [0.0], 0.0)
    with pytest.raises(ValueError, match="shape"):
        sea_state_from_components([1.0, 2.0], [1.0], [0.0, 0.0], 0.0)
    ok = sea_state_from_components([0.05], [1.0], [0.0], 0.0, omega_range=None)
    assert float(ok.wavenumber[0]) == pytest.approx(0.05**2 / G)


def test_calm_sea_has_no_waves():
    sea = calm_sea(7)
    assert sea.omega.shape == (7,)
    assert float(jnp.max(jnp.abs(elevation(sea, 3.0, jnp.arange(5.0), jnp.zeros(5))))) == 0


def test_regular_wave_elevation_and_direction_convention():
    a, w, eps = 1.3, 0.7, 0.4
    k = w**2 / G
    beta = np.pi  # waves from the north travel south, towards β = π
    sea = sea_state_from_components([w], [a], [eps], beta)
    x = jnp.array([0.0, 10.0, -35.0])
    y = jnp.array([5.0, -3.0, 20.0])
    t = 2.5
    expected = a * np.sin(
        w * t - k * (np.asarray(x) * np.cos(beta) + np.asarray(y) * np.sin(beta)) + eps
    )
    np.testing.assert_allclose(elevation(sea, t, x, y), expected, rtol=1e-13, atol=1e-14)
    # The pattern moves south at the phase speed ω/k: what is at x now is at x − c·dt later.
    c, dt = w / k, 3.0
    later = elevation(sea, t + dt, x - c * dt, y)
    np.testing.assert_allclose(later, elevation(sea, t, x, y), rtol=1e-10, atol=1e-12)
    # Shapes follow the inputs.
    grid = wave_elevation(sea, t, jnp.zeros((2, 3)), jnp.ones((2, 3)))  # eager path
    assert grid.shape == (2, 3)
