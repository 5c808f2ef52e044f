"""The crane drives and the wire on the crane-tip port (MODEL.md §10–11).

Two subsystems attach to the multibody here, each through a port:

- **Crane drives** are torque sources on the joints: a joint quasi-force τ_j enters row
  6 + j of ṗ. The reaction on the preceding link (and on the vessel) is not written
  anywhere: it comes out of the multibody IC-field, whose joint quasi-force acts between
  the two bodies the joint connects. The torque is the computed-torque + PI of eq. 110
  (`control.crane`), on the reference of the rate-limited model of eq. 99.
- **The wire** hangs from the crane tip (a point on the last link). The tip port gives its
  inertial position and velocity, node 0 of the lumped wire (`wire.py`); the force of
  wire element 1 on the tip, F (inertial NED), returns through the same port as the
  quasi-force J_tipᵀ [Rᵀ F; 0]. The wire's power on the multibody is therefore exactly
  ν_tipᵀ Rᵀ F = ẋ_0ᵀ F.

**Load feed-forward.** A crane drive holding 100 t at 20 m reach must resist ~2e7 N·m: a PI
designed on the crane's own inertia (eq. 110) would sag by radians before its integral
caught up. Real crane drives measure the hook load (a load cell at the tip); the
controller here adds the measured tip load to g_c, τ_ff = −(J_tipᵀ [Rᵀ F; 0])_joints,
scaled by the array leaf `load_feedforward` ∈ [0, 1] (1 by default; 0 gives eq. 110 as
printed). Because F is the stiff wire force, the feed-forward is integrated together with
it, in the implicit part of the IMEX split.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from . import _validation as check
from .control.crane import (
    CraneControlParams,
    check_crane_reference,
    crane_control_torque,
    crane_dynamics,
    default_crane_gains,
)
from .control.reference_filter import (
    ReferenceFilterParams,
    ReferenceOutput,
    ReferenceState,
    crane_reference_filter,
    reference_filter_derivative,
    reference_initial_state,
)
from .kinematics import rotation
from .multibody import Multibody, point_jacobian, point_position
from .wire import WireParams, check_wire_state, hanging_initial_state, top_force, wire_derivative

#: Closed-loop natural frequency [rad/s] of the crane drives on the moving vessel: the
#: controller's model holds the vessel fixed, so the vessel's motion is a disturbance it
#: rejects as ~1/ω_n². At 1 rad/s the reference sea moved the jib by ±2°; 3 rad/s keeps
#: the joints within a few tenths of a degree and stays far from the solver's step scale.
IN_LOOP_CRANE_OMEGA_N = 3.0


class CraneController(eqx.Module):
    """The crane's reference model, set-point and computed-torque + PI gains (eq. 99, 110).

    reference: the per-joint rate-limited reference filter (k joints).
    setpoint: (k,) joint set-points q_r [rad] (held constant over a run).
    gains: `CraneControlParams` (K_p, K_d, K_I, drive limits, joint limits).
    load_feedforward: () in [0, 1], the share of the measured tip load fed forward.
    """

    reference: ReferenceFilterParams
    setpoint: Float[Array, " k"]
    gains: CraneControlParams
    load_feedforward: Float[Array, ""]

    def __init__(self, reference, setpoint, gains, load_feedforward=1.0):
        self.reference = reference
        self.setpoint = jnp.asarray(setpoint, dtype=float)
        self.gains = gains
        self.load_feedforward = jnp.asarray(load_feedforward, dtype=float)
        k = gains.kp.shape[0]
        check.check_shape("setpoint", self.setpoint, (k,))
        check.check_finite("setpoint", self.setpoint)
        check.check_shape("reference.v_max", reference.v_max, (k,))
        check.check_shape("load_feedforward", self.load_feedforward, ())
        check.check_in_range("load_feedforward", self.load_feedforward, 0.0, 1.0)
        check_crane_reference(gains, self.setpoint, "setpoint")


def default_crane_controller(
    mb: Multibody,
    setpoint=None,
    *,
    smooth: bool = False,
    load_feedforward=1.0,
    omega_n=IN_LOOP_CRANE_OMEGA_N,
    **gain_options,
) -> CraneController:
    """Pole-placement gains at `setpoint` (default: the reference angles of MODEL.md §12)
    and the default crane reference filter. `gain_options` go to `default_crane_gains`
    (zeta, integral_ratio, tau_max, lower, upper)."""
    if setpoint is None:
        from .reference import reference_crane_angles

        setpoint = reference_crane_angles()
    gains = default_crane_gains(mb, setpoint, omega_n, smooth=smooth, **gain_options)
    return CraneController(crane_reference_filter(smooth=smooth), setpoint, gains, load_feedforward)


class CraneState(eqx.Module):
    """Crane controller state: reference model (q_cd, q̇_cd) (k,) each, and ∫ e₁ dt (k,)."""

    reference: ReferenceState
    integral: Float[Array, " k"]


class WireState(eqx.Module):
    """Wire nodes 1..N_e: positions `pos` [m] and velocities `vel` [m/s], (N_e, 3), NED."""

    pos: Float[Array, "e 3"]
    vel: Float[Array, "e 3"]


def crane_initial_state(q_c: Float[Array, " k"]) -> CraneState:
    """At rest on the joint angles `q_c` (k,) [rad]: the reference starts there."""
    q_c = jnp.asarray(q_c, dtype=float)
    return CraneState(reference_initial_state(q_c), jnp.zeros_like(q_c))


def crane_drive(
    crane: CraneController,
    mb: Multibody,
    q: Float[Array, " n"],
    omega: Float[Array, " n"],
    state: CraneState,
    g: float,
) -> tuple[Float[Array, " n"], CraneState, ReferenceOutput]:
    """Joint drive quasi-force (n,) (zero on the vessel rows), d(state)/dt, reference.

    The torque is eq. 110 on the measured joint angles and rates; the load feed-forward
    is not here (see `tip_quasi_force`).
    """
    q_c, omega_c = q[6:], omega[6:]
    ref, d_reference = reference_filter_derivative(crane.reference, state.reference, crane.setpoint)
    dynamics = crane_dynamics(mb, q_c, omega_c, g)
    tau_c, d_integral = crane_control_torque(
        crane.gains, dynamics, q_c, omega_c, state.integral, ref
    )
    tau = jnp.zeros(mb.n).at[6:].set(tau_c)
    return tau, CraneState(d_reference, d_integral), ref


def tip_port(
    mb: Multibody, tip: Float[Array, "3"], q: Float[Array, " n"], omega: Float[Array, " n"]
) -> tuple[Float[Array, "3"], Float[Array, "3"]]:
    """Inertial (NED) position [m] and velocity [m/s] of the crane tip, `tip` (3,) in the
    last link's frame: node 0 of the wire."""
    body = mb.n_joints
    pos = point_position(mb, q, body, tip)
    vel_body = point_jacobian(mb, q, body, tip)[0:3] @ omega
    return pos, rotation(q[3:6]) @ vel_body


def tip_quasi_force(
    mb: Multibody,
    tip: Float[Array, "3"],
    q: Float[Array, " n"],
    force: Float[Array, "3"],
    load_feedforward=0.0,
) -> Float[Array, " n"]:
    """J_tipᵀ [Rᵀ F; 0] (n,) of an inertial force F [N] on the crane tip, with the share
    `load_feedforward` of its joint rows cancelled by the crane drives' feed-forward."""
    jac = point_jacobian(mb, q, mb.n_joints, tip)[0:3]
    tau = jac.T @ (rotation(q[3:6]).T @ force)
    return tau.at[6:].multiply(1.0 - load_feedforward)


def wire_tip_coupling(
    wire: WireParams,
    mb: Multibody,
    tip: Float[Array, "3"],
    q: Float[Array, " n"],
    omega: Float[Array, " n"],
    state: WireState,
    current: Float[Array, "3"],
    rho: float,
    g: float,
    *,
    load_feedforward=0.0,
    smooth: bool = False,
    part: str = "all",
) -> tuple[Float[Array, " n"], WireState, Float[Array, "3"]]:
    """The wire on the tip port: (quasi-force on the multibody (n,), d(wire)/dt, F).

    part: "all"; "stiff" (element forces, ẋ = v, and the tip force with its
    feed-forward: the implicit part) or "nonstiff" (gravity, buoyancy, drag; no tip
    force). F is the force of element 1 on the tip [N], NED (zero for "nonstiff").
    """
    top_pos, top_vel = tip_port(mb, tip, q, omega)
    d_pos, d_vel = wire_derivative(
        wire, state.pos, state.vel, top_pos, top_vel, current, rho, g, smooth=smooth, part=part
    )
    if part == "nonstiff":
        return jnp.zeros(mb.n), WireState(d_pos, d_vel), jnp.zeros(3)
    force = top_force(wire, state.pos, state.vel, top_pos, top_vel, smooth=smooth)
    tau = tip_quasi_force(mb, tip, q, force, load_feedforward)
    return tau, WireState(d_pos, d_vel), force


def wire_initial_state(
    wire: WireParams, mb: Multibody, tip, q, rho: float, g: float, state: WireState | None = None
) -> WireState:
    """Hanging at rest below the tip at pose `q`, or the given `state` after checking that it
    belongs to this tip (ValueError otherwise)."""
    top_pos, _ = tip_port(mb, tip, q, jnp.zeros(mb.n))
    if state is None:
        pos, vel = hanging_initial_state(wire, top_pos, rho, g)
        return WireState(pos, vel)
    check_wire_state(wire, state.pos, state.vel, top_pos)
    return WireState(jnp.asarray(state.pos, dtype=float), jnp.asarray(state.vel, dtype=float))


def static_tip_force(wire: WireParams, mb: Multibody, tip, q, rho: float, g: float) -> Array:
    """Force [N] (NED) of the wire hanging at rest from the tip at pose `q` (3,)."""
    top_pos, _ = tip_port(mb, tip, q, jnp.zeros(mb.n))
    pos, vel = hanging_initial_state(wire, top_pos, rho, g)
    return top_force(wire, pos, vel, top_pos, jnp.zeros(3))


def is_loaded(wire: WireParams | None) -> bool:
    """True for a concrete wire with `attached` > 0 (used for reporting only)."""
    return wire is not None and check.is_concrete(wire.attached) and float(wire.attached) > 0


__all__ = [
    "CraneController",
    "CraneState",
    "WireState",
    "crane_drive",
    "crane_initial_state",
    "default_crane_controller",
    "is_loaded",
    "static_tip_force",
    "tip_port",
    "tip_quasi_force",
    "wire_initial_state",
    "wire_tip_coupling",
]
