"""The gradient descent every tuner shares: Adam on unconstrained parameters θ with a
divergence guard, and the held-out comparison of designs.

A tuner gives `descend` a function θ -> ((J, aux), ∂J/∂θ) (its batch cost's
`value_and_grad`, in this process or summed over Dask workers by
`tuning.distributed_cost.MemberGradients`); a step whose cost or gradient is not finite,
or whose closed loop failed, is reported (a warning under the command's name) and
undone, the step size halved, and the last good θ kept.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np
import optax

from .commands import warn


@dataclass
class TuningResult:
    """The tuned design, the default it started from and the history of the descent."""

    design: object
    initial: object
    history: list[dict] = field(default_factory=list)
    rejected: list[dict] = field(default_factory=list)


def all_finite(tree) -> bool:
    """Whether every leaf of `tree` is finite."""
    return all(bool(jnp.all(jnp.isfinite(x))) for x in jax.tree_util.tree_leaves(tree))


def descend(value_and_grad, theta, iterations, learning_rate, progress=True, name=""):
    """Adam from `theta`; returns (best θ, history, rejected steps).

    value_and_grad(θ) -> ((cost, aux), grad) with aux["ok"] (bool array) and aux["terms"].
    A step with a non-finite cost or gradient, or a failed member, is reported on stderr
    and undone: θ returns to the best good point and the step size is halved.
    """
    rate = learning_rate
    optimiser = optax.adam(rate)
    opt_state = optimiser.init(theta)
    history, rejected = [], []
    best = (np.inf, theta)
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=iterations, unit="step", desc=f"tune {name}".strip())
    for step in range(iterations):
        tick = time.perf_counter()
        (cost, aux), grad = value_and_grad(theta)
        ok = bool(np.all(np.asarray(aux["ok"]))) and all_finite((cost, grad))
        record = {
            "step": step,
            "cost": float(cost),
            "terms": {k: float(np.mean(v)) for k, v in aux["terms"].items()},
            "wall_s": time.perf_counter() - tick,
        }
        if bar is not None:
            bar.update(1)
        if not ok:
            rejected.append(record)
            warn(
                f"step {step}: cost {float(cost):.4g}, closed loop ok "
                f"{np.asarray(aux['ok']).tolist()}: the step diverged; keeping the last good "
                f"gains (cost {best[0]:.4g}) and halving the step to {rate / 2:.3g}"
            )
            theta = best[1]
            rate /= 2.0
            optimiser = optax.adam(rate)
            opt_state = optimiser.init(theta)
            continue
        history.append(record)
        if float(cost) < best[0]:
            best = (float(cost), theta)
        updates, opt_state = optimiser.update(grad, opt_state, theta)
        theta = optax.apply_updates(theta, updates)
        if bar is not None:
            bar.set_postfix(cost=f"{float(cost):.4g}")
    if bar is not None:
        bar.close()
    return best[1], history, rejected


def score_designs(designs: dict, cost_of, labels) -> dict:
    """{name: {"cost", "terms", "per_member"}} of each design; cost_of(design) returns a
    batch cost's (J, aux). RuntimeError naming the design if a member's solve failed."""
    out = {}
    for name, design in designs.items():
        cost, aux = cost_of(design)
        if not bool(np.all(np.asarray(aux["ok"]))):
            raise RuntimeError(f"the closed loop of design {name!r} failed on {labels}")
        out[name] = {
            "cost": float(cost),
            "terms": {k: float(np.mean(v)) for k, v in aux["terms"].items()},
            "per_member": np.asarray(aux["cost"]).tolist(),
        }
    return out
