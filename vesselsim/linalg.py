"""Small dense solves in plain jnp, with no LAPACK call.

Why not `jnp.linalg`: inside a vmapped solve on CPU, jaxlib 0.10.x runs batched LAPACK
kernels (LU, `eigh`) in parallel over XLA's intra-op thread pool and waits inside that
pool, which can deadlock the runtime when every pool thread waits (see
`tests/test_cpu_stress.py`). The matrices of the hot loop are tiny (3×3 blocks, the
n × n inertia with n = 6 + k), so closed forms and an unrolled Cholesky cost a few
microseconds and run anywhere, batched or not.

Shapes are static; loops over them unroll at trace time.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float


def det3(a: Float[Array, "... 3 3"]) -> Float[Array, "..."]:
    """Determinant of 3×3 matrices (leading axes batch)."""
    return (
        a[..., 0, 0] * (a[..., 1, 1] * a[..., 2, 2] - a[..., 1, 2] * a[..., 2, 1])
        - a[..., 0, 1] * (a[..., 1, 0] * a[..., 2, 2] - a[..., 1, 2] * a[..., 2, 0])
        + a[..., 0, 2] * (a[..., 1, 0] * a[..., 2, 1] - a[..., 1, 1] * a[..., 2, 0])
    )


def inv3(a: Float[Array, "... 3 3"]) -> Float[Array, "... 3 3"]:
    """Inverse of 3×3 matrices by cofactors: adj(A) / det(A) (leading axes batch).

    Exact in exact arithmetic; for the well-conditioned blocks it is used on (allocation
    Gram matrices, implicit-stage blocks I + h·(…)) its rounding is that of an LU.
    """
    c00 = a[..., 1, 1] * a[..., 2, 2] - a[..., 1, 2] * a[..., 2, 1]
    c01 = a[..., 1, 2] * a[..., 2, 0] - a[..., 1, 0] * a[..., 2, 2]
    c02 = a[..., 1, 0] * a[..., 2, 1] - a[..., 1, 1] * a[..., 2, 0]
    c10 = a[..., 0, 2] * a[..., 2, 1] - a[..., 0, 1] * a[..., 2, 2]
    c11 = a[..., 0, 0] * a[..., 2, 2] - a[..., 0, 2] * a[..., 2, 0]
    c12 = a[..., 0, 1] * a[..., 2, 0] - a[..., 0, 0] * a[..., 2, 1]
    c20 = a[..., 0, 1] * a[..., 1, 2] - a[..., 0, 2] * a[..., 1, 1]
    c21 = a[..., 0, 2] * a[..., 1, 0] - a[..., 0, 0] * a[..., 1, 2]
    c22 = a[..., 0, 0] * a[..., 1, 1] - a[..., 0, 1] * a[..., 1, 0]
    det = a[..., 0, 0] * c00 + a[..., 0, 1] * c01 + a[..., 0, 2] * c02
    adj = jnp.stack(
        [
            jnp.stack([c00, c10, c20], axis=-1),
            jnp.stack([c01, c11, c21], axis=-1),
            jnp.stack([c02, c12, c22], axis=-1),
        ],
        axis=-2,
    )
    return adj / det[..., None, None]


def solve3(a: Float[Array, "3 3"], b: Float[Array, "3 ..."]) -> Float[Array, "3 ..."]:
    """x with A x = b for a 3×3 A (b a vector (3,) or a matrix (3, r))."""
    return inv3(a) @ b


def cholesky(a: Float[Array, "n n"]) -> Float[Array, "n n"]:
    """Lower-triangular L with A = L Lᵀ for a symmetric positive definite A (unrolled).

    One row at a time, so the trace has n steps of vector work rather than n² scalars.
    """
    n = a.shape[0]
    lower = jnp.zeros_like(a)
    for j in range(n):
        row = lower[j, :j]
        d = jnp.sqrt(a[j, j] - row @ row)
        col = (a[j + 1 :, j] - lower[j + 1 :, :j] @ row) / d
        lower = lower.at[j, j].set(d).at[j + 1 :, j].set(col)
    return lower


def cholesky_solve(lower: Float[Array, "n n"], b: Float[Array, " n"]) -> Float[Array, " n"]:
    """x with L Lᵀ x = b, from the factor of `cholesky` (forward, then back substitution)."""
    n = lower.shape[0]
    y = jnp.zeros_like(b)
    for i in range(n):
        y = y.at[i].set((b[i] - lower[i, :i] @ y[:i]) / lower[i, i])
    x = jnp.zeros_like(b)
    for i in reversed(range(n)):
        x = x.at[i].set((y[i] - lower[i + 1 :, i] @ x[i + 1 :]) / lower[i, i])
    return x


def factored_spd_solve(
    a: Float[Array, "n n"], lower: Float[Array, "n n"], b: Float[Array, " n"]
) -> Float[Array, " n"]:
    """x (n,) with A x = b for a symmetric positive definite A whose factor L (`cholesky`)
    the caller already has, differentiated as A⁻¹ rather than through the substitutions.

    The forward value is `cholesky_solve(L, b)`. Derivatives come from
    `jax.lax.custom_linear_solve`: ẋ = A⁻¹ (ḃ − Ȧ x), and reverse mode is one more solve
    with the same factor (A is symmetric) and the outer product −x̄ xᵀ for Ā. Why: reverse
    mode through the unrolled factorisation and substitutions (scatters into L and x)
    cost about three times this on XLA:CPU, inside every step of a tuning gradient.
    L is held constant for the derivative (`stop_gradient`): the rule needs only A.
    """
    lower = jax.lax.stop_gradient(lower)
    return jax.lax.custom_linear_solve(
        lambda v: a @ v, b, lambda _, r: cholesky_solve(lower, r), symmetric=True
    )


def cholesky_columns(a: Float[Array, "n n"]) -> tuple[list[Array], list[Array]]:
    """The columns of L (A = L Lᵀ, A symmetric positive definite) and its diagonal, unrolled.

    Outer-product form: column j is A's column j (zeroed above the diagonal) over √A_jj,
    then A loses the rank-one l lᵀ. Every step is a few whole-vector operations, with no
    scatter into L, so the trace is short. Returns ([l_0 … l_{n−1}], each (n,) with exact
    zeros above row j, [L_00 … L_{n−1,n−1}] as scalars): `cholesky`'s factor up to rounding.
    """
    n = a.shape[0]
    columns, diagonal = [], []
    for j in range(n):
        col = a[:, j]
        d = jnp.sqrt(col[j])
        lower = col * (np.arange(n) >= j) / d
        if j + 1 < n:
            a = a - lower[:, None] * lower[None, :]
        columns.append(lower)
        diagonal.append(d)
    return columns, diagonal


def spd_solve(a: Float[Array, "n n"], b: Float[Array, " n"]) -> Float[Array, " n"]:
    """x (n,) with A x = b for a small symmetric positive definite A (the inertia B(q)).

    `cholesky_columns`, then column-oriented forward and back substitution (each step one
    scalar and one vector update). The value uses the lower triangle of A; derivatives
    are those of A⁻¹ b for the whole (symmetric) A, as in `factored_spd_solve`.
    """
    factor = cholesky_columns(jax.lax.stop_gradient(a))
    return jax.lax.custom_linear_solve(
        lambda v: a @ v, b, lambda _, r: _columns_solve(factor, r), symmetric=True
    )


def _columns_solve(factor, b):
    """x with L Lᵀ x = b for the factor (columns, diagonal) of `cholesky_columns`."""
    columns, diagonal = factor
    n = len(columns)
    y = []
    for j in range(n):
        y.append(b[j] / diagonal[j])
        b = b - columns[j] * y[j]
    # Lᵀ x = y from the last row up; x holds the entries solved so far, zeros elsewhere.
    x = jnp.zeros_like(b)
    unit = np.eye(n)
    for j in reversed(range(n)):
        x = x + unit[j] * ((y[j] - columns[j] @ x) / diagonal[j])
    return x


def inv_small(a: Float[Array, "n n"]) -> Float[Array, "n n"]:
    """Inverse of a small square matrix by Gauss–Jordan elimination without pivoting.

    Only for matrices whose leading minors stay well away from zero, such as the implicit
    stages' I + hγ·(damping, mobility) blocks (diagonally dominant for every step the
    solver takes); a 3×3 goes to `inv3`.
    """
    n = a.shape[0]
    if n == 3:
        return inv3(a)
    work = jnp.concatenate([a, jnp.eye(n, dtype=a.dtype)], axis=1)
    for j in range(n):
        work = work.at[j].divide(work[j, j])
        factors = work[:, j].at[j].set(0.0)
        work = work - factors[:, None] * work[j][None, :]
    return work[:, n:]
