"""Crane joint controller: computed torque plus PI, on the isolated crane (MODEL.md §10).

The crane is modelled, for control, with the vessel held fixed at the origin and upright
(vessel coordinates and quasi-velocities zero; MODEL.md eq. 100–109):

    B_c(q_c) ω̇_c + C_c(q_c, ω_c) ω_c + g_c(q_c) = τ_c            (k joints)

B_c, C_c ω_c and g_c are not written by hand: they come from the multibody IC-field of
MODEL.md §3–4 (`vesselsim.multibody`). With the vessel rows constrained (ω̇_v = 0, their
constraint forces discarded), the joint rows of B ω̇ = f_p + τ − Ḃ ω give

    B_c = B[6:, 6:],   C_c ω_c = (Ḃ ω)[6:] − f_p[6:],   g_c = ∂V/∂q_c = −(gravity quasi-force)[6:],

which are B's joint block (composite-rigid-body algorithm) and the Newton–Euler pass of
the fixed-base crane with zero joint accelerations (`multibody.fixed_base_bias`):
C_c ω_c + g_c is that pass with gravity, C_c ω_c the same pass without.

The controller (MODEL.md eq. 110), with the reference (q_cd, q̇_cd, q̈_cd) from the crane
reference model (eq. 99, `reference_filter.crane_reference_filter`):

    e₁ = q_c − q_cd,   e₂ = ω_c − q̇_cd,   ė_I = e₁
    τ  = C_c ω_c + g_c + B_c q̈_cd − K_d e₂ − K_p e₁ − K_I e_I
    τ_c = sat(τ, ±τ_max)

With exact model knowledge and no saturation the closed loop is B_c(q_c) ë₁ + K_d ė₁ +
K_p e₁ + K_I ∫e₁ = 0. Anti-windup is conditional integration: ė_I = s(τ) e₁, where s is the
slope of the saturation (1 inside the limits, 0 while clipped; the smooth variant uses the
smooth slope), so the integrator stops while the drive is at its limit. Units: joint
angles [rad] (revolute) or [m] (prismatic), torques [N·m] (or forces [N]).
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .. import validation as check
from ..constants import GRAVITY
from ..linalg import spd_solve
from ..multibody import (
    Multibody,
    chain_in_frames,
    composite_inertia,
    fixed_base_bias,
    link_frames,
    mass_matrix,
)
from ..ports import Kinematics
from .reference_filter import (
    ReferenceFilterParams,
    ReferenceOutput,
    ReferenceState,
    crane_reference_filter,
    reference_filter_derivative,
    reference_initial_state,
)
from .saturation import DEFAULT_SHARPNESS, saturate

#: Default design: closed-loop natural frequency [rad/s], relative damping [-] and the
#: integral ratio K_I = K_p ω_n · ratio (the integral zero a decade below ω_n).
DEFAULT_CRANE_OMEGA_N = 1.0
DEFAULT_CRANE_ZETA = 1.0
DEFAULT_CRANE_INTEGRAL_RATIO = 0.1
#: Closed-loop natural frequency [rad/s] of the crane drives on the moving vessel: the
#: controller's model holds the vessel fixed, so the vessel's motion is a disturbance it
#: rejects as ~1/ω_n². At 1 rad/s the reference sea moved the jib by ±2°; 3 rad/s keeps
#: the joints within a few tenths of a degree and stays far from the solver's step scale.
IN_LOOP_CRANE_OMEGA_N = 3.0


def _vessel_fixed(mb: Multibody, x_c: Float[Array, " k"]) -> Float[Array, " n"]:
    """The full (n,) vector with zero vessel entries and the joint entries `x_c`."""
    return jnp.concatenate([jnp.zeros(6), jnp.asarray(x_c, dtype=float)])


@eqx.filter_jit  # one program: op by op, B(q) is a few hundred kernels looked up at start-up
def joint_inertia(mb: Multibody, setpoint) -> Float[Array, " k"]:
    """B_jj [kg·m²]: the diagonal of the crane block of B at `setpoint` (k,) [rad], vessel
    at the origin, as `default_crane_gains` places its poles on."""
    return jnp.diag(mass_matrix(mb, _vessel_fixed(mb, setpoint))[6:, 6:])


def _check_joint_vector(mb: Multibody, name: str, value) -> Array:
    value = jnp.asarray(value, dtype=float)
    check.check_shape(name, value, (mb.n_joints,))
    return value


def crane_dynamics(
    mb: Multibody, q_c, omega_c, g=GRAVITY
) -> tuple[Float[Array, "k k"], Float[Array, " k"], Float[Array, " k"]]:
    """Isolated crane dynamics with the vessel fixed at the origin, upright (MODEL.md §10).

    Args:
        mb: the multibody (vessel + k-joint chain).
        q_c: (k,) joint coordinates [rad or m].
        omega_c: (k,) joint rates [rad/s or m/s].
        g: gravitational acceleration [m/s²].

    Returns:
        (B_c, C_c ω_c, g_c): the (k, k) joint block of the mass matrix B(q) [kg·m²], the
        (k,) Coriolis/centripetal torques C_c ω_c = (Ḃ ω − f_p)[joints] [N·m] and the (k,)
        gravity torques g_c = ∂V/∂q_c [N·m], all from `vesselsim.multibody` at
        q = [0₆, q_c], ω = [0₆, ω_c]. The crane then obeys B_c ω̇_c + C_c ω_c + g_c = τ_c.
        (For prismatic joints read kg for kg·m² and N for N·m.)
    """
    q_c = _check_joint_vector(mb, "q_c", q_c)
    omega_c = _check_joint_vector(mb, "omega_c", omega_c)
    chain = chain_in_frames(mb, link_frames(mb, _vessel_fixed(mb, q_c)))
    return _crane_model(composite_inertia(chain)[6:, 6:], chain, omega_c, g)


def _crane_model(b_c, chain, omega_c, g):
    """(B_c, C_c ω_c, g_c) from B's joint block and the chain: the one implementation
    that `crane_dynamics` and `crane_dynamics_from_kinematics` share."""
    coriolis, gravity = fixed_base_bias(chain, omega_c, g)
    return b_c, coriolis, gravity


def crane_acceleration(mb: Multibody, q_c, omega_c, tau_c, g=GRAVITY) -> Float[Array, " k"]:
    """ω̇_c (k,) of the isolated crane under joint torques `tau_c` (k,) [N·m], gravity on.

    Solves B_c ω̇_c = τ_c − C_c ω_c − g_c (vessel held fixed at the origin, upright) by
    an unrolled Cholesky (B_c is SPD; batched LAPACK under vmap can deadlock the CPU runtime).
    """
    b_c, c_omega, g_c = crane_dynamics(mb, q_c, omega_c, g)
    tau_c = _check_joint_vector(mb, "tau_c", tau_c)
    return spd_solve(b_c, tau_c - c_omega - g_c)


def _ordered_limits(name, upper, params) -> None:
    if check.is_concrete((params.lower, upper)):
        lo, hi = np.asarray(params.lower), np.asarray(upper)
        if np.any(np.isnan(lo)) or np.any(np.isnan(hi)) or not np.all(lo <= hi):
            raise ValueError(
                f"joint limits must satisfy lower <= upper, got lower {lo.tolist()}, "
                f"upper {hi.tolist()}"
            )


_PER_JOINT = check.shape("k")
_GAIN_CHECKS = {
    "kp": (_PER_JOINT, "finite", "nonnegative"),
    "kd": (_PER_JOINT, "finite", "nonnegative"),
    "ki": (_PER_JOINT, "finite", "nonnegative"),
    "tau_max": ("positive",),
    "sharpness": (check.shape(), "positive"),
    "upper": (_ordered_limits,),
}


class CraneControlParams(eqx.Module):
    """Crane computed-torque + PI gains and limits (MODEL.md eq. 110); array leaves.

    Attributes:
        kp: (k,) proportional gains K_p >= 0 [N·m/rad].
        kd: (k,) derivative gains K_d >= 0 [N·m·s/rad].
        ki: (k,) integral gains K_I >= 0 [N·m/(rad·s)].
        tau_max: (k,) drive limits > 0 on |τ_c| [N·m]; +inf (default) for none.
        lower, upper: (k,) joint limits [rad] (−inf, +inf by default), used to reject
            unreachable references (`check_crane_reference`); lower <= upper.
        sharpness: () dimensionless sharpness k > 0 of the smooth saturation.
        smooth: static; False for the exact clip (simulation), True for the smooth,
            differentiable saturation (gradient-based tuning).
    (For prismatic joints read m for rad and N for N·m.)
    """

    kp: Float[Array, " k"] = eqx.field(converter=check.as_float)
    kd: Float[Array, " k"] = eqx.field(converter=check.as_float)
    ki: Float[Array, " k"] = eqx.field(converter=check.as_float)
    tau_max: Float[Array, " k"] = eqx.field(converter=check.as_float, default=None)
    lower: Float[Array, " k"] = eqx.field(converter=check.as_float, default=None)
    upper: Float[Array, " k"] = eqx.field(converter=check.as_float, default=None)
    sharpness: Float[Array, ""] = eqx.field(converter=check.as_float, default=DEFAULT_SHARPNESS)
    smooth: bool = eqx.field(static=True, converter=bool, default=False)

    def __post_init__(self):
        # None is no limit, a scalar the same limit on every joint.
        k = np.shape(self.kp)
        for name, fill in (("tau_max", jnp.inf), ("lower", -jnp.inf), ("upper", jnp.inf)):
            value = getattr(self, name)
            if value is None:
                setattr(self, name, jnp.full(k, fill))
            elif len(k) == 1:  # any other kp is reported by __check_init__
                setattr(self, name, jnp.broadcast_to(check.as_float(value), k))

    def __check_init__(self):
        check.check_fields(self, _GAIN_CHECKS)


def check_crane_reference(params: CraneControlParams, q_ref, name: str = "q_ref") -> None:
    """Raise ValueError if a crane reference `q_ref` (k,) or (s, k) [rad] leaves the limits.

    Checking the set-points is enough: the critically damped reference model (eq. 99)
    moves monotonically from the start to each set-point, so it never overshoots them.
    Traced values (under jit) are not checked.
    """
    if not check.is_concrete((q_ref, params.lower, params.upper)):
        return
    rows = np.atleast_2d(np.asarray(q_ref, dtype=float))
    lo, hi = np.asarray(params.lower), np.asarray(params.upper)
    if rows.shape[-1] != lo.shape[0]:
        raise ValueError(f"{name} must have {lo.shape[0]} joint entries, got {rows.shape}")
    for row in rows:
        for j, value in enumerate(row):
            if not lo[j] <= value <= hi[j]:
                raise ValueError(
                    f"unreachable crane reference {name}: joint {j + 1} (index {j}) at "
                    f"{value:.6g} rad ({np.rad2deg(value):.4g}°) is outside its allowed range "
                    f"[{lo[j]:.6g}, {hi[j]:.6g}] rad "
                    f"([{np.rad2deg(lo[j]):.4g}°, {np.rad2deg(hi[j]):.4g}°])"
                )


def default_crane_gains(
    mb: Multibody,
    q_ref,
    omega_n=DEFAULT_CRANE_OMEGA_N,
    zeta=DEFAULT_CRANE_ZETA,
    *,
    integral_ratio=DEFAULT_CRANE_INTEGRAL_RATIO,
    tau_max=None,
    lower=None,
    upper=None,
    sharpness=DEFAULT_SHARPNESS,
    smooth: bool = False,
) -> CraneControlParams:
    """Pole placement on the diagonal of B_c at the reference pose `q_ref` (k,) [rad].

    Per joint, with B_jj = B_c(q_ref)[j, j] [kg·m²]: K_p = B_jj ω_n², K_d = 2 ζ ω_n B_jj,
    K_I = K_p ω_n · integral_ratio (1/10 by default). `omega_n` [rad/s] and `zeta` [-] are
    scalars or (k,). The remaining arguments go to `CraneControlParams`; `q_ref` is
    checked against the joint limits.
    """
    q_ref = _check_joint_vector(mb, "q_ref", q_ref)
    check.check_positive("omega_n", omega_n)
    check.check_positive("zeta", zeta)
    check.check_nonnegative("integral_ratio", integral_ratio)
    omega_n = jnp.asarray(omega_n, dtype=float)
    zeta = jnp.asarray(zeta, dtype=float)
    b_jj = joint_inertia(mb, q_ref)
    kp = b_jj * omega_n**2
    kd = 2.0 * zeta * omega_n * b_jj
    ki = kp * omega_n * integral_ratio
    params = CraneControlParams(kp, kd, ki, tau_max, lower, upper, sharpness, smooth)
    check_crane_reference(params, q_ref)
    return params


def _saturation_slope(x: Array, limit: Array, sharpness: Array, smooth: bool) -> Array:
    """d sat(x)/dx of `saturate`: 1 inside the limits, 0 while clipped (smooth: tanh box)."""
    if not smooth:
        return jnp.where(jnp.abs(x) <= limit, 1.0, 0.0)
    finite = jnp.isfinite(limit)
    a = jnp.where(finite, limit, 1.0)
    s = sharpness / a
    slope = 0.5 * (jnp.tanh(s * (x + a)) - jnp.tanh(s * (x - a)))
    return jnp.where(finite, slope, 1.0)


def crane_control_derivative(
    params: CraneControlParams,
    mb: Multibody,
    q_c,
    omega_c,
    e_int,
    ref: ReferenceOutput,
    g=GRAVITY,
) -> tuple[Float[Array, " k"], Float[Array, " k"]]:
    """Computed torque + PI of MODEL.md eq. 110, with conditional-integration anti-windup.

    Args:
        params: gains and limits.
        mb: the multibody whose crane is controlled (its model is the controller's).
        q_c, omega_c: (k,) measured joint angles [rad] and rates [rad/s].
        e_int: (k,) the controller state e_I = ∫ e₁ dt [rad·s].
        ref: the reference (q_cd, q̇_cd, q̈_cd), each (k,), from `reference_filter_derivative`.
        g: gravitational acceleration [m/s²] used for g_c.

    Returns:
        (tau, d_e_int): the drive torques τ_c = sat(τ, ±τ_max) (k,) [N·m], with
        τ = C_c ω_c + g_c + B_c q̈_cd − K_d e₂ − K_p e₁ − K_I e_I, and ė_I = s(τ) e₁ (k,)
        [rad], s the saturation slope (integration stops while τ is clipped).
        A concrete reference outside the joint limits raises ValueError.
    """
    check_crane_reference(params, ref.x, "ref.x")
    q_c = _check_joint_vector(mb, "q_c", q_c)
    omega_c = _check_joint_vector(mb, "omega_c", omega_c)
    e_int = _check_joint_vector(mb, "e_int", e_int)
    dynamics = crane_dynamics(mb, q_c, omega_c, g)
    return crane_control_torque(params, dynamics, q_c, omega_c, e_int, ref)


def crane_control_torque(
    params: CraneControlParams,
    dynamics: tuple[Array, Array, Array],
    q_c,
    omega_c,
    e_int,
    ref: ReferenceOutput,
) -> tuple[Float[Array, " k"], Float[Array, " k"]]:
    """`crane_control_derivative` with the model terms given: dynamics = (B_c, C_c ω_c, g_c)
    from `crane_dynamics` at (q_c, omega_c). For an assembly that evaluates the crane
    dynamics once per step and shares it; the joint limits are not checked here.
    """
    b_c, c_omega, g_c = dynamics
    e1 = q_c - ref.x
    e2 = omega_c - ref.dx
    tau = c_omega + g_c + b_c @ ref.ddx - params.kd * e2 - params.kp * e1 - params.ki * e_int
    tau_c = saturate(tau, params.tau_max, params.sharpness, params.smooth)
    slope = _saturation_slope(tau, params.tau_max, params.sharpness, params.smooth)
    return tau_c, slope * e1


def crane_errors(q_c: ArrayLike, omega_c: ArrayLike, ref: ReferenceOutput) -> tuple[Array, Array]:
    """(e₁, e₂) = (q_c − q_cd, ω_c − q̇_cd), each (k,) [rad, rad/s] (MODEL.md eq. 110)."""
    return jnp.asarray(q_c) - ref.x, jnp.asarray(omega_c) - ref.dx


def crane_dynamics_from_kinematics(
    mb: Multibody, kin: Kinematics, g=GRAVITY, omega_c=None
) -> tuple[Float[Array, "k k"], Float[Array, " k"], Float[Array, " k"]]:
    """`crane_dynamics` at the plant's own joint angles and rates (or the joint rates
    `omega_c` (k,) given), from the port step.

    In vessel body axes B(q) and the `Chain` depend on the joint coordinates alone, so the
    vessel-fixed model of eq. 100–109 shares the plant's: B_c is B's joint block
    (`kin.inertia[6:, 6:]`, the added mass acts on the vessel block only) and C_c ω_c, g_c
    the fixed-base Newton–Euler pass over `kin.chain` (`multibody.fixed_base_bias`). No
    second walk of the chain.

    Returns (B_c (k, k) [kg·m²], C_c ω_c (k,) [N·m], g_c (k,) [N·m]), as `crane_dynamics`.
    """
    omega_c = kin.omega[6:] if omega_c is None else omega_c
    return _crane_model(kin.inertia[6:, 6:], kin.chain, omega_c, g)


def _within_limits(name, setpoint, crane) -> None:
    check_crane_reference(crane.gains, setpoint, name)


_CONTROLLER_CHECKS = {
    "setpoint": (_PER_JOINT, "finite", _within_limits),
    "reference": (check.sub("{}.v_max", _PER_JOINT, part=lambda ref: ref.v_max),),
    "load_feedforward": (check.shape(), (0.0, 1.0)),
}


class CraneController(eqx.Module):
    """The crane's reference model, set-point and computed-torque + PI gains (eq. 99, 110).

    reference: the per-joint rate-limited reference filter (k joints).
    setpoint: (k,) joint set-points q_r [rad] (held constant over a run).
    gains: `CraneControlParams` (K_p, K_d, K_I, drive limits, joint limits).
    load_feedforward: () in [0, 1], the share of the measured tip load fed forward.
    """

    reference: ReferenceFilterParams
    setpoint: Float[Array, " k"] = eqx.field(converter=check.as_float)
    gains: CraneControlParams
    load_feedforward: Float[Array, ""] = eqx.field(converter=check.as_float, default=1.0)

    def __check_init__(self):
        check.check_fields(self, _CONTROLLER_CHECKS, k=self.gains.kp.shape[0])


def default_crane_controller(
    mb: Multibody,
    setpoint,
    *,
    smooth: bool = False,
    load_feedforward=1.0,
    omega_n=IN_LOOP_CRANE_OMEGA_N,
    **gain_options,
) -> CraneController:
    """Pole-placement gains at `setpoint` (k,) [rad] and the default crane reference
    filter. `gain_options` go to `default_crane_gains` (zeta, integral_ratio, tau_max,
    lower, upper)."""
    gains = default_crane_gains(mb, setpoint, omega_n, smooth=smooth, **gain_options)
    reference = crane_reference_filter(smooth=smooth, joints=mb.n_joints)
    return CraneController(reference, setpoint, gains, load_feedforward)


class CraneState(eqx.Module):
    """Crane controller state: reference model (q_cd, q̇_cd) (k,) each, and ∫ e₁ dt (k,)."""

    reference: ReferenceState
    integral: Float[Array, " k"]


def crane_initial_state(q_c: Float[Array, " k"]) -> CraneState:
    """At rest on the joint angles `q_c` (k,) [rad]: the reference starts there."""
    q_c = jnp.asarray(q_c, dtype=float)
    return CraneState(reference_initial_state(q_c), jnp.zeros_like(q_c))


def crane_drive(
    crane: CraneController, mb: Multibody, kin: Kinematics, state: CraneState, g=GRAVITY
) -> tuple[Float[Array, " k"], CraneState, ReferenceOutput]:
    """Drive torques τ_c (k,) [N·m] on the joint port, d(state)/dt and the reference.

    The torque is eq. 110 on the measured joint angles and rates, with the controller's
    model from the port step (`crane_dynamics_from_kinematics`). The load feed-forward is
    the wire port's (`ports.tip_quasi_force`).
    """
    q_c, omega_c = kin.q[6:], kin.omega[6:]
    ref, d_reference = reference_filter_derivative(crane.reference, state.reference, crane.setpoint)
    dynamics = crane_dynamics_from_kinematics(mb, kin, g)
    tau_c, d_integral = crane_control_torque(
        crane.gains, dynamics, q_c, omega_c, state.integral, ref
    )
    return tau_c, CraneState(d_reference, d_integral), ref
