"""The DP closed loop: vessel + crane, hydrodynamics, thrusters, thrust control, allocation,
reference model, DP PID and passive observer, all in one diffrax state (MODEL.md §9–10).

Signal flow per right-hand side: the observer sees the measured [N, E, ψ] (plus noise)
and the commanded τ_c; the DP PID works on the reference model's (x_d, ẋ_d) and the
observer's (η̂, ν̂), never on the true states; allocation turns τ_c into thrust commands;
each thruster's PI sets its motor torque; the thruster model gives the thrust, which
loads the vessel through its port, and its inflow sees the vessel's motion through
that same port. The crane drives (computed torque + PI on a rate-limited reference) act
on the joints, and the wire hangs from the crane tip port (`crane_wire.py`).

Stiffness and the IMEX split: with a wire, the element forces (and the tip force they put on
the multibody) are stiff, with real eigenvalues down to −10⁴ s⁻¹; everything else (waves,
thrusters, controllers) is not. `closed_loop_stiff_field` is that stiff part and
`closed_loop_vector_field(..., part="explicit")` the rest; an IMEX solver (KenCarp3/4/5)
takes the first implicitly and the second explicitly (`solve_closed_loop` picks this by
default when the model has a wire; benchmarks/bench_full_model.py measures the choice).
"""

from __future__ import annotations

from typing import Any

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from jaxtyping import Array, Float

from . import _validation as check
from .control.allocation import ThrustAllocation, allocate_saturated
from .control.dp import DPParams, default_dp_gains, dp_derivative, reference_mass_damping3
from .control.observer import (
    ObserverParams,
    ObserverState,
    default_observer_gains,
    observer_derivative,
    observer_initial_state,
)
from .control.reference_filter import (
    ReferenceFilterParams,
    ReferenceState,
    StepSchedule,
    case_study_initial,
    reference_filter_derivative,
    reference_initial_state,
    schedule_value,
    vessel_reference_filter,
)
from .control.thrust_control import (
    ThrustControlGains,
    default_thrust_gains,
    thrust_controller_derivative,
    torque_limit,
)
from .crane_wire import (
    CraneController,
    CraneState,
    WireState,
    crane_drive,
    crane_initial_state,
    default_crane_controller,
    tip_port,
    tip_quasi_force,
    wire_initial_state,
    wire_tip_coupling,
)
from .hydro.model import Environment, hydro_quasi_force
from .kinematics import beta, rotation
from .multibody import gravity_quasi_force, momentum_rate
from .simulate import SimulationError, _canonical, ic_field_inertia
from .system import JointHold, VesselModel, joint_hold_force, static_equilibrium
from .thrusters import (
    ThrusterParams,
    reference_thrusters,
    shaft_power,
    thrust_to_body_wrench,
    thruster_axial_speed,
    thruster_forces,
    thruster_state_derivative,
)
from .wire import element_tensions, top_force


class DPController(eqx.Module):
    """Thrusters and the whole DP control chain; every gain is an array leaf.

    `start` (3,) is the set-point before the schedule's first step [N m, E m, ψ rad].
    `smooth` (static) selects the smooth saturations everywhere, for gradients.
    """

    thrusters: ThrusterParams
    thrust_gains: ThrustControlGains
    allocation: ThrustAllocation
    reference: ReferenceFilterParams
    schedule: StepSchedule
    start: Float[Array, "3"]
    dp: DPParams
    observer: ObserverParams
    smooth: bool = eqx.field(static=True, default=False)


def default_dp_controller(
    tp: float = 8.0,
    schedule: StepSchedule | None = None,
    start=None,
    smooth: bool = False,
    anti_windup: bool = True,
) -> DPController:
    """The reference thrusters with the default gain recipes of every controller.

    DP gains by pole placement on the 3-DOF mass and damping (`default_dp_gains`), the
    observer by Fossen's recipe for peak period `tp` [s], thrust PI from the bollard
    point. The default schedule holds `start` (station keeping).
    """
    thrusters = reference_thrusters()
    allocation = ThrustAllocation.from_thrusters(thrusters)
    mass3, damping3 = reference_mass_damping3()
    # The command limit is what allocation can deliver on each axis alone.
    t_max = np.asarray(allocation.t_max)
    tau_max = np.abs(np.asarray(allocation.matrix)) @ t_max
    dp = default_dp_gains(mass3, damping3, tau_max=tau_max, smooth=smooth, anti_windup=anti_windup)
    start = case_study_initial() if start is None else jnp.asarray(start, dtype=float)
    if schedule is None:
        schedule = StepSchedule([1e9], [np.asarray(start)])
    return DPController(
        thrusters=thrusters,
        thrust_gains=default_thrust_gains(thrusters),
        allocation=allocation,
        reference=vessel_reference_filter(smooth=smooth),
        schedule=schedule,
        start=start,
        dp=dp,
        observer=default_observer_gains(mass3, damping3, tp),
        smooth=smooth,
    )


class ClosedLoopState(eqx.Module):
    """Everything that integrates. Shapes: n = 6 + k DOFs, m thrusters."""

    q: Float[Array, " n"]  # generalised coordinates [m, rad]
    p: Float[Array, " n"]  # quasi-momentum of the IC-field (added mass included)
    shaft_speed: Float[Array, " m"]  # ω_p [rad/s]
    duct_speed: Float[Array, " m"]  # u_a [m/s]
    thrust_integral: Float[Array, " m"]  # ∫ e_T dt [N·s]
    reference: ReferenceState  # x_d, ẋ_d (N, E, ψ)
    dp_integral: Float[Array, "3"]  # ∫ e dt, NED [m·s, m·s, rad·s]
    observer: ObserverState
    energy: Float[Array, ""]  # ∫ Σ |P_i| dt [J]
    saturated_time: Float[Array, " m"]  # time each thruster spent at its torque limit [s]
    crane: CraneState | None = None  # crane reference model and PI integral (k,)
    wire: WireState | None = None  # wire nodes 1..N_e (N_e, 3), NED


class Signals(eqx.Module):
    """What a right-hand side computes on the way, for outputs and plots (per time)."""

    omega: Array  # quasi-velocities (n,)
    eta_d: Array  # reference x_d (3,)
    eta_d_dot: Array  # (3,)
    eta_hat: Array  # observer η̂ (3,)
    nu_hat: Array  # observer ν̂ (3,)
    measurement: Array  # y (3,)
    tau_command: Array  # τ_c body (3,)
    thrust_command: Array  # T_c (m,)
    thrust: Array  # T (m,)
    motor_torque: Array  # Q_m (m,)
    power: Array  # P = Q_m ω_p (m,)
    saturated: Array  # 1 where Q_m is at its limit (m,)
    crane_reference: Array | None = None  # q_cd (k,) [rad]
    crane_torque: Array | None = None  # drive torques τ_c (k,) [N·m], feed-forward included
    tip_position: Array | None = None  # crane tip, NED (3,) [m]
    tip_force: Array | None = None  # force of the wire on the tip, NED (3,) [N]
    tension: Array | None = None  # element tensions T_1..T_N_e (N_e,) [N]


def _smooth_flag(x, smooth):
    return jax.nn.sigmoid(50.0 * x) if smooth else jnp.where(x > 0, 1.0, 0.0)


def _feedforward(crane) -> Array | float:
    """The crane drives' load feed-forward share (0 without a `CraneController`)."""
    return crane.load_feedforward if isinstance(crane, CraneController) else 0.0


def _wire(args, state, omega, part: str):
    """The wire on the tip port: quasi-force (n,) and d(wire)/dt for `part`."""
    model, env, ctrl, crane, _ = args
    tau, d_wire, _ = wire_tip_coupling(
        model.wire,
        model.multibody,
        model.tip,
        state.q,
        omega,
        state.wire,
        env.current,
        model.hydro.rho,
        model.hydro.g,
        load_feedforward=_feedforward(crane),
        smooth=ctrl.smooth,
        part=part,
    )
    return tau, d_wire


def _crane_and_wire(t, state, args, omega, part):
    """Crane drive and wire quasi-forces (n,) and their state derivatives and signals."""
    model, env, _, crane, _ = args
    mb, hydro = model.multibody, model.hydro
    tau = jnp.zeros(mb.n)
    d_crane = None
    extra = {}
    if isinstance(crane, CraneController):
        tau_drive, d_crane, ref = crane_drive(crane, mb, state.q, omega, state.crane, hydro.g)
        tau = tau + tau_drive
        extra["crane_reference"] = ref.x
        extra["crane_torque"] = tau_drive[6:]
    elif isinstance(crane, JointHold):
        tau = tau + joint_hold_force(mb, crane, state.q, omega, hydro.g)
    d_wire = None
    if model.wire is not None:
        feedforward = _feedforward(crane)
        tau_wire, d_wire = _wire(args, state, omega, "all" if part == "all" else "nonstiff")
        tau = tau + tau_wire
        top_pos, top_vel = tip_port(mb, model.tip, state.q, omega)
        w = state.wire
        force = top_force(model.wire, w.pos, w.vel, top_pos, top_vel, smooth=args[2].smooth)
        extra["tip_position"] = top_pos
        extra["tip_force"] = force
        extra["tension"] = element_tensions(
            model.wire, w.pos, w.vel, top_pos, top_vel, smooth=args[2].smooth
        )
        if "crane_torque" in extra:
            # What the drives deliver includes the load feed-forward.
            load = tip_quasi_force(mb, model.tip, state.q, force)[6:]
            extra["crane_torque"] = extra["crane_torque"] - feedforward * load
    return tau, d_crane, d_wire, extra


def closed_loop_rhs(
    t, state: ClosedLoopState, args, part: str = "all"
) -> tuple[ClosedLoopState, Signals]:
    """(d state/dt, signals); args = (model, env, controller, crane, noise).

    crane: a `CraneController` (eq. 99 + 110), a `JointHold`, or None (free joints).
    part (static): "all", or "explicit" = all but `closed_loop_stiff_field`.
    """
    model, env, ctrl, _, noise = args
    mb, hydro = model.multibody, model.hydro
    n = mb.n
    inertia = ic_field_inertia(mb, hydro.added_mass_matrix(n))
    q = state.q
    omega = jnp.linalg.solve(inertia(q), state.p)
    rot = rotation(q[3:6])
    nu_r = omega[0:6] - jnp.concatenate([rot.T @ env.current, jnp.zeros(3)])

    # Measurement and observer (the controller never sees the true state).
    y = jnp.stack([q[0], q[1], q[5]])
    if noise is not None:
        y = y + noise.evaluate(t)
    ref_out, d_reference = reference_filter_derivative(
        ctrl.reference, state.reference, schedule_value(ctrl.schedule, t, ctrl.start, ctrl.smooth)
    )
    tau_c, d_dp = dp_derivative(
        ctrl.dp, state.dp_integral, ref_out.x, ref_out.dx, state.observer.eta, state.observer.nu
    )
    obs_out, d_observer = observer_derivative(ctrl.observer, state.observer, y, tau_c)

    # Allocation, local thrust control, thruster dynamics.
    tp = ctrl.thrusters
    thrust_cmd = allocate_saturated(ctrl.allocation, tau_c, smooth=ctrl.smooth)
    thrust, _ = thruster_forces(tp, state.shaft_speed, state.duct_speed, hydro.rho)
    q_motor, d_thrust_int = thrust_controller_derivative(
        ctrl.thrust_gains,
        state.thrust_integral,
        thrust_cmd,
        thrust,
        state.shaft_speed,
        tp.p_max,
        smooth=ctrl.smooth,
    )
    u_t = thruster_axial_speed(tp, nu_r)
    d_shaft, d_duct = thruster_state_derivative(
        tp, state.shaft_speed, state.duct_speed, q_motor, u_t, hydro.rho
    )
    power = shaft_power(q_motor, state.shaft_speed)
    limit = torque_limit(state.shaft_speed, tp.p_max, ctrl.thrust_gains.q_max, smooth=ctrl.smooth)
    saturated = _smooth_flag(jnp.abs(q_motor) - 0.999 * limit, ctrl.smooth)

    # The rigid IC-field with every force through its port.
    tau = gravity_quasi_force(mb, q, hydro.g) + hydro_quasi_force(t, q, omega, (hydro, env))
    tau = tau.at[0:6].add(thrust_to_body_wrench(tp, thrust))
    tau_crane, d_crane, d_wire, extra = _crane_and_wire(t, state, args, omega, part)
    tau = tau + tau_crane
    d_q = beta(q) @ omega
    d_p = momentum_rate(inertia, q, omega) + tau

    d_state = ClosedLoopState(
        q=d_q,
        p=d_p,
        shaft_speed=d_shaft,
        duct_speed=d_duct,
        thrust_integral=d_thrust_int,
        reference=d_reference,
        dp_integral=d_dp,
        observer=d_observer,
        energy=jnp.sum(jnp.sqrt(power**2 + 1.0)) if ctrl.smooth else jnp.sum(jnp.abs(power)),
        saturated_time=saturated,
        crane=d_crane,
        wire=d_wire,
    )
    signals = Signals(
        omega=omega,
        eta_d=ref_out.x,
        eta_d_dot=ref_out.dx,
        eta_hat=obs_out.eta,
        nu_hat=obs_out.nu,
        measurement=y,
        tau_command=tau_c,
        thrust_command=thrust_cmd,
        thrust=thrust,
        motor_torque=q_motor,
        power=power,
        saturated=saturated,
        **extra,
    )
    return d_state, signals


def closed_loop_vector_field(t, state, args, part: str = "all"):
    """diffrax vector field of the DP closed loop (`part` as in `closed_loop_rhs`)."""
    return closed_loop_rhs(t, state, args, part)[0]


def closed_loop_explicit_field(t, state, args):
    """The non-stiff part: everything but `closed_loop_stiff_field`."""
    return closed_loop_rhs(t, state, args, "explicit")[0]


def closed_loop_stiff_field(t, state, args):
    """The stiff part of the IMEX split: the wire element forces on the nodes (with ẋ = v)
    and on the crane tip, with the drives' load feed-forward. Zero for every other state."""
    mb, hydro = args[0].multibody, args[0].hydro
    inertia = ic_field_inertia(mb, hydro.added_mass_matrix(mb.n))
    omega = jnp.linalg.solve(inertia(state.q), state.p)
    tau, d_wire = _wire(args, state, omega, "stiff")
    zeros = jax.tree_util.tree_map(jnp.zeros_like, state)
    return eqx.tree_at(lambda s: (s.p, s.wire), zeros, (tau, d_wire))


def initial_closed_loop_state(
    model: VesselModel,
    ctrl: DPController,
    q0=None,
    crane: CraneController | JointHold | None = None,
    wire_state: WireState | None = None,
) -> ClosedLoopState:
    """At rest at `q0` (default: hydrostatic equilibrium at the controller's start pose).

    A wire starts hanging at rest below the tip (or at `wire_state`, checked against the
    tip: ValueError if it does not belong there). A `CraneController` starts with its
    reference on the initial joint angles and its integral holding the static joint load
    its model does not know (the vessel's heel, the load share not fed forward), so the
    loop starts in equilibrium.
    """
    if q0 is None:
        guess = jnp.zeros(model.n).at[jnp.array([0, 1, 5])].set(ctrl.start)
        if model.multibody.n_joints == 3:
            from .reference import reference_crane_angles

            guess = guess.at[6:].set(reference_crane_angles())
        q0 = static_equilibrium(model, guess)
    q0 = jnp.asarray(q0, dtype=float)
    mb, hydro = model.multibody, model.hydro
    m = ctrl.thrusters.position.shape[0]
    eta0 = jnp.stack([q0[0], q0[1], q0[5]])
    wire = None
    if model.wire is not None:
        wire = wire_initial_state(model.wire, mb, model.tip, q0, hydro.rho, hydro.g, wire_state)
    crane_state = None
    if isinstance(crane, CraneController):
        crane_state = crane_initial_state(q0[6:])
        zero = jnp.zeros(mb.n)
        tau_model, _, _ = crane_drive(crane, mb, q0, zero, crane_state, hydro.g)
        need = -gravity_quasi_force(mb, q0, hydro.g)[6:]
        if wire is not None:
            top_pos, top_vel = tip_port(mb, model.tip, q0, zero)
            force = top_force(model.wire, wire.pos, wire.vel, top_pos, top_vel)
            load = tip_quasi_force(mb, model.tip, q0, force)[6:]
            need = need - (1.0 - crane.load_feedforward) * load
        ki = crane.gains.ki
        integral = jnp.where(ki > 0, (tau_model[6:] - need) / jnp.where(ki > 0, ki, 1.0), 0.0)
        crane_state = CraneState(crane_state.reference, integral)
    return ClosedLoopState(
        q=q0,
        p=jnp.zeros(model.n),
        shaft_speed=jnp.zeros(m),
        duct_speed=jnp.zeros(m),
        thrust_integral=jnp.zeros(m),
        reference=reference_initial_state(eta0),
        dp_integral=jnp.zeros(3),
        observer=observer_initial_state(eta0),
        energy=jnp.zeros(()),
        saturated_time=jnp.zeros(m),
        crane=crane_state,
        wire=wire,
    )


class ClosedLoopRun(eqx.Module):
    """Saved closed-loop states and signals; leading axis is time (T)."""

    t: Array
    state: ClosedLoopState
    signals: Signals
    num_steps: Array
    result: Any


IMEX_SOLVERS = (diffrax.KenCarp3, diffrax.KenCarp4, diffrax.KenCarp5, diffrax.Sil3)


def default_solver(model: VesselModel, rtol: float = 1e-4) -> diffrax.AbstractSolver:
    """Tsit5 without a wire; with one, KenCarp4 IMEX (the wire implicit).

    Its root finder is diffrax's default chord iteration for rtol >= 1e-5 and Newton (a
    fresh Jacobian per iteration) below. On the loaded case study at rtol 1e-4
    (benchmarks/bench_full_model.py) the chord ran 3.4× faster than Newton and was no
    less accurate; at rtol 1e-6 it kept failing and shrinking the step, as the stiff wire
    Jacobian turns with the element directions, and Newton is the one that finishes.
    A traced rtol (tolerances as array leaves) gets the chord.
    """
    if model.wire is None:
        return diffrax.Tsit5()
    if not check.is_concrete(rtol) or float(rtol) >= 1e-5:
        return diffrax.KenCarp4()
    return diffrax.KenCarp4(root_finder=diffrax.with_stepsize_controller_tols(optx.Newton)())


def closed_loop_terms(solver: diffrax.AbstractSolver, model: VesselModel):
    """The diffrax terms for `solver`: (explicit, stiff) for an IMEX solver, else one term."""
    if isinstance(solver, IMEX_SOLVERS):
        if model.wire is None:
            raise ValueError(f"{type(solver).__name__} is an IMEX solver: it needs a wire model")
        return diffrax.MultiTerm(
            diffrax.ODETerm(closed_loop_explicit_field), diffrax.ODETerm(closed_loop_stiff_field)
        )
    return diffrax.ODETerm(closed_loop_vector_field)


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
) -> ClosedLoopRun:
    """Pure, jittable, differentiable closed-loop solve saving at `ts` [s].

    solver: default `default_solver(model, rtol)`; an IMEX solver gets the split
    (`closed_loop_terms`). dt: a fixed step [s] instead of the adaptive PID controller.
    """
    solver = default_solver(model, rtol) if solver is None else solver
    controller = (
        diffrax.PIDController(rtol=rtol, atol=atol) if dt is None else diffrax.ConstantStepSize()
    )
    args = (model, env, ctrl, crane, noise)
    sol = diffrax.diffeqsolve(
        closed_loop_terms(solver, model),
        solver,
        t0=ts[0],
        t1=ts[-1],
        dt0=dt,
        y0=state0,
        args=args,
        saveat=diffrax.SaveAt(ts=ts),
        stepsize_controller=controller,
        max_steps=max_steps,
        throw=False,
    )
    signals = jax.vmap(lambda t, s: closed_loop_rhs(t, s, args)[1])(sol.ts, sol.ys)
    return ClosedLoopRun(sol.ts, sol.ys, signals, sol.stats["num_steps"], sol.result)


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
    ts = jnp.asarray(ts, dtype=float)
    if ts.ndim != 1 or ts.shape[0] < 2 or not np.all(np.diff(np.asarray(ts)) > 0):
        raise ValueError("ts must be a strictly increasing 1-D array of at least 2 times")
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
    state0 = initial_closed_loop_state(model, ctrl, q0, crane, wire_state)
    model, env, ctrl, state0, crane = _canonical((model, env, ctrl, state0, crane))
    count = _chunks(ts.shape[0] - 1) if progress else 1
    length = (ts.shape[0] - 1) // count
    bar = _progress_bar(float(ts[-1] - ts[0])) if progress else None
    runs = []
    for i in range(count):
        chunk = ts[i * length : (i + 1) * length + 1]
        if runs:
            state0 = jax.tree_util.tree_map(lambda x: x[-1], runs[-1].state)
        run = solve_closed_loop(model, env, ctrl, state0, chunk, crane, noise, **solver_options)
        check_run(run, float(chunk[0]))
        runs.append(run)
        if bar is not None:
            bar.update(float(chunk[-1] - chunk[0]))
    if bar is not None:
        bar.close()
    return _join(runs)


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


def _chunks(intervals: int, most: int = 25) -> int:
    """The largest divisor of `intervals` up to `most`: equal chunks share one compilation."""
    return max(c for c in range(1, most + 1) if intervals % c == 0)


def _progress_bar(total: float):
    from tqdm.auto import tqdm

    return tqdm(
        total=total,
        unit="sim s",
        bar_format="{l_bar}{bar}| {n:.0f}/{total:.0f} s [{elapsed}<{remaining}]",
    )


def _join(runs: list[ClosedLoopRun], axis: int = 0) -> ClosedLoopRun:
    """One run from consecutive chunks (each later chunk repeats its first time); `axis`
    is the time axis (1 for a batch of runs)."""
    if len(runs) == 1:
        return runs[0]
    later = (slice(None),) * axis + (slice(1, None),)

    def join(*xs):
        return jnp.concatenate([xs[0]] + [x[later] for x in xs[1:]], axis=axis)

    return ClosedLoopRun(
        t=join(*[r.t for r in runs]),
        state=jax.tree_util.tree_map(join, *[r.state for r in runs]),
        signals=jax.tree_util.tree_map(join, *[r.signals for r in runs]),
        num_steps=sum(r.num_steps for r in runs),
        result=runs[-1].result,
    )
