"""A batch cost and its gradient with each member on a Dask worker.

The tuning cost is a mean over members (sea-state seeds × load cases). `MemberGradients`
sends each member's `value_and_grad` to the cluster as one task and sums the results on
the client in member order, so the value and the gradient do not depend on how many
workers there are or which one ran what: each member is the same compiled program on
one CPU, and the sum is always taken in the same order (bit for bit, on workers of one
kind of machine).

A member is named by a small frozen spec that carries its scenario (`tuning.tune_dp
.DPMember`, `tuning.tune_crane.CraneMember`, `tuning.tune_ahc.AHCMember`, each beside its
tuner's cost): the worker builds its one-member batch from it (once per process, keyed by
the scenario's digest) and runs the module-level `value_and_grad` of the tuner's cost,
which it compiles once for every member of the same shapes. This module knows no tuner:
a spec's own `value_and_grad(θ)` is the task (`member_task`).
"""

from __future__ import annotations

import functools
import time

import jax
import numpy as np

#: A batch's `labels` are static (they key the compiled program): one-member batches on a
#: worker all get this one, so every member reuses one program.
MEMBER_LABEL = ("member",)


def member_task(theta, spec):
    """((J, aux), ∂J/∂θ) of the one member `spec` at θ, as numpy: `spec.value_and_grad(θ)`
    (a Dask worker's task)."""
    return spec.value_and_grad(theta)


class MemberGradients:
    """θ -> ((J, aux), ∂J/∂θ) of the mean cost over `members`, each member's
    `member_value_and_grad` a task on `client`'s cluster.

    J and ∂J/∂θ are the sums of the members' values and gradients, taken in member order,
    over the member count; aux = {"cost": (B,), "terms": {name: (B,)}, "ok": (B,)}, as the
    in-process batch cost's. `seconds` holds each call's wall time [s]. task: what runs
    a member, task(θ, spec) -> ((J, aux), grad) (default `member_task`).
    """

    def __init__(self, client, members, task=None):
        self.client = client
        self.members = tuple(members)
        self.task = member_task if task is None else task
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
