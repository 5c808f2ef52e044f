"""Slowly varying wave drift, Newman's approximation (MODEL.md §8, eq. 68–69)."""

import jax

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_rank_promotion", "raise")

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from vesselsim.hydro.drift import (  # noqa: E402
    drift_envelope,
    drift_envelope_double_sum,
    drift_force,
    drift_force_double_sum,
)
from vesselsim.hydro.sea import sea_state, sea_state_from_components  # noqa: E402

RHO, G = 1025.0, 9.81
L, B = 107.0, 22.0
C_SURGE, C_SWAY = 0.3, 0.5

force_fast = jax.jit(drift_force)
force_slow = jax.jit(drift_force_double_sum)
make_sea = jax.jit(sea_state, static_argnums=3)


def test_linear_time_sum_equals_double_sum():
    rng = np.random.default_rng(1)
    sea = make_sea(1.5, 8.0, 3.0, 50, 2.0, jax.random.PRNGKey(0))
    envelope = jax.jit(drift_envelope)
    envelope_ref = jax.jit(drift_envelope_double_sum)
    for t in rng.uniform(0.0, 3000.0, 20):
        psi = rng.uniform(-np.pi, np.pi)
        np.testing.assert_allclose(envelope(sea, t), envelope_ref(sea, t), rtol=1e-10)
        fast = force_fast(sea, t, psi, L, B, C_SURGE, C_SWAY, RHO, G)
        slow = force_slow(sea, t, psi, L, B, C_SURGE, C_SWAY, RHO, G)
        np.testing.assert_allclose(fast, slow, rtol=1e-10, atol=1e-10 * np.abs(slow).max())
        assert np.abs(np.asarray(fast[:2])).max() > 0


def test_regular_wave_gives_mean_drift_on_a_reflecting_wall():
    # One component: F₂ = ζ², the classical mean drift ½ ρ g c ζ² per metre of wall.
    zeta = 1.4
    # Head sea: waves travel south (β = π), vessel heads north: pushed astern (−x_b).
    head = sea_state_from_components([0.8], [zeta], [0.3], np.pi)
    for t in [0.0, 13.0, 250.0]:
        f = force_fast(head, t, 0.0, L, B, C_SURGE, C_SWAY, RHO, G)
        np.testing.assert_allclose(f[0], -0.5 * RHO * G * C_SURGE * B * zeta**2, rtol=1e-12)
        assert abs(float(f[1])) < 1e-12 * abs(float(f[0]))
        np.testing.assert_array_equal(np.asarray(f[2:]), 0.0)
    # Beam sea: waves travel east (β = π/2), vessel heads north: pushed to starboard (+y_b).
    beam = sea_state_from_components([0.8], [zeta], [0.3], 0.5 * np.pi)
    f = force_fast(beam, 5.0, 0.0, L, B, C_SURGE, C_SWAY, RHO, G)
    np.testing.assert_allclose(f[1], 0.5 * RHO * G * C_SWAY * L * zeta**2, rtol=1e-12)
    assert abs(float(f[0])) < 1e-12 * abs(float(f[1]))
    # Relative angle β − ψ: the same sea seen from a vessel turned by 30°.
    psi = np.deg2rad(30.0)
    f = force_fast(beam, 5.0, psi, L, B, C_SURGE, C_SWAY, RHO, G)
    rel = 0.5 * np.pi - psi
    np.testing.assert_allclose(
        f[:2],
        [
            0.5 * RHO * G * zeta**2 * C_SURGE * B * np.cos(rel),
            0.5 * RHO * G * zeta**2 * C_SWAY * L * np.sin(rel),
        ],
        rtol=1e-12,
    )


def test_two_components_beat_at_the_difference_frequency():
    # F₂ = ζ₁² + ζ₂² + 2 ζ₁ ζ₂ cos((ω₁ − ω₂) t + ε₁ − ε₂), written out by hand.
    z1, z2, w1, w2, e1, e2 = 0.9, 0.5, 0.70, 0.76, 0.2, 1.9
    sea = sea_state_from_components([w1, w2], [z1, z2], [e1, e2], np.pi)
    for t in np.linspace(0.0, 200.0, 7):
        expected = z1**2 + z2**2 + 2 * z1 * z2 * np.cos((w1 - w2) * t + e1 - e2)
        np.testing.assert_allclose(drift_envelope(sea, t), expected, rtol=1e-12)


def test_gradient_in_hs_matches_finite_differences():
    def surge(hs):
        sea = sea_state(hs, 8.0, 3.0, 50, 2.8, jax.random.PRNGKey(3))
        return drift_force(sea, 40.0, 0.1, L, B, C_SURGE, C_SWAY)[0]

    value_and_grad = jax.jit(jax.value_and_grad(surge))
    value, grad = value_and_grad(1.5)
    h = 1e-5
    fd = (value_and_grad(1.5 + h)[0] - value_and_grad(1.5 - h)[0]) / (2 * h)
    np.testing.assert_allclose(grad, fd, rtol=1e-8)
    np.testing.assert_allclose(grad, 2 * value / 1.5, rtol=1e-12)  # F ∝ Hs²
    assert abs(float(value)) > 0


@pytest.mark.parametrize(
    "kwargs, name",
    [
        (dict(c_surge=-0.1), "c_surge"),
        (dict(c_sway=1.2), "c_sway"),
        (dict(length=0.0), "length"),
        (dict(beam=-3.0), "beam"),
    ],
)
def test_bad_drift_parameters_are_rejected(kwargs, name):
    sea = sea_state_from_components([0.8], [1.0], [0.0], 0.0)
    args = dict(length=L, beam=B, c_surge=C_SURGE, c_sway=C_SWAY)
    args.update(kwargs)
    for fn in (drift_force, drift_force_double_sum):
        with pytest.raises(ValueError, match=name):
            fn(sea, 0.0, 0.0, **args)
    ok = drift_force(sea, 0.0, 0.0, L, B, 1.0, 0.0)
    assert float(ok[1]) == 0.0 and float(ok[0]) > 0
    assert jnp.all(jnp.isfinite(ok))
