"""A test bench for the winch: drum, drive, controller and wire below a crane tip that
moves as prescribed (fixed, or heaving sinusoidally), without the vessel.

It is the winch subsystem alone, as a manufacturer would test it: statics at every
payout, the energy audit, a lowering in calm water and the compensator against a known
tip heave. State: `BenchState`; integrate `bench_derivative` with a stiff solver (the
wire's axial modes are at −10³ to −10⁴ s⁻¹), e.g. `solve_bench`.
"""

from __future__ import annotations

import diffrax
import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from .constants import GRAVITY, RHO_WATER
from .control.winch import (
    PayoutPlan,
    WinchControlState,
    WinchGains,
    winch_control_start,
)
from .winch import (
    WinchParams,
    WinchState,
    holding_integral,
    paid_out,
    payout_force,
    winch_at_rest,
    winch_rates,
)
from .wire import (
    WireParams,
    WireState,
    dissipation_rate,
    element_tensions,
    external_node_forces,
    hanging_initial_state,
    node_properties,
    wire_derivative,
)


class TipMotion(eqx.Module):
    """The crane tip at NED `position` [m] plus a heave `amplitude` [m] (+ down) of
    `period` [s]: z_0(t) = z + A (1 − cos(2π t / P)), at rest at t = 0 (a tip that
    started at full speed would jerk the wire)."""

    position: Float[Array, "3"] = eqx.field(converter=lambda x: jnp.asarray(x, dtype=float))
    amplitude: Float[Array, ""] = eqx.field(converter=lambda x: jnp.asarray(x, dtype=float))
    period: Float[Array, ""] = eqx.field(converter=lambda x: jnp.asarray(x, dtype=float))

    def at(self, t) -> tuple[Float[Array, "3"], Float[Array, "3"]]:
        """(position, velocity) of the tip at time t [s], NED."""
        w = 2.0 * jnp.pi / self.period
        down = jnp.array([0.0, 0.0, 1.0])
        return (
            self.position + down * self.amplitude * (1.0 - jnp.cos(w * t)),
            down * self.amplitude * w * jnp.sin(w * t),
        )


class Bench(eqx.Module):
    """Everything the bench reads: wire (its `length` is the state's), winch, gains,
    plan, tip, water density [kg/m³] and gravity [m/s²]."""

    wire: WireParams
    winch: WinchParams
    gains: WinchGains
    plan: PayoutPlan
    tip: TipMotion
    rho: float = RHO_WATER
    g: float = GRAVITY
    smooth: bool = eqx.field(static=True, default=False)


class BenchState(eqx.Module):
    """The winch, its controller, the wire nodes and the audit's integrals [J]:
    friction, element damping and drag dissipation, and the tip's work on the wire."""

    winch: WinchState
    control: WinchControlState
    wire: WireState
    friction: Float[Array, ""]
    damping: Float[Array, ""]
    drag: Float[Array, ""]
    tip_work: Float[Array, ""]


def bench_signals(bench: Bench, t, state: BenchState):
    """(wire paid out, tip position, tip velocity, F_l [N], element tensions [N])."""
    w = state.winch
    wire = paid_out(bench.wire, w.length, bench.winch.drum_radius * w.drum_speed)
    tip_pos, tip_vel = bench.tip.at(t)
    pos, vel = state.wire.pos, state.wire.vel
    force = payout_force(wire, pos, vel, tip_pos, tip_vel, bench.rho, bench.g)
    tension = element_tensions(wire, pos, vel, tip_pos, tip_vel)
    return wire, tip_pos, tip_vel, force, tension


def _drag_force(wire: WireParams, pos, vel, tip_pos, rho, g):
    # The drag of `external_node_forces`: its total less the weight and buoyancy.
    _, dry_mass, volume, wet, _ = node_properties(wire, pos, rho)
    total = external_node_forces(wire, pos, vel, tip_pos, jnp.zeros(3), rho, g)
    return total.at[:, 2].add(-g * (dry_mass - wet * rho * volume))


def bench_derivative(t, state: BenchState, bench: Bench) -> BenchState:
    """d(state)/dt of the bench at time t [s] (still water: no current)."""
    wire, tip_pos, tip_vel, force, tension = bench_signals(bench, t, state)
    w, winch = state.winch, bench.winch
    pos, vel = state.wire.pos, state.wire.vel
    d_winch, command = winch_rates(
        winch,
        bench.gains,
        bench.plan,
        w,
        state.control,
        line_force=force,
        tension=tension[0],
        tip_heave_rate=tip_vel[2],
        smooth=bench.smooth,
    )
    d_pos, d_vel = wire_derivative(
        wire, pos, vel, tip_pos, tip_vel, jnp.zeros(3), bench.rho, bench.g
    )
    drag = wire.attached * _drag_force(wire, pos, vel, tip_pos, bench.rho, bench.g)
    nodes_power = -jnp.sum(drag * vel)
    top = tension[0] * (pos[0] - tip_pos) / jnp.linalg.norm(pos[0] - tip_pos)
    return BenchState(
        winch=d_winch,
        control=command.derivative,
        wire=WireState(d_pos, d_vel),
        friction=winch.friction * w.drum_speed**2,
        damping=dissipation_rate(wire, pos, vel, tip_pos, tip_vel),
        drag=nodes_power,
        # The tip pulls element 1 with −F (F its force on the tip, along u_1).
        tip_work=-(top @ tip_vel),
    )


def bench_start(bench: Bench, length, t0: float = 0.0) -> BenchState:
    """The wire hanging at rest at payout `length` [m], the drive holding it."""
    wire = paid_out(bench.wire, length)
    tip_pos, tip_vel = bench.tip.at(t0)
    pos, vel = hanging_initial_state(wire, tip_pos, bench.rho, bench.g)
    force = payout_force(wire, pos, vel, tip_pos, tip_vel, bench.rho, bench.g)
    winch = winch_at_rest(length, force, bench.winch)
    tension = element_tensions(wire, pos, vel, tip_pos, tip_vel)[0]
    # The PI's integral holds what the load feed-forward does not.
    integral = holding_integral(bench.gains, bench.winch, force, tension)
    zero = jnp.zeros(())
    return BenchState(
        winch, winch_control_start(length, integral), WireState(pos, vel), zero, zero, zero, zero
    )


def solve_bench(
    bench: Bench,
    start: BenchState,
    duration: float,
    *,
    dt_save: float = 0.1,
    rtol: float = 1e-8,
    atol: float = 1e-8,
    max_steps: int = 200_000,
):
    """Integrate the bench from `start` for `duration` [s] (Kvaerno5, adaptive), saving
    every `dt_save` [s]: the diffrax Solution."""
    ts = jnp.arange(0.0, duration + 0.5 * dt_save, dt_save)
    return diffrax.diffeqsolve(
        diffrax.ODETerm(bench_derivative),
        diffrax.Kvaerno5(),
        0.0,
        duration,
        1e-3,
        start,
        args=bench,
        saveat=diffrax.SaveAt(ts=ts),
        stepsize_controller=diffrax.PIDController(rtol=rtol, atol=atol, dtmin=None),
        max_steps=max_steps,
    )
