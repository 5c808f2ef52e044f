"""Box-hull hydrostatics in closed form, the small-angle restoring matrix, and bad input."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import vesselsim as vs
from vesselsim.hydro.restoring import buoyancy_force
from vesselsim.reference import reference_model

RHO, G = 1025.0, 9.81


def test_metacentric_heights_of_the_box():
    hull = vs.BoxHull(107.0, 22.0, 10.0, 5.1184)
    km_t, km_l = hull.metacentre_heights()
    t0 = 5.1184
    np.testing.assert_allclose(km_t, t0 / 2 + 22.0**2 / (12 * t0), rtol=1e-12)
    np.testing.assert_allclose(km_l, t0 / 2 + 107.0**2 / (12 * t0), rtol=1e-12)
    gm_t, gm_l = hull.metacentric_heights(6.0)
    assert abs(float(gm_t) - 4.4392) < 1e-3 and abs(float(gm_l) - 182.96) < 1e-2


def test_small_angle_restoring_matches_fossen_G():
    """Vessel alone: ∂(weights + buoyancy)/∂η = −diag(0, 0, ρgA_w, ρg∇GM_T, ρg∇GM_L, 0)."""
    model = reference_model(crane=False)
    mb, hull = model.multibody, model.hydro.hull

    def restoring(eta):
        return vs.gravity_quasi_force(mb, eta, G) + buoyancy_force(hull, eta, RHO, G)

    stiffness = -np.asarray(jax.jacfwd(restoring)(jnp.zeros(6)))
    volume = 107.0 * 22.0 * float(hull.draught)
    gm_t, gm_l = (float(x) for x in hull.metacentric_heights(6.0))
    expected = np.diag(
        [0, 0, RHO * G * 107 * 22, RHO * G * volume * gm_t, RHO * G * volume * gm_l, 0]
    )
    np.testing.assert_allclose(stiffness, expected, rtol=1e-9, atol=1e-6 * expected.max())


@pytest.mark.parametrize(
    "draught, match",
    [
        (0.0, r"hull\.draught must lie in \(0, depth = 10\.0\) m .* got 0\.0"),
        (-1.0, r"hull\.draught must lie in \(0, depth = 10\.0\) m .* got -1\.0"),
        (10.0, r"hull\.draught must lie in \(0, depth = 10\.0\) m .* got 10\.0"),
        (12.0, r"hull\.draught must lie in \(0, depth = 10\.0\) m .* got 12\.0"),
    ],
)
def test_draught_out_of_or_under_the_water_is_rejected(draught, match):
    with pytest.raises(ValueError, match=match):
        vs.BoxHull(107.0, 22.0, 10.0, draught)


def test_bad_hydrodynamic_coefficients_are_rejected():
    hydro = reference_model().hydro
    with pytest.raises(ValueError, match=r"added_mass must be >= 0"):
        vs.Hydrodynamics(hydro.hull, hydro.panels, -np.ones(6), np.ones(6))
    with pytest.raises(ValueError, match=r"drift_coefficients must lie in \[0\.0, 1\.0\]"):
        vs.Hydrodynamics(
            hydro.hull, hydro.panels, np.ones(6), np.ones(6), drift_coefficients=(1.2, 0.5)
        )
    with pytest.raises(ValueError, match=r"current must have shape \(3,\)"):
        vs.Environment(current=[0.2, 0.0])


def test_buoyancy_is_one_vertical_force_so_its_moment_is_normal_to_it():
    """A single force F at a point has a moment M = r × F with M · F = 0; the roll, pitch and
    yaw moments of the metacentric model must be that of one vertical force (else weights
    and buoyancy would spin a heeled, trimmed vessel about the vertical)."""
    hull = vs.BoxHull(107.0, 22.0, 10.0, 5.1184)
    rng = np.random.default_rng(7)
    for _ in range(20):
        heave, phi, theta, psi = rng.uniform([-0.5, -0.3, -0.1, -3.0], [0.5, 0.3, 0.1, 3.0])
        q = jnp.array([1.0, 2.0, heave, phi, theta, psi])
        wrench = np.asarray(buoyancy_force(hull, q, RHO, G))
        force, moment = wrench[:3], wrench[3:]
        assert abs(force @ moment) <= 1e-12 * np.linalg.norm(force) * np.linalg.norm(moment)
        # And the force is vertical in the inertial frame.
        vertical = np.asarray(vs.rotation(q[3:6])) @ force
        np.testing.assert_allclose(vertical[:2], 0.0, atol=1e-9 * abs(vertical[2]))
