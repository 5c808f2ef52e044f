"""A batch cost's value and gradient with each member a Dask task (`MemberGradients`):
the mean of the members' own, summed in member order, whatever the number of workers."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tuning.cluster import cluster_client
from tuning.distributed_cost import MemberGradients, reduce_members


def quadratic_member(theta, spec):
    """A member whose cost is Σ w (θ − c)², with its gradient in closed form (no JAX)."""
    weight, centre = spec
    terms = {k: weight * np.sum((np.asarray(v) - centre) ** 2) for k, v in theta.items()}
    cost = sum(terms.values())
    grad = {k: 2.0 * weight * (np.asarray(v) - centre) for k, v in theta.items()}
    aux = {
        "cost": np.array([cost]),
        "terms": {k: np.array([t]) for k, t in terms.items()},
        "ok": np.array([True]),
    }
    return (np.asarray(cost), aux), grad


SPECS = [(1.0 + 0.1 * i, 0.3 * i) for i in range(7)]
THETA = {"a": np.array([0.5, -1.0, 2.0]), "b": np.array([0.25])}


@pytest.fixture(scope="module")
def clients():
    with cluster_client(1) as one, cluster_client(2) as two:
        yield one, two


def test_the_mean_cost_and_gradient_are_the_members_own(clients):
    (cost, aux), grad = MemberGradients(clients[1], SPECS, quadratic_member)(THETA)

    def mean_cost(theta):  # the same cost by JAX's own gradient, in this process
        return jnp.mean(
            jnp.stack([w * sum(jnp.sum((v - c) ** 2) for v in theta.values()) for w, c in SPECS])
        )

    expected, expected_grad = jax.value_and_grad(mean_cost)(
        jax.tree_util.tree_map(jnp.asarray, THETA)
    )
    np.testing.assert_allclose(cost, expected, rtol=1e-14)
    for k in THETA:
        np.testing.assert_allclose(grad[k], expected_grad[k], rtol=1e-14)
    assert aux["cost"].shape == (len(SPECS),) and aux["ok"].all()
    assert sorted(aux["terms"]) == ["a", "b"]


def test_one_worker_and_two_give_the_same_bits(clients):
    one = MemberGradients(clients[0], SPECS, quadratic_member)(THETA)
    two = MemberGradients(clients[1], SPECS, quadratic_member)(THETA)
    leaves = jax.tree_util.tree_leaves
    assert all(np.array_equal(a, b) for a, b in zip(leaves(one), leaves(two), strict=True))


def test_the_sum_is_taken_in_member_order():
    # Floating-point addition is not associative: 1e16 + 1 − 1e16 is 0 in this order.
    results = [quadratic_member({"a": np.zeros(1)}, (w, 0.0)) for w in (1.0, 1.0, 1.0)]
    values = [1e16, 1.0, -1e16]
    results = [((np.asarray(v), r[0][1]), r[1]) for v, r in zip(values, results, strict=True)]
    (cost, _), _ = reduce_members(results)
    assert cost == ((1e16 + 1.0) - 1e16) / 3


@pytest.mark.slow  # compiles the DP cost's gradient on the workers and here (minutes)
def test_the_dp_members_on_workers_add_up_to_the_batch_cost_here(clients):
    from tuning.cost import batch_cost
    from tuning.design import from_params, to_params
    from tuning.scenarios import make_batch
    from tuning.tune_dp import TP, dp_members
    from vesselsim.control.design import default_design
    from vesselsim.reference import reference_scenario

    scenario = reference_scenario()
    theta = to_params(default_design(), TP)
    members = dp_members(scenario, "unloaded", (0, 1), 20.0, 0.05)
    (cost, aux), grad = MemberGradients(clients[1], members)(theta)
    batch = make_batch(scenario, ("unloaded",), (0, 1), 20.0)
    here, here_grad = jax.value_and_grad(
        lambda th: batch_cost(from_params(th, TP), batch, dt=0.05)[0]
    )(theta)
    # One vmapped program here, one program a member there: equal to rounding.
    np.testing.assert_allclose(cost, here, rtol=1e-12)
    for k in theta:
        np.testing.assert_allclose(grad[k], here_grad[k], rtol=1e-9, atol=1e-14)
    assert aux["ok"].all()
