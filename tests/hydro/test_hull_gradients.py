"""Reverse mode through a wave run of the whole wetted hull, in Hs and the hull beam."""

import equinox as eqx
import jax.numpy as jnp

from vesselsim.reference import reference_environment, reference_model
from vesselsim.simulate import solve_multibody
from vesselsim.system import free_floating_force, static_equilibrium

from ..finite_differences import assert_grad_matches_central_differences

HS0 = 1.5  # m: the sea the amplitudes are scaled from (JONSWAP amplitudes ∝ Hs)


def test_grad_of_a_20_s_wave_run_in_hs_and_beam_matches_central_differences():
    base = reference_model(crane=False, wetted="hull")
    env0 = reference_environment(seed=1, hs=HS0, waves_from_deg=60.0)
    q0 = static_equilibrium(base)
    ts = jnp.linspace(0.0, 20.0, 41)

    def motion(x):
        hs, beam = x[0], x[1]
        sea = eqx.tree_at(lambda s: s.amplitude, env0.sea, env0.sea.amplitude * (hs / HS0))
        env = eqx.tree_at(lambda e: e.sea, env0, sea)
        # The beam of the wetted box (wave loads) and of the hydrostatic box (buoyancy).
        model = eqx.tree_at(lambda m: (m.hydro.panels.beam, m.hydro.hull.beam), base, (beam, beam))
        traj = solve_multibody(
            model.multibody,
            q0,
            jnp.zeros(6),
            ts,
            free_floating_force,
            (model, env, None),
            model.hydro.g,
            model.added_mass(),
            dt=0.05,
            max_steps=450,
        )
        q = traj.q - q0[None, :]
        # Heave [m], sway [m] and roll [rad], as a mean square with roll in degrees.
        return jnp.mean(q[:, 1] ** 2 + q[:, 2] ** 2 + jnp.rad2deg(q[:, 3]) ** 2)

    x0 = jnp.array([HS0, float(base.hydro.hull.beam)])
    # Steps: 1 mm of Hs, 2 mm of beam (at 1 cm the difference's own truncation error in the
    # beam, 1.3e-4 of the derivative, exceeds the tolerance; at 3 mm and 1 mm it agrees).
    assert_grad_matches_central_differences(motion, x0, steps=(1e-3, 2e-3), rtol=1e-4)
