"""Thrust allocation τ_c = H T_c over (surge, sway, yaw) (MODEL.md §10, eq. 81)."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vesselsim.control.allocation import (
    ThrustAllocation,
    allocate,
    allocate_saturated,
    allocation_matrix,
)
from vesselsim.reference import reference_thrusters
from vesselsim.thrusters import ThrusterParams, thrust_to_body_wrench

Z = 4.1184
YAW_SCALE = np.array([1.0, 1.0, 1.0 / 50.0])  # compare N·m with N through a 50 m arm


def layout(positions, directions):
    return ThrusterParams(positions, directions, 1.0, 0.5, 1.0, 0.8, 100.0, 1.0, 100.0, 1e6)


@pytest.fixture(scope="module")
def redundant():
    """Reference mains and bow tunnel, plus a stern tunnel and a fixed oblique bow thruster."""
    th = layout(
        [[-50, 7, Z], [-50, -7, Z], [45, 0, Z], [-40, 0, Z], [30, 3, Z]],
        [[1, 0, 0], [1, 0, 0], [0, 1, 0], [0, 1, 0], [0.6, 0.8, 0]],
    )
    limits = [400e3, 400e3, 100e3, 300e3, 200e3]
    return th, ThrustAllocation.from_thrusters(th, t_max=limits)


def random_taus(n, seed):
    rng = np.random.default_rng(seed)
    return rng.normal(size=(n, 3)) * np.array([3e5, 3e5, 1e7])


def test_reference_matrix_closed_form():
    H = allocation_matrix(reference_thrusters())
    # Mains along +x at y = +7 and −7 (yaw −7 and +7 per newton), tunnel along +y at x = 45.
    np.testing.assert_allclose(H, [[1, 1, 0], [0, 0, 1], [-7, 7, 45]], atol=1e-14)


def test_square_case_is_the_inverse():
    alloc = ThrustAllocation.from_thrusters(reference_thrusters())
    H = np.asarray(alloc.matrix)
    for tau in random_taus(10, 0):
        T = allocate(alloc, jnp.asarray(tau))
        np.testing.assert_allclose(H @ np.asarray(T), tau, rtol=1e-12, atol=1e-6)
        np.testing.assert_allclose(T, np.linalg.solve(H, tau), rtol=1e-12, atol=1e-6)


def test_redundant_case_meets_tau(redundant):
    _, alloc = redundant
    H = np.asarray(alloc.matrix)
    for tau in random_taus(10, 1):
        np.testing.assert_allclose(
            H @ np.asarray(allocate(alloc, jnp.asarray(tau))), tau, atol=1e-5
        )


def test_weighted_pseudo_inverse_minimises_weighted_thrust(redundant):
    th, _ = redundant
    rng = np.random.default_rng(2)
    for tau in random_taus(5, 3):
        w = rng.uniform(0.2, 5.0, 5)
        alloc = ThrustAllocation.from_thrusters(th, weights=w, t_max=1e5)
        T = np.asarray(allocate(alloc, jnp.asarray(tau)))
        H = np.asarray(alloc.matrix)
        # min Σ w T² s.t. H T = τ  ⇔  T = W^-½ s, s the minimum-norm solution of H W^-½ s = τ.
        s, *_ = np.linalg.lstsq(H / np.sqrt(w)[None, :], tau, rcond=None)
        np.testing.assert_allclose(T, s / np.sqrt(w), rtol=1e-9, atol=1e-6)
        # And moving along the null space of H only raises the cost.
        null = np.linalg.svd(H)[2][3:]
        cost = lambda x, w=w: float(np.sum(w * x * x))
        for d in null:
            assert cost(T + 1e3 * d) > cost(T) and cost(T - 1e3 * d) > cost(T)


def test_wrench_rows_match_H(redundant):
    th, alloc = redundant
    T = jnp.asarray(np.random.default_rng(4).normal(size=5) * 1e5)
    wrench = thrust_to_body_wrench(th, T)
    np.testing.assert_allclose(wrench[jnp.array([0, 1, 5])], alloc.matrix @ T, rtol=1e-12)


# --- Saturation-aware allocation -------------------------------------------------------

FEASIBLE = [np.array([0.0, 350e3, 0.0]), np.array([200e3, 300e3, 5e6])]


def test_saturated_allocation_achieves_feasible_tau(redundant):
    _, alloc = redundant
    H, t_max = np.asarray(alloc.matrix), np.asarray(alloc.t_max)
    solve = jax.jit(allocate_saturated)
    for tau in FEASIBLE:
        plain = np.asarray(allocate(alloc, jnp.asarray(tau)))
        assert np.any(np.abs(plain) > t_max)  # the plain pseudo-inverse breaks a limit
        T = np.asarray(solve(alloc, jnp.asarray(tau)))
        assert np.all(np.abs(T) <= t_max * (1 + 1e-12))
        np.testing.assert_allclose(H @ T, tau, atol=1e-5)


def test_saturated_allocation_unchanged_inside_limits(redundant):
    _, alloc = redundant
    tau = jnp.array([5e4, 2e4, 1e6])
    np.testing.assert_allclose(allocate_saturated(alloc, tau), allocate(alloc, tau), rtol=1e-10)


def test_saturated_allocation_respects_limits_when_infeasible(redundant):
    _, alloc = redundant
    t_max = np.asarray(alloc.t_max)
    for tau in (np.array([0.0, 1e6, 0.0]), np.array([-2e6, 5e5, -3e7])):
        for smooth in (False, True):
            T = np.asarray(allocate_saturated(alloc, jnp.asarray(tau), smooth=smooth))
            assert np.all(np.isfinite(T))
            assert np.all(np.abs(T) <= t_max * (1 + 1e-12))
    # Exact variant, pure sway far above capacity: every sway thruster at its limit, yaw kept.
    T = np.asarray(allocate_saturated(alloc, jnp.array([0.0, 1e6, 0.0])))
    np.testing.assert_allclose(np.abs(T[2:]), t_max[2:], rtol=1e-12)
    np.testing.assert_allclose((np.asarray(alloc.matrix) @ T)[2], 0.0, atol=1e-3)


def test_smooth_allocation_close_and_differentiable(redundant):
    _, alloc = redundant
    H, t_max = np.asarray(alloc.matrix), np.asarray(alloc.t_max)
    smooth = jax.jit(lambda a, t: allocate_saturated(a, t, smooth=True))
    for tau in FEASIBLE:
        T = np.asarray(smooth(alloc, jnp.asarray(tau)))
        assert np.all(np.abs(T) < t_max)
        err = np.linalg.norm((H @ T - tau) * YAW_SCALE) / np.linalg.norm(tau * YAW_SCALE)
        assert err < 3e-3
    small = jnp.array([5e4, 2e4, 1e6])
    np.testing.assert_allclose(smooth(alloc, small), allocate(alloc, small), rtol=1e-3)
    # Gradient through the reweighting and the soft clip against central differences.
    f = lambda t: jnp.sum(smooth(alloc, t) ** 2) / 1e10
    tau = jnp.asarray(FEASIBLE[1])
    g = jax.grad(f)(tau)
    for k in range(3):
        h = 1e-6 * float(jnp.abs(tau).max())
        e = jnp.zeros(3).at[k].set(h)
        np.testing.assert_allclose(g[k], (f(tau + e) - f(tau - e)) / (2 * h), rtol=1e-5, atol=1e-14)


def test_no_retrace_on_new_numbers(redundant):
    th, alloc = redundant
    solve = eqx.filter_jit(eqx.debug.assert_max_traces(allocate_saturated, max_traces=1))
    for w, tau in ((1.0, FEASIBLE[0]), (2.0, FEASIBLE[1])):
        new = ThrustAllocation.from_thrusters(th, weights=jnp.full(5, w), t_max=alloc.t_max)
        solve(new, jnp.asarray(tau))


# --- Singular layouts and bad input --------------------------------------------------


@pytest.mark.parametrize(
    ("positions", "directions", "reason"),
    [
        (
            [[-50, 7, Z], [-50, -7, Z], [45, 0, Z]],
            [[1, 0, 0], [1, 0, 0], [-1, 0, 0]],
            r"rank 2 < 3 because all thrust directions are parallel",
        ),
        (
            [[0, 0, 0], [0, 0, 0], [0, 0, 0]],
            [[1, 0, 0], [0, 1, 0], [0.6, 0.8, 0]],
            r"rank 2 < 3 because the yaw moment is a fixed combination .* \(zero or common",
        ),
        (
            [[5, 0, Z], [0, 5, Z], [0, 0, Z], [5, -20, Z]],  # all lines through (5, 5)
            [[0, 1, 0], [1, 0, 0], [1, 1, 0], [0, -1, 0]],
            r"rank 2 < 3 because the yaw moment",
        ),
        (
            [[-50, 7, Z], [45, 0, Z]],
            [[1, 0, 0], [0, 1, 0]],
            r"rank 2 < 3 because there are only 2 thruster\(s\) for 3 degrees",
        ),
        (
            [[-50, 7, Z], [-50, -7, Z], [45, 0, Z]],
            [[0, 0, 1], [0, 0, 1], [0, 0, 1]],
            r"rank 0 < 3 because no thruster has a horizontal thrust component",
        ),
    ],
)
def test_singular_layout_raises(positions, directions, reason):
    with pytest.raises(ValueError, match=r"thrust allocation is impossible: H has " + reason):
        ThrustAllocation.from_thrusters(layout(positions, directions), t_max=1e5)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"weights": [1.0, 0.0, 1.0]}, r"weights must be > 0, got \[1.0, 0.0, 1.0\]"),
        ({"weights": [1.0, 1.0]}, r"weights must have shape \(3,\), got \(2,\)"),
        ({"t_max": [1e5, -1.0, 1e5]}, r"t_max must be > 0"),
        ({"matrix": np.ones((2, 3))}, r"matrix must have shape \(3, m\), got \(2, 3\)"),
    ],
)
def test_bad_allocation_input_raises(kwargs, message):
    args = {"matrix": np.asarray(allocation_matrix(reference_thrusters()))} | kwargs
    with pytest.raises(ValueError, match=message):
        ThrustAllocation(**args)
