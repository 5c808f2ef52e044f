"""Nonlinear passive observer with wave filter and bias estimation (MODEL.md §10, eq. 86–87).

After Fossen & Strand (1999). Measurements y = [N, E, ψ] of the body origin (NED, m, m,
rad), control τ_c = [X, Y, N] in body axes (N, N, N·m). Per DOF i (N, E, ψ):

    ξ̂̇ = A_w ξ̂ + K₁ ỹ,     A_w = [[0, I₃], [−diag(ω₀ᵢ²), −2 diag(λᵢ ω₀ᵢ)]]
    η̂̇ = Rz(ψ) ν̂ + K₂ ỹ,   ỹ = y − ŷ,  ŷ = η̂ + C_w ξ̂,  C_w = [0₃, I₃]
    b̂̇ = −T_b⁻¹ b̂ + K₃ ỹ
    M ν̂̇ = −D ν̂ + Rz(ψ)ᵀ b̂ + τ_c + K₄ Rz(ψ)ᵀ ỹ

ξ̂ = [ξ̂₁, ξ̂₂]: ξ̂₂ = C_w ξ̂ is the wave-frequency motion estimate [m, m, rad], ξ̂₁ its
time integral. η̂ (NED) is the low-frequency pose, b̂ a slowly varying bias force in NED
axes [N, N, N·m], ν̂ the low-frequency body velocity [m/s, m/s, rad/s]. The yaw entry of
ỹ is wrapped to (−π, π]. Rz(ψ) uses the *measured* heading y_ψ, as Fossen & Strand do:
it keeps the error dynamics linear (time-varying) and is what makes the passivity proof
work; the compass is accurate enough for this.

Per DOF the wave filter is a notch: with K₃ = K₄ = 0,
η̂/y = ω_c (s² + 2λω₀ s + ω₀²) / ((s + ω_c)(s² + 2ζ_n ω₀ s + ω₀²)), a notch of depth
λ/ζ_n at ω₀ behind a first-order low-pass at ω_c.
"""

from __future__ import annotations

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .. import validation as check
from ..kinematics import rot_z
from .reference_filter import wrap_angle

#: Default gain recipe (MODEL.md §10, Fossen): λ, ζ_n and ω_c / ω₀.
DEFAULT_LAMBDA = 0.1
DEFAULT_ZETA_N = 1.0
DEFAULT_CUTOFF_RATIO = 1.2
#: K₄ = κ₄ · diag(M) with κ₄ = 0.1 s⁻² ("0.1, M-scaled"): the velocity loop then closes
#: near sqrt(κ₄) ≈ 0.32 rad/s, above the DP bandwidth (≈ 0.06 rad/s) and below the wave
#: band (ω₀ = 0.785 rad/s for Tp = 8 s).
DEFAULT_K4_RATE = 0.1
#: K₃ = 0.1 s⁻¹ · K₄: Fossen's ordering 1/T_b ≪ K₃/K₄ < ω₀ < ω_c holds for T_b = 1000 s.
DEFAULT_K3_RATIO = 0.1
#: Bias time constants T_b [s].
DEFAULT_BIAS_TIME = 1000.0


_DOF = check.shape(3)
_CHECKS = {
    "omega0": (_DOF, "positive", "finite"),
    "lam": (_DOF, "nonnegative"),
    "k1": (
        check.shape(6),
        "finite",
        check.sub("{}[:3]", (-np.inf, 0.0), part=lambda k1: k1[:3]),
        check.sub("{}[3:]", "nonnegative", part=lambda k1: k1[3:]),
    ),
    "k2": (_DOF, "nonnegative", "finite"),
    "k3": (_DOF, "nonnegative", "finite"),
    "k4": (_DOF, "nonnegative", "finite"),
    "t_b": (_DOF, "positive"),
    "mass": (_DOF, "positive", "finite"),
    "damping": (_DOF, "nonnegative"),
}


class ObserverParams(eqx.Module):
    """Gains and model of the passive observer; every number is an array leaf.

    Attributes (all per DOF N, E, ψ; units for N and E, ψ in rad instead of m):
        omega0: (3,) wave-filter peak frequencies ω₀ > 0 [rad/s].
        lam: (3,) wave-filter relative damping λ >= 0 [-].
        k1: (6,) diagonals of K₁ = [diag(k1[:3]); diag(k1[3:])]: k1[:3] <= 0 [-] feeds
            ξ̂̇₁, k1[3:] >= 0 [1/s] feeds ξ̂̇₂ (the notch structure of Fossen & Strand).
        k2: (3,) diag K₂ >= 0 [1/s].
        k3: (3,) diag K₃ >= 0 [N/(m·s)] (bias rate per metre of innovation).
        k4: (3,) diag K₄ >= 0 [N/m] in body axes (force per metre of innovation).
        t_b: (3,) bias time constants T_b > 0 [s] (+inf: random-walk bias).
        mass: (3,) M = rigid + added mass [kg, kg, kg·m²], > 0.
        damping: (3,) linear damping D [kg/s, kg/s, kg·m²/s], >= 0.
    """

    omega0: Float[Array, "3"] = eqx.field(converter=check.as_float)
    lam: Float[Array, "3"] = eqx.field(converter=check.as_float)
    k1: Float[Array, "6"] = eqx.field(converter=check.as_float)
    k2: Float[Array, "3"] = eqx.field(converter=check.as_float)
    k3: Float[Array, "3"] = eqx.field(converter=check.as_float)
    k4: Float[Array, "3"] = eqx.field(converter=check.as_float)
    t_b: Float[Array, "3"] = eqx.field(converter=check.as_float)
    mass: Float[Array, "3"] = eqx.field(converter=check.as_float)
    damping: Float[Array, "3"] = eqx.field(converter=check.as_float)

    def __check_init__(self):
        check.check_fields(self, _CHECKS)


def default_observer_gains(
    mass3: ArrayLike,
    damping3: ArrayLike,
    tp: ArrayLike = 8.0,
    *,
    omega0: ArrayLike | None = None,
    lam: ArrayLike = DEFAULT_LAMBDA,
    zeta_n: ArrayLike = DEFAULT_ZETA_N,
    omega_c: ArrayLike | None = None,
    k4_rate: ArrayLike = DEFAULT_K4_RATE,
    k3_ratio: ArrayLike = DEFAULT_K3_RATIO,
    t_b: ArrayLike = DEFAULT_BIAS_TIME,
) -> ObserverParams:
    """Fossen's gain recipe, exactly as MODEL.md §10 gives it.

    ω₀ᵢ = 2π/Tp, λᵢ = 0.1, ζ_nᵢ = 1, ω_cᵢ = 1.2 ω₀ᵢ,
    K₁ = [diag(−2(ζ_nᵢ − λᵢ) ω_cᵢ/ω₀ᵢ); diag(2 ω₀ᵢ (ζ_nᵢ − λᵢ))], K₂ = diag(ω_cᵢ).
    "K₄ ≈ 0.1, M-scaled" is read as K₄ = κ₄ diag(M) with κ₄ = `k4_rate` = 0.1 s⁻²:
    K₄ Rᵀỹ is a force (it enters M ν̂̇) and ỹ a length, so K₄ has units of M/s² (N/m).
    K₃ = `k3_ratio` · K₄ with k3_ratio = 0.1 s⁻¹ [N/(m·s)], T_b = 1000 s.

    Args:
        mass3: (3,) M [kg, kg, kg·m²]; damping3: (3,) D [kg/s, kg/s, kg·m²/s].
        tp: peak wave period [s] (sets ω₀ unless `omega0` is given).
        omega0, lam, zeta_n, omega_c, k4_rate, k3_ratio, t_b: scalars or (3,).
    """

    def vec(x):
        return jnp.broadcast_to(jnp.asarray(x, dtype=float), (3,))

    if omega0 is None:
        check.check_positive("tp", tp)
        omega0 = 2.0 * jnp.pi / vec(tp)
    omega0 = vec(omega0)
    check.check_positive("omega0", omega0)
    omega_c = DEFAULT_CUTOFF_RATIO * omega0 if omega_c is None else vec(omega_c)
    lam, zeta_n = vec(lam), vec(zeta_n)
    check.check_positive("omega_c", omega_c)
    check.check_nonnegative("lam", lam)
    check.check_positive("zeta_n", zeta_n)
    if check.is_concrete((lam, zeta_n)) and not np.all(np.asarray(zeta_n) >= np.asarray(lam)):
        raise ValueError(
            f"zeta_n must be >= lam for a notch, got {zeta_n.tolist()} < {lam.tolist()}"
        )
    check.check_nonnegative("k4_rate", k4_rate)
    check.check_nonnegative("k3_ratio", k3_ratio)
    mass3 = jnp.asarray(mass3, dtype=float)
    check.check_shape("mass3", mass3, (3,))
    check.check_positive("mass3", mass3)
    k1 = jnp.concatenate([-2.0 * (zeta_n - lam) * omega_c / omega0, 2.0 * omega0 * (zeta_n - lam)])
    k4 = vec(k4_rate) * mass3
    k3 = vec(k3_ratio) * k4
    return ObserverParams(omega0, lam, k1, omega_c, k3, k4, vec(t_b), mass3, damping3)


class ObserverState(eqx.Module):
    """Observer state: xi (6,) [ξ̂₁ (m·s, m·s, rad·s), ξ̂₂ (m, m, rad)], eta (3,) η̂ NED,
    bias (3,) b̂ NED [N, N, N·m], nu (3,) ν̂ body [m/s, m/s, rad/s]."""

    xi: Float[Array, "6"]
    eta: Float[Array, "3"]
    bias: Float[Array, "3"]
    nu: Float[Array, "3"]


class ObserverOutput(eqx.Module):
    """What the observer hands on: eta η̂ (3,) NED, nu ν̂ (3,) body, eta_wave ξ̂₂ (3,)
    the wave-frequency motion estimate, y_tilde ỹ (3,) the innovation (yaw wrapped)."""

    eta: Float[Array, "3"]
    nu: Float[Array, "3"]
    eta_wave: Float[Array, "3"]
    y_tilde: Float[Array, "3"]


def observer_initial_state(
    eta0: ArrayLike, nu0: ArrayLike | None = None, bias0: ArrayLike | None = None
) -> ObserverState:
    """Observer started at the pose `eta0` (3,), with no wave motion; ν̂, b̂ default to 0."""
    eta0 = jnp.asarray(eta0, dtype=float)
    check.check_shape("eta0", eta0, (3,))
    nu0 = jnp.zeros(3) if nu0 is None else jnp.asarray(nu0, dtype=float)
    bias0 = jnp.zeros(3) if bias0 is None else jnp.asarray(bias0, dtype=float)
    check.check_shape("nu0", nu0, (3,))
    check.check_shape("bias0", bias0, (3,))
    return ObserverState(jnp.zeros(6), eta0, bias0, nu0)


def observer_derivative(
    params: ObserverParams,
    state: ObserverState,
    y: Float[Array, "3"],
    tau_c: Float[Array, "3"],
) -> tuple[ObserverOutput, ObserverState]:
    """Passive observer, MODEL.md §10 eq. 86–87.

    Args:
        params: gains and the 3-DOF model (M, D).
        state: (ξ̂, η̂, b̂, ν̂).
        y: (3,) measured [N, E, ψ] (NED, m, m, rad), noise included if any.
        tau_c: (3,) body-frame control force [N, N, N·m] actually commanded.

    Returns:
        (output, d_state).
    """
    p = params
    xi1, xi2 = state.xi[0:3], state.xi[3:6]
    y_hat = state.eta + xi2
    y_tilde = (y - y_hat).at[2].set(wrap_angle(y[2] - y_hat[2]))
    rot = rot_z(y[2])
    d_xi = jnp.concatenate(
        [xi2, -(p.omega0**2) * xi1 - 2.0 * p.lam * p.omega0 * xi2]
    ) + p.k1 * jnp.concatenate([y_tilde, y_tilde])
    d_eta = rot @ state.nu + p.k2 * y_tilde
    d_bias = -state.bias / p.t_b + p.k3 * y_tilde
    force = -p.damping * state.nu + rot.T @ state.bias + tau_c + p.k4 * (rot.T @ y_tilde)
    d_nu = force / p.mass
    out = ObserverOutput(state.eta, state.nu, xi2, y_tilde)
    return out, ObserverState(d_xi, d_eta, d_bias, d_nu)


def measurement_noise(
    key: Array, ts: Float[Array, " n"], sigma: Float[Array, "3"]
) -> diffrax.LinearInterpolation:
    """Gaussian measurement noise on [N, E, ψ], reproducible from a JAX PRNG `key`.

    Independent N(0, σ²) samples are drawn at the grid `ts` (n,) [s] (strictly increasing)
    and linearly interpolated in between, so a diffrax vector field sees a continuous
    input; `.evaluate(t)` gives the (3,) noise [m, m, rad] at time t. Beyond the ends of
    `ts` diffrax extrapolates linearly, so let `ts` cover the whole simulation. The same key
    gives the same noise; the grid spacing sets its bandwidth.

    Args:
        key: a `jax.random` key.
        ts: (n,) sample times, n >= 2.
        sigma: (3,) standard deviations >= 0 [m, m, rad].
    """
    ts = jnp.asarray(ts, dtype=float)
    sigma = jnp.asarray(sigma, dtype=float)
    if ts.ndim != 1 or ts.shape[0] < 2:
        raise ValueError(f"ts must have shape (n,) with n >= 2, got {ts.shape}")
    check.check_shape("sigma", sigma, (3,))
    check.check_nonnegative("sigma", sigma)
    check.check_finite("sigma", sigma)
    if check.is_concrete(ts) and not np.all(np.diff(np.asarray(ts)) > 0):
        raise ValueError(f"ts must be strictly increasing, got {np.asarray(ts).tolist()[:8]}…")
    samples = jax.random.normal(key, (ts.shape[0], 3), dtype=float) * sigma[None, :]
    return diffrax.LinearInterpolation(ts=ts, ys=samples)
