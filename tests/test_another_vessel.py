"""A vessel that is not the reference (tests/another_vessel.py: four thrusters, a two-joint
crane) through the core: DP design and allocation, statics, the crane drives, the wind on
two crane members and a closed-loop solve."""

import jax.numpy as jnp
import numpy as np
import pytest

from vesselsim import ports
from vesselsim.constants import GRAVITY, RHO_WATER, STEEL_DENSITY
from vesselsim.control.allocation import allocate, allocate_saturated
from vesselsim.control.crane import default_crane_controller, joint_inertia
from vesselsim.scenario import WindSpec
from vesselsim.simulate import canonical, default_solver, solve_closed_loop
from vesselsim.system import ClosedLoop, initial_closed_loop_state, wind_loads
from vesselsim.wind.field import wind_velocity

from . import another_vessel as av

DURATION, DT = 60.0, 0.5


@pytest.fixture(scope="module")
def scenario():
    return av.another_scenario()


@pytest.fixture(scope="module")
def dp(scenario):
    return scenario.dp_controller()


@pytest.fixture(scope="module")
def crane(scenario, dp):
    # As the case study tunes it: at the unloaded static pose.
    q_unloaded = initial_closed_loop_state(scenario.case(False), dp).q
    return default_crane_controller(scenario.model.multibody, q_unloaded[6:])


@pytest.fixture(scope="module")
def closed_loop(scenario, dp, crane):
    model, env = scenario.model, scenario.environment()
    state = initial_closed_loop_state(model, dp, None, crane, env=env)
    ts = jnp.arange(0.0, DURATION + DT / 2, DT)
    args = canonical((model, env, dp, state, ts, crane))
    run = solve_closed_loop(
        *args, solver=default_solver(model), rtol=scenario.solver.rtol, atol=scenario.solver.atol
    )
    return state, run


def test_the_vessel_is_not_the_reference(scenario):
    assert scenario.thrusters.count == 4
    assert scenario.model.multibody.n_joints == 2 and scenario.model.n == 8
    assert scenario.layout.thrusters == ("main_stbd", "main_port", "bow_tunnel", "stern_tunnel")
    assert scenario.layout.joints == ("slew", "luff")
    assert np.shape(scenario.model.windage.crane.area) == (2,)
    # The tip at the reference pose: slew 90° puts the boom to port, 20 m luffed by 40°.
    q = jnp.zeros(8).at[6:].set(scenario.model.crane_pose)
    tip = np.asarray(scenario.model.tip_position(q))
    reach = av.BOOM_LENGTH * np.cos(np.deg2rad(40.0))
    height = av.DEPTH - av.DRAUGHT + av.PEDESTAL_HEIGHT + av.BOOM_LENGTH * np.sin(np.deg2rad(40.0))
    np.testing.assert_allclose(tip, [-25.0, -reach, -height], atol=1e-9)


def test_dp_allocates_over_four_thrusters(dp):
    alloc = dp.allocation
    assert alloc.matrix.shape == (3, 4) and alloc.t_max.shape == (4,)
    # Columns [u_x, u_y, x u_y − y u_x] of the layout (eq. 81).
    np.testing.assert_allclose(
        alloc.matrix, [[1, 1, 0, 0], [0, 0, 1, 1], [-6, 6, 38, -32]], atol=1e-12
    )
    # Equal mains and equal tunnels: each pair's bollard thrusts alike, the mains larger.
    t_max = np.asarray(alloc.t_max)
    assert t_max[0] == pytest.approx(t_max[1]) and t_max[2] == pytest.approx(t_max[3])
    assert 200e3 < t_max[0] < 400e3 and 100e3 < t_max[2] < t_max[0]
    # The command limit per axis is what the four deliver on it alone.
    np.testing.assert_allclose(dp.dp.tau_max[0:2], [2 * t_max[0], 2 * t_max[2]], rtol=1e-12)
    tau = jnp.array([50e3, 80e3, 2e6])
    thrust = allocate(alloc, tau)
    assert thrust.shape == (4,)
    np.testing.assert_allclose(alloc.matrix @ thrust, tau, rtol=1e-9)
    # Minimum norm over the redundant fourth thruster: the mains share surge equally but
    # for the yaw they also give, and pure sway splits over the tunnels by their arms.
    sway = np.asarray(allocate(alloc, jnp.array([0.0, 100e3, 0.0])))
    np.testing.assert_allclose(sway[2] + sway[3], 100e3, rtol=1e-9)
    np.testing.assert_allclose(sway[0], -sway[1], rtol=1e-9)
    # Above the limits the exact saturated allocation keeps every unit inside its own.
    big = allocate_saturated(alloc, jnp.array([1e6, 0.0, 0.0]))
    assert np.all(np.abs(np.asarray(big)) <= t_max * (1 + 1e-12))
    assert np.asarray(big)[0] == pytest.approx(t_max[0])


def test_static_equilibrium_draught_and_heel(scenario, dp):
    hull = scenario.model.hydro.hull
    crane_mass = av.PEDESTAL_MASS + av.BOOM_MASS
    unloaded = initial_closed_loop_state(scenario.case(False), dp)
    # A box floats at m / (ρ L B): the vessel and the crane, the unloaded wire carries nothing.
    closed_form = (av.MASS + crane_mass) / (RHO_WATER * av.LENGTH * av.BEAM)
    np.testing.assert_allclose(float(hull.draught + unloaded.q[2]), closed_form, rtol=1e-9)
    loaded = initial_closed_loop_state(scenario.model, dp)
    wire = scenario.model.wire
    payload = wire.payload.mass - RHO_WATER * wire.payload.volume
    closed_form = (av.MASS + crane_mass + float(payload)) / (RHO_WATER * av.LENGTH * av.BEAM)
    # The wire's own 300 kg (part of it submerged) is not in the closed form: 0.2 mm.
    np.testing.assert_allclose(float(hull.draught + loaded.q[2]), closed_form, atol=5e-4)
    # The load hangs to port, so she heels to port (φ < 0): moment over ρ g ∇ GM_T.
    tip = np.asarray(
        scenario.model.tip_position(jnp.zeros(8).at[6:].set(scenario.model.crane_pose))
    )
    boom_arm = -tip[1] / 2
    moment = GRAVITY * (float(payload) * -tip[1] + av.BOOM_MASS * boom_arm)
    gm_t = float(hull.metacentric_heights(av.KG)[0])
    stiffness = RHO_WATER * GRAVITY * float(hull.displacement()) * gm_t
    heel = float(loaded.q[3])
    assert heel < 0 and float(unloaded.q[3]) > 0.2 * heel
    np.testing.assert_allclose(heel, -moment / stiffness, rtol=0.1)
    # The state: one shaft, duct and thrust integral per thruster, a (2,) crane state.
    assert loaded.shaft_speed.shape == loaded.duct_speed.shape == (4,)
    assert loaded.thrust_integral.shape == loaded.saturated_time.shape == (4,)
    assert loaded.wire.pos.shape == (4, 3)


def test_crane_drives_for_two_joints(scenario, crane):
    mb = scenario.model.multibody
    assert crane.setpoint.shape == (2,) and crane.reference.v_max.shape == (2,)
    inertia = np.asarray(joint_inertia(mb, crane.setpoint))
    # Pole placement on each joint's own inertia: the luff carries the 20 m boom,
    # m L² / 3 about its heel; the slew that boom's reach, more.
    boom = av.BOOM_MASS * av.BOOM_LENGTH**2 / 3.0
    assert inertia[1] == pytest.approx(boom, rel=0.01)
    assert inertia[0] > inertia[1] * np.cos(float(crane.setpoint[1])) ** 2 * 0.9
    np.testing.assert_allclose(crane.gains.kp, inertia * 3.0**2, rtol=1e-12)


def test_wind_on_the_hull_and_two_crane_members(scenario, dp):
    """Steady beam wind from starboard on the upright vessel at rest: the hull and both
    crane members are pushed to port, each member by the flow normal to it."""
    heading = np.rad2deg(scenario.start[2])
    windy = scenario.replace(wind=WindSpec(15.0, from_deg=heading + 90.0, gusts=False))
    model, env = windy.model, windy.environment()
    loop = ClosedLoop(model, env, dp)
    members = model.windage.crane
    q = jnp.zeros(8).at[5].set(scenario.start[2]).at[6:].set(model.crane_pose)
    kin = ports.kinematics(
        model.multibody,
        model.added_mass(),
        q,
        jnp.zeros(8),
        momentum_rate=False,
        link_points=members.center,
        link_axes=members.axis,
    )
    hull, crane = (np.asarray(x) for x in wind_loads(loop, 0.0, kin))
    assert hull.shape == (6,) and crane.shape == (2, 3)
    assert hull[1] < -10e3 and np.all(crane[:, 1] < 0)
    # ½ ρ_a C_D A |w_n| w_n: the pedestal stands across the whole wind, the boom (to port,
    # luffed 40°) takes sin³ 40° of it sideways; each at its own height's speed.
    heights = -np.asarray(kin.links.position[:, 2])
    speed = np.linalg.norm(np.asarray(wind_velocity(env.wind, 0.0, jnp.asarray(heights))), axis=1)
    assert speed[1] > speed[0] > 10.0  # the boom's centre is higher, both near 10 m
    scale = 0.5 * float(model.windage.hull.air_density) * np.asarray(members.area) * 1.2
    luff = float(q[7])
    expected = -scale * speed**2 * np.array([1.0, np.sin(luff) ** 3])
    np.testing.assert_allclose(crane[:, 1], expected, rtol=1e-9)


# Its own compile for a loop the case study below also runs (loaded, four thrusters, two
# joints): slow, with its energy and wire checks repeated on the case study's loaded run.
@pytest.mark.slow
def test_closed_loop_holds_station(scenario, closed_loop):
    state0, run = closed_loop
    assert int(run.result._value) == 0  # diffrax's successful
    q = np.asarray(run.state.q)
    assert q.shape == (121, 8) and np.all(np.isfinite(q))
    # The DP holds its set-point within a metre in 1 m seas and a 0.15 m/s current.
    assert np.max(np.abs(q[:, 0:2] - np.asarray(scenario.start[0:2]))) < 2.0
    assert np.max(np.abs(np.rad2deg(q[:, 5] - scenario.start[2]))) < 1.0
    # Roll about its static heel, within a degree.
    assert np.max(np.abs(np.rad2deg(q[:, 3] - float(state0.q[3])))) < 1.0
    signals = run.signals
    assert signals.thrust.shape == (121, 4) and signals.power.shape == (121, 4)
    assert signals.crane_reference.shape == (121, 2) and signals.crane_torque.shape == (121, 2)
    # The drives hold the joints on their set-points.
    error = q[:, 6:] - np.asarray(signals.crane_reference)
    assert np.max(np.abs(np.rad2deg(error))) < 0.5
    # All four units work against the current and the waves' drift.
    assert np.all(np.max(np.abs(np.asarray(signals.thrust)), axis=0) > 1e3)
    # Energy is the integral of Σ |P_i|, and positive.
    energy = np.asarray(run.state.energy)
    assert energy[-1] > 0 and np.all(np.diff(energy) >= 0)
    power = np.sum(np.abs(np.asarray(signals.power)), axis=1)
    integral = np.sum(0.5 * (power[1:] + power[:-1]) * DT)
    np.testing.assert_allclose(energy[-1], integral, rtol=0.05)
    # The wire carries the payload's submerged weight.
    wire = scenario.model.wire
    weight = float(wire.payload.mass - RHO_WATER * wire.payload.volume) * GRAVITY
    tension = np.asarray(signals.tension)
    assert tension.shape == (121, 4)
    np.testing.assert_allclose(np.mean(tension[:, -1]), weight, rtol=0.05)


# --- Through the studies, their files and the tuning -----------------------------------

#: The case study's wind: 10 m/s from the starboard bow, gusts, fed forward.
WIND = WindSpec(10.0, from_deg=60.0)
THRUSTER_NAMES = list(av.LAYOUT.thrusters)
JOINT_NAMES = list(av.LAYOUT.joints)


def _legend(ax) -> list[str]:
    return [t.get_text() for t in ax.get_legend().get_texts()]


@pytest.fixture(scope="module")
def case_study(tmp_path_factory):
    """60 s of the 5 m step north, loaded and unloaded, in a gusty wind, and its files."""
    from vesselsim.studies.case_study import run_case_study
    from vesselsim.studies.io import write_results

    scenario = av.another_scenario(manoeuvre=True, wind=WIND)
    result = run_case_study(scenario, duration=DURATION, progress=False)
    paths = write_results(result, tmp_path_factory.mktemp("case_study") / "out")
    return result, paths


def test_case_study_of_another_vessel(case_study):
    result, _ = case_study
    assert result.layout == av.LAYOUT
    for case in ("loaded", "unloaded"):
        run = result.runs[case]
        q = np.asarray(run.state.q)
        assert q.shape == (121, 8) and np.all(np.isfinite(q))
        assert np.asarray(run.signals.thrust).shape == (121, 4)
        # Under way to the 5 m step: north moves toward it, east and heading are held.
        assert 0.5 < q[-1, 0] < 6.0 and np.max(np.abs(q[:, 1])) < 2.0
        assert np.max(np.abs(np.rad2deg(q[:, 5] - av.START[2]))) < 1.0
    summary = result.summary
    # The load heels her to port; the unloaded crane barely.
    assert summary["loaded"]["roll_mean_deg"] < -0.5
    assert abs(summary["unloaded"]["roll_mean_deg"]) < 0.5
    # The wire carries the payload's submerged weight (its own adds under 1 %).
    payload = result.scenario.model.wire.payload
    weight = float(payload.mass - RHO_WATER * payload.volume) * GRAVITY
    assert 1e3 * summary["loaded"]["tension_mean_kn"] == pytest.approx(weight, rel=0.05)
    assert result.info["wind_feedforward"] and result.info["wind_speed_m_s"] == 10.0
    # Energy is the integral of Σ |P_i|, and positive.
    run = result.runs["loaded"]
    energy = np.asarray(run.state.energy)
    assert energy[-1] > 0 and np.all(np.diff(energy) >= 0)
    power = np.sum(np.abs(np.asarray(run.signals.power)), axis=1)
    integral = np.sum(0.5 * (power[1:] + power[:-1]) * DT)
    np.testing.assert_allclose(energy[-1], integral, rtol=0.05)


def test_case_study_files_name_four_thrusters_and_two_joints(case_study):
    import json

    import xarray as xr

    from vesselsim.studies import figures

    result, paths = case_study
    with xr.open_dataset(paths["results"]) as ds:
        assert ds.sizes["thruster"] == 4 and ds.sizes["joint"] == 2
        assert list(ds["thruster"].values) == THRUSTER_NAMES
        assert list(ds["joint"].values) == JOINT_NAMES
        assert ds["thrust"].dims == ("case", "time", "thruster")
        assert ds["power"].shape == (2, 121, 4)
        for name in ("joint_angle", "joint_rate", "crane_reference", "crane_joint_error"):
            assert ds[name].dims == ("case", "time", "joint"), name
        assert ds.sizes["element"] == 4 and ds.sizes["node"] == 4
    summary = json.loads(paths["summary"].read_text())
    for case in ("loaded", "unloaded"):
        assert len(summary[case]["crane_joint_error_rms_deg"]) == 2
    report = paths["report"].read_text()
    assert "Thrusters (4): main_stbd, main_port, bow_tunnel, stern_tunnel" in report
    assert "crane joints (2): slew, luff" in report
    # Not the paper's vessel: the report neither claims its configuration nor grades it
    # against the paper's findings.
    assert "another vessel" in report and "Against the paper" not in report
    with xr.open_dataset(paths["results"]) as ds:
        assert "not the paper's configuration" in ds.attrs["references"]
    for name in figures.FIGURES:
        assert paths[name].is_file() and paths[name].stat().st_size > 10_000, name
    # The legends name the four thrusters and the two joints.
    fig = figures.figure_power(result)
    names = figures.layout_names(THRUSTER_NAMES)
    assert _legend(fig.axes[0]) == names and _legend(fig.axes[1]) == names
    figures.pyplot().close(fig)
    fig = figures.figure_differences(result)
    assert _legend(fig.axes[0]) == JOINT_NAMES
    figures.pyplot().close(fig)


# The DP runs and the lowering each compile a program of their own for this vessel (half a
# minute to a minute each); its case study above keeps the default run's check that a
# vessel other than the paper's runs end to end, so these run with the slow checks.
@pytest.mark.slow
def test_station_keeping_of_another_vessel():
    from vesselsim.studies import dp_runs, figures

    scenario = av.another_scenario()
    run, summary = dp_runs.run_station_keeping(scenario, duration=30.0)
    assert np.asarray(run.state.q).shape[-1] == 8  # no wire: the DP runs carry no load
    assert summary["north_error_max_m"] < 1.0 and summary["east_error_max_m"] < 1.0
    assert summary["yaw_error_max_deg"] < 0.5
    assert len(summary["saturated_time_s"]) == 4 and summary["energy_kwh"] > 0
    fig = figures.figure_power({"station keeping": run}, scenario.layout)
    assert _legend(fig.axes[0]) == figures.layout_names(THRUSTER_NAMES)
    figures.pyplot().close(fig)


@pytest.mark.slow
def test_lowering_of_another_vessel(tmp_path):
    import json

    import xarray as xr

    from vesselsim.scenario import Lowering
    from vesselsim.studies.lowering import run_lowering
    from vesselsim.studies.lowering_io import FIGURES, write_lowering

    scenario = av.another_scenario(lowering=Lowering(depth=5.0, hold=10.0))
    result = run_lowering(scenario, progress=False)
    summary = result.summary
    assert summary["reached_depth_m"] == pytest.approx(5.0, abs=0.25)
    assert summary["slack_sling_ok"] and summary["payload_mass_kg"] == av.PAYLOAD_MASS
    # At depth the top element carries the payload's submerged weight and at most the whole
    # wire's weight in air (part of it is under water).
    wet_payload = GRAVITY * av.PAYLOAD_MASS * (1.0 - RHO_WATER / STEEL_DENSITY)
    wire = result.scenario.model.wire
    wire_in_air = GRAVITY * STEEL_DENSITY * float(wire.area) * summary["target_length_m"]
    assert wet_payload < 1e3 * summary["static_tension_kn"] < wet_payload + wire_in_air
    assert np.asarray(result.run.state.q).shape[-1] == 8
    paths = write_lowering(result, tmp_path / "lowering")
    with xr.open_dataset(paths["results"]) as ds:
        assert np.all(np.isfinite(ds["top_tension"].values))
    assert json.loads(paths["summary"].read_text())["depth_m"] == 5.0
    # Every figure but the wind's (there is none).
    assert set(paths) == {*FIGURES, "results", "summary", "report"} - {"fig_wind"}
    assert all(paths[name].is_file() for name in FIGURES if name != "fig_wind")


# Each compiles its own program (a vmapped batch of members; a reverse-mode solve): two
# more minutes, so they run with the slow checks.


@pytest.mark.slow
def test_monte_carlo_of_two_members_of_another_vessel(tmp_path):
    from tuning.monte_carlo import Limits, operability, run_monte_carlo, sea_grid, write_results

    grid = sea_grid(seeds=(0, 1), hs=(1.0,), tp=(7.0,), relative_deg=(30.0,))
    stats, info = run_monte_carlo(
        av.another_scenario(), grid, horizon=30.0, settle=10.0, chunk=2, progress=False
    )
    assert info["members"] == info["computed"] == 2 and info["failed"] == 0
    assert info["payload_mass_kg"] == av.PAYLOAD_MASS
    assert np.all(stats["ok"])
    # 1 m seas: about the static heel of 1.2°, the payload's weight on the wire.
    assert np.all((stats["max_roll_deg"] > 1.0) & (stats["max_roll_deg"] < 3.0))
    assert np.all(np.abs(stats["max_tension_kn"] / 427.0 - 1.0) < 0.1)
    limits = Limits()
    written = write_results(stats, info, operability(stats, limits), limits, tmp_path)
    assert all(p.is_file() for p in written)


@pytest.mark.slow
def test_one_dp_tuning_iteration_on_another_vessel():
    from tuning.tune_dp import tune

    result = tune(
        av.another_scenario(), mode="unloaded", seeds=(0,), horizon=30.0, iterations=1,
        progress=False,
    )  # fmt: skip
    assert len(result.history) == 1 and not result.rejected
    step = result.history[0]
    assert np.isfinite(step["cost"]) and step["cost"] > 0
    # Every term is the four thrusters' and the vessel's: finite and non-negative.
    assert all(np.isfinite(v) and v >= 0 for v in step["terms"].values())
    assert step["terms"]["energy"] > 0 and step["terms"]["thrust_rate"] > 0
    for name in ("omega_n", "zeta", "integral_ratio"):
        assert np.all(np.isfinite(np.asarray(getattr(result.design, name))))


def test_crane_files_and_filters_take_their_joint_count(tmp_path):
    from vesselsim.control.design import default_crane_design, load_crane_gains, save_crane_gains
    from vesselsim.control.reference_filter import CRANE_RATE_LIMIT, crane_reference_filter

    path = save_crane_gains(default_crane_design(2), tmp_path / "crane.json")
    assert load_crane_gains(path).omega_n.shape == (2,)  # the file's lists say 2
    with pytest.raises(ValueError, match=r"omega_n must have shape \(3,\)"):
        load_crane_gains(path, 3)
    ref = crane_reference_filter(joints=2)
    np.testing.assert_array_equal(ref.v_max, [CRANE_RATE_LIMIT] * 2)
    assert ref.angular == (False, False)
    with pytest.raises(ValueError, match="needs `joints`"):
        crane_reference_filter()
    with pytest.raises(ValueError, match="2 entries"):
        crane_reference_filter([0.1, 0.1, 0.1], joints=2)
