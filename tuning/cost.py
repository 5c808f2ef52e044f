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

from vesselsim.control.design import Design, apply_design
from vesselsim.simulate import solve_closed_loop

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


def _weighted(terms, weights: CostWeights):
    return (
        weights.position * terms["position"]
        + weights.heading * terms["heading"]
        + weights.energy * terms["energy"]
        + weights.thrust_rate * terms["thrust_rate"]
    )


def member_cost(design: Design, member, ts, base, weights, rtol, atol, dt, max_steps, adjoint=None):
    """(J, terms, ok) of one batch member; ok is False if its solve failed. adjoint: how
    diffrax differentiates the solve (default: `solve_closed_loop`'s)."""
    model, env, state0, hold, noise = member
    ctrl = apply_design(design, base)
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
        dt=dt,
        max_steps=max_steps,
        adjoint=adjoint,
    )
    terms = member_terms(run, ts, ctrl.allocation.t_max)
    ok = (run.result == diffrax.RESULTS.successful) & jnp.all(jnp.isfinite(run.state.q))
    return _weighted(terms, weights), terms, ok


def fixed_step_count(span: tuple[float, float], dt: float) -> int:
    """The number of steps diffrax takes with the constant step dt [s] over span (t0, t1)
    [s] (the last one shortened to land on t1), plus one for rounding."""
    t0, t1 = span
    return int(math.ceil((t1 - t0) / dt - 1e-9)) + 1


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
    dt: a fixed Tsit5 step [s]. A fixed step makes J a smooth function of the gains (an
    adaptive one jumps with every change in the step sequence), so that it can be
    differentiated and checked by finite differences. The default 0.05 s is the mean step
    of adaptive Tsit5 at rtol 1e-6 on this loop (0.052 s); 0.1 s sits at the edge of
    stability and 0.2 s diverges. None: adaptive steps at rtol, atol.
    max_steps: the solver's step bound. Default: with a fixed step, its exact count, and
    reverse mode keeps one checkpoint per step; adaptive, 200 000 steps.

    Why a checkpoint per step: diffrax's default keeps O(log max_steps) of them, and its
    backward pass then re-runs each step about four times (binomial checkpointing); with
    one each, a step is re-run once, inside its own reverse-mode pass. On the
    `benchmarks/bench_gradient_cost.py` batch cut to 60 s, that took the gradient from
    6.5 s to 4.6 s (one core). The memory is about 1 kB per
    step and member (the state and the solver's last evaluation): XLA's memory analysis
    gives 10 MB of temporaries for two members over 300 s at 0.05 s.
    """
    members = (batch.models, batch.envs, batch.states, batch.holds, batch.noises)
    adjoint = None
    if max_steps is None and dt is not None:
        max_steps = fixed_step_count(batch.span, dt)
        adjoint = diffrax.RecursiveCheckpointAdjoint(checkpoints=max_steps)
    elif max_steps is None:
        max_steps = 200_000

    def one(member):
        return member_cost(
            design, member, batch.ts, batch.base, weights, rtol, atol, dt, max_steps, adjoint
        )

    cost, terms, ok = jax.vmap(one)(members)
    return jnp.mean(cost), {"cost": cost, "terms": terms, "ok": ok}
