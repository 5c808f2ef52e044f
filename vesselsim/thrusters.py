"""The two-state thruster model of Healey et al. (1995) and the thruster layout (MODEL.md §9).

Per thruster i the states are the shaft speed ω_p,i [rad/s] and the axial flow speed in the
duct u_a,i [m/s], both positive when the thruster pushes the vessel along its unit direction
u_i. With u_p = 0.7 R ω_p, V² = u_p² + u_a², θ = atan2(u_a, u_p), α = p_0.7 − θ and the duct
area A = π R²:

    L = ½ ρ V² A C_L sin 2α,        D = ½ ρ V² A C_D (1 − cos 2α)
    T = L cos θ − D sin θ,           Q_h = 0.7 R (L sin θ + D cos θ)
    J_p ω̇_p = Q_m − d_p ω_p − Q_h,   m_w u̇_a + 2 ρ A |ū_a| ū_a = T,   ū_a = u_a − u_T

Reverse thrust: sin 2α and cos 2α have period π in θ, and (ω_p, u_a) → (−ω_p, −u_a) turns θ
into θ ± π, so T and Q_h are odd functions of the state. The model is therefore symmetric
in both directions of rotation; this is exact for a tunnel thruster (symmetric blade
sections) and a deliberate simplification for the main propellers, whose reverse bollard
thrust equals the forward one here.

Ports: u_T,i = u_iᵀ v_P,i is the speed of the thruster along its own axis from the vessel
motion (body-frame velocity of the thruster point, `thruster_axial_speed`). The vessel
receives the body-frame wrench Σ [u_i T_i; r_i × u_i T_i] about the body origin
(`thrust_to_body_wrench`). The pair is power-consistent: Σ T_i u_T,i = νᵀ wrench.
"""

from __future__ import annotations

from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from . import validation as check
from .constants import RHO_WATER

# Below |V| = 1e-12 m/s the inflow angle is undefined; the forces there are < 1e-20 N.
_V2_MIN = 1e-24


def _nonzero_rows(name, value, obj) -> None:
    if check.is_concrete(value):
        lengths = np.linalg.norm(np.asarray(value), axis=1)
        if not np.all(lengths > 0):
            bad = np.flatnonzero(~(lengths > 0)).tolist()
            raise ValueError(
                f"{name} must be non-zero vectors, got zero length for thrusters {bad}: "
                f"{np.asarray(value).tolist()}"
            )


def _per_thruster(value, m: int):
    arr = check.as_float(value)
    return jnp.full((m,), arr) if arr.ndim == 0 else arr


_PER_THRUSTER = check.shape("m")
_CHECKS = {
    "position": (check.shape("m", 3, nonempty=True, noun="thrusters"), "finite"),
    "direction": (check.shape("m", 3), "finite", _nonzero_rows),
    "radius": (_PER_THRUSTER, "positive"),
    "pitch": (_PER_THRUSTER, "positive", (0.0, float(np.pi / 2))),
    "lift_coefficient": (_PER_THRUSTER, "nonnegative"),
    "drag_coefficient": (_PER_THRUSTER, "nonnegative"),
    "shaft_inertia": (_PER_THRUSTER, "positive"),
    "shaft_friction": (_PER_THRUSTER, "nonnegative"),
    "duct_mass": (_PER_THRUSTER, "positive"),
    "p_max": (_PER_THRUSTER, "positive"),
}


class ThrusterParams(eqx.Module):
    """A set of m thrusters: per-thruster coefficients as (m,) arrays, layout as (m, 3).

    position: (m, 3) r_i, thruster centre in body axes [m] (x fwd, y stbd, z down).
    direction: (m, 3) u_i, unit thrust direction in body axes (normalised on input).
    radius: (m,) propeller / duct radius R [m]; A = π R².
    pitch: (m,) pitch angle at 0.7 R, p_0.7 [rad], in (0, π/2].
    lift_coefficient, drag_coefficient: (m,) C_L, C_D of the blade section [-].
    shaft_inertia: (m,) J_p [kg·m²] (propeller, entrained water, shaft and motor rotor).
    shaft_friction: (m,) d_p [N·m·s/rad].
    duct_mass: (m,) m_w [kg], the water mass in the duct (see `duct_fluid_mass`).
    p_max: (m,) rated shaft power P_max [W].

    The number of thrusters m is the shape of the arrays (static); every number is a leaf.
    Scalars given for the (m,) entries are broadcast to all thrusters.
    """

    position: Float[Array, "m 3"]
    direction: Float[Array, "m 3"]
    radius: Float[Array, " m"]
    pitch: Float[Array, " m"]
    lift_coefficient: Float[Array, " m"]
    drag_coefficient: Float[Array, " m"]
    shaft_inertia: Float[Array, " m"]
    shaft_friction: Float[Array, " m"]
    duct_mass: Float[Array, " m"]
    p_max: Float[Array, " m"]

    def __init__(
        self,
        position,
        direction,
        radius,
        pitch,
        lift_coefficient,
        drag_coefficient,
        shaft_inertia,
        shaft_friction,
        duct_mass,
        p_max,
    ):
        # m comes from the layout, and a zero direction would be NaN once normalised: the
        # layout is checked before it is used.
        self.position = check.as_float(position)
        m = check.check_value("position", self.position, _CHECKS["position"])["m"]
        direction = check.as_float(direction)
        check.check_value("direction", direction, _CHECKS["direction"], m=m)
        self.direction = direction / jnp.linalg.norm(direction, axis=1, keepdims=True)
        self.radius, self.pitch, self.lift_coefficient, self.drag_coefficient = (
            _per_thruster(x, m) for x in (radius, pitch, lift_coefficient, drag_coefficient)
        )
        self.shaft_inertia, self.shaft_friction, self.duct_mass, self.p_max = (
            _per_thruster(x, m) for x in (shaft_inertia, shaft_friction, duct_mass, p_max)
        )

    def __check_init__(self):
        check.check_fields(self, _CHECKS)

    @property
    def count(self) -> int:
        """Number of thrusters m (static)."""
        return self.position.shape[0]

    @property
    def area(self) -> Float[Array, " m"]:
        """Duct area A = π R² [m²]."""
        return jnp.pi * self.radius**2


def duct_fluid_mass(radius, duct_length, rho=RHO_WATER) -> Float[Array, " m"]:
    """m_w = ρ A L_duct [kg]: the water column in a duct of radius R and length L_duct [m]."""
    radius = jnp.asarray(radius, dtype=float)
    return rho * jnp.pi * radius**2 * jnp.asarray(duct_length, dtype=float)


def smooth_abs(x, eps: float | None):
    """|x| (eps None) or sqrt(x² + eps²), whose derivatives of every order are continuous."""
    if eps is None:
        return jnp.abs(x)
    return jnp.sqrt(x * x + eps * eps)


def thruster_forces(
    params: ThrusterParams, omega_p: Float[Array, " m"], u_a: Float[Array, " m"], rho
) -> tuple[Float[Array, " m"], Float[Array, " m"]]:
    """Thrust T [N] along u_i and hydrodynamic shaft torque Q_h [N·m], each (m,) (§9, eq. 70–73).

    omega_p: shaft speeds [rad/s]; u_a: duct axial flow speeds [m/s]; rho: water density
    [kg/m³]. T > 0 pushes the vessel along u_i; Q_h > 0 opposes ω_p > 0.

    Gradients are finite everywhere: at V = 0 the inflow angle is replaced by 0, where the
    forces (∝ V²) and their first derivatives vanish anyway.
    """
    u_p = 0.7 * params.radius * omega_p
    v2 = u_p * u_p + u_a * u_a
    moving = v2 > _V2_MIN
    # atan2(0, 0) has a NaN gradient: feed it a harmless point where V vanishes.
    theta = jnp.arctan2(jnp.where(moving, u_a, 0.0), jnp.where(moving, u_p, 1.0))
    alpha = params.pitch - theta
    q_dyn = 0.5 * rho * v2 * params.area
    lift = q_dyn * params.lift_coefficient * jnp.sin(2.0 * alpha)
    drag = q_dyn * params.drag_coefficient * (1.0 - jnp.cos(2.0 * alpha))
    cos_t, sin_t = jnp.cos(theta), jnp.sin(theta)
    thrust = lift * cos_t - drag * sin_t
    torque = 0.7 * params.radius * (lift * sin_t + drag * cos_t)
    return thrust, torque


def thruster_state_derivative(
    params: ThrusterParams,
    omega_p: Float[Array, " m"],
    u_a: Float[Array, " m"],
    q_motor: Float[Array, " m"],
    u_T: Float[Array, " m"],
    rho,
    *,
    abs_eps: float | None = None,
) -> tuple[Float[Array, " m"], Float[Array, " m"]]:
    """(ω̇_p [rad/s²], u̇_a [m/s²]), each (m,), of the shaft and duct flow (§9, eq. 70, 75).

    J_p ω̇_p = Q_m − d_p ω_p − Q_h;  m_w u̇_a = T − 2 ρ A |ū_a| ū_a,  ū_a = u_a − u_T.

    q_motor: motor torque Q_m [N·m] (from the local thrust controller). u_T: speed of the
    thruster along u_i from the vessel motion [m/s] (the port, `thruster_axial_speed`).
    abs_eps: static; None uses the exact |ū_a| (its derivative is already continuous), a
    float [m/s] uses sqrt(ū_a² + eps²) so that second derivatives are smooth too.
    """
    thrust, torque = thruster_forces(params, omega_p, u_a, rho)
    omega_dot = (q_motor - params.shaft_friction * omega_p - torque) / params.shaft_inertia
    u_rel = u_a - u_T
    duct_drag = 2.0 * rho * params.area * smooth_abs(u_rel, abs_eps) * u_rel
    u_a_dot = (thrust - duct_drag) / params.duct_mass
    return omega_dot, u_a_dot


def shaft_power(q_motor: Float[Array, " m"], omega_p: Float[Array, " m"]) -> Float[Array, " m"]:
    """P_i = Q_m,i ω_p,i [W] (§9); the energy drawn is ∫ Σ |P_i| dt."""
    return q_motor * omega_p


def thruster_axial_speed(params: ThrusterParams, nu: Float[Array, "6"]) -> Float[Array, " m"]:
    """u_T,i = u_iᵀ (v + ω × r_i) [m/s], from the body-frame vessel velocity ν = [v; ω] (6,).

    Pass the velocity relative to the water (ν minus the current) for the inflow seen by
    the thruster.
    """
    v_point = nu[None, 0:3] + jnp.cross(nu[None, 3:6], params.position)
    return jnp.sum(params.direction * v_point, axis=1)


def thrust_to_body_wrench(params: ThrusterParams, thrust: Float[Array, " m"]) -> Float[Array, "6"]:
    """Body-frame wrench (6,) = [Σ u_i T_i; Σ r_i × u_i T_i] about the body origin [N, N·m] (§9)."""
    force = params.direction * thrust[:, None]
    moment = jnp.cross(params.position, force)
    return jnp.concatenate([jnp.sum(force, axis=0), jnp.sum(moment, axis=0)])


class BollardPoint(NamedTuple):
    """Steady state of each thruster at zero vessel speed (u_T = 0) and shaft power P, (m,) each.

    omega_p [rad/s], u_a [m/s], thrust [N], torque = hydrodynamic Q_h [N·m],
    q_motor = Q_m = P/ω_p [N·m], power = Q_m ω_p [W].
    """

    omega_p: Array
    u_a: Array
    thrust: Array
    torque: Array
    q_motor: Array
    power: Array


def _bisect(f, low, high, iterations: int = 200):
    """Root of the decreasing function f in [low, high], elementwise (f(low) > 0 > f(high))."""

    def body(_, bracket):
        lo, hi = bracket
        mid = 0.5 * (lo + hi)
        pos = f(mid) > 0
        return jnp.where(pos, mid, lo), jnp.where(pos, hi, mid)

    lo, hi = jax.lax.fori_loop(0, iterations, body, (low, high))
    return 0.5 * (lo + hi)


def _polish(f, x):
    """One Newton step from a root found without gradients: exact value, correct derivative."""
    x0 = jax.lax.stop_gradient(x)
    value, slope = jax.jvp(f, (x0,), (jnp.ones_like(x0),))
    return x0 - value / slope


def bollard_point(params: ThrusterParams, rho=RHO_WATER, power=None) -> BollardPoint:
    """Bollard steady state (u_T = 0, ω̇_p = u̇_a = 0) of every thruster at shaft power P [W].

    power: (m,) or scalar; defaults to P_max. Closed form: in the steady duct equation
    2 ρ A u_a² = T(u_p, u_a), both sides are homogeneous of degree 2 in (u_p, u_a), so the
    flow ratio k = u_a/u_p is a constant of the thruster; then T = c_T ω², Q_h = c_Q ω², and
    the shaft speed solves c_Q ω³ + d_p ω² = P. Both scalar roots are bracketed and bisected,
    then polished by a Newton step so that the result is differentiable in the parameters.
    Forward rotation; the reverse point is the negative of every field but the power.
    """
    rho = jnp.asarray(rho, dtype=float)
    power = params.p_max if power is None else jnp.broadcast_to(power, params.p_max.shape)
    check.check_positive("power", power)
    return _bollard_point(params, rho, power)


@eqx.filter_jit  # one program: op by op, the bisections are hundreds of kernels at start-up
def _bollard_point(params: ThrusterParams, rho, power) -> BollardPoint:
    """`bollard_point` with its inputs checked."""
    omega_unit = 1.0 / (0.7 * params.radius)  # shaft speed at which u_p = 1 m/s
    two_rho_a = 2.0 * rho * params.area

    def flow_residual(k):
        return thruster_forces(params, omega_unit, k, rho)[0] - two_rho_a * k * k

    # At α = 0 (k = tan p) lift and drag vanish, so the root lies below it.
    k_high = jnp.tan(jnp.minimum(params.pitch, 1.5))
    k = _polish(flow_residual, _bisect(flow_residual, jnp.zeros_like(k_high), k_high))
    u_a1 = k * 0.7 * params.radius  # steady u_a at ω_p = 1 rad/s
    c_thrust, c_torque = thruster_forces(params, jnp.ones_like(k), u_a1, rho)

    def power_residual(w):
        return power - (c_torque * w + params.shaft_friction) * w * w

    w_high = (power / c_torque) ** (1.0 / 3.0)
    omega = _polish(power_residual, _bisect(power_residual, jnp.zeros_like(w_high), w_high))
    q_motor = (c_torque * omega + params.shaft_friction) * omega
    return BollardPoint(
        omega_p=omega,
        u_a=u_a1 * omega,
        thrust=c_thrust * omega * omega,
        torque=c_torque * omega * omega,
        q_motor=q_motor,
        power=q_motor * omega,
    )
