"""The crane drives and the wire on the tip port, coupled to the floating vessel (§10–12).

Independent references: the hydrostatic moment balance of a box hull (heel and trim), the
energy balance of a passive run, finite differences for gradients.
"""

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vesselsim import ports
from vesselsim import reference as ref
from vesselsim.control.crane import CraneController, crane_drive, default_crane_controller
from vesselsim.hydro.model import Environment, hydro_quasi_force
from vesselsim.hydro.restoring import buoyancy_force
from vesselsim.kinematics import beta
from vesselsim.multibody import gravity_quasi_force, momentum_rate, point_position
from vesselsim.reference import default_dp_controller, reference_model, reference_wire
from vesselsim.simulate import ic_field_inertia
from vesselsim.system import VesselModel, initial_closed_loop_state, static_equilibrium
from vesselsim.wire import (
    PayloadParams,
    WireState,
    dissipation_rate,
    hanging_initial_state,
    node_properties,
    static_tip_force,
    tip_wire_derivative,
    top_force,
    wire_energy,
)

RHO, G = ref.RHO_WATER, ref.GRAVITY


# --- Heel and trim against the hydrostatic moment balance ----------------------------------


def _closed_form_heel_trim(payload_net_weight):
    """tan φ = M_roll / (ρ g ∇ GM_T), tan θ = M_pitch / (ρ g ∇ GM_L) for the box hull of
    MODEL.md §12, from the table's masses and the crane geometry at [90°, 30°, 30°]; the
    suspended load acts at the crane tip. Body axes: x fwd, y stbd, z down, origin on the
    design waterline; weights are point masses at their CGs."""
    length, beam, depth = ref.HULL_LENGTH, ref.HULL_BEAM, ref.HULL_DEPTH
    t0 = ref.DESIGN_DRAUGHT
    base_x, base_z = -35.0, -(depth - t0)
    luff = np.deg2rad(30.0)
    king_top = base_z - 7.0
    boom_end_y, boom_end_z = -15.0 * np.cos(luff), king_top - 15.0 * np.sin(luff)
    # (weight [N], x, y, z) of the vessel, king, boom, jib and the load at the tip.
    items = [
        (ref.VESSEL_MASS * G, 0.0, 0.0, -(6.0 - t0)),
        (10e3 * G, base_x, 0.0, base_z - 3.5),
        (6e3 * G, base_x, boom_end_y / 2, (king_top + boom_end_z) / 2),
        (3e3 * G, base_x, boom_end_y - 5.0, boom_end_z),
        (payload_net_weight, base_x, boom_end_y - 10.0, boom_end_z),
    ]
    w, x, y, z = (np.array(c) for c in zip(*items, strict=True))
    total = w.sum()
    draught = total / (RHO * G * length * beam)
    kb = draught / 2
    kg = t0 + np.sum(w * -z) / total  # keel to CG
    gm_t = kb + beam**2 / (12 * draught) - kg
    gm_l = kb + length**2 / (12 * draught) - kg
    heel = np.arctan(np.sum(w * y) / (total * gm_t))  # port (y < 0) down: φ < 0
    trim = np.arctan(-np.sum(w * x) / (total * gm_l))  # aft weight: bow up, θ > 0
    return heel, trim


def test_heel_and_trim_from_the_payload_match_the_hydrostatic_moment_balance():
    wire = reference_wire()
    pos, _ = hanging_initial_state(wire, jnp.array([0.0, 0.0, -19.38]), RHO, G)
    # Net weight of wire + payload hanging below the tip: the static top tension.
    net = float(
        top_force(wire, pos, jnp.zeros_like(pos), jnp.array([0.0, 0.0, -19.38]), jnp.zeros(3))[2]
    )
    q_unloaded = np.asarray(static_equilibrium(reference_model(wire=0.0)))
    q_loaded = np.asarray(static_equilibrium(reference_model(wire=True)))
    heel0, trim0 = _closed_form_heel_trim(0.0)
    heel1, trim1 = _closed_form_heel_trim(net)
    d_heel, d_trim = q_loaded[3] - q_unloaded[3], q_loaded[4] - q_unloaded[4]
    np.testing.assert_allclose(d_heel, heel1 - heel0, rtol=0.05)
    np.testing.assert_allclose(d_trim, trim1 - trim0, rtol=0.05)
    # MODEL.md §12 quotes about −2.1° for the payload alone.
    assert -2.4 < np.rad2deg(d_heel) < -1.9
    # Weights, buoyancy and the hanging load are vertical forces: at rest they leave no
    # surge, sway or yaw load on the heeled, trimmed vessel.
    model = reference_model(wire=True)
    mb, hydro = model.multibody, model.hydro
    q = jnp.asarray(q_loaded)
    zero = jnp.zeros(mb.n)
    tau = gravity_quasi_force(mb, q, G) + hydro_quasi_force(0.0, q, zero, (hydro, Environment()))
    force = static_tip_force(model.wire, model.tip_position(q), RHO, G)
    kin = ports.kinematics(mb, model.added_mass(), q, zero, tip=model.tip, momentum_rate=False)
    tau = np.asarray(tau + ports.tip_quasi_force(kin, force))
    weight = ref.VESSEL_MASS * G
    np.testing.assert_allclose(tau[[0, 1]], 0.0, atol=1e-9 * weight)
    np.testing.assert_allclose(tau[5], 0.0, atol=1e-9 * weight * ref.HULL_LENGTH)


def test_the_payload_is_a_parameter_and_half_of_it_heels_half_as_much():
    """A 50 t payload (`reference_payload(50e3)`, steel) heels the vessel by the closed-form
    moment balance of its own net weight: about half the 100 t heel (the wire's own
    weight, 0.6 t, is the same in both)."""
    q_unloaded = np.asarray(static_equilibrium(reference_model(wire=0.0)))
    heels = {}
    for mass in (50e3, 100e3):
        wire = reference_wire(payload=ref.reference_payload(mass))
        top = jnp.array([0.0, 0.0, -19.38])
        pos, _ = hanging_initial_state(wire, top, RHO, G)
        net = float(top_force(wire, pos, jnp.zeros_like(pos), top, jnp.zeros(3))[2])
        heel0, _ = _closed_form_heel_trim(0.0)
        heel1, _ = _closed_form_heel_trim(net)
        q = np.asarray(static_equilibrium(reference_model(wire=wire)))
        heels[mass] = q[3] - q_unloaded[3]
        np.testing.assert_allclose(heels[mass], heel1 - heel0, rtol=0.05)
    np.testing.assert_allclose(heels[50e3] / heels[100e3], 0.5, rtol=0.05)


# --- A lift without DP: vessel, crane and wire (the test's own assembly) -------------------


class Lift(eqx.Module):
    q: jax.Array
    p: jax.Array
    wire: WireState
    crane: object  # CraneState or None
    # (5,) ∫ P dt [J]: vessel buoyancy, vessel damping, wire drag + buoyancy, joint
    # dampers, wire element damping.
    work: jax.Array


def _lift_field(part):
    """The test's own assembly of vessel + crane + wire (no DP), split for IMEX."""

    def field(t, y, args):
        model, crane, spring = args
        mb, hydro, wire = model.multibody, model.hydro, model.wire
        calm = (hydro, Environment())
        inertia = ic_field_inertia(mb, hydro.added_mass_matrix(mb.n))
        omega = jnp.linalg.solve(inertia(y.q), y.p)
        ff = crane.load_feedforward if crane is not None else 0.0
        kin = ports.kinematics(
            mb,
            hydro.added_mass_matrix(mb.n),
            y.q,
            y.p,
            tip=model.tip,
            momentum_rate=part != "stiff",
        )
        top_pos, top_vel = kin.tip.position, kin.tip_velocity_ned
        common = (wire, y.wire, top_pos, top_vel, jnp.zeros(3), hydro.rho, hydro.g)
        zero = jax.tree_util.tree_map(jnp.zeros_like, y)
        if part == "stiff":
            d_wire, force = tip_wire_derivative(*common, part="stiff")
            tau_w = ports.tip_quasi_force(kin, force, ff)
            return eqx.tree_at(lambda s: (s.p, s.wire), zero, (tau_w, d_wire))
        d_wire, _ = tip_wire_derivative(*common, part="nonstiff")
        tau = gravity_quasi_force(mb, y.q, hydro.g) + hydro_quasi_force(t, y.q, omega, calm)
        d_crane, p_joints = None, jnp.zeros(())
        if crane is not None:
            tau_c, d_crane, _ = crane_drive(crane, mb, kin, y.crane, hydro.g)
            tau = tau.at[6:].add(tau_c)
        else:  # passive joint springs and dampers about the start pose
            stiffness, damping, q_ref = spring
            tau = tau.at[6:].add(-stiffness * (y.q[6:] - q_ref) - damping * omega[6:])
            p_joints = -jnp.sum(damping * omega[6:] ** 2)
        # Port powers for the energy account.
        nu = omega[0:6]
        buoy = buoyancy_force(hydro.hull, y.q, hydro.rho, hydro.g)
        p_buoy = nu @ buoy
        p_damp = nu @ (hydro_quasi_force(t, y.q, omega, calm)[0:6] - buoy)
        mass = _node_mass(wire, y.wire.pos)  # dry mass: the passive wire has no added mass
        weight = jnp.zeros_like(y.wire.pos).at[:, 2].set(wire.attached * mass * hydro.g)
        p_wire = jnp.sum((mass[:, None] * d_wire.vel - weight) * y.wire.vel)
        p_elements = -dissipation_rate(wire, y.wire.pos, y.wire.vel, top_pos, top_vel)
        d_work = jnp.stack([p_buoy, p_damp, p_wire, p_joints, p_elements])
        d_q = beta(y.q) @ omega
        d_p = momentum_rate(inertia, y.q, omega) + tau
        return Lift(d_q, d_p, d_wire, d_crane, d_work)

    return field


def _node_mass(wire, pos):
    return node_properties(wire, pos, RHO)[4]


def _passive_model():
    """The reference model with a wire whose nodes carry no added mass (a node's added mass
    changes as it crosses the surface, which makes ½ m v² no energy of the system)."""
    w = reference_wire()
    payload = PayloadParams(100e3, 100e3 / 7850.0, 5.5, 1.0, 0.0)
    wire = eqx.tree_at(
        lambda x: (x.added_mass_coefficient, x.payload), w, (jnp.array(0.0), payload)
    )
    base = reference_model()
    return VesselModel(base.multibody, base.hydro, wire, base.tip, base.crane_pose)


@eqx.filter_jit
def _solve_lift(y0, args, ts, rtol):
    terms = diffrax.MultiTerm(
        diffrax.ODETerm(_lift_field("explicit")), diffrax.ODETerm(_lift_field("stiff"))
    )
    return diffrax.diffeqsolve(
        terms,
        diffrax.KenCarp4(),
        ts[0],
        ts[-1],
        None,
        y0,
        args,
        saveat=diffrax.SaveAt(ts=ts),
        stepsize_controller=diffrax.PIDController(rtol=rtol, atol=rtol),
        max_steps=100_000,
    ).ys


def _stored_energy(model, spring, y):
    """Kinetic (IC-field incl. added mass) + rigid-body gravity −Σ m g z_cg + wire
    (kinetic, elastic, gravity) + joint springs [J]."""
    mb = model.multibody
    omega = jnp.linalg.solve(ic_field_inertia(mb, model.hydro.added_mass_matrix(mb.n))(y.q), y.p)
    potential = -mb.vessel.mass * G * point_position(mb, y.q, 0, mb.vessel.cg)[2]
    for i, link in enumerate(mb.links):
        potential = potential - link.body.mass * G * point_position(mb, y.q, i + 1, link.body.cg)[2]
    top_pos = model.tip_position(y.q)
    wire = wire_energy(model.wire, y.wire.pos, y.wire.vel, top_pos, G)
    springs = 0.5 * jnp.sum(spring[0] * (y.q[6:] - spring[2]) ** 2)
    return 0.5 * omega @ y.p + potential + wire + springs


@pytest.mark.slow  # ~2 min: a tight-tolerance IMEX solve of its own
def test_passive_energy_balance_of_vessel_crane_and_wire():
    """No controllers: the stored energy (kinetic of IC-field and wire, elastic, gravity,
    joint springs) changes by the work of buoyancy minus what hydrodynamic damping, drag,
    the joint dampers and the wire's element damping dissipate. Free vessel in calm water,
    joints on passive springs at the start pose (the crane sags under the load), the
    wire pulled up to 1 m aside and the vessel heeled 2° at t = 0."""
    model = _passive_model()
    mb = model.multibody
    q0 = static_equilibrium(model).at[3].add(np.deg2rad(2.0))
    top = model.tip_position(q0)
    pos, vel = hanging_initial_state(model.wire, top, RHO, G)
    pos = pos.at[:, 1].add(jnp.linspace(0.2, 1.0, pos.shape[0]))
    spring = (jnp.full(3, 1e9), jnp.full(3, 5e7), q0[6:])
    y0 = Lift(q0, jnp.zeros(mb.n), WireState(pos, vel), None, jnp.zeros(5))
    ys = _solve_lift(y0, (model, None, spring), jnp.array([0.0, 10.0]), 1e-7)
    y1 = jax.tree_util.tree_map(lambda x: x[-1], ys)
    change = float(_stored_energy(model, spring, y1) - _stored_energy(model, spring, y0))
    work = np.asarray(y1.work)
    assert np.all(work[1:] <= 0.0)  # damping, drag, dampers only dissipate
    scale = np.abs(work).sum()
    assert scale > 1e5  # the motion is real: hundreds of kJ flow through the ports
    np.testing.assert_allclose(change, work.sum(), rtol=0, atol=1e-5 * scale)


# --- Crane controller in the loop ------------------------------------------------------------


def test_crane_controller_starts_in_equilibrium_with_the_load():
    """At the static pose the integral state holds what the drive model does not know, so
    the initial joint accelerations vanish: the crane does not sag at t = 0."""
    model = reference_model(wire=True)
    ctrl = default_dp_controller()
    q0 = initial_closed_loop_state(model, ctrl).q
    crane = default_crane_controller(model.multibody, q0[6:], load_feedforward=0.3)
    state = initial_closed_loop_state(model, ctrl, q0, crane)
    from vesselsim.system import ClosedLoop, closed_loop_vector_field

    d = closed_loop_vector_field(0.0, state, ClosedLoop(model, Environment(), ctrl, crane))
    load_scale = 1e7  # N·m, the payload's torque on the luff joint
    assert np.max(np.abs(np.asarray(d.p[6:]))) < 1e-6 * load_scale
    assert np.max(np.abs(np.asarray(d.wire.vel))) < 1e-6


def test_bad_crane_and_wire_inputs_raise():
    model = reference_model(wire=True)
    ctrl = default_dp_controller()
    q0 = initial_closed_loop_state(model, ctrl).q
    top = model.tip_position(q0)
    pos, vel = hanging_initial_state(model.wire, top, RHO, G)
    with pytest.raises(ValueError, match="does not belong to this crane tip"):
        initial_closed_loop_state(model, ctrl, q0, None, WireState(pos + 30.0, vel))
    with pytest.raises(ValueError, match="unreachable crane reference q_ref"):
        default_crane_controller(model.multibody, q0[6:] + 1.0, upper=q0[6:] + 0.5)
    crane = default_crane_controller(model.multibody, q0[6:])
    with pytest.raises(ValueError, match="load_feedforward"):
        CraneController(crane.reference, crane.setpoint, crane.gains, 1.5)
    with pytest.raises(ValueError, match="wire must be a WireParams"):
        VesselModel(model.multibody, model.hydro, wire="steel")


# --- Gradients through the coupled vessel + crane + wire -----------------------------------

GRAD_DT, GRAD_STEPS = 0.01, 200  # 2 s at a fixed step: AD and FD see the same discrete map


def _lift_cost(theta, model, crane, y0):
    """Joint tracking error and payload motion over 2 s, from a swinging start.

    theta = [payload mass scale, wire damping ratio, K_p (3), K_I (3)] as multipliers of
    the defaults (array leaves, differentiated).
    """
    wire = eqx.tree_at(
        lambda w: (w.payload.mass, w.damping_ratio),
        model.wire,
        (model.wire.payload.mass * theta[0], theta[1]),
    )
    gains = eqx.tree_at(
        lambda g: (g.kp, g.ki),
        crane.gains,
        (crane.gains.kp * theta[2:5], crane.gains.ki * theta[5:8]),
    )
    model = eqx.tree_at(lambda m: m.wire, model, wire)
    crane = eqx.tree_at(lambda c: c.gains, crane, gains)
    terms = diffrax.MultiTerm(
        diffrax.ODETerm(_lift_field("explicit")), diffrax.ODETerm(_lift_field("stiff"))
    )
    solver = diffrax.KenCarp4(root_finder=diffrax.VeryChord(rtol=1e-8, atol=1e-8))
    ts = jnp.linspace(0.0, GRAD_DT * GRAD_STEPS, 11)
    ys = diffrax.diffeqsolve(
        terms,
        solver,
        0.0,
        ts[-1],
        GRAD_DT,
        y0,
        (model, crane, None),
        saveat=diffrax.SaveAt(ts=ts),
        max_steps=GRAD_STEPS + 1,
    ).ys
    joint_error = ys.q[:, 6:] - crane.setpoint[None, :]
    swing = ys.wire.pos[:, -1, :2] - y0.wire.pos[-1, :2][None, :]
    return jnp.sum(joint_error**2) * 1e4 + jnp.sum(swing**2) + jnp.sum(ys.crane.integral**2)


@pytest.mark.slow  # ~2–3 min: reverse mode through an IMEX solve with implicit stages
def test_gradients_wrt_payload_wire_damping_and_crane_gains_match_finite_differences():
    model = reference_model(wire=reference_wire(smooth=True))
    mb = model.multibody
    q0 = static_equilibrium(model)
    crane = default_crane_controller(mb, q0[6:], smooth=True)
    top = model.tip_position(q0)
    pos, vel = hanging_initial_state(model.wire, top, RHO, G)
    pos = pos.at[:, 1].add(jnp.linspace(0.1, 0.5, pos.shape[0]))
    from vesselsim.control.crane import crane_initial_state

    y0 = Lift(
        q0,
        jnp.zeros(mb.n),
        WireState(pos, vel),
        crane_initial_state(q0[6:]),
        jnp.zeros(5),
    )
    theta = jnp.array([1.0, 2.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0])
    cost = eqx.filter_jit(_lift_cost)
    grad = np.asarray(eqx.filter_jit(jax.grad(_lift_cost))(theta, model, crane, y0))
    assert np.all(np.isfinite(grad)) and np.all(grad != 0.0)
    for i in range(theta.shape[0]):
        h = 1e-4 * float(theta[i])
        fd = (
            float(cost(theta.at[i].add(h), model, crane, y0))
            - float(cost(theta.at[i].add(-h), model, crane, y0))
        ) / (2 * h)
        np.testing.assert_allclose(grad[i], fd, rtol=1e-3, err_msg=f"theta[{i}]")
