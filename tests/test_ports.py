"""The port step: kinematics once per evaluation, f_p and ports as the multibody gives them,
and power balance at every port (ωᵀ J_Pᵀ F_P = ν_Pᵀ F_P)."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import vesselsim as vs
from vesselsim import multibody, ports, system
from vesselsim.hydro.model import hull_loads
from vesselsim.reference import (
    case_study_schedule,
    default_dp_controller,
    reference_crane_controller,
    reference_environment,
    reference_model,
)


def _loaded_loop():
    model = reference_model(wire=True)
    ctrl = default_dp_controller(schedule=case_study_schedule())
    crane = reference_crane_controller(model)
    state = system.initial_closed_loop_state(model, ctrl, None, crane)
    # Move it: a state at rest hides velocity terms.
    key = jax.random.key(0)
    state = eqx.tree_at(lambda s: s.p, state, 1e6 * jax.random.normal(key, state.p.shape))
    loop = system.ClosedLoop(model, reference_environment(0), ctrl, crane)
    return loop, state


class _Counter:
    def __init__(self, fn):
        self.fn, self.calls = fn, 0

    def __call__(self, *args, **kwargs):
        self.calls += 1
        return self.fn(*args, **kwargs)


@pytest.fixture
def counted(monkeypatch):
    """Count every call of the link-frame walk and of the port step, wherever imported."""
    walk, port_step = multibody.link_frames, ports.kinematics
    frames, step = _Counter(walk), _Counter(port_step)
    for module in list(__import__("sys").modules.values()):
        name = getattr(module, "__name__", "")
        if not name.startswith("vesselsim"):
            continue
        if getattr(module, "link_frames", None) is walk:
            monkeypatch.setattr(module, "link_frames", frames)
        if getattr(module, "kinematics", None) is port_step:
            monkeypatch.setattr(module, "kinematics", step)
    return frames, step


@pytest.mark.parametrize(
    "field",
    [
        system.closed_loop_vector_field,
        system.closed_loop_explicit_field,
        system.closed_loop_stiff_field,
    ],
)
def test_each_evaluation_walks_the_chain_once(counted, field):
    loop, state = _loaded_loop()
    frames, step = counted
    frames.calls = step.calls = 0  # the set-up above evaluates the model at rest
    jax.make_jaxpr(lambda s: field(10.0, s, loop))(state)
    assert step.calls == 1, f"ports.kinematics called {step.calls} times"
    assert frames.calls == 1, f"link_frames called {frames.calls} times"


def test_port_step_matches_the_multibody_functions():
    """ω, f_p (reverse mode through B(q), multibody.momentum_rate) and the tip port
    (point_position, point_jacobian) from the one linearised walk of the chain."""
    model = reference_model(wire=True)
    mb, added = model.multibody, model.added_mass()
    q = jnp.array([3.0, -2.0, 0.4, 0.05, -0.03, 0.7, 1.2, 0.4, 0.6])
    omega = jnp.array([0.3, -0.2, 0.05, 0.02, -0.01, 0.04, 0.2, -0.1, 0.3])
    p = (vs.mass_matrix(mb, q) + added) @ omega
    kin = jax.jit(lambda q, p: ports.kinematics(mb, added, q, p, tip=model.tip))(q, p)
    np.testing.assert_allclose(kin.omega, omega, rtol=1e-12, atol=1e-14)
    f_p = vs.momentum_rate(lambda qq: vs.mass_matrix(mb, qq) + added, q, omega)
    np.testing.assert_allclose(kin.momentum_rate, f_p, rtol=1e-10, atol=1e-6)
    k = mb.n_joints
    np.testing.assert_allclose(
        kin.tip.position, vs.point_position(mb, q, k, model.tip), rtol=1e-13, atol=1e-12
    )
    jac = vs.point_jacobian(mb, q, k, model.tip)
    np.testing.assert_allclose(kin.tip.jacobian, jac, rtol=1e-13, atol=1e-12)
    np.testing.assert_allclose(kin.tip_velocity_ned, vs.rotation(q[3:6]) @ jac[0:3] @ omega)


def test_power_at_every_port_balances():
    """ωᵀ (J_Pᵀ F_P) of each named contribution equals the power the subsystem's force
    delivers at its own port velocity: ν_Pᵀ F_P (vessel origin, thrusters), ẋ_tipᵀ F
    (wire, before the drives' feed-forward) and q̇_cᵀ τ_c (drives)."""
    loop, state = _loaded_loop()
    _, signals = jax.jit(lambda s: system.closed_loop_rhs(10.0, s, loop))(state)
    kin = ports.kinematics(
        loop.plant.multibody,
        loop.plant.added_mass(),
        state.q,
        state.p,
        tip=loop.plant.tip,
        thruster_points=loop.dp.thrusters.position,
    )
    omega = np.asarray(kin.omega)
    qf = signals.quasi_forces
    nu = omega[0:6]
    hull = hull_loads(loop.plant.hydro, loop.env, 10.0, state.q, kin.omega)
    for name, wrench in zip(("restoring", "hydrodynamics", "waves", "drift"), hull, strict=True):
        np.testing.assert_allclose(omega @ getattr(qf, name), nu @ np.asarray(wrench), rtol=1e-9)
    thrust = np.asarray(loop.dp.thrusters.direction) * np.asarray(signals.thrust)[:, None]
    port_power = np.sum(np.asarray(kin.thrusters.velocity) * thrust)
    np.testing.assert_allclose(omega @ qf.thrusters, port_power, rtol=1e-9)
    # The drives' feed-forward cancels the load's joint rows: the wire's net power is
    # the tip power less that of the cancelled joint torques.
    force = np.asarray(signals.tip_force)
    joint_load = np.asarray(ports.tip_quasi_force(kin, signals.tip_force))[6:]
    ff = float(loop.crane.load_feedforward)
    wire_power = np.asarray(kin.tip_velocity_ned) @ force - ff * omega[6:] @ joint_load
    np.testing.assert_allclose(omega @ qf.wire, wire_power, rtol=1e-9)
    drives = np.asarray(signals.crane_torque) + ff * joint_load
    np.testing.assert_allclose(omega @ qf.drives, omega[6:] @ drives, rtol=1e-9)
