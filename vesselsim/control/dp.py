"""Dynamic-positioning PID controller with anti-windup (MODEL.md §10, eq. 76–80).

Errors are formed in the North-East-heading axes of the inertial NED frame (MODEL.md §1):

    e   = x_d − x̂              (heading entry wrapped to (−π, π])
    e_D = ẋ_d − dx̂/dt,         dx̂/dt = Rz(ψ̂) ν̂   (ν̂ = [û, v̂, r̂] from the observer)
    e_I = ∫ e dt               (the controller state, NED axes)
    τ_n = K_p e + K_D e_D + K_I e_I                    [N, N, N·m], NED axes
    τ_b = Rz(ψ̂)ᵀ τ_n                                  body axes (surge, sway, yaw)
    τ_c = sat(τ_b, ±τ_max)                             the command to thrust allocation

Rz(ψ)ᵀ rotates the two force rows and leaves the yaw moment unchanged (Rz is the 3-DOF
rotation with a unit yaw row). Sign example: heading east (ψ = 90°), a pure north error
gives τ_b = (0, −K_p e_N, 0), a force to port, which for that heading points north.

Anti-windup by back-calculation (Åström & Hägglund): the part of the command that the
saturation removed, rotated back to NED, Δ_n = Rz(ψ̂)(τ_b − τ_c), bleeds the integrator,

    ė_I = e − Δ_n / K_aw,

so while the command is saturated e_I settles where the command sits at its limit
instead of growing without bound, and the plain integral resumes as soon as it is not.
Δ_n is zero inside the limits (exactly for the clip), so the unsaturated loop is the
plain PID. The exact clip is for simulation, a smooth tanh-based one (`saturate`) for
gradients; both are static choices.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .. import validation as check
from ..kinematics import rot_z
from .reference_filter import wrap_angle
from .saturation import DEFAULT_SHARPNESS, saturate

#: Default closed-loop design (surge/north, sway/east, yaw): natural frequencies [rad/s]
#: and relative damping. Periods ≈ 105 s (N, E) and ≈ 79 s (ψ): just faster than the
#: reference model (ω_r = 0.05 rad/s) so the vessel can follow it, and far below the wave
#: band so the loop does not react to residual wave-frequency motion.
DEFAULT_OMEGA_N = (0.06, 0.06, 0.08)
DEFAULT_ZETA = 0.9
#: K_I = K_p ω_n · ratio: the integral zero sits a decade below ω_n.
DEFAULT_INTEGRAL_RATIO = 0.1


_DOF = check.shape(3)
_CHECKS = {
    "kp": (_DOF, "nonnegative", "finite"),
    "kd": (_DOF, "nonnegative", "finite"),
    "ki": (_DOF, "nonnegative", "finite"),
    "tau_max": (_DOF, "positive"),
    "k_aw": (_DOF, "positive", "finite"),
    "sharpness": (check.shape(), "positive"),
}


class DPParams(eqx.Module):
    """DP PID gains and limits; every number is an array leaf (jax.grad reaches all).

    Attributes:
        kp: (3,) proportional gains [N/m, N/m, N·m/rad], NED axes, >= 0.
        kd: (3,) derivative gains [N·s/m, N·s/m, N·m·s/rad], >= 0.
        ki: (3,) integral gains [N/(m·s), N/(m·s), N·m/(rad·s)], >= 0.
        tau_max: (3,) limits > 0 of the body-frame command |τ_c| [N, N, N·m] (surge, sway,
            yaw); +inf for none.
        k_aw: (3,) back-calculation gains > 0 [N/m, N/m, N·m/rad]: the saturated excess
            Δ_n (N) is fed back to ė_I as Δ_n / k_aw (m). Smaller means stronger
            anti-windup; k_aw = K_I T_t with tracking time T_t. Default: K_p (1 where
            K_p = 0); `default_dp_gains` uses sqrt(K_I K_D).
        sharpness: () dimensionless sharpness of the smooth saturation (`saturate`).
        smooth: static; exact clip (False) or smooth tanh saturation (True).
        anti_windup: static; False switches the back-calculation off (plain integrator).
    """

    kp: Float[Array, "3"] = eqx.field(converter=check.as_float)
    kd: Float[Array, "3"] = eqx.field(converter=check.as_float)
    ki: Float[Array, "3"] = eqx.field(converter=check.as_float)
    tau_max: Float[Array, "3"] = eqx.field(converter=check.as_float, default=(np.inf,) * 3)
    k_aw: Float[Array, "3"] = eqx.field(converter=check.as_float, default=None)
    sharpness: Float[Array, ""] = eqx.field(converter=check.as_float, default=DEFAULT_SHARPNESS)
    smooth: bool = eqx.field(static=True, converter=bool, default=False)
    anti_windup: bool = eqx.field(static=True, converter=bool, default=True)

    def __post_init__(self):
        if self.k_aw is None:
            # T_t = T_i; an axis without P action gets 1 (it only matters when saturated).
            kp = check.as_float(self.kp)
            self.k_aw = jnp.where(kp > 0, kp, 1.0)

    def __check_init__(self):
        check.check_fields(self, _CHECKS)


def default_dp_gains(
    mass3: ArrayLike,
    damping3: ArrayLike,
    omega_n: ArrayLike = DEFAULT_OMEGA_N,
    zeta: ArrayLike = DEFAULT_ZETA,
    integral_ratio: ArrayLike = DEFAULT_INTEGRAL_RATIO,
    tau_max: ArrayLike = (np.inf, np.inf, np.inf),
    smooth: bool = False,
    anti_windup: bool = True,
    sharpness=DEFAULT_SHARPNESS,
) -> DPParams:
    """PID gains by pole placement on the decoupled 3-DOF vessel (MODEL.md §10).

    For each DOF the low-frequency model is M ẍ + D ẋ = τ (surge ≈ north etc. at the
    design heading); with τ = K_p e + K_D e_D the closed loop is
    M s² + (D + K_D) s + K_p = 0, so natural frequency ω_n and damping ζ need

        K_p = M ω_n²,   K_D = 2 ζ ω_n M − D  (clipped at 0),   K_I = K_p ω_n · ratio.

    Defaults: ω_n = (0.06, 0.06, 0.08) rad/s, ζ = 0.9, ratio = 0.1 (integral zero a
    decade below ω_n, which moves the PD poles only slightly). The back-calculation gain
    follows the tracking-time rule T_t = sqrt(T_i T_d), i.e. k_aw = sqrt(K_I K_D) (K_p
    where that is 0).

    Args:
        mass3: (3,) M = rigid + added mass in surge, sway [kg] and yaw [kg·m²], > 0.
        damping3: (3,) linear damping D [kg/s, kg/s, kg·m²/s], >= 0.
        omega_n, zeta, integral_ratio: (3,) or scalar design numbers (> 0, > 0, >= 0).
        tau_max: (3,) body-frame command limits [N, N, N·m].
    """
    mass3 = jnp.asarray(mass3, dtype=float)
    damping3 = jnp.asarray(damping3, dtype=float)
    check.check_shape("mass3", mass3, (3,))
    check.check_shape("damping3", damping3, (3,))
    check.check_positive("mass3", mass3)
    check.check_nonnegative("damping3", damping3)
    omega_n = jnp.broadcast_to(jnp.asarray(omega_n, dtype=float), (3,))
    zeta = jnp.broadcast_to(jnp.asarray(zeta, dtype=float), (3,))
    integral_ratio = jnp.broadcast_to(jnp.asarray(integral_ratio, dtype=float), (3,))
    check.check_positive("omega_n", omega_n)
    check.check_positive("zeta", zeta)
    check.check_nonnegative("integral_ratio", integral_ratio)
    kp = mass3 * omega_n**2
    # Natural damping larger than the design needs: no negative derivative gain.
    kd = jnp.maximum(2.0 * zeta * omega_n * mass3 - damping3, 0.0)
    ki = kp * omega_n * integral_ratio
    product = ki * kd
    # Double `where`: a finite gradient of sqrt where K_I K_D = 0.
    k_track = jnp.sqrt(jnp.where(product > 0, product, 1.0))
    k_aw = jnp.where(product > 0, k_track, kp)
    return DPParams(kp, kd, ki, tau_max, k_aw, sharpness, smooth, anti_windup)


def dp_errors(
    eta_d: Float[Array, "3"],
    eta_d_dot: Float[Array, "3"],
    eta_hat: Float[Array, "3"],
    nu_hat: Float[Array, "3"],
) -> tuple[Float[Array, "3"], Float[Array, "3"]]:
    """(e, e_D) of eq. 76–78 in NED axes; the heading error is wrapped to (−π, π]."""
    e = (eta_d - eta_hat).at[2].set(wrap_angle(eta_d[2] - eta_hat[2]))
    e_dot = eta_d_dot - rot_z(eta_hat[2]) @ nu_hat
    return e, e_dot


def dp_derivative(
    params: DPParams,
    e_int: Float[Array, "3"],
    eta_d: Float[Array, "3"],
    eta_d_dot: Float[Array, "3"],
    eta_hat: Float[Array, "3"],
    nu_hat: Float[Array, "3"],
) -> tuple[Float[Array, "3"], Float[Array, "3"]]:
    """DP PID, MODEL.md §10 eq. 76–80, with back-calculation anti-windup.

    Args:
        params: gains and limits.
        e_int: (3,) controller state e_I = ∫ e dt [m·s, m·s, rad·s], NED axes.
        eta_d, eta_d_dot: (3,) desired pose (N, E [m], ψ [rad]) and its rate, NED axes
            (the reference model's x_d, ẋ_d).
        eta_hat: (3,) estimated pose, NED axes (observer η̂).
        nu_hat: (3,) estimated body velocity (u, v [m/s], r [rad/s]) (observer ν̂).

    Returns:
        (tau_c, d_e_int): the body-frame command (3,) [N, N, N·m] (surge, sway, yaw),
        saturated at ±tau_max, and ė_I (3,).
    """
    e, e_dot = dp_errors(eta_d, eta_d_dot, eta_hat, nu_hat)
    tau_n = params.kp * e + params.kd * e_dot + params.ki * e_int
    rot = rot_z(eta_hat[2])
    tau_b = rot.T @ tau_n
    tau_c = saturate(tau_b, params.tau_max, params.sharpness, params.smooth)
    if params.anti_windup:
        excess_n = rot @ (tau_b - tau_c)
        d_e_int = e - excess_n / params.k_aw
    else:
        d_e_int = e
    return tau_c, d_e_int
