"""The winch on the crane tip: a one-layer drum that pays out the lumped wire.

The drum (inertia J, radius r, viscous friction c_f) sits at the crane tip and turns at
ω [rad/s], positive paying out: the wire out of the drum has length l with l̇ = r ω. One
layer: r does not change with the wire wound on, and J (drum, gear and motor reflected to
the drum, and the wound wire) is taken as constant. The electric drive is a first-order
torque loop, τ̇ = (sat(τ_c) − τ) / T_m, its command limited to
|τ_c| ≤ min(τ_max, P_max / |ω|) (torque and power limits; `drive_torque_limit`).

The wire keeps its N_e elements; their rest lengths follow the payout, L_e = l / N_e
(`paid_out`). The nodes then gain mass as wire is paid out: node i holds the share c_i
of the wire out (1/N_e, and 1/(2 N_e) at the payload node), and the drum holds the rest of
the wire, C − l (C the wire on the drum at l = 0). Mass is conserved by construction:
μ l out plus μ (C − l) on the drum.

The equations are Lagrange's for the coordinates (x_1..x_N, θ), l = r θ, with

    T = ½ J ω² + Σ ½ M_i(l) |v_i|²
    V = Σ_e ½ k(l) δ_e² H(δ_e) − Σ_i m_i(l) g z_i + Σ_i ρ g V_i(l) S(z_i) − μ (C − l) g z_0

(k = E A N_e / l, δ_e = |x_e − x_(e−1)| − l/N_e, S(z) = ∫₀ᶻ s the integral of the wet
fraction, so −∂V/∂z_i is the weight less the buoyancy of `wire.wire_derivative`; the
drum's wire sits at the tip's depth z_0). For the nodes this is M_i v̇_i = F_i − Ṁ_i v_i
(`wire.wire_derivative` with `length_rate`), and for the drum

    J ω̇ = τ − c_f ω + r F_l,   F_l = Σ_e T_e / N_e + Σ_e ½ k δ_e² H / l
                                   + g Σ_i c_i (μ z_i − ρ A S(z_i)) − μ g z_0 + Σ_i ½ M_i' |v_i|²

(`payout_force`; T_e includes the element damping with δ̇_e = u_eᵀ Δv_e − l̇ / N_e). Hanging
at rest, F_l is the wet weight of payload and wire out: the drum holds what a continuous
wire would put on it. The energy balance is then exact (tests/test_winch.py):

    d/dt (T + V) = τ ω − c_f ω² − Σ_e c δ̇_e² H − P_drag + (work of the tip on the wire)

with the ∂M_i/∂z of a node crossing the surface left out, as the fixed-length wire
leaves it out. The motor's power is P = τ ω: the motor energy integrates max(P, 0), the
regenerated energy (lowering under load) max(−P, 0), reported apart.

Units: SI; lengths [m], the wire's node positions NED (z down), torques [N·m] positive in
the payout direction.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from . import validation as check
from .constants import GRAVITY, RHO_WATER
from .control.saturation import saturate
from .control.winch import PayoutPlan, WinchCommand, WinchControlState, WinchGains, winch_control
from .wire import (
    SLACK_WIDTH,
    SURFACE_WIDTH,
    WireParams,
    element_states,
    node_mass_rates,
    node_properties,
)

_SCALAR = check.shape()
# The share of the drive's power a commanded line speed may ask of it at the load's
# tension (`line_speed_limit`): what is left accelerates and brakes the drum.
POWER_MARGIN = 0.8

_WINCH_CHECKS = {
    "drum_inertia": (_SCALAR, "finite", "positive"),
    "drum_radius": (_SCALAR, "finite", "positive"),
    "friction": (_SCALAR, "finite", "nonnegative"),
    "torque_time_constant": (_SCALAR, "finite", "positive"),
    "max_torque": (_SCALAR, "finite", "positive"),
    "max_power": (_SCALAR, "finite", "positive"),
    "max_line_speed": (_SCALAR, "finite", "positive"),
    "capacity": (_SCALAR, "finite", "positive"),
}


class WinchParams(eqx.Module):
    """The drum and its drive; every number is a scalar array leaf (vmap-able, tunable).

    drum_inertia: J [kg·m²] (> 0), drum, gear and motor reflected to the drum, and the
        wound wire (one layer: constant).
    drum_radius: r [m] (> 0). friction: viscous c_f [N·m·s/rad] (>= 0).
    torque_time_constant: T_m [s] (> 0) of the drive's torque loop.
    max_torque: τ_max [N·m] (> 0). max_power: P_max [W] (> 0), of the motor.
    max_line_speed: the drive's rated line speed [m/s] (> 0): the fastest payout a plan
        may ask for.
    capacity: C [m] (> 0), the wire on the drum when none is paid out.
    """

    drum_inertia: Float[Array, ""] = eqx.field(converter=check.as_float, default=8.0e3)
    drum_radius: Float[Array, ""] = eqx.field(converter=check.as_float, default=1.0)
    friction: Float[Array, ""] = eqx.field(converter=check.as_float, default=2.0e3)
    torque_time_constant: Float[Array, ""] = eqx.field(converter=check.as_float, default=0.05)
    max_torque: Float[Array, ""] = eqx.field(converter=check.as_float, default=1.6e6)
    # Sized for heave compensation: the reference 100 t at up to 2.5 m/s of line speed
    # (payout plus the tip's heave in beam seas) takes about 2.2 MW.
    max_power: Float[Array, ""] = eqx.field(converter=check.as_float, default=3.0e6)
    max_line_speed: Float[Array, ""] = eqx.field(converter=check.as_float, default=2.5)
    capacity: Float[Array, ""] = eqx.field(converter=check.as_float, default=300.0)

    def __check_init__(self):
        check.check_fields(self, _WINCH_CHECKS)


def rating(name: str, winch: WinchParams | None = None) -> float:
    """The number `name` of `winch` [its unit], or of the default winch (None) read off the
    field's default: the checks made before a model is built construct no arrays, and so
    compile nothing."""
    if winch is None:
        return float(WinchParams.__dataclass_fields__[name].default)
    return float(getattr(winch, name))


class WinchState(eqx.Module):
    """What integrates in the winch (scalars).

    length: l, the wire out of the drum [m]. drum_speed: ω [rad/s], + paying out.
    torque: the drive's torque τ [N·m], + in the payout direction.
    motor_energy, regenerated_energy: ∫ max(±τ ω, 0) dt [J].
    """

    length: Float[Array, ""]
    drum_speed: Float[Array, ""]
    torque: Float[Array, ""]
    motor_energy: Float[Array, ""]
    regenerated_energy: Float[Array, ""]


def paid_out(wire: WireParams, length, rate=None) -> WireParams:
    """`wire` with length l = `length` [m] paid out at l̇ = `rate` [m/s] (None: fixed)."""
    wire = eqx.tree_at(lambda w: w.length, wire, jnp.asarray(length, dtype=float))
    return eqx.tree_at(
        lambda w: w.length_rate,
        wire,
        None if rate is None else jnp.asarray(rate, dtype=float),
        is_leaf=lambda x: x is None,
    )


def wet_integral(z) -> Float[Array, "..."]:
    """S(z) = ∫₀ᶻ s(ζ) dζ [m] of the wet fraction s = ½ (1 + tanh(2 z / w)) (`wire`)."""
    a = 2.0 / SURFACE_WIDTH
    # log cosh(a z), overflow-free: |a z| + log1p(e^(−2|a z|)) − log 2.
    x = jnp.abs(a * z)
    return 0.5 * z + 0.5 * (x + jnp.log1p(jnp.exp(-2.0 * x)) - jnp.log(2.0)) / a


def _elastic_tension(wire: WireParams, delta, smooth: bool):
    # The spring part of `wire._tension` (the damping left out).
    k = wire.element_stiffness
    if smooth:
        return k * SLACK_WIDTH * jax.nn.softplus(delta / SLACK_WIDTH)
    return jnp.where(delta > 0.0, k * delta, 0.0)


def payout_force(
    wire: WireParams,
    pos: Float[Array, "n 3"],
    vel: Float[Array, "n 3"],
    tip_pos: Float[Array, "3"],
    tip_vel: Float[Array, "3"],
    rho=RHO_WATER,
    g=GRAVITY,
) -> Float[Array, ""]:
    """F_l [N]: the wire's generalised force on the payout coordinate l (module
    docstring), for the wire `paid_out` to its current length and rate; scaled by
    `attached`. Hanging at rest it is the wet weight of the payload and the wire out."""
    n = wire.n_elements
    smooth = wire.smooth
    _, delta, _, tension = element_states(wire, pos, vel, tip_pos, tip_vel, None)
    spring = _elastic_tension(wire, delta, smooth)
    # ½ k δ² / l, from k ∝ 1/l (the smooth law's spring energy taken as T²/(2k)).
    stretch = jnp.sum(tension) / n + jnp.sum(spring**2) / (2.0 * wire.element_stiffness) / (
        wire.length
    )
    share = jnp.ones(n).at[-1].set(0.5) / n
    mu = wire.density * wire.area
    z = pos[:, 2]
    gravity = (
        g * jnp.sum(share * (mu * z - rho * wire.area * wet_integral(z))) - mu * g * tip_pos[2]
    )
    kinetic = 0.5 * jnp.sum(node_mass_rates(wire, pos, rho) * jnp.sum(vel * vel, axis=-1))
    return wire.attached * (stretch + gravity + kinetic)


def wire_potential(
    wire: WireParams, winch: WinchParams, pos, tip_pos, rho=RHO_WATER, g=GRAVITY
) -> Float[Array, ""]:
    """V [J] of the module docstring: spring (exact law), weight, buoyancy (through S) and
    the drum's wire at the tip; scaled by `attached`."""
    _, delta, _, _ = element_states(wire, pos, jnp.zeros_like(pos), tip_pos, jnp.zeros(3), False)
    spring = 0.5 * wire.element_stiffness * jnp.sum(jnp.maximum(delta, 0.0) ** 2)
    ell, dry_mass, volume, _, _ = node_properties(wire, pos, rho)
    z = pos[:, 2]
    weight = -g * jnp.sum(dry_mass * z) + rho * g * jnp.sum(volume * wet_integral(z))
    drum = -wire.density * wire.area * (winch.capacity - wire.length) * g * tip_pos[2]
    return wire.attached * (spring + weight + drum)


def wire_kinetic(wire: WireParams, pos, vel, rho=RHO_WATER) -> Float[Array, ""]:
    """Σ ½ M_i |v_i|² [J], added mass included (still water); scaled by `attached`."""
    mass = node_properties(wire, pos, rho)[4]
    return wire.attached * 0.5 * jnp.sum(mass * jnp.sum(vel * vel, axis=-1))


def drive_torque_limit(winch: WinchParams, drum_speed, smooth: bool = False):
    """The drive's torque limit at drum speed ω [N·m]: min(τ_max, P_max / |ω|); smooth:
    (τ_max⁻² + ω² / P_max²)^(−½), below both and C^∞ through ω = 0."""
    if smooth:
        return 1.0 / jnp.sqrt(winch.max_torque**-2 + (drum_speed / winch.max_power) ** 2)
    return jnp.minimum(winch.max_torque, winch.max_power / jnp.maximum(jnp.abs(drum_speed), 1e-12))


def line_speed_limit(winch: WinchParams, tension, smooth: bool = False):
    """The fastest line speed [m/s] the controller may ask for at top tension T [N]:
    the rated `max_line_speed`, and below the speed at which the load's power T v
    reaches `POWER_MARGIN` of the drive's (past it the drive, whose torque limit falls as
    P_max / ω, could not hold the load, and the drum would run away). smooth: the
    harmonic-like (a⁻² + b⁻²)^(−½), below both."""
    by_power = POWER_MARGIN * winch.max_power / jnp.maximum(jnp.abs(tension), 1.0)
    if smooth:
        return 1.0 / jnp.sqrt(winch.max_line_speed**-2 + by_power**-2)
    return jnp.minimum(winch.max_line_speed, by_power)


def _positive_part(x, smooth: bool, scale=1.0):
    if smooth:
        return 0.5 * (x + jnp.sqrt(x * x + scale * scale))
    return jnp.maximum(x, 0.0)


def winch_derivative(
    winch: WinchParams,
    state: WinchState,
    torque_command,
    line_force,
    *,
    smooth: bool = False,
) -> WinchState:
    """d(state)/dt of the drum and drive (module docstring).

    torque_command: τ_c [N·m], saturated here to `drive_torque_limit`. line_force: the
    wire's F_l [N] (`payout_force`). smooth (static): smooth limit and energy split (the
    split's corner rounded at 1 W).
    """
    limit = drive_torque_limit(winch, state.drum_speed, smooth)
    command = saturate(torque_command, limit, smooth=smooth)
    power = state.torque * state.drum_speed
    return WinchState(
        length=winch.drum_radius * state.drum_speed,
        drum_speed=(
            state.torque + winch.drum_radius * line_force - winch.friction * state.drum_speed
        )
        / winch.drum_inertia,
        torque=(command - state.torque) / winch.torque_time_constant,
        motor_energy=_positive_part(power, smooth),
        regenerated_energy=_positive_part(-power, smooth),
    )


def winch_rates(
    winch: WinchParams,
    gains: WinchGains,
    plan: PayoutPlan,
    state: WinchState,
    control: WinchControlState,
    *,
    line_force,
    tension,
    tip_heave_rate,
    smooth: bool = False,
) -> tuple[WinchState, WinchCommand]:
    """The winch under its controller: (d(state)/dt, the controller's `WinchCommand`,
    whose `derivative` is d(control)/dt). line_force: the wire's F_l [N]; tension: the
    measured top tension [N]; tip_heave_rate: the tip's vertical velocity, NED [m/s]."""
    command = winch_control(
        gains,
        plan,
        control,
        length=state.length,
        drum_speed=state.drum_speed,
        tip_heave_rate=tip_heave_rate,
        tension=tension,
        radius=winch.drum_radius,
        torque_limit=drive_torque_limit(winch, state.drum_speed, smooth),
        speed_limit=line_speed_limit(winch, tension, smooth),
        smooth=smooth,
    )
    return winch_derivative(winch, state, command.torque, line_force, smooth=smooth), command


def holding_integral(gains: WinchGains, winch: WinchParams, line_force, tension):
    """The PI integral ξ [rad] with which the drive, at rest, holds the wire's pull F_l
    [N] on the drum less the load feed-forward's share of the top tension [N]."""
    rest = -winch.drum_radius * (line_force - gains.load_feedforward * tension)
    return jnp.where(gains.ki > 0, rest / jnp.maximum(gains.ki, 1e-12), 0.0)


def winch_at_rest(length, line_force=0.0, winch: WinchParams | None = None) -> WinchState:
    """The drum still at payout `length` [m], its drive holding `line_force` [N]."""
    winch = WinchParams() if winch is None else winch
    zero = jnp.zeros(())
    return WinchState(
        length=jnp.asarray(length, dtype=float),
        drum_speed=zero,
        torque=-winch.drum_radius * jnp.asarray(line_force, dtype=float),
        motor_energy=zero,
        regenerated_energy=zero,
    )
