"""The lowering study and `vesselsim lowering`: its input checks, and one short real
lowering through the splash zone with and without heave compensation.

The two real runs share one compiled solve (the same chunk of save times; the compensation
and the plan are array arguments), and the command's run reuses it too.
"""

import json
import math

import equinox as eqx
import numpy as np
import pytest

from vesselsim import cli
from vesselsim import user_input as ui
from vesselsim.constants import GRAVITY, RHO_WATER, STEEL_DENSITY
from vesselsim.reference import reference_scenario, reference_wire
from vesselsim.scenario import Lowering, Sea, Solver
from vesselsim.studies import lowering
from vesselsim.winch import WinchParams

DRIVE = WinchParams()
WIRE = reference_wire()
#: The wire's mass per metre [kg/m], dry and less its buoyancy.
MU = float(WIRE.density * WIRE.area)
MU_WET = MU * (1.0 - RHO_WATER / float(WIRE.density))

# Short enough for the default run: ≈ 15 m of payout at 1 m/s, a 30 s settle and a hold
# long enough for the compensator's washout to let go of the tip's rise as the payload's
# buoyancy lifts the vessel.
SHORT = dict(depth=10.0, speed=1.0, hold=40.0, hs=1.0)


def scenario(payload_mass=100e3, hs=1.5, dt=0.5, **plan):
    """The reference scenario holding station (no manoeuvre) with the lowering `plan`
    (`Lowering`'s fields), its sea of Hs `hs` [m] and a payload of `payload_mass` [kg]
    (one that the payload itself would refuse, 0 or less or NaN, put in past its checks,
    as a traced or batched value can be), saved every `dt` [s]."""
    valid = payload_mass > 0 and math.isfinite(payload_mass)
    base = reference_scenario(
        sea=Sea(hs=hs),
        manoeuvre=False,
        payload_mass=payload_mass if valid else 100e3,
        lowering=Lowering(**plan),
        solver=Solver(dt=dt),
    )
    if valid:
        return base
    model = eqx.tree_at(lambda m: m.wire.payload.mass, base.model, np.asarray(payload_mass))
    return base.replace(model=model)


# --- Bad inputs ---------------------------------------------------------------------------

# The sea's numbers (Hs, Tp, its direction and seed) are the scenario's, checked where it is
# built (the command's checks below refuse them with exit 2).
BAD = [
    (dict(depth=-5.0), "depth"),
    (dict(depth=0.0), "depth"),
    (dict(depth=math.nan), "depth"),
    (dict(depth=math.inf), "depth"),
    (dict(speed=0.0), "speed"),
    (dict(speed=-0.5), "speed"),
    (dict(speed=math.nan), "speed"),
    (dict(speed=1.5 * float(DRIVE.max_line_speed)), "speed"),
    (dict(hold=0.0), "hold"),
    (dict(hold=math.nan), "hold"),
    (dict(start_height=-1.0), "start_height"),
    (dict(start_height=math.nan), "start_height"),
    (dict(payload_mass=0.0), "payload_mass"),
    (dict(payload_mass=-1e3), "payload_mass"),
    (dict(payload_mass=math.nan), "payload_mass"),
    (dict(dt=0.0), "dt"),
    (dict(dt=5.0), "dt"),
]


@pytest.fixture
def no_solve(monkeypatch):
    """Fails the test if a lowering reaches its solve."""

    def reached(*args, **kwargs):
        raise AssertionError("the solve was reached before the input was refused")

    monkeypatch.setattr(lowering, "_solve", reached)


@pytest.mark.parametrize("kwargs, name", BAD)
def test_a_bad_input_is_a_value_error_naming_it_and_its_range(kwargs, name, no_solve):
    with pytest.raises(ValueError) as err:
        lowering.run_lowering(scenario(**kwargs), progress=False)
    message = str(err.value)
    assert message.startswith(name), message
    assert "must be" in message, message
    value = next(iter(kwargs.values()))
    if isinstance(value, float) and math.isnan(value):
        assert "nan" in message


def test_a_depth_beyond_the_drum_names_the_wire_it_needs(no_solve):
    # The tip is above the water, so a depth just short of the drum's wire needs more.
    depth = float(DRIVE.capacity) - 1.0
    with pytest.raises(ValueError, match=rf"^depth {depth:g} m needs .* capacity") as err:
        lowering.run_lowering(scenario(depth=depth), progress=False)
    needed = float(str(err.value).split(" needs ")[1].split(" m ")[0])
    assert needed > float(DRIVE.capacity)


def test_a_start_above_the_tip_and_a_payload_the_drive_cannot_hold_are_refused(no_solve):
    with pytest.raises(ValueError, match=r"^start_height must be at most"):
        lowering.run_lowering(scenario(start_height=200.0), progress=False)
    # Heavier in air than the drive's torque limit holds on the drum.
    mass = 1.2 * float(DRIVE.max_torque / DRIVE.drum_radius) / GRAVITY
    with pytest.raises(ValueError, match=r"^payload_mass .* more than the drive holds"):
        lowering.run_lowering(scenario(payload_mass=mass), progress=False)


def test_a_foreign_winch_or_gains_object_is_refused(no_solve):
    with pytest.raises(ValueError, match=r"^winch must be a WinchParams"):
        lowering.run_lowering(scenario(winch={"capacity": 300.0}), progress=False)
    with pytest.raises(ValueError, match=r"^gains must be a WinchGains"):
        lowering.run_lowering(scenario(gains=1.0), progress=False)


CLI_BAD = [
    (["--depth", "-5"], "--depth"),
    (["--depth", "nan"], "--depth"),
    (["--depth", str(float(DRIVE.capacity) + 100.0)], "--depth"),
    (["--speed", "0"], "--speed"),
    (["--speed", str(1.5 * float(DRIVE.max_line_speed))], "--speed"),
    (["--hold", "0"], "--hold"),
    (["--payload-mass", "0"], "--payload-mass"),
    (["--hs", "-1"], "--hs"),
    (["--tp", "inf"], "--tp"),
    (["--heading", "nan"], "--heading"),
    (["--start-height", "-2"], "--start-height"),
]


def test_the_command_passes_its_options_on(monkeypatch, tmp_path):
    seen = {}

    def record(scenario, progress):
        plan, sea = scenario.lowering, scenario.sea
        seen.update(
            depth=plan.depth, speed=plan.speed, ahc=plan.ahc, hs=sea.hs, tp=sea.tp,
            heading=sea.waves_from_deg, payload_mass=float(scenario.model.wire.payload.mass),
            seed=sea.seed, hold=plan.hold, start_height=plan.start_height, progress=progress,
        )  # fmt: skip
        raise ValueError("recorded")  # stops the command before it writes anything

    monkeypatch.setattr(lowering, "run_lowering", record)
    argv = ["lowering", "--depth", "30", "--speed", "0.8", "--no-ahc", "--hs", "2", "--tp", "9"]
    argv += ["--heading", "45", "--payload-mass", "5e4", "--seed", "3", "--hold", "20"]
    argv += ["--start-height", "2", "--out", str(tmp_path / "low")]
    assert ui.run_command("vesselsim", cli.main, argv) == ui.EXIT_INPUT
    assert seen == dict(
        depth=30.0, speed=0.8, ahc=False, hs=2.0, tp=9.0, heading=45.0, payload_mass=5e4,
        seed=3, hold=20.0, start_height=2.0, progress=True,
    )  # fmt: skip
    assert cli.build_parser().parse_args(["lowering"]).ahc is True


@pytest.mark.parametrize("argv, name", CLI_BAD)
def test_the_command_refuses_a_bad_option_with_one_line_and_exit_2(argv, name, monkeypatch, capsys):
    def reached(*args, **kwargs):
        raise AssertionError("a lowering was started before the input was refused")

    monkeypatch.setattr(lowering, "run_lowering", reached)
    code = ui.run_command("vesselsim", cli.main, ["lowering", *argv])
    err = capsys.readouterr().err
    assert code == ui.EXIT_INPUT
    lines = [x for x in err.splitlines() if x.strip()]
    assert len(lines) == 1 and "error:" in lines[0] and name in lines[0], err


def test_the_command_refuses_a_depth_the_drum_cannot_reach_with_exit_2(no_solve, tmp_path, capsys):
    depth = float(DRIVE.capacity) - 1.0  # passes the option's range, not the statics
    argv = ["lowering", "--depth", f"{depth:g}", "--out", str(tmp_path / "low")]
    code = ui.run_command("vesselsim", cli.main, argv)
    err = capsys.readouterr().err
    assert code == ui.EXIT_INPUT
    assert "capacity" in err and "Traceback" not in err
    assert not (tmp_path / "low").exists()


# --- One short real lowering --------------------------------------------------------------

KEYS = {
    "max_tension_kn", "min_tension_kn", "static_tension_kn", "dynamic_amplification",
    "slack_limit_kn", "slack_events", "slack_sling_ok", "reached_depth_m", "depth_error_pct",
    "payout_speed_error_rms", "payload_heave_std_m", "tip_heave_std_m", "heave_reduction",
    "drum_power_rms_kw", "motor_energy_kwh", "regenerated_energy_kwh", "real_time_factor",
    "compile_time_s", "steps", "depth_m", "speed_m_s", "ahc", "hs_m", "tp_s", "heading_deg",
    "payload_mass_kg", "seed", "jax_version", "backend", "cpu",
}  # fmt: skip


@pytest.fixture(scope="module")
def lowered(tmp_path_factory):
    result = lowering.run_lowering(scenario(**SHORT), progress=False)
    out = tmp_path_factory.mktemp("lowering") / "out"
    paths = lowering.write_lowering(result, out)
    return result, out, paths


def _last(t, x, seconds):
    return x[t >= t[-1] - seconds - 1e-9]


def test_the_summary_has_every_key_and_the_payload_reaches_the_depth(lowered):
    result, _, _ = lowered
    s, run = result.summary, result.run
    assert KEYS <= set(s)
    t = np.asarray(run.t)
    payload_z = np.asarray(run.state.wire.pos)[:, -1, 2]
    # It starts at rest in the air, start_height (5 m) above the surface ...
    assert payload_z[0] == pytest.approx(-5.0, abs=1e-3)
    # ... and ends at the set depth within 1 %, over the last 30 s of the hold.
    reached = float(np.mean(_last(t, payload_z, 30.0)))
    assert abs(reached - SHORT["depth"]) < 0.01 * SHORT["depth"]
    assert s["reached_depth_m"] == pytest.approx(reached)
    assert abs(s["depth_error_pct"]) < 1.0
    # The run covers the payout, the settle and at least the hold.
    payout = s["target_length_m"] - s["initial_length_m"]
    assert t[-1] >= payout / SHORT["speed"] + lowering.SETTLE + SHORT["hold"]
    assert np.asarray(run.state.winch.length)[-1] == pytest.approx(s["target_length_m"], abs=0.5)


def test_the_tensions_match_the_statics_and_stay_clear_of_slack(lowered):
    result, _, _ = lowered
    s, run = result.summary, result.run
    m = SHORT.get("payload_mass", 100e3)
    length = s["target_length_m"]
    # Wet weight at depth: the steel payload less its buoyancy, and at most the whole wire's.
    payload_wet = m * (1.0 - RHO_WATER / STEEL_DENSITY) * GRAVITY
    assert (
        payload_wet / 1e3 < s["static_tension_kn"] < (payload_wet + MU_WET * length * GRAVITY) / 1e3
    )
    assert s["slack_limit_kn"] == pytest.approx(0.1 * (m + MU * length) * GRAVITY / 1e3)
    top = np.asarray(run.signals.tension)[:, 0]
    # Hanging at rest in air at the start: the payload's weight in air, and a little wire.
    assert m * GRAVITY < top[0] < (m + MU * s["initial_length_m"]) * GRAVITY * 1.001
    assert s["max_tension_kn"] == pytest.approx(np.max(top) / 1e3)
    assert s["dynamic_amplification"] >= 1.0
    # At depth the tension swings about its static value.
    assert s["hold_max_tension_kn"] >= s["static_tension_kn"] * 0.99
    assert s["hold_dynamic_amplification"] <= s["dynamic_amplification"]
    # Hs 1 m: the tension never comes near slack.
    assert s["slack_events"] == 0 and s["slack_sling_ok"]
    assert s["min_tension_kn"] > s["slack_limit_kn"]
    # Lowering under load regenerates more than the drive spends.
    assert s["regenerated_energy_kwh"] > s["motor_energy_kwh"] >= 0.0
    assert s["real_time_factor"] > 0 and s["compile_time_s"] > 0 and s["steps"] > 0


def test_heave_compensation_holds_the_payload_still_and_without_it_it_follows_the_tip(lowered):
    on = lowered[0].summary
    off = lowering.run_lowering(scenario(**SHORT, ahc=False), progress=False).summary
    assert not off["ahc"] and on["ahc"]
    # The same sea moves the tip alike; only the compensated payload stays still.
    assert off["tip_heave_std_m"] == pytest.approx(on["tip_heave_std_m"], rel=0.2)
    assert on["heave_reduction"] > 0.5
    assert off["payload_heave_std_m"] > 3.0 * on["payload_heave_std_m"]
    # Uncompensated, the drum pays out at the set speed alone.
    assert off["payout_speed_error_rms"] < on["payout_speed_error_rms"]


def test_the_files_are_written_with_units(lowered):
    import xarray as xr

    result, out, paths = lowered
    names = {p.name for p in out.iterdir()}
    assert {"results.nc", "summary.json", "report.md"} <= names
    figures = sorted(n for n in names if n.endswith(".png"))
    assert len(figures) == 4
    assert all((out / n).stat().st_size > 0 for n in figures)
    summary = json.loads((out / "summary.json").read_text())
    assert KEYS <= set(summary)
    assert summary["steps"] == result.summary["steps"]
    with xr.open_dataset(out / "results.nc", engine="h5netcdf") as ds:
        for name in ("payout", "payout_reference", "drum_speed", "drum_torque", "drum_power",
                     "top_tension", "tip_z", "payload_depth", "vessel_north", "vessel_east",
                     "vessel_heave", "vessel_roll", "vessel_pitch", "vessel_heading"):  # fmt: skip
            assert ds[name].dims == ("time",) and ds[name].attrs["units"], name
        assert ds.sizes["time"] == np.asarray(result.run.t).size
        depth = ds["payload_depth"].values
        assert float(np.mean(_last(ds["time"].values, depth, 30.0))) == pytest.approx(
            result.summary["reached_depth_m"]
        )
    report = (out / "report.md").read_text()
    assert all(f"({n})" in report for n in figures)
    assert "max_tension_kn" in report
    assert set(paths) >= {"results", "summary", "report"}


def test_the_command_runs_it_and_prints_the_summary_and_files(lowered, tmp_path, capsys):
    out = tmp_path / "low"
    argv = ["lowering", "--depth", "10", "--speed", "1", "--hold", "40", "--hs", "1"]
    assert cli.main([*argv, "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    for key in ("max_tension_kn", "slack_sling_ok", "reached_depth_m", "real-time factor"):
        assert key in printed
    assert "results.nc" in printed and "summary.json" in printed
    summary = json.loads((out / "summary.json").read_text())
    # The same settings and seed as the study's run: the same lowering.
    assert summary["reached_depth_m"] == pytest.approx(lowered[0].summary["reached_depth_m"])
