"""The diffrax solve of the multibody: invariants, port power, gradients, compilation."""

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import vesselsim as vs
from vesselsim.simulate import multibody_vector_field

from .finite_differences import (
    assert_grad_matches_central_differences,
    assert_jvp_matches_central_differences,
)


def moving_state():
    q0 = (
        jnp.zeros(9)
        .at[3:6]
        .set(jnp.array([0.05, -0.03, 0.4]))
        .at[6:]
        .set(vs.reference_crane_angles())
    )
    omega0 = jnp.array([0.5, -0.2, 0.1, 0.02, -0.01, 0.03, 0.3, -0.2, 0.4])
    return q0, omega0


def test_free_motion_conserves_energy_and_momentum():
    """No external force: T, inertial linear and angular momentum constant over 60 s."""
    mb = vs.reference_multibody()
    q0, omega0 = moving_state()
    ts = jnp.linspace(0.0, 60.0, 61)
    traj = vs.simulate_multibody(
        mb, q0, omega0, ts, solver=diffrax.Dopri8(), rtol=1e-12, atol=1e-12
    )
    # All joints really move (several radians over the run).
    assert np.all(np.ptp(np.asarray(traj.q[:, 6:]), axis=0) > 1.0)
    energy = np.asarray(traj.kinetic_energy)
    assert np.max(np.abs(energy / energy[0] - 1.0)) <= 1e-8
    lin, ang = jax.vmap(lambda q, w: vs.inertial_momentum(mb, q, w))(traj.q, traj.omega)
    lin, ang = np.asarray(lin), np.asarray(ang)
    assert np.max(np.linalg.norm(lin - lin[0], axis=1)) / np.linalg.norm(lin[0]) <= 1e-8
    assert np.max(np.linalg.norm(ang - ang[0], axis=1)) / np.linalg.norm(ang[0]) <= 1e-8


def port_forces(t, q, omega, args):
    """A force on the jib tip, a torque on the boom, a force on the vessel bow, a slew torque."""
    mb = args
    tau = vs.point_quasi_force(mb, q, 3, [10.0, 0.0, 0.0], force=jnp.array([2e4, -1e4, 3e4]))
    tau += vs.point_quasi_force(mb, q, 2, [0.0, 0.0, 0.0], torque=jnp.array([1e4, 5e3, -2e4]))
    tau += vs.point_quasi_force(mb, q, 0, [50.0, 5.0, 2.0], force=jnp.array([1e5, 2e5, 0.0]))
    return tau + jnp.zeros(9).at[6].set(4e4 * jnp.sin(t))


def test_port_power_balance():
    """dT/dt along the vector field equals Σ ν_Pᵀ F_P of the port forces."""
    mb = vs.reference_multibody()
    rng = np.random.default_rng(0)

    def energy(y):
        q, p = y
        return 0.5 * p @ jnp.linalg.solve(vs.mass_matrix(mb, q), p)

    for _ in range(5):
        q = jnp.asarray(np.concatenate([rng.normal(size=3), rng.uniform(-0.4, 0.4, 6)]))
        omega = jnp.asarray(rng.normal(size=9) * 0.3)
        t = float(rng.uniform(0, 10))
        y = (q, vs.mass_matrix(mb, q) @ omega)
        dy = multibody_vector_field(t, y, (mb, None, port_forces, mb, 0.0))
        _, dT = jax.jvp(energy, (y,), (dy,))
        power = (
            vs.point_velocity(mb, q, omega, 3, [10.0, 0, 0])[0:3] @ jnp.array([2e4, -1e4, 3e4])
            + vs.point_velocity(mb, q, omega, 2, [0.0, 0, 0])[3:6] @ jnp.array([1e4, 5e3, -2e4])
            + vs.point_velocity(mb, q, omega, 0, [50.0, 5.0, 2.0])[0:3] @ jnp.array([1e5, 2e5, 0.0])
            + omega[6] * 4e4 * np.sin(t)
        )
        np.testing.assert_allclose(dT, power, rtol=1e-9)


def joint_spring(t, q, omega, args):
    """Joint springs and dampers holding the crane near its reference pose."""
    stiffness, damping, q_ref = args
    return jnp.zeros(9).at[6:].set(-stiffness * (q[6:] - q_ref) - damping * omega[6:])


def _link_loss(adjoint):
    """A 5 s solve's final attitude and energy as a function of θ = (boom mass, jib offset
    along the boom), fixed step; `adjoint` for diffrax."""
    mb0 = vs.reference_multibody()
    q0, omega0 = moving_state()
    ts = jnp.linspace(0.0, 5.0, 6)
    args = (jnp.array([2e5, 4e5, 1e5]), jnp.array([2e4, 2e4, 1e4]), vs.reference_crane_angles())

    def loss(theta):
        boom_mass, boom_length = theta
        links = list(mb0.links)
        links[1] = eqx.tree_at(lambda l: l.body.mass, links[1], boom_mass)
        links[2] = eqx.tree_at(
            lambda l: l.offset, links[2], jnp.array([1.0, 0.0, 0.0]) * boom_length
        )
        mb = vs.Multibody(mb0.vessel, links)
        traj = vs.solve_multibody(
            mb, q0, omega0, ts, joint_spring, args, 9.81, dt=0.025, adjoint=adjoint
        )
        return jnp.sum(traj.q[-1, 3:] ** 2) + 1e-9 * traj.kinetic_energy[-1]

    return loss


LINK_THETA, LINK_STEPS = jnp.array([6e3, 15.0]), (6.0, 1e-3)


def test_gradient_wrt_link_mass_and_offset_matches_finite_differences():
    """Forward mode (jax.jvp) against central differences."""
    loss = _link_loss(diffrax.ForwardMode())
    assert_jvp_matches_central_differences(loss, LINK_THETA, LINK_STEPS, rtol=1e-5)


@pytest.mark.slow  # ~1.5 min on one core: compiling reverse mode through the solve
def test_reverse_mode_gradient_wrt_link_mass_and_offset_matches_finite_differences():
    """jax.grad (diffrax's checkpointed adjoint) against central differences."""
    loss = _link_loss(None)
    assert_grad_matches_central_differences(loss, LINK_THETA, LINK_STEPS, rtol=1e-5)


def test_second_call_with_new_numbers_does_not_recompile():
    traces = []

    def traced_spring(t, q, omega, args):
        traces.append(1)  # runs only while JAX traces
        return joint_spring(t, q, omega, args)

    mb = vs.reference_multibody()
    q0, omega0 = moving_state()
    args = (jnp.array([2e5, 4e5, 1e5]), jnp.array([2e4, 2e4, 1e4]), vs.reference_crane_angles())
    ts = jnp.linspace(0.0, 1.0, 5)
    vs.simulate_multibody(mb, q0, omega0, ts, traced_spring, args)
    n_traces = len(traces)
    assert n_traces > 0
    # A Python float leaf (weakly typed) must not force a new compilation either.
    heavier = eqx.tree_at(lambda m: m.links[2].body.mass, mb, 4e3)
    traj = vs.simulate_multibody(
        heavier, q0 * 1.1, omega0 * 0.5, ts + 2.0, traced_spring, (args[0] * 2, args[1], args[2])
    )
    assert len(traces) == n_traces
    assert float(traj.t[0]) == 2.0


def test_failed_and_diverging_solves_raise():
    mb = vs.reference_multibody()
    q0, omega0 = moving_state()
    ts = jnp.linspace(0.0, 10.0, 3)
    with pytest.raises(vs.SimulationError, match="the solve failed: .*max_steps"):
        vs.simulate_multibody(mb, q0, omega0, ts, max_steps=4)
    # A solve that returns non-finite values is reported with the time it went wrong.
    q = jnp.tile(q0, (3, 1)).at[2, 0].set(jnp.nan)
    diverged = vs.Trajectory(ts, q, q, q, jnp.zeros(3), jnp.asarray(10), diffrax.RESULTS.successful)
    with pytest.raises(vs.SimulationError, match=r"diverged: non-finite state at t = 10 s"):
        vs.simulate.check_trajectory(diverged)


def test_bad_times_are_rejected():
    mb = vs.reference_multibody()
    q0, omega0 = moving_state()
    with pytest.raises(ValueError, match="ts must be strictly increasing"):
        vs.simulate_multibody(mb, q0, omega0, jnp.array([0.0, 2.0, 1.0]))
    with pytest.raises(ValueError, match=r"omega0 must have shape \(9,\)"):
        vs.simulate_multibody(mb, q0, omega0[:6], jnp.array([0.0, 1.0]))
