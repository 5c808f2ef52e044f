"""The port step: kinematics once per evaluation, f_p and ports as the multibody gives them,
and power balance at every port (ωᵀ J_Pᵀ F_P = ν_Pᵀ F_P)."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import vesselsim as vs
from vesselsim import multibody, ports, system
from vesselsim.constants import GRAVITY
from vesselsim.control.crane import (
    crane_acceleration,
    crane_dynamics,
    crane_dynamics_from_kinematics,
)
from vesselsim.hydro.model import hull_loads
from vesselsim.reference import (
    case_study_schedule,
    default_dp_controller,
    reference_crane_controller,
    reference_environment,
    reference_model,
)

from .oracles import jacobian_mass_matrix

#: Primitives that lower to LAPACK (or its batched CPU kernels) on CPU.
LAPACK = {"lu", "lu_pivots_to_permutation", "cholesky", "triangular_solve", "eigh", "qr", "svd"}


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
# The solver's own stiff part walks its ports in `vesselsim.solver.port_coupling`.
def test_each_evaluation_walks_the_chain_once(counted, field):
    loop, state = _loaded_loop()
    frames, step = counted
    frames.calls = step.calls = 0  # the set-up above evaluates the model at rest
    jax.make_jaxpr(lambda s: field(10.0, s, loop))(state)
    assert step.calls == 1, f"ports.kinematics called {step.calls} times"
    assert frames.calls == 1, f"link_frames called {frames.calls} times"


def test_port_step_matches_the_multibody_functions():
    """ω, B, f_p (against reverse mode through B(q), multibody.momentum_rate), the CG, tip
    and thruster ports (point_position, point_jacobian) from the one walk of the chain."""
    model = reference_model(wire=True)
    mb, added = model.multibody, model.added_mass()
    thrusters = default_dp_controller().thrusters.position
    q = jnp.array([3.0, -2.0, 0.4, 0.05, -0.03, 0.7, 1.2, 0.4, 0.6])
    omega = jnp.array([0.3, -0.2, 0.05, 0.02, -0.01, 0.04, 0.2, -0.1, 0.3])
    p = (vs.mass_matrix(mb, q) + added) @ omega
    kin = jax.jit(
        lambda q, p: ports.kinematics(mb, added, q, p, tip=model.tip, thruster_points=thrusters)
    )(q, p)
    np.testing.assert_allclose(kin.omega, omega, rtol=1e-12, atol=1e-14)
    inertia = jacobian_mass_matrix(mb, q) + added
    np.testing.assert_allclose(kin.inertia, inertia, rtol=1e-12, atol=1e-12 * np.abs(inertia).max())
    f_p = vs.momentum_rate(lambda qq: jacobian_mass_matrix(mb, qq) + added, q, omega)
    assert np.linalg.norm(kin.momentum_rate - f_p) <= 1e-12 * np.linalg.norm(f_p)
    k = mb.n_joints
    np.testing.assert_allclose(
        kin.tip.position, vs.point_position(mb, q, k, model.tip), rtol=1e-13, atol=1e-12
    )
    jac = vs.point_jacobian(mb, q, k, model.tip)
    np.testing.assert_allclose(kin.tip.jacobian, jac, rtol=1e-13, atol=1e-12)
    np.testing.assert_allclose(kin.tip.velocity, jac[0:3] @ omega, rtol=1e-13, atol=1e-14)
    np.testing.assert_allclose(kin.tip_velocity_ned, vs.rotation(q[3:6]) @ jac[0:3] @ omega)
    for i in range(k + 1):
        jac = vs.point_jacobian(mb, q, i, mb.body(i).cg)
        np.testing.assert_allclose(kin.cg[i], jac, rtol=1e-13, atol=1e-12)
    for i, r in enumerate(thrusters):
        jac = vs.point_jacobian(mb, q, 0, r)
        np.testing.assert_allclose(kin.thrusters.jacobian[i], jac, rtol=0, atol=1e-14)
        np.testing.assert_allclose(kin.thrusters.velocity[i], jac[0:3] @ omega, atol=1e-14)
        np.testing.assert_allclose(
            kin.thrusters.position[i], vs.point_position(mb, q, 0, r), rtol=1e-14
        )


def test_crane_model_from_the_port_step_is_the_vessel_fixed_model():
    """On a moving, heeled vessel the port step's crane model is `crane_dynamics` at the
    plant's joint angles and rates: B and the chain depend on the joints alone."""
    model = reference_model(wire=True)
    mb, added = model.multibody, model.added_mass()
    q = jnp.array([30.0, -20.0, 0.7, 0.1, -0.06, 2.1, 0.8, 0.5, -0.3])
    omega = jnp.array([1.2, -0.4, 0.3, 0.05, -0.04, 0.07, 0.3, -0.2, 0.4])
    p = (vs.mass_matrix(mb, q) + added) @ omega

    @jax.jit
    def both(q, p):
        kin = ports.kinematics(mb, added, q, p, tip=model.tip, momentum_rate=False)
        return (
            crane_dynamics_from_kinematics(mb, kin, GRAVITY),
            crane_dynamics(mb, q[6:], kin.omega[6:], GRAVITY),
        )

    from_kin, fixed = both(q, p)
    for a, b in zip(from_kin, fixed, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-13, atol=1e-12 * np.abs(b).max())
    assert np.abs(fixed[1]).max() > 1e2  # the rates load the joints


def _primitives(jaxpr) -> set[str]:
    names = set()
    for eqn in jaxpr.eqns:
        names.add(eqn.primitive.name)
        for value in eqn.params.values():
            for sub in value if isinstance(value, tuple | list) else (value,):
                if isinstance(sub, jax.extend.core.ClosedJaxpr):
                    names |= _primitives(sub.jaxpr)
                elif isinstance(sub, jax.extend.core.Jaxpr):
                    names |= _primitives(sub)
    return names


def test_batched_solves_call_no_lapack():
    """ω = (B + B_A)⁻¹ p, the crane's ω̇_c and `acceleration_from_momentum_rate` under vmap:
    no LAPACK primitive in the trace (batched LAPACK can deadlock the CPU runtime), and
    the same numbers as one state at a time and as a dense LU."""
    model = reference_model(wire=True)
    mb, added = model.multibody, model.added_mass()
    key_q, key_w = jax.random.split(jax.random.key(1))
    q = 0.3 * jax.random.normal(key_q, (4, mb.n))
    omega = 0.2 * jax.random.normal(key_w, (4, mb.n))
    p = jax.jit(jax.vmap(lambda q, w: (vs.mass_matrix(mb, q) + added) @ w))(q, omega)
    tau = jnp.array([1e5, -2e5, 3e4])

    def one(q, p, w):
        kin = ports.kinematics(mb, added, q, p, tip=model.tip)
        accel = crane_acceleration(mb, q[6:], w[6:], tau)
        inertia = lambda qq: vs.mass_matrix(mb, qq) + added
        w_dot = multibody.acceleration_from_momentum_rate(inertia, q, w, kin.momentum_rate)
        return kin.omega, accel, w_dot

    batched = jax.jit(jax.vmap(one))
    assert not _primitives(jax.make_jaxpr(jax.vmap(one))(q, p, omega).jaxpr) & LAPACK
    out = batched(q, p, omega)
    np.testing.assert_allclose(out[0], omega, rtol=1e-11, atol=1e-13)
    single, dynamics = jax.jit(one), jax.jit(crane_dynamics)
    for i in range(q.shape[0]):
        for a, b in zip(out, single(q[i], p[i], omega[i]), strict=True):
            np.testing.assert_allclose(a[i], b, rtol=1e-12, atol=1e-14)
        b_c, c_w, g_c = dynamics(mb, q[i, 6:], omega[i, 6:])
        lu = np.linalg.solve(np.asarray(b_c), np.asarray(tau - c_w - g_c))
        np.testing.assert_allclose(out[1][i], lu, rtol=1e-11)


def test_power_at_every_port_balances():
    """ωᵀ (J_Pᵀ F_P) of each named contribution equals the power the subsystem's force
    delivers at its own port velocity: ν_Pᵀ F_P (vessel origin, thrusters), ẋ_tipᵀ F
    (wire, before the drives' feed-forward) and q̇_cᵀ τ_c (drives)."""
    loop, state = _loaded_loop()
    _, signals = jax.jit(lambda s: system.closed_loop_rhs(10.0, s, loop))(state)
    # Compiled, not op by op: each of their few hundred kernels would compile on its own.
    kin = jax.jit(
        lambda s: ports.kinematics(
            loop.plant.multibody,
            loop.plant.added_mass(),
            s.q,
            s.p,
            tip=loop.plant.tip,
            thruster_points=loop.dp.thrusters.position,
        )
    )(state)
    omega = np.asarray(kin.omega)
    qf = signals.quasi_forces
    nu = omega[0:6]
    hull = jax.jit(lambda q, w: hull_loads(loop.plant.hydro, loop.env, 10.0, q, w))(
        state.q, kin.omega
    )
    for name, wrench in zip(("restoring", "hydrodynamics", "waves", "drift"), hull, strict=True):
        np.testing.assert_allclose(omega @ getattr(qf, name), nu @ np.asarray(wrench), rtol=1e-9)
    thrust = np.asarray(loop.dp.thrusters.direction) * np.asarray(signals.thrust)[:, None]
    port_power = np.sum(np.asarray(kin.thrusters.velocity) * thrust)
    np.testing.assert_allclose(omega @ qf.thrusters, port_power, rtol=1e-9)
    # The drives' feed-forward cancels the load's joint rows: the wire's net power is
    # the tip power less that of the cancelled joint torques.
    force = np.asarray(signals.tip_force)
    joint_load = np.asarray(jax.jit(ports.tip_quasi_force)(kin, signals.tip_force))[6:]
    ff = float(loop.crane.load_feedforward)
    wire_power = np.asarray(kin.tip_velocity_ned) @ force - ff * omega[6:] @ joint_load
    np.testing.assert_allclose(omega @ qf.wire, wire_power, rtol=1e-9)
    drives = np.asarray(signals.crane_torque) + ff * joint_load
    np.testing.assert_allclose(omega @ qf.drives, omega[6:] @ drives, rtol=1e-9)
