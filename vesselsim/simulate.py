"""Diffrax solves of the rigid multibody under given quasi-forces (MODEL.md §2, eq. 50).

The state is (q, p): q̇ = β(q) B(q)⁻¹ p and ṗ = f_p(q, ω) + τ, with τ the quasi-forces.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from . import _validation as check
from .kinematics import beta
from .multibody import (
    Multibody,
    check_coordinates,
    gravity_quasi_force,
    mass_matrix,
    momentum_rate,
)

QuasiForce = Callable[[Array, Array, Array, Any], Array]
"""forces(t, q, omega, args) -> τ (n,): body-frame force, torque about the origin, joints."""


class SimulationError(RuntimeError):
    """A solve failed (step-size collapse, too many steps) or produced non-finite values."""


class Trajectory(eqx.Module):
    """Saved states of a multibody solve; leading axis is time (T)."""

    t: Float[Array, " T"]  # s
    q: Float[Array, "T n"]  # [m, rad]
    omega: Float[Array, "T n"]  # [m/s, rad/s]
    p: Float[Array, "T n"]  # quasi-momentum [kg·m/s, kg·m²/s]
    kinetic_energy: Float[Array, " T"]  # J
    num_steps: Array  # accepted + rejected steps
    result: Any  # diffrax.RESULTS


def ic_field_inertia(mb: Multibody, added_mass: Array | None) -> Callable[[Array], Array]:
    """q ↦ B(q) + B_A: the inertia of the IC-field, rigid plus constant added mass (§6)."""
    if added_mass is None:
        return lambda q: mass_matrix(mb, q)
    return lambda q: mass_matrix(mb, q) + added_mass


def multibody_vector_field(t, y, args):
    """d(q, p)/dt for diffrax; args = (mb, added_mass, forces, force_args, g)."""
    mb, added_mass, forces, force_args, g = args
    q, p = y
    inertia = ic_field_inertia(mb, added_mass)

    omega = jnp.linalg.solve(inertia(q), p)
    tau = gravity_quasi_force(mb, q, g)
    if forces is not None:
        tau = tau + forces(t, q, omega, force_args)
    return beta(q) @ omega, momentum_rate(inertia, q, omega) + tau


@eqx.filter_jit
def solve_multibody(
    mb: Multibody,
    q0: Float[Array, " n"],
    omega0: Float[Array, " n"],
    ts: Float[Array, " T"],
    forces: QuasiForce | None = None,
    force_args: Any = None,
    g: Float[Array, ""] | float = 0.0,
    added_mass: Float[Array, "n n"] | None = None,
    *,
    solver: diffrax.AbstractSolver | None = None,
    rtol: float = 1e-9,
    atol: float = 1e-9,
    dt: float | None = None,
    max_steps: int = 1_000_000,
    throw: bool = False,
    adjoint: diffrax.AbstractAdjoint | None = None,
) -> Trajectory:
    """Pure, jittable, differentiable solve from ts[0] to ts[-1], saving at every ts.

    `g` [m/s²] adds the weight of every body (0 for none); `added_mass` (n, n) joins the
    IC-field, so p = (B + B_A) ω and the kinetic energy includes it. Steps are adaptive (rtol, atol)
    unless a fixed step `dt` [s] is given. No checks on the result unless `throw`;
    `simulate_multibody` is the checked entry point. adjoint: how diffrax differentiates
    the solve (default: reverse mode, checkpointed); `diffrax.ForwardMode()` for jax.jvp
    and jacfwd, cheaper when the outputs outnumber the parameters.
    """
    solver = diffrax.Tsit5() if solver is None else solver
    if dt is None:
        controller = diffrax.PIDController(rtol=rtol, atol=atol)
    else:
        controller = diffrax.ConstantStepSize()
    inertia = ic_field_inertia(mb, added_mass)
    p0 = inertia(q0) @ omega0
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(multibody_vector_field),
        solver,
        t0=ts[0],
        t1=ts[-1],
        dt0=dt,
        y0=(q0, p0),
        args=(mb, added_mass, forces, force_args, jnp.asarray(g, dtype=float)),
        saveat=diffrax.SaveAt(ts=ts),
        stepsize_controller=controller,
        max_steps=max_steps,
        throw=throw,
        adjoint=diffrax.RecursiveCheckpointAdjoint() if adjoint is None else adjoint,
    )
    q, p = sol.ys
    omega = jax.vmap(lambda qq, pp: jnp.linalg.solve(inertia(qq), pp))(q, p)
    energy = 0.5 * jnp.sum(omega * p, axis=-1)
    return Trajectory(
        t=sol.ts,
        q=q,
        omega=omega,
        p=p,
        kinetic_energy=energy,
        num_steps=sol.stats["num_steps"],
        result=sol.result,
    )


def _canonical(tree):
    """Float leaves as strong float64 arrays: Python floats and weakly typed arrays would
    otherwise give a new abstract signature, and so a new compilation, for new numbers."""

    def fix(x):
        if isinstance(x, (float, int)) and not isinstance(x, bool):
            return jnp.asarray(x, dtype=float)
        if eqx.is_array(x) and jnp.issubdtype(x.dtype, jnp.floating):
            return jnp.asarray(x, dtype=float)
        return x

    return jax.tree_util.tree_map(fix, tree)


def check_trajectory(traj: Trajectory) -> Trajectory:
    """Raise SimulationError if the solve failed or any saved value is not finite."""
    if not bool(traj.result == diffrax.RESULTS.successful):
        raise SimulationError(
            f"the solve failed: {diffrax.RESULTS[traj.result]} "
            f"after {int(traj.num_steps)} steps; try a smaller tolerance or check the inputs"
        )
    bad = ~np.isfinite(np.asarray(traj.q)).all(axis=-1) | ~np.isfinite(np.asarray(traj.p)).all(
        axis=-1
    )
    if bad.any():
        first = float(np.asarray(traj.t)[np.argmax(bad)])
        raise SimulationError(f"the solution diverged: non-finite state at t = {first:.6g} s")
    return traj


def simulate_multibody(
    mb: Multibody,
    q0,
    omega0,
    ts,
    forces: QuasiForce | None = None,
    force_args: Any = None,
    *,
    gravity: float = 0.0,
    added_mass=None,
    **solver_options,
) -> Trajectory:
    """Integrate the multibody from (q0, ω0) under `forces`, saving at times `ts` [s].

    `forces(t, q, omega, force_args)` returns the quasi-force τ (n,); pass the same
    function object between calls so the compiled solve is reused. `gravity` [m/s²] adds
    every body's weight through its CG port; `added_mass` (n, n) is a constant inertia
    added to B(q). Raises SimulationError on a failed or
    diverging solve.
    """
    q0 = check_coordinates(mb, q0, "q0")
    omega0 = check_coordinates(mb, omega0, "omega0")
    ts = jnp.asarray(ts, dtype=float)
    if ts.ndim != 1 or ts.shape[0] < 2:
        raise ValueError(f"ts must be a 1-D array of at least 2 times, got shape {ts.shape}")
    if not np.all(np.diff(np.asarray(ts)) > 0):
        raise ValueError("ts must be strictly increasing")
    mb, force_args, added_mass = _canonical((mb, force_args, added_mass))
    if added_mass is not None:
        check.check_shape("added_mass", added_mass, (mb.n, mb.n))
    traj = solve_multibody(
        mb,
        q0,
        omega0,
        ts,
        forces,
        force_args,
        jnp.asarray(gravity, dtype=float),
        added_mass,
        **solver_options,
    )
    return check_trajectory(traj)
