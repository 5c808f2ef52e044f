"""The winch and its wire of varying length on the bench (a fixed or heaving tip, no
vessel): statics at every payout against the weights, mass conservation, the energy
audit, gradients against central differences, and bad input.

Every bench solve here has one shape (60 s, saved every second), so they share one
compilation.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vesselsim.constants import GRAVITY, RHO_WATER
from vesselsim.control.winch import PayoutPlan, WinchGains
from vesselsim.reference import reference_wire
from vesselsim.winch import WinchParams, paid_out, wire_kinetic, wire_potential
from vesselsim.winch_bench import Bench, TipMotion, bench_signals, bench_start, solve_bench
from vesselsim.wire import element_tensions, node_properties

TIP = [0.0, 0.0, -5.0]  # 5 m above the calm surface
DURATION = 60.0
WIRE = reference_wire()
# The wire's steel, from MODEL.md §12's numbers, not from the wire object.
AREA = np.pi * 0.05**2 / 4
MU = 7850.0 * AREA  # kg/m
EA = 1e11 * AREA  # N
PAYLOAD_WET = 100e3 * GRAVITY - RHO_WATER * GRAVITY * (100e3 / 7850.0)  # N


def _bench(target, speed=1.0, amplitude=0.0, gains=None):
    gains = WinchGains(compensation=0.0) if gains is None else gains
    return Bench(
        WIRE, WinchParams(), gains, PayoutPlan(target, speed), TipMotion(TIP, amplitude, 8.0)
    )


def _end(sol):
    return jax.tree_util.tree_map(lambda x: x[-1], sol.ys)


@pytest.fixture(scope="module")
def paid_out_states():
    """From 10 m, paid out at 1 m/s to 20, then 40, then 60 m, each held to 60 s."""
    state = bench_start(_bench(10.0), 10.0)
    out = {}
    for target in (20.0, 40.0, 60.0):
        bench = _bench(target)
        state = _end(solve_bench(bench, state, DURATION, dt_save=1.0, rtol=1e-7, atol=1e-7))
        out[target] = (bench, state)
    return out


@pytest.mark.slow  # three tight-tolerance bench solves, about 40 s
@pytest.mark.parametrize("target", [20.0, 40.0, 60.0])
def test_held_at_each_payout_the_top_tension_is_the_wet_weight(paid_out_states, target):
    bench, state = paid_out_states[target]
    length = float(state.winch.length)
    assert length == pytest.approx(target, abs=1e-3)
    # The wire below the surface: from z = 0 to the payload node, stretch included.
    depth = float(state.wire.pos[-1, 2])
    wet_wire = MU * GRAVITY * length - RHO_WATER * GRAVITY * AREA * depth
    expected = PAYLOAD_WET + wet_wire
    top = float(bench_signals(bench, DURATION, state)[4][0])
    assert top == pytest.approx(expected, rel=5e-3)
    # The drum holds what a continuous wire would put on it: the same weight.
    assert float(bench_signals(bench, DURATION, state)[3]) == pytest.approx(expected, rel=5e-3)


@pytest.mark.slow  # the same solves
@pytest.mark.parametrize("target", [20.0, 40.0, 60.0])
def test_held_at_each_payout_the_stretch_is_the_elastic_one(paid_out_states, target):
    bench, state = paid_out_states[target]
    wire = paid_out(WIRE, state.winch.length)
    nodes = np.concatenate([np.asarray(TIP)[None], np.asarray(state.wire.pos)])
    stretch = np.linalg.norm(np.diff(nodes, axis=0), axis=1) - float(wire.element_length)
    # Each element carries the wet weight of the nodes below it, T_e L_e / (E A).
    _, dry, volume, wet, _ = (np.asarray(a) for a in node_properties(wire, state.wire.pos, 1025.0))
    net = GRAVITY * (dry - wet * RHO_WATER * volume)
    tension = np.cumsum(net[::-1])[::-1]
    expected = tension * float(wire.element_length) / EA
    np.testing.assert_allclose(stretch, expected, rtol=1e-3)
    np.testing.assert_allclose(np.asarray(state.wire.vel), 0.0, atol=1e-4)


def test_wire_on_the_drum_and_out_of_it_stays_the_same(paid_out_states):
    # The nodes hold the wire out but the top half-element, which hangs on the crane tip
    # (`vesselsim.wire`); the drum holds the rest of its capacity.
    capacity = float(WinchParams().capacity)
    for _, state in paid_out_states.values():
        wire = paid_out(WIRE, state.winch.length)
        dry = np.asarray(node_properties(wire, state.wire.pos, RHO_WATER)[1])
        out = dry.sum() - 100e3 + MU * float(wire.element_length) / 2
        drum = MU * (capacity - float(state.winch.length))
        assert (out + drum) == pytest.approx(MU * capacity, rel=1e-9)


@pytest.mark.slow  # a tight-tolerance lowering, about 20 s
def test_the_energy_audit_closes_over_a_lowering_with_a_swinging_payload():
    """60 s: the drive lowers from 20 m to 35 m at 0.5 m/s while the wire, started 0.1 rad
    off the vertical, swings. Motor work = change of kinetic, elastic, gravitational and
    buoyancy energy + friction, element damping and drag."""
    bench = _bench(35.0, speed=0.5)
    start = bench_start(bench, 20.0)
    tip = jnp.asarray(TIP)
    c, s = np.cos(0.1), np.sin(0.1)
    tilt = jnp.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    tilted = tip[None, :] + (start.wire.pos - tip[None, :]) @ tilt.T
    start = eqx.tree_at(lambda st: st.wire.pos, start, tilted)
    end = _end(solve_bench(bench, start, DURATION, dt_save=1.0, rtol=1e-7, atol=1e-7))

    def energy(state):
        wire, tip_pos, _, _, _ = bench_signals(bench, 0.0, state)
        pos, vel = state.wire.pos, state.wire.vel
        drum = 0.5 * bench.winch.drum_inertia * state.winch.drum_speed**2
        return drum + wire_kinetic(wire, pos, vel) + wire_potential(wire, bench.winch, pos, tip_pos)

    work = end.winch.motor_energy - end.winch.regenerated_energy
    dissipated = end.friction + end.damping + end.drag
    assert float(end.winch.length) == pytest.approx(35.0, abs=1e-2)
    assert float(end.drag) > 1e3 and float(end.friction) > 1e3 and float(end.tip_work) == 0.0
    assert float(abs(work - (energy(end) - energy(start)) - dissipated)) <= 1e-6 * float(abs(work))
    # Lowering under load returns the payload's energy to the drive.
    assert float(end.winch.regenerated_energy) > 10 * float(end.winch.motor_energy)


def test_the_drive_holds_the_lowering_speed_without_slack():
    bench = _bench(40.0, speed=0.5)
    sol = solve_bench(bench, bench_start(bench, 20.0), DURATION, dt_save=1.0, rtol=1e-7, atol=1e-7)
    speed = np.asarray(sol.ys.winch.drum_speed) * float(bench.winch.drum_radius)
    t = np.asarray(sol.ts)
    steady = (t > 10.0) & (t < 36.0)  # after the reference's lag, before its approach
    assert np.sqrt(np.mean((speed[steady] - 0.5) ** 2)) < 0.01
    tension = jax.vmap(
        lambda s: element_tensions(
            paid_out(WIRE, s.winch.length), s.wire.pos, s.wire.vel, jnp.asarray(TIP), jnp.zeros(3)
        )[0]
    )(sol.ys)
    assert float(jnp.min(tension)) > 0.9 * PAYLOAD_WET
    assert float(sol.ys.winch.length[-1]) == pytest.approx(40.0, rel=1e-2)


@pytest.mark.parametrize(
    "field, value, message",
    [
        ("drum_radius", -1.0, "drum_radius must be > 0"),
        ("drum_radius", float("nan"), "drum_radius contains NaN"),
        ("drum_inertia", 0.0, "drum_inertia must be > 0"),
        ("drum_inertia", float("nan"), "drum_inertia contains NaN"),
        ("max_line_speed", -0.5, "max_line_speed must be > 0"),
        ("friction", -1.0, "friction must be >= 0"),
    ],
)
def test_bad_winch_parameters_are_named(field, value, message):
    with pytest.raises(ValueError, match=message):
        WinchParams(**{field: value})


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(target_length=-5.0, speed=0.5), "target_length must be > 0"),
        (dict(target_length=float("nan"), speed=0.5), "target_length contains NaN"),
        (dict(target_length=30.0, speed=-0.5), "speed must be > 0"),
        (dict(target_length=30.0, speed=float("nan")), "speed contains NaN"),
    ],
)
def test_bad_payout_plans_are_named(kwargs, message):
    with pytest.raises(ValueError, match=message):
        PayoutPlan(**kwargs)


def test_bad_gains_are_named():
    with pytest.raises(ValueError, match="compensation"):
        WinchGains(compensation=1.5)


@pytest.mark.slow  # reverse mode through ~20 s of a stiff solve compiles for about 2 min
def test_a_lowering_costs_gradient_matches_central_differences():
    import diffrax

    from vesselsim.winch_bench import bench_derivative

    wire = reference_wire(smooth=True)

    def cost(theta):
        feedback, kp, speed, inertia = theta
        bench = Bench(
            wire,
            WinchParams(drum_inertia=inertia),
            WinchGains(payout_feedback=feedback, kp=kp),
            PayoutPlan(30.0, speed),
            TipMotion(TIP, 0.5, 8.0),
            smooth=True,
        )
        ts = jnp.linspace(0.0, 20.0, 41)
        sol = diffrax.diffeqsolve(
            diffrax.ODETerm(bench_derivative),
            diffrax.Kvaerno5(),
            0.0,
            20.0,
            1e-3,
            bench_start(bench, 20.0),
            args=bench,
            saveat=diffrax.SaveAt(ts=ts),
            stepsize_controller=diffrax.PIDController(rtol=1e-7, atol=1e-7),
            max_steps=50_000,
        )
        # The payload's depth against the plan's reference, and a little torque.
        z = sol.ys.wire.pos[:, -1, 2]
        ref = sol.ys.control.length
        return jnp.mean((z - z[0] - (ref - ref[0])) ** 2) + 1e-12 * jnp.mean(sol.ys.winch.torque**2)

    theta = jnp.array([1.0, 5e5, 0.5, 8000.0])
    grad = jax.jit(jax.grad(cost))(theta)
    value = jax.jit(cost)
    for i in range(theta.shape[0]):
        h = 1e-4 * theta[i]
        step = jnp.zeros(4).at[i].set(h)
        central = (value(theta + step) - value(theta - step)) / (2 * h)
        assert float(grad[i]) == pytest.approx(float(central), rel=1e-3)


@pytest.mark.slow  # the loaded vessel's statics and a closed-loop evaluation (~35 s)
def test_the_closed_loop_starts_at_rest_with_the_winch_holding_its_wire():
    """With the winch at rest on its plan's length, the loaded vessel's closed loop starts
    in equilibrium: no payout, no drum acceleration, no torque change, still wire."""
    from vesselsim.control.crane import default_crane_controller
    from vesselsim.reference import default_dp_controller, reference_environment, reference_model
    from vesselsim.system import (
        WinchLoop,
        closed_loop_rhs,
        initial_closed_loop_state,
        with_winch_at_rest,
    )

    model = reference_model(wire=reference_wire(length=20.0))
    dp = default_dp_controller()
    unloaded = reference_model(wire=reference_wire(attached=0.0))
    crane = default_crane_controller(model.multibody, initial_closed_loop_state(unloaded, dp).q[6:])
    winch = WinchLoop(WinchParams(), WinchGains(), PayoutPlan(20.0, 0.5))
    state = with_winch_at_rest(model, initial_closed_loop_state(model, dp, None, crane), winch)
    calm = reference_environment(0, 1e-6, 8.0, 0.0)
    d, signals = eqx.filter_jit(closed_loop_rhs)(0.0, state, _loop(model, calm, dp, crane, winch))
    assert abs(float(d.winch.length)) < 1e-9 and abs(float(d.winch.drum_speed)) < 1e-6
    # The drive holds the wire's pull on the drum, F_l r.
    assert float(state.winch.torque) == pytest.approx(-float(signals.line_force), rel=1e-12)
    assert abs(float(d.winch.torque)) < 1e-3 * abs(float(state.winch.torque))
    # Still vertically; the reference current's drag starts a slow drift sideways.
    np.testing.assert_allclose(np.asarray(d.wire.vel)[:, 2], 0.0, atol=1e-6)
    np.testing.assert_allclose(np.asarray(d.wire.vel)[:, 0:2], 0.0, atol=1e-2)


def _loop(model, env, dp, crane, winch):
    from vesselsim.system import ClosedLoop

    return ClosedLoop(model, env, dp, crane, None, winch)
