"""A batch cost and its gradient with each member on a Dask worker.

The tuning cost is a mean over members (sea-state seeds × load cases). `MemberGradients`
sends each member's `value_and_grad` to the cluster as one task and sums the results on
the client in member order, so the value and the gradient do not depend on how many
workers there are or which one ran what: each member is the same compiled program on
one CPU, and the sum is always taken in the same order (bit for bit, on workers of one
kind of machine).

A member is named by a small frozen spec (`DPMember`, `CraneMember`): the worker builds
its one-member batch from it (once per process, `_cached`) and runs the module-level
`value_and_grad` of the tuner's cost, which it compiles once for every member of the same
shapes.
"""

from __future__ import annotations

import dataclasses
import functools
import time

import jax
import jax.numpy as jnp
import numpy as np

#: A batch's `labels` are static (they key the compiled program): one-member batches on a
#: worker all get this one, so every member reuses one program.
MEMBER_LABEL = ("member",)


@dataclasses.dataclass(frozen=True)
class DPMember:
    """One member of the DP tuning cost: a load case ("unloaded"/"loaded"), a sea-state
    seed, the horizon and fixed step [s], the loaded case's payload [kg], the weights."""

    case: str
    seed: int
    horizon: float
    dt: float
    payload_mass: float
    weights: object  # tuning.cost.CostWeights


@dataclasses.dataclass(frozen=True)
class CraneMember:
    """One member of the crane tuning cost: a sea-state seed, the horizon and fixed step
    [s], the payload [kg], the weights (`tuning.tune_crane.CraneWeights`)."""

    seed: int
    horizon: float
    dt: float
    payload_mass: float
    weights: object


@functools.lru_cache(maxsize=64)
def _cached(spec):
    """The one-member batch of `spec`, built once per process."""
    from vesselsim.reference import reference_payload, reference_wire

    if isinstance(spec, DPMember):
        from .scenarios import make_batch

        wire = reference_wire(payload=reference_payload(spec.payload_mass))
        batch = make_batch((spec.case,), (spec.seed,), spec.horizon, wire=wire)
    else:
        from .tune_crane import make_crane_batch

        batch = make_crane_batch(
            (spec.seed,), spec.horizon, payload=reference_payload(spec.payload_mass)
        )
    return dataclasses.replace(batch, labels=MEMBER_LABEL)


def _dp_loss(theta, batch, weights, dt):
    from .cost import batch_cost
    from .design import from_params
    from .tune_dp import TP

    return batch_cost(from_params(theta, TP), batch, weights, dt=dt)


def _crane_loss(theta, batch, weights, dt):
    from .tune_crane import batch_cost, from_params

    return batch_cost(from_params(theta), batch, weights, dt)


_dp_value_and_grad = jax.jit(
    jax.value_and_grad(_dp_loss, has_aux=True), static_argnames=("weights", "dt")
)
_crane_value_and_grad = jax.jit(
    jax.value_and_grad(_crane_loss, has_aux=True), static_argnames=("weights", "dt")
)


def member_value_and_grad(theta, spec):
    """((J, aux), ∂J/∂θ) of the one member `spec` at θ, as numpy.

    Runs on a worker; aux holds the member's (1,)-shaped "cost", "terms" and "ok"."""
    batch = _cached(spec)
    theta = jax.tree_util.tree_map(jnp.asarray, theta)
    fn = _dp_value_and_grad if isinstance(spec, DPMember) else _crane_value_and_grad
    return jax.device_get(fn(theta, batch, spec.weights, spec.dt))


class MemberGradients:
    """θ -> ((J, aux), ∂J/∂θ) of the mean cost over `members`, each member's
    `member_value_and_grad` a task on `client`'s cluster.

    J and ∂J/∂θ are the sums of the members' values and gradients, taken in member order,
    over the member count; aux = {"cost": (B,), "terms": {name: (B,)}, "ok": (B,)}, as the
    in-process batch cost's. `seconds` holds each call's wall time [s]. task: what runs
    a member, task(θ, spec) -> ((J, aux), grad).
    """

    def __init__(self, client, members, task=None):
        self.client = client
        self.members = tuple(members)
        self.task = member_value_and_grad if task is None else task
        self.seconds: list[float] = []

    def __call__(self, theta):
        tick = time.perf_counter()
        theta = jax.tree_util.tree_map(np.asarray, theta)
        futures = [
            self.client.submit(self.task, theta, spec, pure=False, retries=2)
            for spec in self.members
        ]
        results = self.client.gather(futures)
        self.seconds.append(time.perf_counter() - tick)
        return reduce_members(results)


def reduce_members(results):
    """((J, aux), grad) of the mean over members of their ((J_i, aux_i), grad_i), summed
    left to right in the order given."""
    count = len(results)
    values = [r[0][0] for r in results]
    grads = [r[1] for r in results]
    total = functools.reduce(lambda a, b: a + b, values)
    grad = functools.reduce(lambda a, b: jax.tree_util.tree_map(np.add, a, b), grads)
    grad = jax.tree_util.tree_map(lambda g: g / count, grad)
    auxes = [r[0][1] for r in results]
    aux = {
        "cost": np.concatenate([a["cost"] for a in auxes]),
        "terms": {k: np.concatenate([a["terms"][k] for a in auxes]) for k in auxes[0]["terms"]},
        "ok": np.concatenate([a["ok"] for a in auxes]),
    }
    return (np.asarray(total / count), aux), grad
