"""The DP closed loop: vessel + crane, hydrodynamics, thrusters, thrust control, allocation,
reference model, DP PID and passive observer, all in one diffrax state (MODEL.md §9–10).

Signal flow per right-hand side: the observer sees the measured [N, E, ψ] (plus noise)
and the commanded τ_c; the DP PID works on the reference model's (x_d, ẋ_d) and the
observer's (η̂, ν̂), never on the true states; allocation turns τ_c into thrust commands;
each thruster's PI sets its motor torque; the thruster model gives the thrust, which
loads the vessel through its port, and its inflow sees the vessel's motion through
that same port.
"""

from __future__ import annotations

from typing import Any

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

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
from .hydro.model import Environment, hydro_quasi_force
from .kinematics import beta, rotation
from .multibody import gravity_quasi_force, momentum_rate
from .simulate import SimulationError, _canonical, ic_field_inertia
from .system import JointHold, VesselModel, default_joint_hold, joint_hold_force, static_equilibrium
from .thrusters import (
    ThrusterParams,
    reference_thrusters,
    shaft_power,
    thrust_to_body_wrench,
    thruster_axial_speed,
    thruster_forces,
    thruster_state_derivative,
)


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


def _smooth_flag(x, smooth):
    return jax.nn.sigmoid(50.0 * x) if smooth else jnp.where(x > 0, 1.0, 0.0)


def closed_loop_rhs(t, state: ClosedLoopState, args) -> tuple[ClosedLoopState, Signals]:
    """(d state/dt, signals); args = (model, env, controller, hold, noise)."""
    model, env, ctrl, hold, noise = args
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
    if hold is not None:
        tau = tau + joint_hold_force(mb, hold, q, omega, hydro.g)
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
    )
    return d_state, signals


def closed_loop_vector_field(t, state, args):
    """diffrax vector field of the DP closed loop."""
    return closed_loop_rhs(t, state, args)[0]


def initial_closed_loop_state(model: VesselModel, ctrl: DPController, q0=None) -> ClosedLoopState:
    """At rest at `q0` (default: hydrostatic equilibrium at the controller's start pose)."""
    if q0 is None:
        guess = jnp.zeros(model.n).at[jnp.array([0, 1, 5])].set(ctrl.start)
        if model.multibody.n_joints == 3:
            from .reference import reference_crane_angles

            guess = guess.at[6:].set(reference_crane_angles())
        q0 = static_equilibrium(model, guess)
    q0 = jnp.asarray(q0, dtype=float)
    m = ctrl.thrusters.position.shape[0]
    eta0 = jnp.stack([q0[0], q0[1], q0[5]])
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
    )


class ClosedLoopRun(eqx.Module):
    """Saved closed-loop states and signals; leading axis is time (T)."""

    t: Array
    state: ClosedLoopState
    signals: Signals
    num_steps: Array
    result: Any


@eqx.filter_jit
def solve_closed_loop(
    model: VesselModel,
    env: Environment,
    ctrl: DPController,
    state0: ClosedLoopState,
    ts: Float[Array, " T"],
    hold: JointHold | None = None,
    noise: diffrax.LinearInterpolation | None = None,
    *,
    solver: diffrax.AbstractSolver | None = None,
    rtol: float = 1e-6,
    atol: float = 1e-6,
    dt: float | None = None,
    max_steps: int = 2_000_000,
) -> ClosedLoopRun:
    """Pure, jittable, differentiable closed-loop solve saving at `ts` [s]."""
    solver = diffrax.Tsit5() if solver is None else solver
    controller = (
        diffrax.PIDController(rtol=rtol, atol=atol) if dt is None else diffrax.ConstantStepSize()
    )
    args = (model, env, ctrl, hold, noise)
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(closed_loop_vector_field),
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
    hold: JointHold | None = None,
    noise=None,
    progress: bool = False,
    **solver_options,
) -> ClosedLoopRun:
    """Simulate the DP closed loop, saving at `ts` [s]; raises SimulationError on failure.

    With `progress`, the solve runs in equal chunks of `ts` (one compilation) and a
    progress bar shows simulated time.

    The crane joints are held at their initial angles (`default_joint_hold`) unless a
    `hold` is given. `noise` is an optional `measurement_noise(...)` interpolation.
    """
    ts = jnp.asarray(ts, dtype=float)
    if ts.ndim != 1 or ts.shape[0] < 2 or not np.all(np.diff(np.asarray(ts)) > 0):
        raise ValueError("ts must be a strictly increasing 1-D array of at least 2 times")
    state0 = initial_closed_loop_state(model, ctrl, q0)
    if hold is None and model.multibody.n_joints > 0:
        hold = default_joint_hold(model, state0.q[6:])
    model, env, ctrl, state0, hold = _canonical((model, env, ctrl, state0, hold))
    count = _chunks(ts.shape[0] - 1) if progress else 1
    length = (ts.shape[0] - 1) // count
    bar = _progress_bar(float(ts[-1] - ts[0])) if progress else None
    runs = []
    for i in range(count):
        chunk = ts[i * length : (i + 1) * length + 1]
        if runs:
            state0 = jax.tree_util.tree_map(lambda x: x[-1], runs[-1].state)
        run = solve_closed_loop(model, env, ctrl, state0, chunk, hold, noise, **solver_options)
        if not bool(run.result == diffrax.RESULTS.successful):
            raise SimulationError(
                f"the closed-loop solve failed at t ≈ {float(chunk[0]):.1f} s: "
                f"{diffrax.RESULTS[run.result]} after {int(run.num_steps)} steps"
            )
        if not np.all(np.isfinite(np.asarray(run.state.q))):
            raise SimulationError("the closed-loop solution diverged: non-finite state")
        runs.append(run)
        if bar is not None:
            bar.update(float(chunk[-1] - chunk[0]))
    if bar is not None:
        bar.close()
    return _join(runs)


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


def _join(runs: list[ClosedLoopRun]) -> ClosedLoopRun:
    """One run from consecutive chunks (each later chunk repeats its first time)."""
    if len(runs) == 1:
        return runs[0]

    def join(*xs):
        return jnp.concatenate([xs[0]] + [x[1:] for x in xs[1:]])

    return ClosedLoopRun(
        t=join(*[r.t for r in runs]),
        state=jax.tree_util.tree_map(join, *[r.state for r in runs]),
        signals=jax.tree_util.tree_map(join, *[r.signals for r in runs]),
        num_steps=sum(r.num_steps for r in runs),
        result=runs[-1].result,
    )
