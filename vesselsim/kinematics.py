"""Rotations, skew matrices and the quasi-coordinate transforms α, β (MODEL.md §1–2).

Conventions: NED inertial frame, body frame x forward, y starboard, z down. Euler angles
Θ = [φ, θ, ψ] in radians, zyx order: R(Θ) = Rz(ψ) Ry(θ) Rx(φ) maps body coordinates to
inertial ones (c_n = R c_b).
"""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, Float


def skew(a: Float[Array, "3"]) -> Float[Array, "3 3"]:
    """Skew matrix S(a) with S(a) b = a × b."""
    return jnp.array(
        [
            [0.0, -a[2], a[1]],
            [a[2], 0.0, -a[0]],
            [-a[1], a[0], 0.0],
        ]
    )


def rot_x(angle) -> Float[Array, "3 3"]:
    """Elementary rotation about x by `angle` [rad]."""
    c, s = jnp.cos(angle), jnp.sin(angle)
    return jnp.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(angle) -> Float[Array, "3 3"]:
    """Elementary rotation about y by `angle` [rad]."""
    c, s = jnp.cos(angle), jnp.sin(angle)
    return jnp.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(angle) -> Float[Array, "3 3"]:
    """Elementary rotation about z by `angle` [rad]."""
    c, s = jnp.cos(angle), jnp.sin(angle)
    return jnp.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rotation(theta: Float[Array, "3"]) -> Float[Array, "3 3"]:
    """R(Θ) = Rz(ψ) Ry(θ) Rx(φ), body → inertial (MODEL.md §1, eq. 7)."""
    return rot_z(theta[2]) @ rot_y(theta[1]) @ rot_x(theta[0])


def axis_angle(axis: Float[Array, "3"], angle) -> Float[Array, "3 3"]:
    """Rotation by `angle` [rad] about the unit vector `axis` (Rodrigues' formula)."""
    k = skew(axis)
    return jnp.eye(3) + jnp.sin(angle) * k + (1.0 - jnp.cos(angle)) * (k @ k)


def euler_rate_matrix(theta: Float[Array, "3"]) -> Float[Array, "3 3"]:
    """T_Θ(Θ), with ω_b = T_Θ Θ̇ (MODEL.md §1, eq. 1–6).

    ω_b = [φ̇ − ψ̇ sθ, θ̇ cφ + ψ̇ cθ sφ, −θ̇ sφ + ψ̇ cθ cφ].
    """
    sphi, cphi = jnp.sin(theta[0]), jnp.cos(theta[0])
    sth, cth = jnp.sin(theta[1]), jnp.cos(theta[1])
    return jnp.array(
        [
            [1.0, 0.0, -sth],
            [0.0, cphi, cth * sphi],
            [0.0, -sphi, cth * cphi],
        ]
    )


def euler_rate_matrix_inv(theta: Float[Array, "3"]) -> Float[Array, "3 3"]:
    """T_Θ⁻¹, with Θ̇ = T_Θ⁻¹ ω_b (Fossen's T(Θ)); singular at θ = ±90°."""
    sphi, cphi = jnp.sin(theta[0]), jnp.cos(theta[0])
    cth, tth = jnp.cos(theta[1]), jnp.tan(theta[1])
    return jnp.array(
        [
            [1.0, sphi * tth, cphi * tth],
            [0.0, cphi, -sphi],
            [0.0, sphi / cth, cphi / cth],
        ]
    )


def _blockdiag(a: Float[Array, "3 3"], b: Float[Array, "3 3"], k: int) -> Float[Array, "n n"]:
    n = 6 + k
    out = jnp.zeros((n, n), dtype=a.dtype)
    out = out.at[0:3, 0:3].set(a).at[3:6, 3:6].set(b)
    return out.at[6:, 6:].set(jnp.eye(k, dtype=a.dtype))


def alpha_transpose(q: Float[Array, " n"]) -> Float[Array, "n n"]:
    """αᵀ(q) = blockdiag(Rᵀ, T_Θ, I_k), with ω = αᵀ q̇ (MODEL.md §2, eq. 14, 32)."""
    theta = q[3:6]
    return _blockdiag(rotation(theta).T, euler_rate_matrix(theta), q.shape[0] - 6)


def beta(q: Float[Array, " n"]) -> Float[Array, "n n"]:
    """β(q) = (αᵀ)⁻¹ = blockdiag(R, T_Θ⁻¹, I_k), with q̇ = β ω (MODEL.md §2, eq. 15–16, 33)."""
    theta = q[3:6]
    return _blockdiag(rotation(theta), euler_rate_matrix_inv(theta), q.shape[0] - 6)


def safe_norm(x: Float[Array, "... d"], eps: float = 1e-12) -> Float[Array, ...]:
    """Euclidean norm over the last axis with a finite gradient at zero."""
    sq = jnp.sum(x * x, axis=-1)
    safe_sq = jnp.where(sq > eps * eps, sq, 1.0)
    return jnp.where(sq > eps * eps, jnp.sqrt(safe_sq), 0.0)
