"""Wind loads through the model's ports: the hull's against ½ ρ_a V² A C(γ) read from the
coefficient table, the crane's against a hand computation of the cross-flow drag, the
DP's feed-forward against the load it estimates, and bad input."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vesselsim.control.wind_feedforward import WindFeedforward
from vesselsim.hydro.model import Environment
from vesselsim.reference import (
    BOOM_LENGTH,
    CRANE_BASE,
    JIB_LENGTH,
    KING_HEIGHT,
    default_dp_controller,
    reference_hull_windage,
    reference_model,
    reference_wind,
)
from vesselsim.system import ClosedLoop, closed_loop_rhs, dp_command, initial_closed_loop_state
from vesselsim.wind import HullWindage, WindCoefficients, blendermann_coefficients
from vesselsim.wind.loads import OFFSHORE_SUPPLY_VESSEL

SPEED = 15.0
RHO_AIR = 1.226
# One compiled evaluation per model structure (op by op, each call takes seconds).
rhs = eqx.filter_jit(closed_loop_rhs)


def held(model, ctrl, psi_deg, slew_deg=None):
    """The vessel at rest at heading ψ (and the crane's slew), in a steady wind from north."""
    state = initial_closed_loop_state(model, ctrl)
    q = state.q.at[5].set(np.deg2rad(psi_deg))
    if slew_deg is not None:
        q = q.at[6].set(np.deg2rad(slew_deg))
    state = eqx.tree_at(lambda s: s.q, state, q)
    wind = reference_wind(SPEED, 0.0, gusts=False)
    loop = ClosedLoop(model, Environment(None, (0.0, 0.0, 0.0), wind), ctrl)
    return loop, state


def profile(z, u0=SPEED):
    c = 0.0573 * np.sqrt(1.0 + 0.148 * u0)
    return u0 * (1.0 + c * np.log(z / 10.0))


@pytest.mark.parametrize("psi_deg", [0, 40, 90, 130, 180, 220, 270, 320])
def test_steady_hull_loads_are_the_tables_at_eight_relative_angles(psi_deg):
    model = reference_model(crane=False)
    ctrl = default_dp_controller()
    loop, state = held(model, ctrl, psi_deg)
    signals = rhs(0.0, state, loop)[1]
    got = np.asarray(signals.quasi_forces.wind)
    gamma = (0.0 - psi_deg) % 360.0  # the wind from north, seen from the bow
    w = model.windage.hull
    row = np.asarray(w.coefficients.table)[int(round(gamma / 10.0)) % 36]
    q = 0.5 * RHO_AIR * SPEED**2
    a_l = float(w.lateral_area)
    expected = q * np.array(
        [
            float(w.frontal_area) * row[0],
            a_l * row[1],
            0.0,
            a_l * float(w.roll_arm) * row[2],
            0.0,
            a_l * float(w.length) * row[3],
        ]
    )
    scale = np.max(np.abs(expected))
    np.testing.assert_allclose(got[0:6], expected, rtol=1e-9, atol=1e-9 * scale)
    assert np.all(got[6:] == 0.0)
    np.testing.assert_array_equal(signals.wind_force, got[[0, 1, 5]])


def test_a_beam_wind_pushes_heels_and_turns_the_bow_away():
    model = reference_model(crane=False)
    loop, state = held(model, default_dp_controller(), psi_deg=-60.0)  # wind on 60° stbd bow
    x, y, _, k, _, n = np.asarray(rhs(0.0, state, loop)[1].quasi_forces.wind)[0:6]
    assert y < 0 and k < 0 and n < 0


def crane_by_hand(slew_deg):
    """The head wind's cross-flow drag on king, boom and jib, slewed horizontal (luff 0,
    jib 0) to `slew_deg` (+90 port, −90 starboard), summed into the yaw moment [N·m] about
    the vessel origin; each member normal to the wind, at its own height's mean speed."""
    base_z = -CRANE_BASE[2]  # the deck above the waterline [m]
    side = -np.sign(slew_deg)  # the boom's y: the slew axis is −z
    members = [  # (area, y of the centre, height of the centre)
        (KING_HEIGHT * 1.0, 0.0, base_z + KING_HEIGHT / 2),
        (BOOM_LENGTH * 1.0, side * BOOM_LENGTH / 2, base_z + KING_HEIGHT),
        (JIB_LENGTH * 1.0, side * (BOOM_LENGTH + JIB_LENGTH / 2), base_z + KING_HEIGHT),
    ]
    yaw = 0.0
    for area, y, z in members:
        fx = -0.5 * RHO_AIR * 1.2 * area * profile(z) ** 2  # aft
        yaw += -y * fx
    return yaw


@pytest.mark.parametrize("slew_deg", [90.0, -90.0])
def test_the_cranes_wind_yaw_changes_sign_from_port_to_starboard(slew_deg):
    model = reference_model()
    model = eqx.tree_at(lambda m: m.crane_pose, model, jnp.array([np.deg2rad(slew_deg), 0.0, 0.0]))
    ctrl = default_dp_controller()
    state = initial_closed_loop_state(model, ctrl)
    q = state.q.at[2:6].set(0.0).at[6:].set(model.crane_pose)  # origin on the waterline
    state = eqx.tree_at(lambda s: s.q, state, q)
    wind = reference_wind(SPEED, 0.0, gusts=False)
    loop = ClosedLoop(model, Environment(None, (0.0, 0.0, 0.0), wind), ctrl)
    crane = np.asarray(rhs(0.0, state, loop)[1].quasi_forces.crane_wind)
    expected = crane_by_hand(slew_deg)
    assert np.sign(crane[5]) == np.sign(expected) == np.sign(slew_deg) * -1
    assert crane[5] == pytest.approx(expected, rel=1e-9)
    # The boom across the wind loads the slew drive too (the joint row of the same port).
    assert abs(crane[6]) > 0.0


def test_the_feed_forward_cancels_the_hull_load_it_estimates():
    model = reference_model(crane=False)
    ctrl = default_dp_controller(wind_feedforward=True)
    loop, state = held(model, ctrl, psi_deg=-25.0)
    state = initial_closed_loop_state(model, ctrl, state.q, env=loop.env)
    load = np.asarray(rhs(0.0, state, loop)[1].quasi_forces.wind)[[0, 1, 5]]
    cmd = dp_command(loop, 0.0, state)
    np.testing.assert_allclose(cmd.feedforward, -load, rtol=1e-12)
    np.testing.assert_allclose(cmd.d_wind_filter, 0.0, atol=1e-12)  # started on the reading
    off = eqx.tree_at(lambda c: c.dp.wind.enabled, loop, 0.0)
    assert np.all(np.asarray(dp_command(off, 0.0, state).feedforward) == 0.0)


def test_coefficients_are_interpolated_through_the_table_with_a_continuous_slope():
    table = reference_hull_windage().coefficients
    knots = np.asarray(table.angles)
    np.testing.assert_allclose(jax.vmap(table)(knots), table.table, rtol=0, atol=1e-12)
    slope = jax.vmap(jax.grad(lambda g: table(g)[1]))
    eps = 1e-7
    np.testing.assert_allclose(slope(knots[1:5] - eps), slope(knots[1:5] + eps), rtol=1e-5)


def test_the_blendermann_table_is_symmetric_about_the_centreline():
    table = np.asarray(blendermann_coefficients(OFFSHORE_SUPPLY_VESSEL, 371, 882, 107, 15, 6).table)
    mirror = (-np.arange(36)) % 36
    np.testing.assert_allclose(table[mirror, 0], table[:, 0], atol=1e-14)
    np.testing.assert_allclose(table[mirror, 1:], -table[:, 1:], atol=1e-14)


@pytest.mark.parametrize("shape", [(36, 3), (36,), (3, 4), (36, 4, 1)])
def test_a_coefficient_table_of_the_wrong_shape_is_refused_by_name(shape):
    with pytest.raises(ValueError, match=r"table must have shape \(K, 4\)"):
        WindCoefficients(np.zeros(shape))


def test_bad_windage_and_feed_forward_numbers_are_refused_by_name():
    coefficients = reference_hull_windage().coefficients
    with pytest.raises(ValueError, match="frontal_area"):
        HullWindage(-1.0, 800.0, 107.0, 8.0, coefficients)
    with pytest.raises(ValueError, match="lateral_area"):
        HullWindage(300.0, float("nan"), 107.0, 8.0, coefficients)
    with pytest.raises(ValueError, match="table"):
        WindCoefficients(np.full((36, 4), np.nan))
    with pytest.raises(ValueError, match="time_constant"):
        WindFeedforward(reference_hull_windage(), time_constant=0.0)
    with pytest.raises(ValueError, match="enabled"):
        WindFeedforward(reference_hull_windage(), enabled=2.0)
