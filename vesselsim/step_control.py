"""Adaptive steps that land on the save times without losing their size (`SaveTimeSteps`).

The stiff wire's tension is k_w times millimetres of stretch, so it is read at steps that
end on the save times, not from an interpolant. diffrax's `step_ts` clips the step that
would cross a save time; the PI controller then grows the next step from the clipped one,
a factor of about 1.3 a step, so a save interval near the natural step halves the step.
Here the stretch to the next save time is split into equal steps no longer than the
controller's proposal, and the proposal survives the split.
"""

from __future__ import annotations

from collections.abc import Callable

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import optimistix as optx
from jaxtyping import Array, Float

_TINY = 1e-12  # [s] a distance to a save time below this is that save time


class SaveTimeSteps(diffrax.AbstractAdaptiveStepSizeController):
    """A PI step-size controller whose steps end on each of `ts` (sorted save times [s])
    and stop short of each of `jump_ts` (times where the vector field jumps [s]: set-point
    steps), resuming at it.

    The solver's error must already be scaled (rtol 0, atol 1: `WireIMEX` scales it per
    quantity). The step proposal h comes from the PI law of `diffrax.PIDController`
    (coefficients `pcoeff`, `icoeff`), and it is kept as the state: the distance d to the
    next save time is covered in ceil(d / h) equal steps, and the next proposal is grown
    from h, not from the shortened step.
    """

    targets: Float[Array, " T"]  # the save times and the instants just before each jump
    before_jumps: Float[Array, " J"] | None
    pcoeff: float
    icoeff: float
    safety: float
    factormin: float
    factormax: float
    rtol: float = eqx.field(static=True)
    atol: float = eqx.field(static=True)
    norm: Callable = eqx.field(static=True)

    def __init__(self, ts, jump_ts=None, pcoeff=0.3, icoeff=0.3, safety=0.9):
        ts = jnp.asarray(ts, dtype=float)
        if ts.ndim != 1 or ts.shape[0] < 1:
            raise ValueError(f"ts must be a 1-D array of save times, got shape {ts.shape}")
        # Sorted once here, not at every step.
        if jump_ts is None:
            self.before_jumps, self.targets = None, ts
        else:
            self.before_jumps = jnp.nextafter(jnp.asarray(jump_ts, dtype=float), -jnp.inf)
            self.targets = jnp.sort(jnp.concatenate([ts, self.before_jumps]))
        self.pcoeff, self.icoeff, self.safety = pcoeff, icoeff, safety
        self.factormin, self.factormax = 0.2, 10.0
        self.rtol, self.atol, self.norm = 0.0, 1.0, optx.rms_norm

    def wrap(self, direction):
        return self

    def _landing(self, t0, h):
        """The end of the step from t0 that covers the way to the next save time (or the
        instant before the next jump) in equal steps no longer than h."""
        targets = self.targets
        i = jnp.searchsorted(targets, t0 + _TINY, side="right")
        target = targets[jnp.minimum(i, targets.shape[0] - 1)]
        target = jnp.where(i < targets.shape[0], target, jnp.inf)
        distance = target - t0
        n = jnp.maximum(jnp.ceil(distance / h - 1e-9), 1.0)
        return jnp.where(n <= 1.0, target, t0 + distance / n)

    def init(self, terms, t0, t1, y0, dt0, args, func, error_order):
        if dt0 is None:
            raise ValueError("SaveTimeSteps needs an initial step dt0 [s]")
        h = jnp.asarray(dt0, dtype=jnp.result_type(t0))
        one = jnp.ones((), dtype=h.dtype)
        return self._landing(t0, h), (h, one)

    def adapt_step_size(self, t0, t1, y0, y1_candidate, args, y_error, error_order, state):
        del y0, y1_candidate, args
        proposal, prev_inv = state
        error = self.norm(y_error)
        keep = error < 1.0
        # A step shortened to land on a save time is judged by the error the proposal
        # would have made (the error scales as h^error_order), so the proposal survives it.
        stretch = jnp.maximum(proposal / (t1 - t0), 1.0)
        inv = jax.lax.stop_gradient(1.0 / (jnp.asarray(error) * stretch**error_order))
        finite = jnp.isfinite(inv) & (inv > 0)
        # No error grows the step tenfold; an infinite or NaN one (a stage that did not
        # converge) shrinks it fivefold.
        usable = jnp.where(finite, inv, jnp.where(inv > 0, 1e6, 1e-6))
        factor = (
            self.safety
            * usable ** ((self.icoeff + self.pcoeff) / error_order)
            * prev_inv ** (-self.pcoeff / error_order)
        )
        factor = jnp.clip(
            factor,
            jnp.where(keep & (stretch == 1.0), 1.0, self.factormin),
            jnp.where(keep, self.factormax, self.safety),
        )
        grown = jax.lax.stop_gradient(proposal * factor)
        next_t0 = jnp.where(keep, t1, t0)
        # A step that ended just before a jump of the vector field (a set-point step)
        # resumes at the jump: no step straddles it (as diffrax's `jump_ts`).
        made_jump = False
        if self.before_jumps is not None:
            made_jump = keep & jnp.any(self.before_jumps == next_t0)
            next_t0 = jnp.where(made_jump, jnp.nextafter(next_t0, jnp.inf), next_t0)
        next_t1 = self._landing(next_t0, grown)
        inv = jnp.where(keep & finite, inv, prev_inv)
        return keep, next_t0, next_t1, made_jump, (grown, inv), diffrax.RESULTS.successful
