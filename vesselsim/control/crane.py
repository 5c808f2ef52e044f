"""Crane joint controller: computed torque plus PI, on the isolated crane (MODEL.md §10).

The crane is modelled, for control, with the vessel held fixed at the origin and upright
(vessel coordinates and quasi-velocities zero; MODEL.md eq. 100–109):

    B_c(q_c) ω̇_c + C_c(q_c, ω_c) ω_c + g_c(q_c) = τ_c            (k joints)

B_c, C_c ω_c and g_c are not written by hand: they are the joint rows of the multibody
IC-field of MODEL.md §3–4 (`vesselsim.multibody`). With the vessel rows constrained
(ω̇_v = 0, their constraint forces discarded), the joint rows of B ω̇ = f_p + τ − Ḃ ω give

    B_c = B[6:, 6:],   C_c ω_c = (Ḃ ω)[6:] − f_p[6:],   g_c = ∂V/∂q_c = −(gravity quasi-force)[6:].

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
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .. import _validation as check
from ..multibody import Multibody, gravity_quasi_force, mass_matrix, momentum_rate
from ..reference import GRAVITY
from .reference_filter import DEFAULT_SHARPNESS, ReferenceOutput, saturate

#: Default design: closed-loop natural frequency [rad/s], relative damping [-] and the
#: integral ratio K_I = K_p ω_n · ratio (the integral zero a decade below ω_n).
DEFAULT_CRANE_OMEGA_N = 1.0
DEFAULT_CRANE_ZETA = 1.0
DEFAULT_CRANE_INTEGRAL_RATIO = 0.1


def _vessel_fixed(mb: Multibody, x_c: Float[Array, " k"]) -> Float[Array, " n"]:
    """The full (n,) vector with zero vessel entries and the joint entries `x_c`."""
    return jnp.concatenate([jnp.zeros(6), jnp.asarray(x_c, dtype=float)])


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
    """
    q_c = _check_joint_vector(mb, "q_c", q_c)
    omega_c = _check_joint_vector(mb, "omega_c", omega_c)
    q = _vessel_fixed(mb, q_c)
    omega = _vessel_fixed(mb, omega_c)

    def inertia(qq):
        return mass_matrix(mb, qq)

    # At zero vessel pose and velocity β = I, so q̇ = ω.
    b_full, b_dot = jax.jvp(inertia, (q,), (omega,))
    f_p = momentum_rate(inertia, q, omega)
    coriolis = (b_dot @ omega - f_p)[6:]
    gravity = -gravity_quasi_force(mb, q, g)[6:]
    return b_full[6:, 6:], coriolis, gravity


def crane_acceleration(mb: Multibody, q_c, omega_c, tau_c, g=GRAVITY) -> Float[Array, " k"]:
    """ω̇_c (k,) of the isolated crane under joint torques `tau_c` (k,) [N·m], gravity on.

    Solves B_c ω̇_c = τ_c − C_c ω_c − g_c (vessel held fixed at the origin, upright).
    """
    b_c, c_omega, g_c = crane_dynamics(mb, q_c, omega_c, g)
    tau_c = _check_joint_vector(mb, "tau_c", tau_c)
    return jnp.linalg.solve(b_c, tau_c - c_omega - g_c)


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

    kp: Float[Array, " k"]
    kd: Float[Array, " k"]
    ki: Float[Array, " k"]
    tau_max: Float[Array, " k"]
    lower: Float[Array, " k"]
    upper: Float[Array, " k"]
    sharpness: Float[Array, ""]
    smooth: bool = eqx.field(static=True)

    def __init__(
        self,
        kp,
        kd,
        ki,
        tau_max=None,
        lower=None,
        upper=None,
        sharpness=DEFAULT_SHARPNESS,
        smooth: bool = False,
    ):
        self.kp = jnp.asarray(kp, dtype=float)
        if self.kp.ndim != 1:
            raise ValueError(f"kp must have shape (k,), got {self.kp.shape}")
        shape = self.kp.shape

        def vector(value, fill):
            if value is None:
                return jnp.full(shape, fill)
            return jnp.broadcast_to(jnp.asarray(value, dtype=float), shape)

        self.kd = jnp.asarray(kd, dtype=float)
        self.ki = jnp.asarray(ki, dtype=float)
        self.tau_max = vector(tau_max, jnp.inf)
        self.lower = vector(lower, -jnp.inf)
        self.upper = vector(upper, jnp.inf)
        self.sharpness = jnp.asarray(sharpness, dtype=float)
        self.smooth = bool(smooth)
        for name in ("kp", "kd", "ki"):
            value = getattr(self, name)
            check.check_shape(name, value, shape)
            check.check_finite(name, value)
            check.check_nonnegative(name, value)
        check.check_positive("tau_max", self.tau_max)
        check.check_shape("sharpness", self.sharpness, ())
        check.check_positive("sharpness", self.sharpness)
        if check.is_concrete((self.lower, self.upper)):
            lo, hi = np.asarray(self.lower), np.asarray(self.upper)
            if np.any(np.isnan(lo)) or np.any(np.isnan(hi)) or not np.all(lo <= hi):
                raise ValueError(
                    f"joint limits must satisfy lower <= upper, got lower {lo.tolist()}, "
                    f"upper {hi.tolist()}"
                )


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
    b_jj = jnp.diag(mass_matrix(mb, _vessel_fixed(mb, q_ref))[6:, 6:])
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
