"""The NPD wind: the discretised gusts against an independent quadrature of the spectrum
(DNV-RP-C205 eq. 2.21, written out here again), the time series' mean and variance, the
closed-form variance, and bad input."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import quad

from vesselsim.wind import (
    GUST_FREQUENCY_MAX,
    GUST_FREQUENCY_MIN,
    gust_variance,
    npd_profile,
    npd_variance,
    wind_field,
    wind_speed,
    wind_velocity,
)

SPEEDS = (5.0, 15.0, 30.0)


def npd(f, u0, z=10.0):
    """DNV-RP-C205 (2.21), from the standard's text, not from the package."""
    n = 0.468
    ft = 172.0 * f * (z / 10.0) ** (2.0 / 3.0) * (u0 / 10.0) ** -0.75
    return 320.0 * (u0 / 10.0) ** 2 * (z / 10.0) ** 0.45 / (1.0 + ft**n) ** (5.0 / (3.0 * n))


def band_variance(u0, lo=GUST_FREQUENCY_MIN, hi=GUST_FREQUENCY_MAX):
    # QUADPACK over each decade: the spectrum bends over three of them.
    edges = np.geomspace(lo, hi, 5)
    return sum(
        quad(npd, a, b, args=(u0,), limit=200)[0]
        for a, b in zip(edges[:-1], edges[1:], strict=True)
    )


@pytest.mark.parametrize("speed", SPEEDS)
def test_the_discretised_gusts_carry_the_spectrums_variance_over_the_band(speed):
    expected = band_variance(speed)
    for seed in (0, 1):
        got = float(gust_variance(wind_field(speed, 0.3, jax.random.key(seed))))
        assert got == pytest.approx(expected, rel=1e-6)


@pytest.mark.parametrize("speed", SPEEDS)
def test_the_closed_form_variance_is_the_whole_spectrums_integral(speed):
    whole = quad(npd, 0.0, 1.0, args=(speed,), limit=400)[0]
    whole += quad(npd, 1.0, np.inf, args=(speed,), limit=400)[0]
    assert float(npd_variance(speed)) == pytest.approx(whole, rel=1e-7)


@pytest.mark.parametrize("speed", SPEEDS)
def test_a_long_time_series_has_the_mean_speed_and_the_band_variance(speed):
    """48 h sampled every 0.5 s: the slowest gusts (an hour) pass 48 times."""
    wind = wind_field(speed, 1.0, jax.random.key(7))
    t = jnp.arange(0.0, 48 * 3600.0, 0.5)
    u = np.concatenate(
        [np.asarray(jax.vmap(lambda s: wind_speed(wind, s))(c)) for c in jnp.split(t, 16)]
    )
    assert np.mean(u) == pytest.approx(speed, rel=0.02)
    assert np.var(u) == pytest.approx(band_variance(speed), rel=0.02)


def test_the_profile_is_the_npd_logarithmic_law():
    u0, z = 20.0, np.array([1.0, 10.0, 40.0])
    c = 0.0573 * np.sqrt(1.0 + 0.148 * u0)
    np.testing.assert_allclose(npd_profile(u0, z), u0 * (1.0 + c * np.log(z / 10.0)), rtol=1e-14)


def test_the_wind_blows_towards_where_it_does_not_come_from():
    # From the east (90°): the air moves west, −E.
    wind = wind_field(10.0, np.pi / 2, jax.random.key(0), gusts=False)
    np.testing.assert_allclose(wind_velocity(wind, 0.0), [0.0, -10.0, 0.0], atol=1e-12)


def test_gusts_batch_over_seeds_with_vmap():
    keys = jax.random.split(jax.random.key(0), 4)
    batch = jax.vmap(lambda k: wind_field(12.0, 0.0, k))(keys)
    assert batch.gust_phase.shape == (4, 100)
    speeds = jax.vmap(lambda w: wind_speed(w, 100.0))(batch)
    assert len(set(np.round(np.asarray(speeds), 9))) == 4


def test_the_gust_amplitudes_have_a_finite_derivative_at_calm():
    g = jax.grad(lambda u: gust_variance(wind_field(u, 0.0, jax.random.key(0))))(0.0)
    assert np.isfinite(float(g))


@pytest.mark.parametrize("bad", [-1.0, float("nan"), float("inf")])
def test_a_bad_speed_is_refused_by_name(bad):
    with pytest.raises(ValueError, match="speed"):
        wind_field(bad, 0.0, jax.random.key(0))


def test_a_nan_direction_is_refused_and_others_are_wrapped():
    with pytest.raises(ValueError, match="direction"):
        wind_field(10.0, float("nan"), jax.random.key(0))
    for given, wrapped in [(2 * np.pi + 0.5, 0.5), (-np.pi / 2, 1.5 * np.pi), (0.0, 0.0)]:
        wind = wind_field(10.0, given, jax.random.key(0))
        assert float(wind.direction) == pytest.approx(wrapped, abs=1e-12)


def test_a_bad_band_or_component_count_is_refused_by_name():
    with pytest.raises(ValueError, match="frequency_max"):
        wind_field(10.0, 0.0, jax.random.key(0), frequency_min=0.5, frequency_max=0.1)
    with pytest.raises(ValueError, match="frequency_min"):
        wind_field(10.0, 0.0, jax.random.key(0), frequency_min=0.0)
    with pytest.raises(ValueError, match="n_components"):
        wind_field(10.0, 0.0, jax.random.key(0), n_components=0)
