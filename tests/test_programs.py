"""Stored programs (`vesselsim.programs`): the same results as the function, and a second
process (a fresh wrapper: nothing in memory) loads the program without tracing it."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vesselsim import programs
from vesselsim.programs import stored_program


class Spring(eqx.Module):
    stiffness: jax.Array
    mass: jax.Array
    label: str = eqx.field(static=True, default="spring")


def _solve(spring: Spring, x0, steps: int):
    """Symplectic Euler of a mass on a spring; returns a pytree with a static field."""
    traces.append(1)  # runs once per trace, never when a stored program is called

    def step(carry, _):
        x, v = carry
        v = v - 0.01 * spring.stiffness / spring.mass * x
        return (x + 0.01 * v, v), x

    _, xs = jax.lax.scan(step, (x0, jnp.zeros_like(x0)), None, length=steps)
    return Spring(xs, jnp.sum(xs**2), label=spring.label + "-run")


traces: list = []


@pytest.fixture
def store(tmp_path, monkeypatch):
    # The store's directory, as `enable_compilation_cache` would give it; JAX's own
    # compilation cache is left alone (it is set up once per process, for good).
    monkeypatch.setenv("EQX_ON_ERROR", "nan")
    monkeypatch.setattr(programs, "_store", lambda: tmp_path / "programs")
    return tmp_path / "programs"


def test_stored_program_matches_the_function_and_loads_without_tracing(store):
    spring = Spring(jnp.asarray(4.0), jnp.asarray(2.0))
    x0 = jnp.asarray([1.0, -0.5])
    expected = _solve(spring, x0, 50)
    traces.clear()

    first = stored_program(_solve_fixed, "spring")(spring, x0)
    assert len(traces) == 1 and len(list(store.iterdir())) == 1
    np.testing.assert_allclose(first.stiffness, expected.stiffness, rtol=1e-14)
    assert first.label == "spring-run"

    traces.clear()
    other = Spring(jnp.asarray(9.0), jnp.asarray(3.0))  # new values, same structure
    again = stored_program(_solve_fixed, "spring")(other, x0)  # as a new process would
    assert traces == []  # loaded, not traced
    np.testing.assert_allclose(again.mass, _solve(other, x0, 50).mass, rtol=1e-14)

    # A new structure (a static field, a shape) is a new program.
    traces.clear()
    stored_program(_solve_fixed, "spring")(Spring(other.stiffness, other.mass, "beam"), x0)
    stored_program(_solve_fixed, "spring")(other, jnp.ones(3))
    assert len(traces) == 2 and len(list(store.iterdir())) == 3


def test_without_a_cache_directory_it_is_a_jit(monkeypatch, tmp_path):
    monkeypatch.setenv("EQX_ON_ERROR", "nan")
    monkeypatch.setattr(programs, "_store", lambda: None)
    traces.clear()
    spring = Spring(jnp.asarray(4.0), jnp.asarray(2.0))
    out = stored_program(_solve_fixed, "spring")(spring, jnp.asarray([1.0]))
    np.testing.assert_allclose(out.mass, _solve(spring, jnp.asarray([1.0]), 50).mass)
    assert len(traces) == 2  # the jit's trace and the direct call; nothing stored
    assert not any(tmp_path.iterdir())


def _solve_fixed(spring, x0):
    return _solve(spring, x0, 50)


def test_inside_a_transformation_it_is_the_function(store):
    spring = Spring(jnp.asarray(4.0), jnp.asarray(2.0))
    x0 = jnp.asarray([1.0, -0.5])
    program = stored_program(_solve_fixed, "spring")

    def energy(k):
        return program(Spring(k, spring.mass), x0).mass

    grad = jax.grad(energy)(spring.stiffness)
    step = 1e-6
    fd = (energy(spring.stiffness + step) - energy(spring.stiffness - step)) / (2 * step)
    np.testing.assert_allclose(grad, fd, rtol=1e-6)
    batched = jax.vmap(energy)(jnp.asarray([4.0, 9.0]))
    np.testing.assert_allclose(
        batched[1], _solve(Spring(jnp.asarray(9.0), spring.mass), x0, 50).mass
    )
