"""Checks of user input at the points where parameters enter the library.

Value checks run only on concrete numbers: under `jit`, `vmap` or `grad` the leaves are
tracers, and their values were already checked when the model was first built.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array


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


# --- Field tables -----------------------------------------------------------------------
#
# A parameter class declares its fields with a converter (`as_float`, ...) and lists what
# each field may hold in one table, {field: rules}, that its `__check_init__` hands to
# `check_fields`. A rule is one of
#
#   "positive", "nonnegative", "finite", "spd", "nonzero_vector"   the check_* above;
#   shape(3), shape("m", 3), shape()    the shape, a str naming a dimension shared by fields;
#   (low, high)                         check_in_range;
#   sub("{}[:3]", *rules, part=...)     rules on part of the value, under another name;
#   a callable rule(name, value, obj)   anything else; obj is the checked object.
#
# Shape rules run first, over the whole table, so that no value check meets a malformed
# array and a named dimension is bound (by its first field) before the others use it.


def as_float(x) -> Array:
    """`x` as a float64 array (x64 is on)."""
    return jnp.asarray(x, dtype=float)


def as_float_1d(x) -> Array:
    """`x` as a float64 array of at least one dimension: a scalar becomes shape (1,)."""
    return jnp.atleast_1d(as_float(x))


@dataclasses.dataclass(frozen=True)
class Shape:
    """Rule: the value has shape `dims`; a str entry is a dimension bound by name."""

    dims: tuple[int | str, ...]
    nonempty: bool = False  # the first dimension must be >= 1
    noun: str = ""  # what the first dimension counts, for the message

    def text(self, bound: dict[str, int]) -> str:
        dims = [str(bound.get(d, d)) if isinstance(d, str) else str(d) for d in self.dims]
        return f"({dims[0]},)" if len(dims) == 1 else f"({', '.join(dims)})"


def shape(*dims: int | str, nonempty: bool = False, noun: str = "") -> Shape:
    """Rule: exact shape `dims`, e.g. shape(3), shape("m", 3), shape() for a scalar."""
    return Shape(tuple(dims), nonempty, noun)


@dataclasses.dataclass(frozen=True)
class Sub:
    """Rule: `rules` applied to part(value) under the name template.format(name)."""

    template: str
    rules: tuple
    part: Callable[[Any], Any] | None = None


def sub(template: str, *rules, part: Callable[[Any], Any] | None = None) -> Sub:
    """Rule: check part(value) (the whole value by default) as `template.format(name)`."""
    return Sub(template, rules, part)


_NAMED_RULES = {
    "positive": check_positive,
    "nonnegative": check_nonnegative,
    "finite": check_finite,
    "spd": check_spd,
    "nonzero_vector": check_nonzero_vector,
}


def _check_shape_rule(name: str, value, rule: Shape, bound: dict[str, int]) -> None:
    got = tuple(np.shape(value))
    want = [bound.get(d) if isinstance(d, str) else d for d in rule.dims]  # None: not bound
    fits = len(got) == len(want) and all(
        w is None or w == n for w, n in zip(want, got, strict=True)
    )
    if not fits or (rule.nonempty and got[0] < 1):
        text = rule.text(bound)
        if rule.nonempty:
            text += f" with {rule.dims[0]} >= 1" + (f" {rule.noun}" if rule.noun else "")
        raise ValueError(f"{name} must have shape {text}, got {got}")
    for d, n in zip(rule.dims, got, strict=True):
        if isinstance(d, str):
            bound.setdefault(d, n)


def _apply(name: str, value, rules, obj, bound: dict[str, int], shapes: bool) -> None:
    for rule in rules:
        if isinstance(rule, Sub):
            part = value if rule.part is None else rule.part(value)
            _apply(rule.template.format(name), part, rule.rules, obj, bound, shapes)
        elif isinstance(rule, Shape):
            if shapes:
                _check_shape_rule(name, value, rule, bound)
        elif shapes:
            continue
        elif isinstance(rule, str):
            _NAMED_RULES[rule](name, value)
        elif isinstance(rule, tuple):
            check_in_range(name, value, *rule)
        else:
            rule(name, value, obj)


def check_value(name: str, value, rules, obj=None, **dims: int) -> dict[str, int]:
    """Apply one table entry to `value`; returns the named dimensions, `dims` included.

    For a constructor that must check a value before it can convert it (a vector that
    it normalises, say).
    """
    bound = dict(dims)
    _apply(name, value, rules, obj, bound, shapes=True)
    _apply(name, value, rules, obj, bound, shapes=False)
    return bound


def check_fields(obj, table: dict[str, tuple], prefix: str = "", **dims: int) -> None:
    """Check the fields of `obj` against `table`, naming field f as f"{prefix}{f}".

    dims: named dimensions known in advance (e.g. from another object).
    """
    bound = dict(dims)
    for shapes in (True, False):
        for field, rules in table.items():
            _apply(prefix + field, getattr(obj, field), rules, obj, bound, shapes)
