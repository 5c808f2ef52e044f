"""Every solve: the multibody under given quasi-forces, the free-floating vessel and the
DP closed loop; the solver choice, one chunked driver and the checks of a finished run.

The multibody state is (q, p): q̇ = β(q) B(q)⁻¹ p and ṗ = f_p(q, ω) + τ, with τ the
quasi-forces (MODEL.md §2, eq. 50). The closed loop is `vesselsim.system`'s model; with a
wire its solve is IMEX (`WireIMEX`: KenCarp5, the wire implicit) by default.

`solve_*` functions are pure, jittable and differentiable, and report failure in their
result; `simulate_*` check their inputs, run in chunks with a progress bar where asked,
and raise `SimulationError` on a failed or diverged solve.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from typing import Any

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from jax.flatten_util import ravel_pytree
from jaxtyping import Array, Float

from . import ports
from . import validation as check
from .control.crane import CraneController, default_crane_controller
from .errors import SimulationError  # one class, light to import (`vesselsim.errors`)
from .hydro.model import Environment
from .kinematics import beta
from .multibody import Multibody, check_coordinates, mass_matrix
from .solver import WireIMEX
from .system import (
    ClosedLoop,
    ClosedLoopRun,
    ClosedLoopState,
    DPController,
    JointHold,
    VesselModel,
    WinchLoop,
    closed_loop_explicit_field,
    closed_loop_rhs,
    closed_loop_stiff_field,
    closed_loop_vector_field,
    default_joint_hold,
    free_floating_force,
    initial_closed_loop_state,
    static_equilibrium,
)
from .wire import WireState

QuasiForce = Callable[[Array, Array, Array, Any], Array]
"""forces(t, q, omega, args) -> τ (n,): body-frame force, torque about the origin, joints."""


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
    """d(q, p)/dt for diffrax; args = (mb, added_mass, forces, force_args, g).

    The port step (`ports.kinematics`) gives ω, f_p and the CG ports once; gravity enters
    through the CG ports, `forces` adds its quasi-force.
    """
    mb, added_mass, forces, force_args, g = args
    q, p = y
    added = jnp.zeros((mb.n, mb.n)) if added_mass is None else added_mass
    kin = ports.kinematics(mb, added, q, p)
    tau = jnp.einsum("bin,bi->n", kin.cg[:, 0:3, :], ports.weights(mb, kin, g))
    if forces is not None:
        tau = tau + forces(t, q, kin.omega, force_args)
    return beta(q) @ kin.omega, kin.momentum_rate + tau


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


def canonical(tree):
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
    mb, force_args, added_mass = canonical((mb, force_args, added_mass))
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


def simulate_free_floating(
    model: VesselModel,
    env: Environment,
    ts,
    q0=None,
    omega0=None,
    hold: JointHold | None = None,
    **solver_options,
) -> Trajectory:
    """The vessel and crane in a sea state and current, with no thrusters.

    Starts by default at static equilibrium and at rest. `ts` [s] are the save times.
    Gravity acts on every body; buoyancy, damping, current, waves and drift on the hull;
    the added mass joins the inertia. The crane joints are held at their initial angles
    by `default_joint_hold` unless another `hold` is given. Returns a `Trajectory` (its
    kinetic energy includes the added mass).
    """
    q0 = static_equilibrium(model) if q0 is None else jnp.asarray(q0, dtype=float)
    omega0 = jnp.zeros(model.n) if omega0 is None else omega0
    if hold is None and model.multibody.n_joints > 0:
        hold = default_joint_hold(model, q0[6:])
    return simulate_multibody(
        model.multibody,
        q0,
        omega0,
        ts,
        free_floating_force,
        (model, env, hold),
        gravity=model.hydro.g,
        added_mass=model.added_mass(),
        **solver_options,
    )


# --- The closed loop ------------------------------------------------------------------

IMEX_SOLVERS = (diffrax.KenCarp3, diffrax.KenCarp4, diffrax.KenCarp5, diffrax.Sil3)


def default_solver(model: VesselModel, rtol: float = 1e-4) -> diffrax.AbstractSolver:
    """`WireIMEX` (KenCarp5 IMEX, the stiff wire, crane drives and thrusters implicit in
    structured blocks) for a vessel with a crane or a wire; Tsit5 for the bare vessel.

    On the case study (benchmarks/profile_case_study.py) the unloaded case takes steps of
    ≈ 0.6 s where an explicit solver is held to ≈ 0.14 s by the crane drives' rate
    feedback, and the loaded case's implicit solve is over 33 unknowns in 3 × 3 blocks
    instead of a dense 94 × 94 Jacobian from 94 JVPs.
    """
    if model.wire is None and model.multibody.n_joints == 0:
        return diffrax.Tsit5()
    return WireIMEX(rtol=rtol)


def solver_name(solver: diffrax.AbstractSolver) -> str:
    """A one-line description of `solver` for reports."""
    if isinstance(solver, WireIMEX):
        return f"{solver.method} IMEX (wire, crane drives and thrusters implicit, structured)"
    if not isinstance(solver, IMEX_SOLVERS):
        return type(solver).__name__
    finder = getattr(solver, "root_finder", None)
    kind = "Newton" if isinstance(finder, optx.Newton) else "chord"
    return f"{type(solver).__name__} IMEX (dense implicit part, {kind})"


def closed_loop_terms(
    solver: diffrax.AbstractSolver, model: VesselModel, unflatten: Callable | None = None
):
    """The diffrax terms for `solver`: (explicit, stiff) for diffrax's IMEX solvers, else one
    term (`WireIMEX` evaluates its split itself). unflatten: the state's
    `jax.flatten_util.ravel_pytree` unravel, for terms on the flat state vector (None:
    on the `ClosedLoopState`)."""

    def term(field):
        if unflatten is None:
            return diffrax.ODETerm(field)
        return diffrax.ODETerm(lambda t, y, args: ravel_pytree(field(t, unflatten(y), args))[0])

    if isinstance(solver, IMEX_SOLVERS):
        if model.wire is None:
            raise ValueError(f"{type(solver).__name__} is an IMEX solver: it needs a wire model")
        return diffrax.MultiTerm(term(closed_loop_explicit_field), term(closed_loop_stiff_field))
    return term(closed_loop_vector_field)


@eqx.filter_jit
def solve_closed_loop(
    model: VesselModel,
    env: Environment,
    ctrl: DPController,
    state0: ClosedLoopState,
    ts: Float[Array, " T"],
    crane: CraneController | JointHold | None = None,
    noise: diffrax.LinearInterpolation | None = None,
    *,
    solver: diffrax.AbstractSolver | None = None,
    rtol: float = 1e-6,
    atol: float = 1e-6,
    dt: float | None = None,
    max_steps: int = 2_000_000,
    adjoint: diffrax.AbstractAdjoint | None = None,
    winch: WinchLoop | None = None,
) -> ClosedLoopRun:
    """Pure, jittable, differentiable closed-loop solve saving at `ts` [s].

    solver: default `default_solver(model, rtol)`; diffrax's IMEX solvers get the split
    (`closed_loop_terms`). rtol, atol: `WireIMEX` reads atol as the scale of its
    per-quantity tolerances (`vesselsim.solver.ErrorScale`, whose defaults are those of
    atol = 1e-4). dt: a fixed step [s] instead of the adaptive PID controller.
    adjoint: how diffrax differentiates the solve (default
    `diffrax.RecursiveCheckpointAdjoint()`). winch: a winch paying out the model's wire
    (`vesselsim.system.WinchLoop`; state0 then has its `winch` and `winch_control`).
    """
    solver = default_solver(model, rtol) if solver is None else solver
    dt0 = dt
    if isinstance(solver, WireIMEX):
        # Its error is scaled per quantity inside the solver (`vesselsim.solver.ErrorScale`).
        solver = solver.with_tolerances(rtol, atol)
        # The exact set-point schedule jumps at its times: no step may straddle one.
        jumps = None if ctrl.smooth else ctrl.schedule.times
        controller = solver.step_size_controller(step_ts=ts, jump_ts=jumps)
        if dt is None:
            solver = dataclasses.replace(solver, saves_on_steps=True)
        dt0 = 0.01 if dt is None else dt
    else:
        controller = diffrax.PIDController(rtol=rtol, atol=atol)
    if dt is not None:
        controller = diffrax.ConstantStepSize()
    loop = ClosedLoop(model, env, ctrl, crane, noise, winch)
    sol = diffrax.diffeqsolve(
        closed_loop_terms(solver, model),
        solver,
        t0=ts[0],
        t1=ts[-1],
        dt0=dt0,
        y0=state0,
        args=loop,
        saveat=diffrax.SaveAt(ts=ts),
        stepsize_controller=controller,
        max_steps=max_steps,
        throw=False,
        adjoint=diffrax.RecursiveCheckpointAdjoint() if adjoint is None else adjoint,
    )
    signals = jax.vmap(lambda t, s: closed_loop_rhs(t, s, loop)[1])(sol.ts, sol.ys)
    return ClosedLoopRun(sol.ts, sol.ys, signals, sol.stats["num_steps"], sol.result)


@eqx.filter_jit
def solve_closed_loop_fixed(
    model: VesselModel,
    env: Environment,
    ctrl: DPController,
    state0: ClosedLoopState,
    ts: Float[Array, " T"],
    crane: CraneController | JointHold | None = None,
    noise: diffrax.LinearInterpolation | None = None,
    *,
    steps_per_save: int,
    solver: diffrax.AbstractSolver | None = None,
    winch: WinchLoop | None = None,
) -> ClosedLoopRun:
    """The closed loop in fixed steps: `steps_per_save` (static) steps of `solver` between
    consecutive save times of the uniform grid `ts` [s], so the step is
    (ts[1] − ts[0]) / steps_per_save. Pure, jittable, differentiable.

    solver: an explicit diffrax solver (default `diffrax.Tsit5`), one of diffrax's IMEX
    solvers (with a wire: the split of `closed_loop_terms`) or `WireIMEX` (its tolerances
    do not steer a fixed step; its error only reports a stage that did not converge).
    winch: a winch paying out the model's wire (`vesselsim.system.WinchLoop`; state0 then
    has its `winch` and `winch_control`).

    The steps are the solver's own (`solver.step`), driven by two nested `lax.scan`s instead
    of `diffeqsolve`: with a constant step there is nothing for diffrax's loop to decide,
    and in reverse mode its loop (a checkpointed while loop that carries the save buffer)
    is what costs. Each step's reverse pass re-runs that step's stages (diffrax's solvers
    checkpoint them; a `WireIMEX` step is checkpointed whole); the scan keeps only what
    that needs, about 3.4 kB per step of Tsit5. The states are those of `diffeqsolve` with
    `ConstantStepSize` to rounding (tests/test_fixed_step.py);
    `benchmarks/bench_gradient_cost.py --solve diffeqsolve` times the other way.

    `run.result` is `nonfinite` where a saved state is not finite, else
    `nonlinear_divergence` where a step's implicit solve did not converge (a step's
    non-finite error estimate or failed result), else `successful`; `run.num_steps` is the
    steps taken.
    """
    solver = diffrax.Tsit5() if solver is None else solver
    loop = ClosedLoop(model, env, ctrl, crane, noise, winch)
    if isinstance(solver, WireIMEX):
        # It reads the state's blocks itself (and works on one flat vector inside its
        # step); nothing reads between the steps, so it keeps no dense output.
        solver = dataclasses.replace(solver, saves_on_steps=True)
        ys, ok = fixed_steps(
            solver,
            closed_loop_terms(solver, model),
            state0,
            loop,
            ts,
            steps_per_save,
            checkpoint=True,
        )
        flat = ravel_pytree(ys)[0]
    else:
        check_root_tolerances(solver)
        # The solver works on one flat vector: its stage sums, buffers and their
        # transposes are then one operation each, not one per state leaf (12 % off
        # forward and reverse).
        flat0, unflatten = ravel_pytree(state0)
        terms = closed_loop_terms(solver, model, unflatten)
        flat, ok = fixed_steps(solver, terms, flat0, loop, ts, steps_per_save)
        ys = jax.vmap(unflatten)(flat)
    results = diffrax.RESULTS
    result = results.where(ok, results.successful, results.nonlinear_divergence)
    result = results.where(jnp.all(jnp.isfinite(flat)), result, results.nonfinite)
    signals = jax.vmap(lambda t, s: closed_loop_rhs(t, s, loop)[1])(ts, ys)
    num_steps = jnp.asarray((ts.shape[0] - 1) * steps_per_save)
    return ClosedLoopRun(ts, ys, signals, num_steps, result)


def check_root_tolerances(solver: diffrax.AbstractSolver) -> None:
    """ValueError for an implicit diffrax solver whose root finder has no tolerances of its
    own: at a fixed step no step-size controller lends it its rtol and atol (as
    `diffeqsolve` with `ConstantStepSize` requires); give e.g.
    `diffrax.KenCarp4(root_finder=optimistix.Newton(rtol=1e-8, atol=1e-8))`."""
    if not isinstance(solver, diffrax.AbstractImplicitSolver):
        return
    for name in ("rtol", "atol"):
        value = getattr(solver.root_finder, name, 0.0)
        if not (isinstance(value, (int, float)) or eqx.is_array(value)):
            raise ValueError(
                f"{type(solver).__name__} at a fixed step needs its root finder's {name}: "
                "give root_finder=optimistix.Newton(rtol=..., atol=...) (or diffrax.VeryChord)"
            )


def fixed_steps(
    solver: diffrax.AbstractSolver,
    terms,
    y0,
    args,
    ts: Float[Array, " T"],
    steps_per_save: int,
    *,
    checkpoint: bool = False,
):
    """(ys, ok): `steps_per_save` (static) steps of `solver` on `terms` from y0 between
    consecutive times of the uniform grid `ts` [s], and the states at every ts (leading
    axis T, y0 first). ok (bool): every step's result successful and its error estimate
    (where the solver has one) finite. checkpoint (static): checkpoint each step whole, so
    that reverse mode keeps one state a step and re-runs the step (for a solver whose step
    would keep its every stage: `WireIMEX`'s stage scan)."""
    dt = (ts[1] - ts[0]) / steps_per_save
    solver_state = solver.init(terms, ts[0], ts[0] + dt, y0, args)

    def step(carry, t):
        y, state, ok = carry
        y, error, _, state, result = solver.step(terms, t, t + dt, y, args, state, made_jump=False)
        ok = ok & (result == diffrax.RESULTS.successful)
        if error is not None:
            ok = ok & jnp.all(jnp.isfinite(ravel_pytree(error)[0]))
        return (y, state, ok), None

    if checkpoint:
        step = jax.checkpoint(step, prevent_cse=False)

    def save_interval(carry, t_save):
        carry, _ = jax.lax.scan(step, carry, t_save + dt * jnp.arange(steps_per_save))
        return carry, carry[0]

    init = (y0, solver_state, jnp.asarray(True))
    (_, _, ok), ys = jax.lax.scan(save_interval, init, ts[:-1])
    ys = jax.tree_util.tree_map(lambda a, b: jnp.concatenate([a[None], b]), y0, ys)
    return ys, ok


def check_times(ts) -> Array:
    """`ts` as a strictly increasing 1-D float array of at least 2 times [s], or ValueError."""
    ts = jnp.asarray(ts, dtype=float)
    if ts.ndim != 1 or ts.shape[0] < 2 or not np.all(np.diff(np.asarray(ts)) > 0):
        raise ValueError("ts must be a strictly increasing 1-D array of at least 2 times")
    return ts


def simulate_dp(
    model: VesselModel,
    env: Environment,
    ctrl: DPController,
    ts,
    q0=None,
    crane: CraneController | JointHold | None | str = "default",
    noise=None,
    progress: bool = False,
    wire_state: WireState | None = None,
    **solver_options,
) -> ClosedLoopRun:
    """Simulate the DP closed loop, saving at `ts` [s]; raises SimulationError on failure.

    crane: "default" = `default_crane_controller` at the initial joint angles (eq. 99 +
    110 with load feed-forward); or a `CraneController`, a `JointHold`, or None (free
    joints). `noise` is an optional `measurement_noise(...)` interpolation. With
    `progress`, the solve runs in equal chunks of `ts` (one compilation) and a progress
    bar shows simulated time. `solver_options` go to `solve_closed_loop`.
    """
    ts = check_times(ts)
    if isinstance(crane, str):
        if crane != "default":
            raise ValueError(
                f"crane must be 'default', a CraneController, a JointHold or None, got {crane!r}"
            )
        crane = None
        if model.multibody.n_joints > 0:
            q_start = initial_closed_loop_state(model, ctrl, q0).q if q0 is None else q0
            crane = default_crane_controller(
                model.multibody, jnp.asarray(q_start)[6:], smooth=ctrl.smooth
            )
    state0 = initial_closed_loop_state(model, ctrl, q0, crane, wire_state, env)
    model, env, ctrl, state0, crane = canonical((model, env, ctrl, state0, crane))

    def solve(state, chunk):
        return solve_closed_loop(model, env, ctrl, state, chunk, crane, noise, **solver_options)

    return run_in_chunks(solve, state0, ts, progress=progress)


def run_in_chunks(
    solve: Callable[[Any, Array], ClosedLoopRun],
    state0,
    ts: Float[Array, " T"],
    *,
    progress: bool = False,
    most: int = 25,
    least_length: int = 1,
    batched: bool = False,
    timings: list | None = None,
) -> ClosedLoopRun:
    """The one chunked driver: `solve(state, ts_chunk)` over equal chunks of `ts`.

    Equal chunks share one compilation; each chunk is checked (`check_run`) before the
    next starts from its last state, so a failure is reported at its time. With
    `progress`, a bar shows simulated time (one chunk when off and `most` is not given
    smaller; least_length: the fewest save intervals a chunk holds). batched: the runs
    carry a leading batch axis (time is axis 1). timings: a list that receives each
    chunk's wall time [s] (the first includes the compile).
    """
    count = (
        chunk_count(ts.shape[0] - 1, most, least_length) if progress or timings is not None else 1
    )
    length = (ts.shape[0] - 1) // count
    bar = progress_bar(float(ts[-1] - ts[0])) if progress else None
    last = (lambda x: x[:, -1]) if batched else (lambda x: x[-1])
    runs, state = [], state0
    try:
        for i in range(count):
            chunk = ts[i * length : (i + 1) * length + 1]
            tick = time.perf_counter()
            run = jax.block_until_ready(solve(state, chunk))
            if timings is not None:
                timings.append(time.perf_counter() - tick)
            check_run(run, float(chunk[0]))
            state = jax.tree_util.tree_map(last, run.state)
            runs.append(run)
            if bar is not None:
                bar.update(float(chunk[-1] - chunk[0]))
    finally:
        if bar is not None:
            bar.close()
    return join_runs(runs, axis=1 if batched else 0)


def check_run(run: ClosedLoopRun, t0: float = 0.0) -> None:
    """Raise SimulationError if any solve of `run` (batched or not) failed or diverged."""
    ok = np.atleast_1d(np.asarray(run.result == diffrax.RESULTS.successful))
    if not np.all(ok):
        what = (
            diffrax.RESULTS[run.result]
            if ok.size == 1
            else f"batch members {np.flatnonzero(~ok).tolist()}"
        )
        raise SimulationError(
            f"the closed-loop solve failed after t ≈ {t0:.1f} s: {what} "
            f"after {np.asarray(run.num_steps).tolist()} steps"
        )
    if not np.all(np.isfinite(np.asarray(run.state.q))):
        raise SimulationError("the closed-loop solution diverged: non-finite state")


def chunk_count(intervals: int, most: int = 25, least_length: int = 1) -> int:
    """The largest divisor of `intervals` up to `most` whose chunks are at least
    `least_length` intervals long (1 if none): equal chunks share one compilation."""
    fits = [c for c in range(1, most + 1) if intervals % c == 0 and intervals // c >= least_length]
    return max(fits, default=1)


def progress_bar(total: float):
    """A tqdm bar of simulated time, `total` [s]."""
    from tqdm.auto import tqdm

    return tqdm(
        total=total,
        unit="sim s",
        bar_format="{l_bar}{bar}| {n:.0f}/{total:.0f} s [{elapsed}<{remaining}]",
    )


def join_runs(runs: list[ClosedLoopRun], axis: int = 0) -> ClosedLoopRun:
    """One run from consecutive chunks (each later chunk repeats its first time); `axis`
    is the time axis (1 for a batch of runs)."""
    if len(runs) == 1:
        return runs[0]
    later = (slice(None),) * axis + (slice(1, None),)

    def join(*xs):
        # On the host: op by op on the device, each new shape is a new small compile.
        xs = [np.asarray(x) for x in xs]
        return np.concatenate([xs[0]] + [x[later] for x in xs[1:]], axis=axis)

    return ClosedLoopRun(
        t=join(*[r.t for r in runs]),
        state=jax.tree_util.tree_map(join, *[r.state for r in runs]),
        signals=jax.tree_util.tree_map(join, *[r.signals for r in runs]),
        num_steps=sum(r.num_steps for r in runs),
        result=runs[-1].result,
    )
