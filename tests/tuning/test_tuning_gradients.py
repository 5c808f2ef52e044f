"""Gradients of the closed-loop tuning costs (slow: each compiles an adjoint solve).

jax.grad of the batch cost with respect to every tuned gain (the θ of `tuning.design`,
18 numbers) against central finite differences, on the 300 s horizon; and vmap of grad
over a batch against a Python loop over its members; the crane tuner's cost (12 θ) on
a 20 s horizon against central differences.
"""

import jax
import jax.numpy as jnp
import pytest

from tuning.cost import CostWeights, batch_cost, member_cost
from tuning.design import from_params, to_params
from tuning.scenarios import make_batch
from vesselsim.control.design import default_design
from vesselsim.reference import reference_scenario

pytestmark = pytest.mark.slow
TP = 8.0
DT = 0.05
# member_cost's weights, rtol, atol, fixed step and max_steps; 0.02 s: loaded members.
_OPTIONS = (CostWeights(), 1e-6, 1e-6, 0.02, 200_000)


def test_grad_matches_central_differences_on_300_s():
    batch = make_batch(reference_scenario(), ("unloaded",), seeds=(0,), horizon=300.0)
    theta0 = to_params(default_design(), TP)

    def cost(theta):
        return batch_cost(from_params(theta, TP), batch, dt=DT)[0]

    assert _worst_central_difference_error(cost, theta0) <= 1e-3


def _worst_central_difference_error(cost, theta0, h=1e-4) -> float:
    """max over the components of θ (a dict of (3,) arrays) of |grad − FD| relative to
    the component, with a floor at 1e-4 of the largest component (for gains the cost
    barely depends on, FD's own rounding dominates)."""
    grad = jax.jit(jax.grad(cost))(theta0)
    value = jax.jit(cost)
    scale = max(float(jnp.max(jnp.abs(g))) for g in grad.values())
    assert scale > 0
    worst = 0.0
    for name in theta0:
        for i in range(3):
            step = {k: jnp.zeros(3) for k in theta0}
            step[name] = step[name].at[i].set(h)
            plus = jax.tree_util.tree_map(jnp.add, theta0, step)
            minus = jax.tree_util.tree_map(jnp.subtract, theta0, step)
            fd = (float(value(plus)) - float(value(minus))) / (2 * h)
            g = float(grad[name][i])
            rel = abs(g - fd) / max(abs(fd), 1e-4 * scale)
            print(f"{name}[{i}]: grad {g:+.6e}  central difference {fd:+.6e}  rel {rel:.1e}")
            worst = max(worst, rel)
    return worst


def test_vmap_of_grad_equals_a_loop_over_the_batch():
    batch = make_batch(reference_scenario(), ("unloaded", "loaded"), seeds=(0, 1), horizon=60.0)
    design = default_design()
    members = (batch.models, batch.envs, batch.states, batch.holds, batch.noises)

    def grad_one(d, member):
        return jax.grad(lambda d: member_cost(d, member, batch.ts, batch.base, *_OPTIONS)[0])(d)

    batched = jax.jit(jax.vmap(grad_one, in_axes=(None, 0)))(design, members)
    single = jax.jit(grad_one)
    worst = 0.0
    for b in range(batch.size):
        member = jax.tree_util.tree_map(lambda x, b=b: x[b], members)
        looped = single(design, member)
        assert all(bool(jnp.all(jnp.isfinite(x))) for x in jax.tree_util.tree_leaves(looped))
        assert any(bool(jnp.any(x != 0)) for x in jax.tree_util.tree_leaves(looped))
        for a, c in zip(
            jax.tree_util.tree_leaves(looped), jax.tree_util.tree_leaves(batched), strict=True
        ):
            # Relative per component, floored at 1e-6 of the leaf's largest component.
            floor = jnp.maximum(jnp.abs(a), 1e-6 * jnp.max(jnp.abs(a)) + 1e-300)
            worst = max(worst, float(jnp.max(jnp.abs(c[b] - a) / floor)))
    print(f"vmap of grad against the loop: worst relative difference {worst:.2e}")
    # Batched and single kernels round differently (other fusion and reduction order);
    # 3000 steps of the loop amplify that to 5e-8 at worst (measured with f_p by reverse
    # mode through a second build of B), 1.1e-7 with the port step's one linearised walk
    # of the chain (measured), far below any use.
    assert worst <= 2e-7


def test_crane_cost_grad_matches_central_differences():
    """The crane tuner's cost (loaded, full wire, KenCarp4 at a fixed step), its
    horizon cut to 20 s (the move itself): jax.grad w.r.t. all 12 θ against central
    differences."""
    from tuning import tune_crane
    from vesselsim.control.design import default_crane_design

    batch = tune_crane.make_crane_batch(reference_scenario(manoeuvre=False), (0,), 20.0)
    theta0 = tune_crane.to_params(default_crane_design())

    def cost(theta):
        return tune_crane.batch_cost(tune_crane.from_params(theta), batch)[0]

    assert _worst_central_difference_error(cost, theta0) <= 1e-3
