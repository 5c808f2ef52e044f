"""The closed-loop tuning cost, batched over sea states and load cases.

For one member, over the horizon [0, T] sampled every Δt (the save grid):

    J = w_pos · mean(e_N² + e_E²) / (1 m)²          position error to the reference
      + w_psi · mean(e_ψ²) / (1°)²                   heading error
      + w_energy · E / (1 MW · T)                    thruster energy as mean power [MW]
      + w_rate · mean(Σᵢ (ΔTᵢ/Δt / T_max,i)²) · 1 s²  thrust rate, per thruster capacity

with e = η − η_d (η_d the DP reference model's output), E = ∫ Σ |Q_m ω_p| dt, and T the
delivered thrust. The thrust-rate term punishes chatter and the fast thrust swings that
end in saturation. The batch cost is the mean over members. Every term is smooth; the
controller's `smooth` saturations make the whole loop differentiable.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from vesselsim.control.design import Design, apply_design
from vesselsim.simulate import solve_closed_loop, solve_closed_loop_fixed

from .scenarios import Batch

MW = 1e6
DEFAULT_DT = 0.05


@dataclass(frozen=True)
class CostWeights:
    """Weights of the four cost terms (see the module docstring)."""

    position: float = 1.0
    heading: float = 1.0
    energy: float = 1.0
    thrust_rate: float = 1.0


def member_terms(run, ts, t_max) -> dict[str, jax.Array]:
    """The four cost terms (unweighted) of one closed-loop run saved at `ts`."""
    q, eta_d = run.state.q, run.signals.eta_d
    e_ne = q[:, 0:2] - eta_d[:, 0:2]
    e_psi = jnp.angle(jnp.exp(1j * (q[:, 5] - eta_d[:, 2])))
    dt = ts[1] - ts[0]
    rate = jnp.diff(run.signals.thrust, axis=0) / dt / t_max[None, :]
    horizon = ts[-1] - ts[0]
    return {
        "position": jnp.mean(jnp.sum(e_ne**2, axis=1)),
        "heading": jnp.mean(jnp.rad2deg(e_psi) ** 2),
        "energy": (run.state.energy[-1] - run.state.energy[0]) / (MW * horizon),
        "thrust_rate": jnp.mean(jnp.sum(rate**2, axis=1)),
    }


def weighted(terms, weights: CostWeights):
    """The cost of one member: `member_terms`' terms weighted by `weights` and summed."""
    return (
        weights.position * terms["position"]
        + weights.heading * terms["heading"]
        + weights.energy * terms["energy"]
        + weights.thrust_rate * terms["thrust_rate"]
    )


def member_cost(design: Design, member, ts, base, weights, rtol, atol, dt, max_steps, adjoint=None):
    """(J, terms, ok) of one batch member; ok is False if its solve failed.

    dt: the largest fixed step [s] (`steps_per_save` steps between the saves of the uniform
    grid `ts`, which must then be concrete or `steps` given through `batch_cost`), or None
    for adaptive Tsit5 at rtol, atol within max_steps, differentiated by `adjoint`
    (default: `solve_closed_loop`'s).
    """
    return _member_cost(
        design, member, ts, base, weights, rtol, atol, dt, max_steps, adjoint, steps=None
    )


def _member_cost(design, member, ts, base, weights, rtol, atol, dt, max_steps, adjoint, steps):
    model, env, state0, hold, noise = member
    ctrl = apply_design(design, base)
    if dt is not None:
        if steps is None:
            span = np.asarray(ts)
            steps = steps_per_save((float(span[0]), float(span[-1])), span.shape[0], dt)
        run = solve_closed_loop_fixed(
            model, env, ctrl, state0, ts, hold, noise, steps_per_save=steps, solver=diffrax.Tsit5()
        )
    else:
        run = solve_closed_loop(
            model,
            env,
            ctrl,
            state0,
            ts,
            hold,
            noise,
            solver=diffrax.Tsit5(),
            rtol=rtol,
            atol=atol,
            max_steps=max_steps,
            adjoint=adjoint,
        )
    terms = member_terms(run, ts, ctrl.allocation.t_max)
    ok = (run.result == diffrax.RESULTS.successful) & jnp.all(jnp.isfinite(run.state.q))
    return weighted(terms, weights), terms, ok


def steps_per_save(span: tuple[float, float], n_saves: int, dt: float) -> int:
    """The fixed steps between consecutive saves of a uniform grid of `n_saves` times over
    span (t0, t1) [s]: the fewest whose step, (t1 − t0) / (n_saves − 1) / steps, is at most
    dt [s]."""
    save_step = (span[1] - span[0]) / (n_saves - 1)
    return max(1, math.ceil(save_step / dt - 1e-9))


@eqx.filter_jit
def batch_cost(
    design: Design,
    batch: Batch,
    weights=CostWeights(),
    rtol=1e-6,
    atol=1e-6,
    dt: float | None = DEFAULT_DT,
    max_steps: int | None = None,
):
    """Mean cost over the batch, with the per-member costs, terms and ok flags.

    Returns (J, aux) with aux = {"cost": (B,), "terms": {name: (B,)}, "ok": (B,) bool}.
    dt: the largest fixed Tsit5 step [s]; the step used is the save step of `batch.ts`
    divided by `steps_per_save` (0.05 s exactly for the default 1 s saves). A fixed step
    makes J a smooth function of the gains (an adaptive one jumps with every change in
    the step sequence), so that it can be differentiated and checked by finite
    differences. The default 0.05 s is the mean step of adaptive Tsit5 at rtol 1e-6 on
    this loop (0.052 s); 0.1 s sits at the edge of stability and 0.2 s diverges. None:
    adaptive steps at rtol, atol, at most max_steps (default 200 000).

    The fixed-step solve is `vesselsim.solve_closed_loop_fixed`: diffrax's Tsit5 steps in
    a scan, whose reverse pass re-runs each step once (memory about 3.4 kB per step and
    member). Through `diffeqsolve` with a checkpoint per step the same gradient cost half
    as much again (`benchmarks/bench_gradient_cost.py`).
    """
    members = (batch.models, batch.envs, batch.states, batch.holds, batch.noises)
    steps = None if dt is None else steps_per_save(batch.span, batch.ts.shape[0], dt)
    max_steps = 200_000 if max_steps is None else max_steps

    def one(member):
        return _member_cost(
            design, member, batch.ts, batch.base, weights, rtol, atol, dt, max_steps, None, steps
        )

    cost, terms, ok = jax.vmap(one)(members)
    return jnp.mean(cost), {"cost": cost, "terms": terms, "ok": ok}
