"""Thrust allocation τ_c = H T_c over (surge, sway, yaw) (MODEL.md §10, eq. 81)."""

import itertools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vesselsim.control.allocation import (
    ThrustAllocation,
    _weighted_solve,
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


def test_square_smooth_allocation_is_the_soft_clipped_inverse():
    """Three thrusters: H T = τ has one solution, so any weights give numpy's H⁻¹ τ, and
    the smooth variant (which skips the reweighting rounds) is its soft clip."""
    alloc = ThrustAllocation.from_thrusters(reference_thrusters())
    H, t_max = np.asarray(alloc.matrix), np.asarray(alloc.t_max)
    rng = np.random.default_rng(3)
    for tau in random_taus(5, 1) * 0.2:
        inverse = np.linalg.solve(H, tau)
        w_inv = jnp.asarray(rng.uniform(0.01, 100.0, size=3))
        np.testing.assert_allclose(
            _weighted_solve(alloc.matrix, w_inv, jnp.asarray(tau)), inverse, rtol=1e-8, atol=1e-6
        )
        T = np.asarray(allocate_saturated(alloc, jnp.asarray(tau), smooth=True))
        # The order-16 rational clip: x / (1 + (x/T_max)^16)^(1/16).
        clipped = inverse / (1.0 + (inverse / t_max) ** 16) ** (1.0 / 16.0)
        np.testing.assert_allclose(T, clipped, rtol=1e-10)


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


# --- The Gram solve without LAPACK --------------------------------------------------

weighted_solve = jax.jit(_weighted_solve)


def lstsq_allocation(H, w_inv, tau):
    """numpy's answer: T = W^-½ s, s the minimum-norm least-squares solution of A s = τ with
    A = H W^-½ over the free thrusters (w_inv > 0); removed thrusters get 0."""
    free = w_inv > 0
    T = np.zeros(H.shape[1])
    if free.any():
        root = np.sqrt(w_inv[free])
        T[free] = root * np.linalg.lstsq(H[:, free] * root[None, :], tau, rcond=None)[0]
    return T


def pinv_allocation(H, w_inv, tau):
    """The formula the allocation had before, with numpy's pseudo-inverse of the Gram matrix."""
    gram = (H * w_inv[None, :]) @ H.T
    return w_inv * (H.T @ (np.linalg.pinv(gram, rtol=1e-10, hermitian=True) @ tau))


def free_rank(H, w_inv):
    free = w_inv > 0
    return int(np.linalg.matrix_rank(H[:, free])) if free.any() else 0


def test_weighted_solve_with_all_thrusters_free_is_the_pseudo_inverse(redundant):
    _, alloc = redundant
    H = np.asarray(alloc.matrix)
    rng = np.random.default_rng(5)
    for tau in random_taus(10, 6):
        w_inv = rng.uniform(0.2, 5.0, 5)
        T = np.asarray(weighted_solve(alloc.matrix, jnp.asarray(w_inv), jnp.asarray(tau)))
        np.testing.assert_allclose(T, pinv_allocation(H, w_inv, tau), rtol=1e-10, atol=1e-6)
        np.testing.assert_allclose(H @ T, tau, rtol=1e-10, atol=1e-5)


def test_removed_thrusters_give_numpys_least_squares(redundant):
    """Every subset of free thrusters, rank 0 to 3: one or two free thrusters, the two
    parallel mains, the two parallel tunnels (rank 1) or none at all."""
    _, alloc = redundant
    H = np.asarray(alloc.matrix)
    rng = np.random.default_rng(7)
    ranks = set()
    for k in range(6):
        for free in itertools.combinations(range(5), k):
            for tau in random_taus(4, k):
                w_inv = np.zeros(5)
                w_inv[list(free)] = rng.uniform(0.2, 5.0, k)
                T = np.asarray(weighted_solve(alloc.matrix, jnp.asarray(w_inv), jnp.asarray(tau)))
                expected = lstsq_allocation(H, w_inv, tau)
                rank = free_rank(H, w_inv)
                ranks.add(rank)
                tol = 1e-10 if rank == 3 else 1e-6
                scale = max(np.abs(expected).max(), 1.0)
                np.testing.assert_allclose(T, expected, rtol=0, atol=tol * scale)
                np.testing.assert_allclose(T, pinv_allocation(H, w_inv, tau), atol=tol * scale)
                assert np.all(T[w_inv == 0] == 0)
    assert ranks == {0, 1, 2, 3}


def random_layout(rng, m):
    angle = rng.uniform(0, 2 * np.pi, m)
    r = rng.uniform(-50, 50, (m, 2))
    u = np.stack([np.cos(angle), np.sin(angle)])
    return np.stack([u[0], u[1], r[:, 0] * u[1] - r[:, 1] * u[0]])


def test_least_squares_on_random_layouts():
    """Random layouts of 3–6 thrusters, random free subsets (some with two parallel free
    thrusters), Gram matrices conditioned up to about 1e6 on their range."""
    rng = np.random.default_rng(8)
    worst = {}
    checked = 0
    while checked < 150:
        m = int(rng.integers(3, 7))
        H = random_layout(rng, m)
        k = int(rng.integers(1, m + 1))
        chosen = rng.choice(m, k, replace=False)
        w_inv = np.zeros(m)
        w_inv[chosen] = rng.uniform(0.2, 5.0, k)
        if k >= 2 and rng.uniform() < 0.3:
            H[:, chosen[1]] = H[:, chosen[0]] * np.array([1.0, 1.0, rng.choice([1.0, 1.3])])
        a = H[:, w_inv > 0] * np.sqrt(w_inv[w_inv > 0])[None, :]
        sv = np.linalg.svd(a, compute_uv=False)
        if sv[sv > 1e-8 * sv[0]].min() < 1e-3 * sv[0]:
            continue  # so ill-posed that numpy's answer itself hinges on its cut-off
        tau = rng.normal(size=3) * np.array([3e5, 3e5, 1e7])
        T = np.asarray(weighted_solve(jnp.asarray(H), jnp.asarray(w_inv), jnp.asarray(tau)))
        expected = lstsq_allocation(H, w_inv, tau)
        rank = free_rank(H, w_inv)
        err = np.abs(T - expected).max() / np.abs(expected).max()
        worst[rank] = max(worst.get(rank, 0.0), err)
        checked += 1
    assert worst[3] < 1e-9, worst
    assert max(worst.get(1, 0.0), worst.get(2, 0.0)) < 1e-5, worst


def test_no_free_thruster_gives_zero_and_finite_gradients(redundant):
    _, alloc = redundant
    tau = jnp.asarray(FEASIBLE[1])
    w_inv = jnp.zeros(5)
    assert np.all(np.asarray(weighted_solve(alloc.matrix, w_inv, tau)) == 0)
    g = jax.jit(jax.grad(lambda w, t: jnp.sum(_weighted_solve(alloc.matrix, w, t)), (0, 1)))
    assert all(np.all(np.isfinite(x)) for x in g(w_inv, tau))


def numpy_saturated(H, weights, t_max, tau):
    """The exact saturating allocation, written out in numpy (pseudo-inverse by lstsq)."""
    m = H.shape[1]
    free, fixed = np.ones(m, dtype=bool), np.zeros(m)
    thrust = lstsq_allocation(H, 1.0 / weights, tau)
    for _ in range(m):
        over = free & (np.abs(thrust) > t_max)
        fixed = np.where(over, np.sign(thrust) * t_max, fixed)
        free &= ~over
        rest = lstsq_allocation(H, np.where(free, 1.0 / weights, 0.0), tau - H @ fixed)
        thrust = np.where(free, rest, fixed)
    return np.clip(thrust, -t_max, t_max)


@pytest.mark.parametrize("layout_name", ["reference", "redundant"])
def test_exact_saturation_matches_numpy(redundant, layout_name):
    if layout_name == "reference":
        alloc = ThrustAllocation.from_thrusters(reference_thrusters(), t_max=[3e5, 3e5, 1.5e5])
    else:
        alloc = redundant[1]
    H, w, t_max = (np.asarray(x) for x in (alloc.matrix, alloc.weights, alloc.t_max))
    solve = jax.jit(allocate_saturated)
    removed = 0
    for tau in random_taus(40, 9) * 2.0:  # most of them saturate one thruster or more
        T = np.asarray(solve(alloc, jnp.asarray(tau)))
        expected = numpy_saturated(H, w, t_max, tau)
        removed += int(np.any(np.abs(expected) >= t_max))
        np.testing.assert_allclose(T, expected, rtol=0, atol=1e-6 * t_max.max())
    assert removed > 20


def objective(alloc, tau, smooth):
    return jnp.sum(allocate_saturated(alloc, tau, smooth=smooth) ** 2) / 1e10


objective_value = jax.jit(objective, static_argnames="smooth")
objective_grad = jax.jit(jax.grad(objective, argnums=1), static_argnames="smooth")


def assert_grad_matches_central_differences(alloc, tau, smooth, rtol, step=1e-6):
    """jax.grad against fourth-order central differences (the reweighted allocation curves
    sharply near the limits: second-order differences at this step are off by ≈ 1e-5)."""
    g = objective_grad(alloc, tau, smooth=smooth)
    f = lambda t: objective_value(alloc, t, smooth=smooth)
    h = step * float(jnp.abs(tau).max())
    for k in range(3):
        e = jnp.zeros(3).at[k].set(h)
        fd = (8 * (f(tau + e) - f(tau - e)) - (f(tau + 2 * e) - f(tau - 2 * e))) / (12 * h)
        np.testing.assert_allclose(g[k], fd, rtol=rtol, atol=1e-14)
    return g


def test_exact_saturation_gradient_with_removed_thrusters(redundant):
    """Between switches of the free set the exact variant is smooth; its gradient there runs
    through the damped Gram solve with thrusters removed."""
    _, alloc = redundant
    alloc = ThrustAllocation(alloc.matrix, jnp.array([1.0, 2.0, 1.0, 1.0, 1.0]), alloc.t_max)
    tau = jnp.array([1e5, 5e5, 5e6])
    T = np.asarray(jax.jit(allocate_saturated)(alloc, tau))
    # Port main, bow tunnel and oblique thruster at their limits; the starboard main and the
    # stern tunnel, free, cannot meet the rest: a least-squares best effort.
    t_max = np.asarray(alloc.t_max)
    np.testing.assert_array_equal(np.abs(T) >= t_max * (1 - 1e-12), [1, 0, 1, 0, 1])
    assert np.all(np.abs(T[[1, 3]]) < 0.97 * t_max[[1, 3]])  # away from a switch
    assert np.linalg.norm(np.asarray(alloc.matrix) @ T - np.asarray(tau)) > 1e3
    # T is affine in τ for a fixed free set, so a long step (500 N) is exact and beats rounding.
    assert_grad_matches_central_differences(alloc, tau, smooth=False, rtol=1e-7, step=1e-4)


@pytest.mark.parametrize("tau", [[-2e6, 5e5, -3e7], [0.0, 1e6, 0.0], [2e5, 3e5, 5e6]])
def test_smooth_gradient_where_reweighting_starves_thrusters(redundant, tau):
    _, alloc = redundant
    g = assert_grad_matches_central_differences(alloc, jnp.asarray(tau), smooth=True, rtol=1e-5)
    assert np.all(np.isfinite(np.asarray(g))) and float(jnp.abs(g).max()) > 0.0


@pytest.mark.parametrize("smooth", [False, True])
def test_no_lapack_in_the_batched_allocation(redundant, smooth):
    """Batched LAPACK kernels can deadlock jaxlib 0.10.x's CPU runtime (vesselsim.linalg)."""
    _, alloc = redundant
    for a in (alloc, ThrustAllocation.from_thrusters(reference_thrusters())):
        batched = jax.vmap(lambda t, a=a: allocate_saturated(a, t, smooth=smooth))
        hlo = jax.jit(batched).lower(jnp.asarray(random_taus(4, 0))).as_text().lower()
        for name in ("lapack", "getrf", "syevd", "gesdd", "potrf"):
            assert name not in hlo, name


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
