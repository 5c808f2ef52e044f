"""The model: the plant, its controllers, the state and the vector fields (MODEL.md §2–13).

The plant (`VesselModel`) is the rigid multibody IC-field of vessel + crane with every
other subsystem on its ports: hydrostatics, hydrodynamics, waves and drift on the vessel
origin, gravity on every CG, thrusters on the hull, the lumped wire and payload on the
crane tip, the crane drives on the joints. `ClosedLoop` adds the environment, the DP
chain (`DPController`: thrusters, thrust control, allocation, reference model, PID,
observer) and the crane drives; it is the `args` of every solve.

One evaluation of the right-hand side (`closed_loop_rhs`) is a pipeline of stages (see
`ports`), each a named function that reads the port step and returns a typed output:

1. `loop_kinematics`: ω = B⁻¹ p, frames, B, f_p and every port, once;
2. `dp_command`: measurement → reference model → DP PID → observer → allocation (the
   controllers see the measured [N, E, ψ] and their own states, never the true state);
3. `thruster_stage`, `hull_loads`, `crane_drives` (dispatched on the crane's type at
   trace time: a `CraneController`, a `JointHold` or None), `wire_stage` (and its
   `winch_stage`), `wind_loads`: each returns its port force and its state derivative;
4. `ports.quasi_forces` applies Jᵀ once to the `ports.Forces`; ṗ = f_p + their sum,
   q̇ = β ω; `loop_signals` names what the stages computed.

`Signals` carries every named contribution (`quasi_forces`), so "what did the waves do"
is `run.signals.quasi_forces.waves`.

Stiffness and the IMEX split, defined once (`stiff_terms`, `STIFF_BLOCKS`): the wire's
element forces (on its nodes and on the crane tip, real eigenvalues down to −10⁴ s⁻¹),
the crane drives' rate feedback (`joint_damping`, ≈ −21 s⁻¹) and each thruster's local
loop (`thruster_local_derivative`, ≈ −25 s⁻¹) are stiff, each a function of its port
velocities (`StiffPorts`); everything else is not. `closed_loop_explicit_field` is the
model without them, `closed_loop_stiff_field` them through the port step's Jᵀ, and
`vesselsim.solver.WireIMEX` takes the same terms implicitly through its stage's port maps.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from . import ports
from . import validation as check
from .control.allocation import ThrustAllocation, allocate_saturated
from .control.crane import CraneController, CraneState, crane_drive, crane_initial_state
from .control.dp import DPParams, dp_derivative
from .control.observer import (
    ObserverParams,
    ObserverState,
    observer_derivative,
    observer_initial_state,
)
from .control.reference_filter import (
    ReferenceFilterParams,
    ReferenceState,
    StepSchedule,
    reference_filter_derivative,
    reference_initial_state,
    schedule_value,
)
from .control.thrust_control import (
    ThrustControlGains,
    thrust_controller_derivative,
    torque_limit,
)
from .control.winch import (
    PayoutPlan,
    WinchControlState,
    WinchGains,
)
from .control.wind_feedforward import (
    WindFeedforward,
    feedforward_force,
    filter_rate,
    measured_wind,
)
from .hydro.kinematics import water_motion
from .hydro.model import Environment, Hydrodynamics, hull_loads
from .hydro.restoring import buoyancy_force
from .kinematics import beta
from .multibody import (
    Multibody,
    check_coordinates,
    gravity_quasi_force,
    inertial_to_body,
    mass_matrix,
    point_position,
    point_quasi_force,
)
from .programs import stored_program
from .thrusters import (
    ThrusterParams,
    shaft_power,
    thruster_forces,
    thruster_state_derivative,
)
from .winch import (
    WinchParams,
    WinchState,
    holding_integral,
    paid_out,
    payout_force,
    winch_rates,
)
from .wind.field import wind_speed, wind_velocity
from .wind.loads import Windage, crane_wind_forces, hull_wind_load
from .wire import (
    WireParams,
    WireState,
    elastic_loads,
    static_tip_force,
    tip_loads,
    top_force,
    wire_derivative,
    wire_initial_state,
)

# --- The plant ----------------------------------------------------------------------


class VesselModel(eqx.Module):
    """The vessel + crane multibody, the hydrodynamics of its hull and the crane wire.

    wire: the wire and payload on the crane tip (`WireParams`), or None (no wire at all).
        Its `attached` leaf switches the load on (1) and off (0) inside one vmap batch.
    tip: (3,) the crane tip [m] in the frame of the last link (the wire's port); needed
        with a wire.
    crane_pose: (k,) the crane's joint coordinates at the start of a run [rad or m]
        (default 0): the pose statics and initial states are found at.
    windage: what the wind acts on (`vesselsim.wind.Windage`: the hull and the crane
        links), or None; loads arise only in an `Environment` with a wind.
    """

    multibody: Multibody
    hydro: Hydrodynamics
    wire: WireParams | None
    tip: Float[Array, "3"] | None
    crane_pose: Float[Array, " k"]
    windage: Windage | None

    def __init__(self, multibody, hydro, wire=None, tip=None, crane_pose=None, windage=None):
        self.multibody = multibody
        self.hydro = hydro
        k = multibody.n_joints
        self.crane_pose = jnp.zeros(k) if crane_pose is None else jnp.asarray(crane_pose, float)
        check.check_shape("crane_pose", self.crane_pose, (k,))
        check.check_finite("crane_pose", self.crane_pose)
        if wire is not None:
            if not isinstance(wire, WireParams):
                raise ValueError(f"wire must be a WireParams or None, got {type(wire).__name__}")
            if multibody.n_joints == 0:
                raise ValueError("a wire needs a crane: the multibody has no joints")
            if tip is None:
                raise ValueError("a wire needs the crane tip: give tip (3,) in the last link [m]")
        self.wire = wire
        self.tip = None if tip is None else jnp.asarray(tip, dtype=float)
        if self.tip is not None:
            check.check_shape("tip", self.tip, (3,))
            check.check_finite("tip", self.tip)
        if windage is not None and not isinstance(windage, Windage):
            raise ValueError(f"windage must be a Windage or None, got {type(windage).__name__}")
        if windage is not None and windage.crane is not None:
            got = np.shape(windage.crane.area)[-1]
            if got != k:
                raise ValueError(f"windage.crane must have one member per joint ({k}), got {got}")
        self.windage = windage

    @property
    def n(self) -> int:
        return self.multibody.n

    def added_mass(self) -> Float[Array, "n n"]:
        """B_A (n, n): the hull's added mass, zero on the crane joints (§6)."""
        return self.hydro.added_mass_matrix(self.n)

    def tip_position(self, q: Float[Array, " n"]) -> Float[Array, "3"]:
        """NED position [m] of the crane tip at pose q."""
        return point_position(self.multibody, q, self.multibody.n_joints, self.tip)


class JointHold(eqx.Module):
    """Crane joints held by their drives: gravity compensation plus a PD spring to `reference`.

    τ_j = −g_j(q) − K (q_j − q_ref) − D q̇_j, with g_j the joint part of the weights'
    quasi-force, so the crane stands still on a vessel at rest. stiffness [N·m/rad],
    damping [N·m·s/rad], reference [rad]; each shape (k,).
    """

    stiffness: Float[Array, " k"]
    damping: Float[Array, " k"]
    reference: Float[Array, " k"]


def default_joint_hold(model: VesselModel, reference, natural_frequency=3.0) -> JointHold:
    """A critically damped hold at `natural_frequency` [rad/s] on each joint's own inertia."""
    mb = model.multibody
    reference = jnp.asarray(reference, dtype=float)
    q = jnp.zeros(mb.n).at[6:].set(reference)
    inertia = jnp.diag(mass_matrix(mb, q))[6:]
    return JointHold(natural_frequency**2 * inertia, 2.0 * natural_frequency * inertia, reference)


def joint_hold_torque(hold: JointHold, q, omega, gravity_joints) -> Float[Array, " k"]:
    """Torques (k,) of the `JointHold` drives; `gravity_joints` (k,) are the joint rows of
    the weights' quasi-force at q."""
    return -gravity_joints - hold.stiffness * (q[6:] - hold.reference) - hold.damping * omega[6:]


def free_floating_force(t, q, omega, args) -> Float[Array, " n"]:
    """`QuasiForce` of the free-floating vessel: args = (model, env, hold or None)."""
    model, env, hold = args
    mb = model.multibody
    tau = ports.vessel_wrench(q.shape[0], sum(hull_loads(model.hydro, env, t, q, omega)))
    if hold is not None:
        weight = gravity_quasi_force(mb, q, model.hydro.g)[6:]
        tau = tau.at[6:].add(joint_hold_torque(hold, q, omega, weight))
    return tau


# --- The controllers and the closed loop --------------------------------------------


class DPController(eqx.Module):
    """Thrusters and the whole DP control chain; every gain is an array leaf.

    `start` (3,) is the set-point before the schedule's first step [N m, E m, ψ rad].
    `smooth` (static) selects the smooth saturations of the DP chain, for gradients (the
    wire's slack law is the wire's own, `WireParams.smooth`). `wind`: the wind
    feed-forward (`vesselsim.control.wind_feedforward`), or None for none.
    """

    thrusters: ThrusterParams
    thrust_gains: ThrustControlGains
    allocation: ThrustAllocation
    reference: ReferenceFilterParams
    schedule: StepSchedule
    start: Float[Array, "3"]
    dp: DPParams
    observer: ObserverParams
    smooth: bool = eqx.field(static=True, default=False)
    wind: WindFeedforward | None = None


class WinchLoop(eqx.Module):
    """A winch on the crane tip paying out the plant's wire, and its controller
    (`vesselsim.winch`, `vesselsim.control.winch`): the drum and drive, the gains and the
    payout plan. The wire's length is then the state's payout, not `plant.wire.length`."""

    params: WinchParams
    gains: WinchGains
    plan: PayoutPlan
    smooth: bool = eqx.field(static=True, default=False)


class ClosedLoop(eqx.Module):
    """Everything a closed-loop solve reads besides its state: its `args`.

    plant: the `VesselModel`. env: the sea and current. dp: the `DPController`.
    crane: a `CraneController` (eq. 99 + 110), a `JointHold`, or None (free joints).
    noise: a measurement-noise interpolation of [N, E, ψ] (`measurement_noise`) or None.
    winch: a `WinchLoop` (the plant must have a wire), or None for a fixed wire length.
    """

    plant: VesselModel
    env: Environment
    dp: DPController
    crane: CraneController | JointHold | None = None
    noise: diffrax.LinearInterpolation | None = None
    winch: WinchLoop | None = None


def stage_wire(loop: ClosedLoop, state) -> WireParams | None:
    """The plant's wire as `state` has it: paid out to the winch's length at its payout
    speed, or the plant's own (fixed length, or no wire)."""
    if loop.winch is None or loop.plant.wire is None:
        return loop.plant.wire
    w = state.winch
    return paid_out(loop.plant.wire, w.length, loop.winch.params.drum_radius * w.drum_speed)


def stage_loop(loop: ClosedLoop, state) -> ClosedLoop:
    """`loop` with its plant's wire `stage_wire(loop, state)`: what the wire's implicit
    solve of one stage reads (the winch's states are explicit, so a stage's are known)."""
    if loop.winch is None:
        return loop
    return eqx.tree_at(lambda lp: lp.plant.wire, loop, stage_wire(loop, state))


class ClosedLoopState(eqx.Module):
    """Everything that integrates. Shapes: n = 6 + k DOFs, m thrusters."""

    q: Float[Array, " n"]  # generalised coordinates [m, rad]
    p: Float[Array, " n"]  # quasi-momentum of the IC-field (added mass included)
    shaft_speed: Float[Array, " m"]  # ω_p [rad/s]
    duct_speed: Float[Array, " m"]  # u_a [m/s]
    thrust_integral: Float[Array, " m"]  # ∫ e_T dt [N·s]
    reference: ReferenceState  # x_d, ẋ_d (N, E, ψ)
    dp_integral: Float[Array, "3"]  # ∫ e dt, NED [m·s, m·s, rad·s]
    observer: ObserverState
    energy: Float[Array, ""]  # ∫ Σ |P_i| dt [J]
    saturated_time: Float[Array, " m"]  # time each thruster spent at its torque limit [s]
    crane: CraneState | None = None  # crane reference model and PI integral (k,)
    wire: WireState | None = None  # wire nodes 1..N_e (N_e, 3), NED
    winch: WinchState | None = None  # payout, drum speed, drive torque, energies
    winch_control: WinchControlState | None = None  # payout reference, PI, tip heave
    wind_filter: Array | None = None  # the DP's low-passed measured wind (2,) NED [m/s]


class Signals(eqx.Module):
    """What a right-hand side computes on the way, for outputs and plots (per time)."""

    omega: Array  # quasi-velocities (n,)
    eta_d: Array  # reference x_d (3,)
    eta_d_dot: Array  # (3,)
    eta_hat: Array  # observer η̂ (3,)
    nu_hat: Array  # observer ν̂ (3,)
    measurement: Array  # y (3,)
    tau_command: Array  # τ_c body (3,)
    thrust_command: Array  # T_c (m,)
    thrust: Array  # T (m,)
    motor_torque: Array  # Q_m (m,)
    power: Array  # P = Q_m ω_p (m,)
    saturated: Array  # 1 where Q_m is at its limit (m,)
    quasi_forces: ports.QuasiForces  # every subsystem's J_Pᵀ F_P (n,) each
    crane_reference: Array | None = None  # q_cd (k,) [rad]
    crane_torque: Array | None = None  # drive torques τ_c (k,) [N·m], feed-forward included
    tip_position: Array | None = None  # crane tip, NED (3,) [m]
    tip_force: Array | None = None  # force of the wire on the tip, NED (3,) [N]
    tension: Array | None = None  # element tensions T_1..T_N_e (N_e,) [N]
    payout_reference: Array | None = None  # the compensated payout reference l_r − h [m]
    tip_heave_rate: Array | None = None  # the tip's measured vertical velocity, NED [m/s]
    drum_power: Array | None = None  # τ ω of the winch drive [W] (+ motoring)
    line_force: Array | None = None  # F_l, the wire's pull on the drum's payout [N]
    wind_speed: Array | None = None  # the true wind speed at 10 m, gusts included [m/s]
    wind_force: Array | None = None  # the wind on hull and crane, vessel rows [X, Y, N]
    wind_feedforward: Array | None = None  # τ_ff body (3,) [N, N, N·m]
    measured_wind: Array | None = None  # the DP's filtered wind m (2,) NED [m/s]


def _smooth_flag(x, smooth):
    return jax.nn.sigmoid(50.0 * x) if smooth else jnp.where(x > 0, 1.0, 0.0)


def closed_loop_pose(loop: ClosedLoop, q: Float[Array, " n"]) -> ports.Pose:
    """The port step's `ports.Pose` of the plant at q (n,), with the tip port where the
    plant has a wire."""
    plant = loop.plant
    tip = plant.tip if plant.wire is not None else None
    return ports.pose(plant.multibody, plant.added_mass(), q, tip)


def crane_windage(loop: ClosedLoop):
    """The plant's crane windage where the wind blows on it, else None."""
    plant = loop.plant
    if loop.env.wind is None or plant.windage is None or plant.multibody.n_joints == 0:
        return None
    return plant.windage.crane


def loop_kinematics(
    loop: ClosedLoop, state: ClosedLoopState, at_pose=None, *, momentum_rate: bool = True
) -> ports.Kinematics:
    """The port step of the closed loop at `state`: ω, f_p (unless `momentum_rate` is
    False: the stiff part needs none) and every port the model reads, once: the crane tip
    with a wire, the thrusters, and with f_p the crane links where the wind blows on them.
    at_pose: `closed_loop_pose(loop, state.q)` where the caller already has it."""
    plant = loop.plant
    crane_wind = crane_windage(loop) if momentum_rate else None
    return ports.kinematics(
        plant.multibody,
        plant.added_mass(),
        state.q,
        state.p,
        tip=plant.tip if plant.wire is not None else None,
        thruster_points=loop.dp.thrusters.position,
        momentum_rate=momentum_rate,
        at_pose=at_pose,
        link_points=None if crane_wind is None else crane_wind.center,
        link_axes=None if crane_wind is None else crane_wind.axis,
    )


def wind_loads(loop: ClosedLoop, t, kin: ports.Kinematics):
    """(hull (6,) [N, N·m] at the vessel origin, crane links (k, 3) [N], both body axes)
    of the wind at time t [s], from each port's velocity relative to the air; (None, None)
    without a wind or a windage."""
    wind, windage = loop.env.wind, loop.plant.windage
    if wind is None or windage is None:
        return None, None
    rot, nu = kin.rotation, kin.omega[0:3]
    # The hull's coefficients refer to the wind at 10 m.
    hull_air = rot.T @ wind_velocity(wind, t) - nu
    hull = hull_wind_load(windage.hull, hull_air[0:2])
    crane = None
    if kin.links is not None:
        heights = -kin.links.position[:, 2]
        air = wind_velocity(wind, t, heights) @ rot - kin.links.velocity
        crane = crane_wind_forces(windage.crane, air, kin.link_axes, windage.hull.air_density)
    return hull, crane


class DPCommand(eqx.Module):
    """The DP chain's outputs and state rates at one time: measurement y (3,), reference
    and observer outputs, τ_c (3,) [N, N, N·m] and the allocated thrusts T_c (m,) [N]."""

    measurement: Array
    reference: Any
    observer: Any
    tau: Array
    thrust: Array
    d_reference: ReferenceState
    d_dp: Array
    d_observer: ObserverState
    feedforward: Array | None = None
    d_wind_filter: Array | None = None


def dp_command(loop: ClosedLoop, t, state: ClosedLoopState) -> DPCommand:
    """Measurement → reference model → DP PID → observer → allocation at time t [s].

    The controllers see the measured [N, E, ψ] and their own states, never the true state.
    With a wind feed-forward (`DPController.wind`), τ_ff of the filtered measured wind is
    added to the PID's command: the observer and allocation see the sum.
    """
    ctrl, q = loop.dp, state.q
    y = jnp.stack([q[0], q[1], q[5]])
    if loop.noise is not None:
        y = y + loop.noise.evaluate(t)
    ref_out, d_reference = reference_filter_derivative(
        ctrl.reference, state.reference, schedule_value(ctrl.schedule, t, ctrl.start, ctrl.smooth)
    )
    tau_c, d_dp = dp_derivative(
        ctrl.dp, state.dp_integral, ref_out.x, ref_out.dx, state.observer.eta, state.observer.nu
    )
    tau_ff = d_filter = None
    if ctrl.wind is not None:
        tau_ff = feedforward_force(ctrl.wind, state.wind_filter, y[2])
        measured = measured_wind(ctrl.wind, loop.env.wind, t)
        d_filter = filter_rate(ctrl.wind, state.wind_filter, measured)
        tau_c = tau_c + tau_ff
    obs_out, d_observer = observer_derivative(ctrl.observer, state.observer, y, tau_c)
    thrust_cmd = allocate_saturated(ctrl.allocation, tau_c, smooth=ctrl.smooth)
    return DPCommand(
        y, ref_out, obs_out, tau_c, thrust_cmd, d_reference, d_dp, d_observer, tau_ff, d_filter
    )


# --- The IMEX split: what is stiff ----------------------------------------------------
#
# The one definition of the split. The stiff terms, each a function of its port
# velocities (`StiffPorts`):
#
#   term                                         ports and state blocks it moves
#   the wire's element forces (elastic, damping) the tip port (F); wire nodes (ẋ = v, ẍ)
#   the crane drives' rate feedback −K_d q̇_c     the joint port (τ_d)
#   each thruster's local loop                   shaft_speed, duct_speed, thrust_integral
#
# Everything else is explicit, the winch's drum and drive among them. `stiff_terms`
# evaluates the stiff terms; `closed_loop_rhs(part="explicit")` is the model without
# them; `closed_loop_stiff_field` maps them through the port step's Jᵀ, and
# `vesselsim.solver.WireIMEX` through its stage's port maps (`solver.PortCoupling`).

#: The state blocks with a stiff rate (`stiff_state_rates`); the stiff rate of every
#: other block is zero.
STIFF_BLOCKS = ("p", "wire", "shaft_speed", "duct_speed", "thrust_integral")


class StiffPorts(eqx.Module):
    """The port velocities the stiff terms read (and the tip's position: no stiff term
    moves q, so it is known wherever they are evaluated).

    tip_position, tip_velocity: (3,) the crane tip, NED [m, m/s]; None without a wire.
    joint_rates: (k,) q̇_c [rad/s or m/s]. inflow: (m,) u_T, each thruster's speed through
    the water along its axis [m/s] (`thruster_inflow`).
    """

    tip_position: Float[Array, "3"] | None
    tip_velocity: Float[Array, "3"] | None
    joint_rates: Float[Array, " k"]
    inflow: Float[Array, " m"] | None


class StiffTerms(eqx.Module):
    """The stiff terms at one state (`stiff_terms`).

    tip_force: (3,) the wire's element 1 on the tip, NED [N] (None without a wire); its
        joint rows are net of the drives' load feed-forward once mapped (`load_feedforward`).
    drive_torque: (k,) τ_d = −K_d q̇_c on the joint port [N·m or N].
    wire: the nodes' (ẋ = v, elastic and damping accelerations), or None.
    thrusters: (3, m) (ω̇_p, u̇_a, ż) of the thrusters' local loops, or None where not
        evaluated (`stiff_port_terms`).
    """

    tip_force: Float[Array, "3"] | None
    drive_torque: Float[Array, " k"]
    wire: WireState | None
    thrusters: Float[Array, "3 m"] | None

    def port_forces(self) -> Float[Array, " m0"]:
        """φ = [F, τ_d] (3 + k with a wire, else k): the port forces, in the order of
        `solver.PortCoupling`'s port velocities."""
        if self.tip_force is None:
            return self.drive_torque
        return jnp.concatenate([self.tip_force, self.drive_torque])


@functools.singledispatch
def joint_damping(crane, k: int) -> Float[Array, " k"]:
    """The crane drives' rate-feedback gains (k,) [N·m·s/rad]: K_d of a `CraneController`,
    the damping of a `JointHold`, zero without drives (crane None).

    Why it is singled out: the drives are tuned on the joints' vessel-fixed inertia, but a
    joint on the floating vessel has a smaller effective inertia, so −K_d q̇_c puts a real
    eigenvalue near −21 s⁻¹ on the reference crane, five times faster than anything else
    of the explicit part. An explicit stage would be limited by it to steps of ≈ 0.15 s;
    the IMEX solver takes it implicitly (`vesselsim.solver`).
    """
    raise TypeError(_crane_type_error(crane))


@joint_damping.register(CraneController)
def _controller_damping(crane: CraneController, k: int):
    return crane.gains.kd


@joint_damping.register(JointHold)
def _hold_damping(crane: JointHold, k: int):
    return crane.damping


@joint_damping.register(type(None))
def _no_damping(crane, k: int):
    return jnp.zeros(k)


def _crane_type_error(crane) -> str:
    return f"crane must be a CraneController, a JointHold or None, got {type(crane).__name__}"


def drive_damping_torque(crane, joint_rates: Float[Array, " k"]) -> Float[Array, " k"]:
    """τ_d = −K_d q̇_c (k,) [N·m]: the drives' stiff rate feedback at joint rates (k,)."""
    return -joint_damping(crane, joint_rates.shape[0]) * joint_rates


def without_rate_feedback(crane, torque: Float[Array, " k"], joint_rates) -> Float[Array, " k"]:
    """Drive torques `torque` (k,) [N·m] less their stiff rate feedback
    (`drive_damping_torque` at joint rates (k,)): τ + K_d q̇_c, the explicit part's."""
    return torque + joint_damping(crane, joint_rates.shape[0]) * joint_rates


@functools.singledispatch
def load_feedforward(crane) -> Array | float:
    """The share of the measured tip load the crane drives feed forward: a
    `CraneController`'s `load_feedforward`, 0 for a `JointHold` or free joints."""
    raise TypeError(_crane_type_error(crane))


@load_feedforward.register(CraneController)
def _controller_feedforward(crane: CraneController):
    return crane.load_feedforward


@load_feedforward.register(JointHold)
@load_feedforward.register(type(None))
def _no_feedforward(crane):
    return 0.0


def stiff_port_terms(loop: ClosedLoop, wire: WireState | None, at: StiffPorts) -> StiffTerms:
    """The stiff terms on the multibody's ports and the wire nodes (`StiffTerms` without
    its thrusters): the wire's elastic and damping loads at nodes `wire` (one pass over the
    elements, `wire.elastic_loads`) and the drives' rate feedback.

    loop: as `stage_loop` gives it (its plant's wire at the state's payout)."""
    torque = drive_damping_torque(loop.crane, at.joint_rates)
    params = loop.plant.wire
    if params is None:
        return StiffTerms(None, torque, None, None)
    acc, force, _ = elastic_loads(
        params, wire.pos, wire.vel, at.tip_position, at.tip_velocity, loop.plant.hydro.rho
    )
    return StiffTerms(force, torque, WireState(wire.vel, acc), None)


def thruster_rates(loop: ClosedLoop, x: Float[Array, "3 m"], thrust_cmd, inflow):
    """(ω̇_p, u̇_a, ż) stacked (3, m): the thrusters' stiff local loops at their states
    x = (ω_p, u_a, z) (3, m), commands T_c (m,) [N] and inflows u_T (m,) [m/s]
    (`thruster_local_derivative`)."""
    (d_shaft, d_duct), (_, d_integral) = thruster_local_derivative(
        loop, x[0], x[1], x[2], thrust_cmd, inflow
    )
    return jnp.stack([d_shaft, d_duct, d_integral])


def thruster_states(state: ClosedLoopState) -> Float[Array, "3 m"]:
    """The thrusters' stiff states (ω_p, u_a, z) of `state`, stacked (3, m)."""
    return jnp.stack([state.shaft_speed, state.duct_speed, state.thrust_integral])


def stiff_terms(loop: ClosedLoop, state: ClosedLoopState, at: StiffPorts, thrust_cmd):
    """Every stiff term at `state` and port velocities `at`, thrust commands T_c (m,) [N]
    (`StiffTerms`; loop as in `stiff_port_terms`)."""
    terms = stiff_port_terms(loop, state.wire, at)
    rates = thruster_rates(loop, thruster_states(state), thrust_cmd, at.inflow)
    return dataclasses.replace(terms, thrusters=rates)


def stiff_state_rates(state: ClosedLoopState, terms: StiffTerms, momentum_rate) -> ClosedLoopState:
    """The stiff part's d(state)/dt: `momentum_rate` (n,) on p (the stiff port forces
    through the caller's port maps), the wire's and thrusters' rates of `terms`, zero on
    every block not in `STIFF_BLOCKS`."""
    x = terms.thrusters
    rates = {
        "p": momentum_rate,
        "wire": terms.wire,
        "shaft_speed": x[0],
        "duct_speed": x[1],
        "thrust_integral": x[2],
    }
    names = [name for name in STIFF_BLOCKS if getattr(state, name) is not None]
    zeros = jax.tree_util.tree_map(jnp.zeros_like, state)
    return eqx.tree_at(
        lambda s: tuple(getattr(s, name) for name in names),
        zeros,
        tuple(rates[name] for name in names),
    )


def stiff_ports(loop: ClosedLoop, kin: ports.Kinematics) -> StiffPorts:
    """The `StiffPorts` of the port step `kin` (`loop_kinematics`)."""
    tip = None if kin.tip is None else kin.tip.position
    inflow = thruster_inflow(loop, kin.rotation, kin.thrusters.velocity)
    return StiffPorts(tip, kin.tip_velocity_ned, kin.omega[6:], inflow)


def thruster_inflow(loop: ClosedLoop, rotation, point_velocity) -> Float[Array, " m"]:
    """u_T (m,) [m/s]: each thruster's speed through the water along its axis, from its
    port's body-axes velocity (m, 3) and the uniform current."""
    current_b = rotation.T @ loop.env.current  # uniform: the same at every hull port
    return jnp.sum(loop.dp.thrusters.direction * (point_velocity - current_b[None, :]), axis=1)


def thruster_local_derivative(
    loop: ClosedLoop, shaft_speed, duct_speed, thrust_integral, thrust_cmd, u_t
):
    """((ω̇_p, u̇_a), (Q_m, ż)): the thrusters' shaft and duct-flow rates, each (m,), with
    the motor torque of the local thrust controller and its integrator rate.

    Why it is its own function: a working thruster's local loop is stiff (the duct flow
    alone, m_w u̇_a = T − 2ρA|ū_a|ū_a, has an eigenvalue of −4ρA|ū_a|/m_w, ≈ −25 s⁻¹ on
    the reference thrusters at 5 m/s, and the thrust controller closes a fast loop around
    the shaft), and each thruster's (ω_p, u_a, z) depends only on itself given the command
    and the inflow: the IMEX solver takes these 3 × 3 blocks implicitly
    (`vesselsim.solver`).
    """
    ctrl, rho = loop.dp, loop.plant.hydro.rho
    tp = ctrl.thrusters
    thrust, _ = thruster_forces(tp, shaft_speed, duct_speed, rho)
    q_motor, d_thrust_int = thrust_controller_derivative(
        ctrl.thrust_gains,
        thrust_integral,
        thrust_cmd,
        thrust,
        shaft_speed,
        tp.p_max,
        smooth=ctrl.smooth,
    )
    rates = thruster_state_derivative(tp, shaft_speed, duct_speed, q_motor, u_t, rho)
    return rates, (q_motor, d_thrust_int)


# --- The right-hand side: its stages --------------------------------------------------


class ThrusterOutput(eqx.Module):
    """The thrusters' stage of one evaluation (`thruster_stage`); (m,) each but the
    energy rate."""

    thrust: Array  # T [N]
    rates: tuple[Array, Array, Array]  # (ω̇_p, u̇_a, ż); zero in the explicit part
    motor_torque: Array  # Q_m [N·m]
    power: Array  # P = Q_m ω_p [W]
    saturated: Array  # 1 where Q_m is at its limit
    energy_rate: Array  # () Σ |P_i| [W] (smooth: Σ √(P_i² + 1))


def thruster_stage(
    loop: ClosedLoop, state: ClosedLoopState, kin: ports.Kinematics, thrust_cmd, explicit: bool
) -> ThrusterOutput:
    """Thrust, local loops, power and saturation of the thrusters at their port
    velocities in `kin`, for commands T_c (m,) [N]; explicit (static): the local loops'
    rates are the stiff part's (zero here)."""
    ctrl = loop.dp
    tp = ctrl.thrusters
    thrust, _ = thruster_forces(tp, state.shaft_speed, state.duct_speed, loop.plant.hydro.rho)
    u_t = thruster_inflow(loop, kin.rotation, kin.thrusters.velocity)
    (d_shaft, d_duct), (q_motor, d_integral) = thruster_local_derivative(
        loop, state.shaft_speed, state.duct_speed, state.thrust_integral, thrust_cmd, u_t
    )
    rates = (d_shaft, d_duct, d_integral)
    if explicit:
        rates = tuple(jnp.zeros_like(r) for r in rates)
    power = shaft_power(q_motor, state.shaft_speed)
    limit = torque_limit(state.shaft_speed, tp.p_max, ctrl.thrust_gains.q_max, smooth=ctrl.smooth)
    saturated = _smooth_flag(jnp.abs(q_motor) - 0.999 * limit, ctrl.smooth)
    energy = jnp.sum(jnp.sqrt(power**2 + 1.0)) if ctrl.smooth else jnp.sum(jnp.abs(power))
    return ThrusterOutput(thrust, rates, q_motor, power, saturated, energy)


class DriveOutput(eqx.Module):
    """The crane drives' stage (`crane_drives`).

    torque: (k,) on the joint port [N·m or N], rate feedback included.
    derivative: d(`CraneState`)/dt of a `CraneController`, else None.
    reference: a `CraneController`'s joint reference q_cd (k,) [rad], else None (and the
        signals report no drive torque).
    feedforward: the share of the tip load fed forward (`load_feedforward`).
    """

    torque: Float[Array, " k"]
    derivative: CraneState | None
    reference: Float[Array, " k"] | None
    feedforward: Array | float


@functools.singledispatch
def crane_drives(crane, loop: ClosedLoop, state, kin: ports.Kinematics, weights) -> DriveOutput:
    """The drives of `crane` (a `CraneController`: eq. 99 + 110, a `JointHold`, or None:
    free joints) at the port step `kin`; weights: the bodies' weights (k + 1, 3) at their
    CG ports [N] (`ports.weights`)."""
    raise TypeError(_crane_type_error(crane))


@crane_drives.register(CraneController)
def _controlled_drives(crane: CraneController, loop, state, kin, weights):
    mb, g = loop.plant.multibody, loop.plant.hydro.g
    torque, derivative, reference = crane_drive(crane, mb, kin, state.crane, g)
    return DriveOutput(torque, derivative, reference.x, crane.load_feedforward)


@crane_drives.register(JointHold)
def _held_drives(crane: JointHold, loop, state, kin, weights):
    gravity_joints = jnp.einsum("bin,bi->n", kin.cg[:, 0:3, 6:], weights)
    return DriveOutput(joint_hold_torque(crane, kin.q, kin.omega, gravity_joints), None, None, 0.0)


@crane_drives.register(type(None))
def _free_joints(crane, loop, state, kin, weights):
    return DriveOutput(jnp.zeros(kin.n - 6), None, None, 0.0)


class WinchOutput(eqx.Module):
    """The winch's stage (`winch_stage`): its rates and signals (see `Signals`)."""

    derivative: WinchState
    control_derivative: WinchControlState
    payout_reference: Array
    tip_heave_rate: Array
    drum_power: Array
    line_force: Array


class WireOutput(eqx.Module):
    """The wire's stage (`wire_stage`).

    derivative: the nodes' (ẋ, ẍ); the explicit part's without the element forces.
    tip_position: (3,) NED [m]. tip_force: (3,) element 1 on the tip, NED [N] (the
    explicit part reports it but leaves it to the stiff part). tension: (N_e,) [N].
    winch: the winch's stage, or None.
    """

    derivative: WireState
    tip_position: Float[Array, "3"]
    tip_force: Float[Array, "3"]
    tension: Float[Array, " e"]
    winch: WinchOutput | None


def winch_stage(loop: ClosedLoop, state, wire, tip_pos, tip_vel, tension) -> WinchOutput:
    """d(winch)/dt, d(winch control)/dt and the winch's signals.

    The compensator's tip heave rate is the tip's vertical velocity from the vessel's
    heave, roll and pitch and their rates (a motion reference unit's) and the crane's
    joint angles and rates: the vertical row of the tip's NED velocity, which neither
    the vessel's north, east nor heading enter."""
    winch = loop.winch
    w = state.winch
    rho, g = loop.plant.hydro.rho, loop.plant.hydro.g
    force = payout_force(wire, state.wire.pos, state.wire.vel, tip_pos, tip_vel, rho, g)
    heave_rate = tip_vel[2]
    d_winch, command = winch_rates(
        winch.params,
        winch.gains,
        winch.plan,
        w,
        state.winch_control,
        line_force=force,
        tension=tension,
        tip_heave_rate=heave_rate,
        smooth=winch.smooth,
    )
    return WinchOutput(
        d_winch,
        command.derivative,
        payout_reference=command.payout_reference,
        tip_heave_rate=heave_rate,
        drum_power=w.torque * w.drum_speed,
        line_force=force,
    )


def wire_stage(
    loop: ClosedLoop, t, state: ClosedLoopState, kin: ports.Kinematics, explicit: bool
) -> WireOutput | None:
    """The wire (and winch) on the tip port of `kin` at time t [s]; None without a wire.
    explicit (static): leave the element forces to the stiff part (`stiff_terms`)."""
    plant, env = loop.plant, loop.env
    if plant.wire is None:
        return None
    wire = stage_wire(loop, state)
    w, tip_pos, tip_vel = state.wire, kin.tip.position, kin.tip_velocity_ned
    d_pos, d_vel = wire_derivative(
        wire,
        w.pos,
        w.vel,
        tip_pos,
        tip_vel,
        env.current,
        plant.hydro.rho,
        plant.hydro.g,
        part="nonstiff" if explicit else "all",
        flow=water_motion(env.sea, t, w.pos) if wire.wave_kinematics else None,
    )
    tip_force, tensions = tip_loads(wire, w, tip_pos, tip_vel)
    winch = None
    if loop.winch is not None:
        winch = winch_stage(loop, state, wire, tip_pos, tip_vel, tensions[0])
    return WireOutput(WireState(d_pos, d_vel), tip_pos, tip_force, tensions, winch)


def loop_signals(
    loop: ClosedLoop,
    t,
    state: ClosedLoopState,
    kin: ports.Kinematics,
    cmd: DPCommand,
    thrusters: ThrusterOutput,
    drive: DriveOutput,
    wire: WireOutput | None,
    forces: ports.Forces,
    quasi: ports.QuasiForces,
) -> Signals:
    """The `Signals` of one evaluation from its stages' outputs."""
    crane_torque = None
    if drive.reference is not None:
        # What the drives deliver includes the load feed-forward of the measured tip load.
        load = 0.0 if wire is None else ports.tip_quasi_force(kin, wire.tip_force)[6:]
        crane_torque = forces.drives - drive.feedforward * load
    wind = {}
    if loop.env.wind is not None:
        rows = jnp.array([0, 1, 5])
        wind.update(
            wind_speed=wind_speed(loop.env.wind, t),
            wind_force=(quasi.wind + quasi.crane_wind)[rows],
        )
    if cmd.feedforward is not None:
        wind.update(wind_feedforward=cmd.feedforward, measured_wind=state.wind_filter)
    winch = None if wire is None else wire.winch
    return Signals(
        omega=kin.omega,
        eta_d=cmd.reference.x,
        eta_d_dot=cmd.reference.dx,
        eta_hat=cmd.observer.eta,
        nu_hat=cmd.observer.nu,
        measurement=cmd.measurement,
        tau_command=cmd.tau,
        thrust_command=cmd.thrust,
        thrust=thrusters.thrust,
        motor_torque=thrusters.motor_torque,
        power=thrusters.power,
        saturated=thrusters.saturated,
        quasi_forces=quasi,
        crane_reference=drive.reference,
        crane_torque=crane_torque,
        tip_position=None if wire is None else wire.tip_position,
        tip_force=None if wire is None else wire.tip_force,
        tension=None if wire is None else wire.tension,
        payout_reference=None if winch is None else winch.payout_reference,
        tip_heave_rate=None if winch is None else winch.tip_heave_rate,
        drum_power=None if winch is None else winch.drum_power,
        line_force=None if winch is None else winch.line_force,
        **wind,
    )


# --- The right-hand side --------------------------------------------------------------


def closed_loop_rhs(
    t, state: ClosedLoopState, loop: ClosedLoop, part: str = "all", command=None, at_pose=None
) -> tuple[ClosedLoopState, Signals]:
    """(d state/dt, signals) of the closed loop at time t [s] (module docstring).

    part (static): "all", or "explicit": the model without its stiff terms (`stiff_terms`).
    command, at_pose: `dp_command(loop, t, state)` and `closed_loop_pose(loop, state.q)`
        where the caller already has them (an IMEX stage computes them once for its
        implicit solve and this evaluation).
    """
    if part not in ("all", "explicit"):
        raise ValueError(f"part must be 'all' or 'explicit', got {part!r}")
    explicit = part == "explicit"
    plant = loop.plant
    kin = loop_kinematics(loop, state, at_pose)
    cmd = dp_command(loop, t, state) if command is None else command
    thrusters = thruster_stage(loop, state, kin, cmd.thrust, explicit)
    hull = hull_loads(plant.hydro, loop.env, t, kin.q, kin.omega, kin.rotation)
    weights = ports.weights(plant.multibody, kin, plant.hydro.g)
    drive = crane_drives(loop.crane, loop, state, kin, weights)
    wire = wire_stage(loop, t, state, kin, explicit)
    hull_wind, crane_wind = wind_loads(loop, t, kin)
    forces = ports.Forces(
        gravity=weights,
        restoring=hull.restoring,
        hydrodynamics=hull.hydrodynamics,
        waves=hull.waves,
        drift=hull.drift,
        thrusters=loop.dp.thrusters.direction * thrusters.thrust[:, None],
        # The wire's pull on the tip and the drives' rate feedback are stiff.
        wire=jnp.zeros(3) if wire is None or explicit else wire.tip_force,
        wire_feedforward=jnp.asarray(drive.feedforward, dtype=float),
        drives=without_rate_feedback(loop.crane, drive.torque, kin.omega[6:])
        if explicit
        else drive.torque,
        wind=hull_wind,
        crane_wind=crane_wind,
    )
    quasi = ports.quasi_forces(kin, forces)
    winch = None if wire is None else wire.winch
    d_state = ClosedLoopState(
        q=beta(kin.q) @ kin.omega,
        p=kin.momentum_rate + quasi.total(),
        shaft_speed=thrusters.rates[0],
        duct_speed=thrusters.rates[1],
        thrust_integral=thrusters.rates[2],
        reference=cmd.d_reference,
        dp_integral=cmd.d_dp,
        observer=cmd.d_observer,
        energy=thrusters.energy_rate,
        saturated_time=thrusters.saturated,
        crane=drive.derivative,
        wire=None if wire is None else wire.derivative,
        winch=None if winch is None else winch.derivative,
        winch_control=None if winch is None else winch.control_derivative,
        wind_filter=cmd.d_wind_filter,
    )
    return d_state, loop_signals(loop, t, state, kin, cmd, thrusters, drive, wire, forces, quasi)


def closed_loop_vector_field(t, state, loop: ClosedLoop, part: str = "all"):
    """diffrax vector field of the DP closed loop (`part` as in `closed_loop_rhs`)."""
    return closed_loop_rhs(t, state, loop, part)[0]


def closed_loop_explicit_field(t, state, loop: ClosedLoop, command=None, at_pose=None):
    """The non-stiff part: the model without its stiff terms (`stiff_terms`; command,
    at_pose: as in `closed_loop_rhs`)."""
    return closed_loop_rhs(t, state, loop, "explicit", command, at_pose)[0]


def closed_loop_stiff_field(t, state, loop: ClosedLoop):
    """The stiff part of the IMEX split (`stiff_terms`) at the port step's velocities, its
    port forces through the ports' Jᵀ (the tip's joint rows net of the drives' load
    feed-forward): with `closed_loop_explicit_field`, the whole field. The split for
    diffrax's own IMEX solvers; `vesselsim.solver.WireIMEX` evaluates the same terms
    through its stage's port maps."""
    kin = loop_kinematics(loop, state, momentum_rate=False)
    thrust_cmd = dp_command(loop, t, state).thrust
    terms = stiff_terms(stage_loop(loop, state), state, stiff_ports(loop, kin), thrust_cmd)
    tau = jnp.concatenate([jnp.zeros(6), terms.drive_torque])
    if terms.tip_force is not None:
        tau = tau + ports.tip_quasi_force(kin, terms.tip_force, load_feedforward(loop.crane))
    return stiff_state_rates(state, terms, tau)


# --- Statics and the initial state --------------------------------------------------


def hydrostatic_residual(model: VesselModel, q: Array) -> Array:
    """Net heave force and roll, pitch moments of weights, buoyancy and the hanging wire (3,)."""
    mb, hydro = model.multibody, model.hydro
    tau = gravity_quasi_force(mb, q, hydro.g)
    # In calm water at rest the damping, waves and drift vanish: buoyancy is the hull's
    # whole load (and the residual's program holds no wave kernel).
    tau = tau + ports.vessel_wrench(model.n, buoyancy_force(hydro.hull, q, hydro.rho, hydro.g))
    if model.wire is not None:
        force = static_tip_force(model.wire, model.tip_position(q), hydro.rho, hydro.g)
        force_b = inertial_to_body(q, force)
        tau = tau + point_quasi_force(mb, q, mb.n_joints, model.tip, force_b)
    return tau[2:5]


@eqx.filter_jit
def solve_static_equilibrium(model: VesselModel, q_guess: Array) -> Array:
    """Heave, roll and pitch of `q_guess` (n,) set by 12 Newton steps on
    `hydrostatic_residual`; jittable and traceable in the model, unchecked (see
    `static_equilibrium`)."""

    def residual(x):
        return hydrostatic_residual(model, q_guess.at[2:5].set(x))

    def step(x, _):
        return x - jnp.linalg.solve(jax.jacfwd(residual)(x), residual(x)), None

    x, _ = jax.lax.scan(step, q_guess[2:5], None, length=12)
    return q_guess.at[2:5].set(x)


def _equilibrium_with_residual(model: VesselModel, q_guess: Array) -> tuple[Array, Array]:
    q = solve_static_equilibrium(model, q_guess)
    return q, hydrostatic_residual(model, q)


# One compiled program, kept across processes with its tracing (`vesselsim.programs`):
# run op by op, the residual's few hundred small kernels each compile on first use, and
# tracing it takes seconds of a command's start-up.
_equilibrium_and_residual = stored_program(_equilibrium_with_residual, "static_equilibrium")


def static_equilibrium(model: VesselModel, q_guess=None) -> Float[Array, " n"]:
    """Heave, roll and pitch at which weights and buoyancy balance in calm water.

    A wire hangs at rest from the tip and loads it with its net weight. The other
    coordinates (position, heading, crane joints) are kept from `q_guess` (n,) (default:
    at the origin, heading 0, crane at `model.crane_pose`). RuntimeError if no balance is
    found.
    """
    if q_guess is None:
        q_guess = jnp.zeros(model.n).at[6:].set(model.crane_pose)
    q_guess = check_coordinates(model.multibody, q_guess, "q_guess")
    q, resid = _equilibrium_and_residual(model, q_guess)
    resid = np.asarray(resid)
    weight = float(model.hydro.rho * model.hydro.g * model.hydro.hull.displacement())
    if not np.all(np.isfinite(resid)) or np.max(np.abs(resid[0])) > 1e-6 * weight:
        raise RuntimeError(f"no hydrostatic equilibrium found: residual {resid.tolist()}")
    return q


def initial_closed_loop_state(
    model: VesselModel,
    ctrl: DPController,
    q0=None,
    crane: CraneController | JointHold | None = None,
    wire_state: WireState | None = None,
    env: Environment | None = None,
) -> ClosedLoopState:
    """At rest at `q0` (default: hydrostatic equilibrium at the controller's start pose,
    crane joints at `model.crane_pose`).

    A DP wind feed-forward's filter starts on the anemometer's reading at t = 0 in `env`
    (at zero without one).

    A wire starts hanging at rest below the tip (or at `wire_state`, checked against the
    tip: ValueError if it does not belong there). A `CraneController` starts with its
    reference on the initial joint angles and its integral holding the static joint load
    its model does not know (the vessel's heel, the load share not fed forward), so the
    loop starts in equilibrium.
    """
    if q0 is None:
        guess = jnp.zeros(model.n).at[jnp.array([0, 1, 5])].set(ctrl.start)
        guess = guess.at[6:].set(model.crane_pose)
        q0 = static_equilibrium(model, guess)
    q0 = jnp.asarray(q0, dtype=float)
    if model.wire is not None and wire_state is not None:
        tip = model.tip_position(q0)
        wire_state = wire_initial_state(model.wire, tip, model.hydro.rho, model.hydro.g, wire_state)
    state = _initial_state_at(model, ctrl, q0, crane, wire_state)
    if ctrl.wind is not None:
        start = jnp.zeros(2) if env is None else measured_wind(ctrl.wind, env.wind, 0.0)
        state = eqx.tree_at(lambda s: s.wind_filter, state, start, is_leaf=lambda x: x is None)
    return state


def with_winch_at_rest(
    model: VesselModel, state: ClosedLoopState, winch: WinchLoop
) -> ClosedLoopState:
    """`state` (its wire hanging at rest, `initial_closed_loop_state`) with the winch
    still at the wire's length, its drive holding the wire's pull on the drum and its
    controller's PI integral preloaded with that torque (less the load feed-forward's
    share), so the loop starts in equilibrium."""
    from .control.winch import winch_control_start
    from .winch import winch_at_rest

    if model.wire is None:
        raise ValueError("a winch needs the model's wire (model.wire is None)")
    rho, g = model.hydro.rho, model.hydro.g
    tip = model.tip_position(state.q)
    wire = paid_out(model.wire, model.wire.length, 0.0)
    pos, vel = state.wire.pos, state.wire.vel
    force = payout_force(wire, pos, vel, tip, jnp.zeros(3), rho, g)
    tension = tip_loads(wire, state.wire, tip, jnp.zeros(3))[1][0]
    integral = holding_integral(winch.gains, winch.params, force, tension)
    return eqx.tree_at(
        lambda s: (s.winch, s.winch_control),
        state,
        (
            winch_at_rest(model.wire.length, force, winch.params),
            winch_control_start(model.wire.length, integral),
        ),
        is_leaf=lambda x: x is None,
    )


def _initial_state_from(model, ctrl, q0, crane, wire_state) -> ClosedLoopState:
    """`initial_closed_loop_state` at a given q0, wire_state already checked."""
    mb, hydro = model.multibody, model.hydro
    m = ctrl.thrusters.position.shape[0]
    eta0 = jnp.stack([q0[0], q0[1], q0[5]])
    wire = wire_state
    if model.wire is not None and wire_state is None:
        wire = wire_initial_state(model.wire, model.tip_position(q0), hydro.rho, hydro.g)
    crane_state = None
    if isinstance(crane, CraneController):
        crane_state = crane_initial_state(q0[6:])
        zero = jnp.zeros(mb.n)
        kin = ports.kinematics(
            mb,
            model.added_mass(),
            q0,
            zero,
            tip=model.tip if model.wire is not None else None,
        )
        tau_model, _, _ = crane_drive(crane, mb, kin, crane_state, hydro.g)
        need = -gravity_quasi_force(mb, q0, hydro.g)[6:]
        if wire is not None:
            force = top_force(model.wire, wire.pos, wire.vel, kin.tip.position, jnp.zeros(3))
            load = ports.tip_quasi_force(kin, force)[6:]
            need = need - (1.0 - crane.load_feedforward) * load
        ki = crane.gains.ki
        integral = jnp.where(ki > 0, (tau_model - need) / jnp.where(ki > 0, ki, 1.0), 0.0)
        crane_state = CraneState(crane_state.reference, integral)
    return ClosedLoopState(
        q=q0,
        p=jnp.zeros(model.n),
        shaft_speed=jnp.zeros(m),
        duct_speed=jnp.zeros(m),
        thrust_integral=jnp.zeros(m),
        reference=reference_initial_state(eta0),
        dp_integral=jnp.zeros(3),
        observer=observer_initial_state(eta0),
        energy=jnp.zeros(()),
        saturated_time=jnp.zeros(m),
        crane=crane_state,
        wire=wire,
    )


# One compiled program (see `_equilibrium_and_residual`).
_initial_state_at = stored_program(_initial_state_from, "initial_state")


class ClosedLoopRun(eqx.Module):
    """Saved closed-loop states and signals; leading axis is time (T)."""

    t: Array
    state: ClosedLoopState
    signals: Signals
    num_steps: Array
    result: Any
