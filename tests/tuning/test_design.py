"""The tuner's parametrisation: any θ gives gains inside the stability limits."""

import jax
import jax.numpy as jnp
import numpy as np

from tuning.design import from_params, to_params
from vesselsim.control.design import DESIGN_FIELDS, apply_design, check_design, default_design
from vesselsim.reference import default_dp_controller

TP = 8.0


def test_round_trip():
    design = default_design()
    back = from_params(to_params(design, TP), TP)
    for name in DESIGN_FIELDS:
        np.testing.assert_allclose(getattr(back, name), getattr(design, name), rtol=1e-12)


def test_every_theta_gives_a_stable_pid_on_each_axis():
    """Routh–Hurwitz by the roots: M s³ + (D + K_D) s² + K_p s + K_I for random θ."""
    keys = jax.random.split(jax.random.key(3), 20)
    names = to_params(default_design(), TP).keys()
    for key in keys:
        parts = jax.random.split(key, len(names))
        theta = {
            n: to_params(default_design(), TP)[n] + 2.0 * jax.random.normal(k, (3,))
            for n, k in zip(names, parts, strict=True)
        }
        design = from_params(theta, TP)
        check_design(design, TP)  # raises if a limit is broken
        ctrl = apply_design(design, default_dp_controller())
        mass, damping = np.asarray(ctrl.observer.mass), np.asarray(ctrl.observer.damping)
        for i in range(3):
            poly = [mass[i], damping[i] + ctrl.dp.kd[i], ctrl.dp.kp[i], ctrl.dp.ki[i]]
            assert np.max(np.roots(np.asarray(poly, dtype=float)).real) < 0
        omega_c = ctrl.observer.k2
        assert bool(jnp.all(omega_c > ctrl.observer.omega0))
        assert bool(jnp.all(ctrl.observer.k3 / ctrl.observer.k4 < omega_c))
