"""The unrolled small solves of `vesselsim.linalg` and their derivatives."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vesselsim.linalg import cholesky, factored_spd_solve, spd_solve


def spd(n, seed):
    rng = np.random.default_rng(seed)
    m = rng.normal(size=(n, n))
    return m @ m.T + n * np.eye(n), rng.normal(size=n)


SOLVES = {
    "factored": lambda a, b: factored_spd_solve(a, cholesky(a), b),
    "spd_solve": spd_solve,
}


@pytest.mark.parametrize("name", sorted(SOLVES))
def test_value_is_numpys_solve(name):
    a, b = spd(9, 0)
    np.testing.assert_allclose(
        SOLVES[name](jnp.asarray(a), jnp.asarray(b)), np.linalg.solve(a, b), rtol=1e-12, atol=1e-14
    )


@pytest.mark.parametrize("name", sorted(SOLVES))
def test_derivatives_against_central_differences(name):
    """Reverse and forward mode in A (a symmetric perturbation) and b against central
    differences of numpy's solve: the implicit rule must be A⁻¹'s derivative."""
    a, b = spd(9, 1)
    rng = np.random.default_rng(2)
    da = rng.normal(size=(9, 9))
    da = da + da.T
    db = rng.normal(size=9)
    w = rng.normal(size=9)
    solve = SOLVES[name]

    def f(s):
        return jnp.dot(w, solve(jnp.asarray(a) + s * da, jnp.asarray(b) + s * db))

    h = 1e-6
    numeric = (
        w @ np.linalg.solve(a + h * da, b + h * db) - w @ np.linalg.solve(a - h * da, b - h * db)
    ) / (2 * h)
    np.testing.assert_allclose(jax.grad(f)(0.0), numeric, rtol=1e-7)
    np.testing.assert_allclose(jax.jvp(f, (0.0,), (1.0,))[1], numeric, rtol=1e-7)
    # Reverse mode in the matrix itself: Ā = −x̄ xᵀ with x̄ = A⁻¹ w (A symmetric).
    grad_a = jax.grad(lambda m: jnp.dot(w, solve(m, jnp.asarray(b))))(jnp.asarray(a))
    x, x_bar = np.linalg.solve(a, b), np.linalg.solve(a, w)
    np.testing.assert_allclose(grad_a, -np.outer(x_bar, x), rtol=1e-9, atol=1e-14)


@pytest.mark.parametrize("name", sorted(SOLVES))
def test_vmapped_and_jitted(name):
    pairs = [spd(6, s) for s in range(4)]
    a = jnp.asarray(np.stack([p[0] for p in pairs]))
    b = jnp.asarray(np.stack([p[1] for p in pairs]))
    x = jax.jit(jax.vmap(SOLVES[name]))(a, b)
    for i, (ai, bi) in enumerate(pairs):
        np.testing.assert_allclose(x[i], np.linalg.solve(ai, bi), rtol=1e-12, atol=1e-14)
