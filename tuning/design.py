"""The tuner's unconstrained parameters θ of a `vesselsim.gains.Design`.

Every θ maps to positive gains inside the stability limits of `check_design`:

- DP PID per axis (N, E, ψ): ω_n = exp(θ) [rad/s], ζ = exp(θ) [-], integral ratio
  r = 2ζ·sigmoid(θ). For the decoupled axis M ẍ + (D + K_D) ẋ + K_p x + K_I ∫x = 0,
  Routh–Hurwitz needs (D + K_D) K_p > M K_I, i.e. r < 2ζ.
- Observer per axis: ω_c = ω₀ (1 + exp(θ)) > ω₀, κ₄ = exp(θ) [s⁻²] (K₄ = κ₄ M) and
  K₃/K₄ = ω_c sigmoid(θ) < ω_c [s⁻¹] (T_b = 1000 s stays fixed).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from vesselsim.control.design import Design, check_design


def logit(p):
    return jnp.log(p) - jnp.log1p(-p)


def to_params(design: Design, tp: float) -> dict[str, Float[Array, "3"]]:
    """θ of `design` (the inverse of `from_params`); ValueError if it is out of range."""
    check_design(design, tp)
    omega0 = 2.0 * jnp.pi / tp
    omega_c = design.cutoff_ratio * omega0
    return {
        "log_omega_n": jnp.log(design.omega_n),
        "log_zeta": jnp.log(design.zeta),
        "logit_integral": logit(design.integral_ratio / (2.0 * design.zeta)),
        "log_cutoff_excess": jnp.log(design.cutoff_ratio - 1.0),
        "log_k4_rate": jnp.log(design.k4_rate),
        "logit_k3": logit(design.k3_ratio / omega_c),
    }


def from_params(theta: dict, tp: float) -> Design:
    """The design numbers of θ: positive and inside the stability limits for any θ."""
    zeta = jnp.exp(theta["log_zeta"])
    cutoff_ratio = 1.0 + jnp.exp(theta["log_cutoff_excess"])
    omega_c = cutoff_ratio * 2.0 * jnp.pi / tp
    return Design(
        omega_n=jnp.exp(theta["log_omega_n"]),
        zeta=zeta,
        integral_ratio=2.0 * zeta * jax.nn.sigmoid(theta["logit_integral"]),
        cutoff_ratio=cutoff_ratio,
        k4_rate=jnp.exp(theta["log_k4_rate"]),
        k3_ratio=omega_c * jax.nn.sigmoid(theta["logit_k3"]),
    )
