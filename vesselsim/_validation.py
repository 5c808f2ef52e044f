"""Checks of user input at the points where parameters enter the library.

Value checks run only on concrete numbers: under `jit`, `vmap` or `grad` the leaves are
tracers, and their values were already checked when the model was first built.
"""

from __future__ import annotations

import jax
import numpy as np


def is_concrete(x) -> bool:
    """True when `x` holds numbers that can be inspected now (not a JAX tracer)."""
    leaves = jax.tree_util.tree_leaves(x)
    return not any(isinstance(leaf, jax.core.Tracer) for leaf in leaves)


def _array(name: str, value) -> np.ndarray | None:
    if not is_concrete(value):
        return None
    arr = np.asarray(value, dtype=float)
    if np.any(np.isnan(arr)):
        raise ValueError(f"{name} contains NaN: {arr.tolist()}")
    return arr


def check_shape(name: str, value, shape: tuple[int, ...]) -> None:
    """Raise ValueError unless `value` has exactly `shape`."""
    got = tuple(np.shape(value))
    if got != tuple(shape):
        raise ValueError(f"{name} must have shape {tuple(shape)}, got {got}")


def check_finite(name: str, value) -> None:
    """Raise ValueError if `value` holds NaN or infinity."""
    arr = _array(name, value)
    if arr is not None and not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr.tolist()}")


def check_positive(name: str, value) -> None:
    """Raise ValueError unless every entry of `value` is > 0 (and not NaN)."""
    arr = _array(name, value)
    if arr is not None and not np.all(arr > 0):
        raise ValueError(f"{name} must be > 0, got {arr.tolist()}")


def check_nonnegative(name: str, value) -> None:
    """Raise ValueError unless every entry of `value` is >= 0 (and not NaN)."""
    arr = _array(name, value)
    if arr is not None and not np.all(arr >= 0):
        raise ValueError(f"{name} must be >= 0, got {arr.tolist()}")


def check_in_range(name: str, value, low: float, high: float) -> None:
    """Raise ValueError unless low <= value <= high everywhere."""
    arr = _array(name, value)
    if arr is not None and not np.all((arr >= low) & (arr <= high)):
        raise ValueError(f"{name} must lie in [{low}, {high}], got {arr.tolist()}")


def check_spd(name: str, value) -> None:
    """Raise ValueError unless `value` is a symmetric positive definite 3×3 matrix."""
    check_shape(name, value, (3, 3))
    arr = _array(name, value)
    if arr is None:
        return
    if not np.allclose(arr, arr.T, rtol=1e-10, atol=1e-12 * max(1.0, np.abs(arr).max())):
        raise ValueError(f"{name} must be symmetric, got {arr.tolist()}")
    if not np.all(np.linalg.eigvalsh(arr) > 0):
        raise ValueError(
            f"{name} must be positive definite, got eigenvalues {np.linalg.eigvalsh(arr).tolist()}"
        )


def check_nonzero_vector(name: str, value) -> None:
    """Raise ValueError if the 3-vector `value` has zero length."""
    check_shape(name, value, (3,))
    arr = _array(name, value)
    if arr is not None and not np.linalg.norm(arr) > 0:
        raise ValueError(f"{name} must be a non-zero vector, got {arr.tolist()}")
