"""Winch control: a payout plan, a PI drum-speed loop and active heave compensation.

Payout reference (a lowering at a set speed to a set length): the reference speed v_r
follows v_set tanh((l_target − l_r) / (v_set T_a)) through a first-order lag T_v, and
l̇_r = v_r. It starts and stops without a jump in speed, and ends on l_target with the
time constant T_a.

Heave compensation: the payload hangs about l below the tip, so a tip that moves down
by h moves it down by h too. The compensator hauls that in: its line-speed command is

    v_c = v_r − a ż_0 + h / T_h + k_l ((l_r − h) − l),    ḣ = a ż_0 − h / T_h,

with ż_0 the tip's measured vertical velocity (NED, + down: the motion reference unit's
heave, roll and pitch rates with the crane's joint rates, see `system`), h its washed-out
integral (the tip's heave about its mean; T_h keeps a slow drift of the vessel's draught
out of it), a ∈ [0, 1] the compensation (0: off) and k_l the feedback on the payout error
against the compensated reference l_r − h.

Drum-speed loop: ω_r = sat(v_c) / r (at the line speed the drive can hold the load at,
`vesselsim.winch.line_speed_limit`) and τ_c = −f r T + k_p (ω_r − ω) + k_i ξ, with T the
measured top tension (f its feed-forward share) and back-calculation anti-windup,
ξ̇ = (ω_r − ω) + k_aw (sat(τ_c) − τ_c) / k_i.

Every gain is an array leaf (tunable by gradient; `smooth` selects the smooth saturation).
Units: SI, torques [N·m] positive in the payout direction.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from .. import validation as check
from .saturation import saturate

_SCALAR = check.shape()

_GAIN_CHECKS = {
    "speed_time_constant": (_SCALAR, "finite", "positive"),
    "approach_time": (_SCALAR, "finite", "positive"),
    "kp": (_SCALAR, "finite", "nonnegative"),
    "ki": (_SCALAR, "finite", "nonnegative"),
    "anti_windup": (_SCALAR, "finite", "nonnegative"),
    "compensation": (_SCALAR, "finite", (0.0, 1.0)),
    "payout_feedback": (_SCALAR, "finite", "nonnegative"),
    "washout_time": (_SCALAR, "finite", "positive"),
    "load_feedforward": (_SCALAR, "finite", (0.0, 1.0)),
}


class WinchGains(eqx.Module):
    """The winch controller's gains; every one a scalar array leaf.

    speed_time_constant: T_v [s], the reference speed's lag. approach_time: T_a [s].
    kp: [N·m·s/rad], ki: [N·m/rad] of the drum-speed PI; anti_windup: k_aw [1/s].
    compensation: a ∈ [0, 1] (1: heave compensation on). payout_feedback: k_l [1/s].
    washout_time: T_h [s]. load_feedforward: f ∈ [0, 1].
    """

    speed_time_constant: Float[Array, ""] = eqx.field(converter=check.as_float, default=2.0)
    approach_time: Float[Array, ""] = eqx.field(converter=check.as_float, default=2.0)
    kp: Float[Array, ""] = eqx.field(converter=check.as_float, default=5.0e5)
    ki: Float[Array, ""] = eqx.field(converter=check.as_float, default=2.0e6)
    anti_windup: Float[Array, ""] = eqx.field(converter=check.as_float, default=5.0)
    compensation: Float[Array, ""] = eqx.field(converter=check.as_float, default=1.0)
    payout_feedback: Float[Array, ""] = eqx.field(converter=check.as_float, default=1.0)
    washout_time: Float[Array, ""] = eqx.field(converter=check.as_float, default=60.0)
    load_feedforward: Float[Array, ""] = eqx.field(converter=check.as_float, default=0.0)

    def __check_init__(self):
        check.check_fields(self, _GAIN_CHECKS)


class PayoutPlan(eqx.Module):
    """Where the winch goes: l_target [m] (> 0) at `speed` [m/s] (> 0)."""

    target_length: Float[Array, ""] = eqx.field(converter=check.as_float)
    speed: Float[Array, ""] = eqx.field(converter=check.as_float)

    def __check_init__(self):
        check.check_fields(
            self,
            {
                "target_length": (_SCALAR, "finite", "positive"),
                "speed": (_SCALAR, "finite", "positive"),
            },
        )


class WinchControlState(eqx.Module):
    """l_r [m], v_r [m/s], the PI integral ξ [rad] and the tip heave h [m]."""

    length: Float[Array, ""]
    speed: Float[Array, ""]
    integral: Float[Array, ""]
    heave: Float[Array, ""]


class WinchCommand(eqx.Module):
    """One evaluation of the controller: τ_c [N·m], ω_r [rad/s], the compensated payout
    reference l_r − h [m], and d(state)/dt."""

    torque: Float[Array, ""]
    drum_speed: Float[Array, ""]
    payout_reference: Float[Array, ""]
    derivative: WinchControlState


def winch_control_start(length, integral=0.0) -> WinchControlState:
    """At rest on payout `length` [m]; `integral` [rad] preloads the PI."""
    zero = jnp.zeros(())
    return WinchControlState(
        jnp.asarray(length, dtype=float), zero, jnp.asarray(integral, dtype=float), zero
    )


def winch_control(
    gains: WinchGains,
    plan: PayoutPlan,
    state: WinchControlState,
    *,
    length,
    drum_speed,
    tip_heave_rate,
    tension,
    radius,
    torque_limit,
    speed_limit,
    smooth: bool = False,
) -> WinchCommand:
    """The controller of the module docstring.

    length: measured payout l [m]; drum_speed: ω [rad/s]; tip_heave_rate: ż_0 [m/s],
    NED (+ down); tension: measured top tension T [N]; radius: drum r [m];
    torque_limit: the drive's limit now [N·m] (`winch.drive_torque_limit`);
    speed_limit: the fastest line speed to command [m/s] (`winch.line_speed_limit`): the
    compensator saturates there rather than ask for more than the drive can hold.
    """
    v_set = plan.speed
    target = v_set * jnp.tanh((plan.target_length - state.length) / (v_set * gains.approach_time))
    a = gains.compensation
    d_heave = a * tip_heave_rate - state.heave / gains.washout_time
    reference = state.length - state.heave
    line_speed = (
        state.speed
        - a * tip_heave_rate
        + state.heave / gains.washout_time
        + gains.payout_feedback * (reference - length)
    )
    omega_r = saturate(line_speed, speed_limit, smooth=smooth) / radius
    error = omega_r - drum_speed
    feedforward = -gains.load_feedforward * radius * tension
    torque = feedforward + gains.kp * error + gains.ki * state.integral
    excess = saturate(torque, torque_limit, smooth=smooth) - torque
    d_integral = error + gains.anti_windup * excess / jnp.maximum(gains.ki, 1e-12)
    derivative = WinchControlState(
        length=state.speed,
        speed=(target - state.speed) / gains.speed_time_constant,
        integral=d_integral,
        heave=d_heave,
    )
    return WinchCommand(torque, omega_r, reference, derivative)
