"""Local thrust control: a PI loop on thrust per thruster, with a power limit (MODEL.md §10).

Eq. 82–85 with an explicit integrator state z (m,) [N·s]:

    e_T = T_c − T_m,    Q_d = K_pT e_T + K_iT z,    Q_m = sat(Q_d, ±Q_lim(ω_p))
    ż = e_T + K_aw (Q_m − Q_d)                      (back-calculation anti-windup)

While the torque saturates, the back-calculation term pulls K_iT z towards Q_m with time
constant 1 / (K_iT K_aw); with the default K_aw = 1/K_pT that is the integral time
T_i = K_pT / K_iT, so the integrator stays within the torque limit instead of winding up.
K_aw = 0 gives the plain PI with no anti-windup.

Power limit: Q_lim = min(P_max/|ω_p|, Q_max) [N·m], so that |Q_m ω_p| <= P_max and the
torque stays finite at ω_p = 0. The smooth variant (for gradients) uses

    Q_lim = P_max / (|ω_p|ⁿ + ω_min ⁿ)^(1/n),  ω_min = P_max / Q_max,
    sat(x) = x / (1 + (x/Q_lim)ⁿ)^(1/n),     n = SMOOTH_ORDER = 8 (even: no |·| needed),

both infinitely differentiable, both still strictly within the power limit, and within
0.1 % of the exact ones away from the corners (|x| < Q_lim/2, |ω_p| > 2 ω_min).

Inputs from elsewhere: T_c from thrust allocation, T_m the measured thrust (the thruster
model's T at the current state), ω_p the measured shaft speed, P_max from ThrusterParams.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from .. import validation as check
from ..constants import RHO_WATER
from ..thrusters import ThrusterParams, bollard_point
from .saturation import SMOOTH_ORDER, saturate_rational

_PER_THRUSTER = check.shape("m")
_CHECKS = {
    "k_p": (_PER_THRUSTER, "nonnegative"),
    "k_i": (_PER_THRUSTER, "nonnegative"),
    "k_aw": (_PER_THRUSTER, "nonnegative"),
    "q_max": (_PER_THRUSTER, "positive"),
}


class ThrustControlGains(eqx.Module):
    """Gains of the local thrust PI, one entry per thruster, (m,) each.

    k_p: K_pT [N·m/N = m];  k_i: K_iT [m/s];  k_aw: anti-windup gain K_aw [1/m] (0: none);
    q_max: motor torque cap Q_max [N·m], the torque limit at and near ω_p = 0.
    """

    k_p: Float[Array, " m"] = eqx.field(converter=check.as_float_1d)
    k_i: Float[Array, " m"] = eqx.field(converter=check.as_float_1d)
    k_aw: Float[Array, " m"] = eqx.field(converter=check.as_float_1d)
    q_max: Float[Array, " m"] = eqx.field(converter=check.as_float_1d)

    def __check_init__(self):
        check.check_fields(self, _CHECKS)


def default_thrust_gains(
    thrusters: ThrusterParams,
    rho=RHO_WATER,
    *,
    proportional: float = 0.5,
    integral_time: float = 0.25,
    torque_margin: float = 2.0,
) -> ThrustControlGains:
    """The default recipe, scaled by each thruster's bollard point at rated power.

    With Q_r, T_r the motor torque and thrust at the rated bollard point (`bollard_point`),
    the plant from motor torque to steady thrust has a gain of about T_r/Q_r, so
      K_pT = proportional · Q_r/T_r [m],  K_iT = K_pT / integral_time [m/s],
      K_aw = 1/K_pT (tracking time = integral time),  Q_max = torque_margin · Q_r.
    For the reference thrusters: K_pT ≈ 0.27 m (main), 0.18 m (tunnel); T_i = 0.25 s; the
    thrust settles in about a second after a step inside the power limit.
    """
    point = bollard_point(thrusters, rho)
    ratio = point.q_motor / point.thrust
    k_p = proportional * ratio
    return ThrustControlGains(
        k_p=k_p,
        k_i=k_p / integral_time,
        k_aw=1.0 / k_p,
        q_max=torque_margin * point.q_motor,
    )


def torque_limit(
    omega_p: Float[Array, " m"],
    p_max: Float[Array, " m"],
    q_max: Float[Array, " m"],
    *,
    smooth: bool = False,
) -> Float[Array, " m"]:
    """Q_lim(ω_p) [N·m], (m,): min(P_max/|ω_p|, Q_max), or its smooth variant (eq. 85)."""
    omega_min = p_max / q_max
    if smooth:
        n = SMOOTH_ORDER
        return p_max / (omega_p**n + omega_min**n) ** (1.0 / n)
    # max() rather than a division by |ω_p| keeps the value and gradient finite at ω_p = 0.
    return p_max / jnp.maximum(jnp.abs(omega_p), omega_min)


def thrust_controller_derivative(
    gains: ThrustControlGains,
    state: Float[Array, " m"],
    T_c: Float[Array, " m"],
    T_m: Float[Array, " m"],
    omega_p: Float[Array, " m"],
    p_max: Float[Array, " m"],
    *,
    smooth: bool = False,
) -> tuple[Float[Array, " m"], Float[Array, " m"]]:
    """(Q_m [N·m], ż [N]), each (m,): motor torque and integrator rate (MODEL.md §10, eq. 82–85).

    state: integrator z = ∫ e_T dt [N·s], (m,). T_c: commanded thrust [N]; T_m: measured
    thrust [N]; omega_p: shaft speed [rad/s]; p_max: rated power [W] (ThrusterParams.p_max).
    smooth: static; False gives the exact min and clip (for simulation), True the smooth
    limit and saturation (for gradients through saturated phases).
    """
    check.check_positive("p_max", p_max)
    e_t = T_c - T_m
    q_d = gains.k_p * e_t + gains.k_i * state
    q_lim = torque_limit(omega_p, p_max, gains.q_max, smooth=smooth)
    q_m = saturate_rational(q_d, q_lim, smooth=smooth)
    return q_m, e_t + gains.k_aw * (q_m - q_d)
