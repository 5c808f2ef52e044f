"""The lowering's checks up front and nothing silently wrong in its results.

* Every refusal of `vesselsim lowering` names the option as typed and its range for this
  vessel and winch, and comes before any solve is compiled; the depth range it states
  agrees with the statics, and with a closed-form bound on them.
* The JONSWAP spectrum and the sea's validity are finite for any positive finite Tp.
* A statistic over too short a window is null with a note, and the summary is strict JSON.
* The winch's validity entries (drum, line speed, drive power, the payload's path and
  depth) on fabricated runs, and the command's exit 3 where the lowering did not happen as
  asked; one real runaway lowering (slow).

The fabricated runs carry the attributes of a `ClosedLoopRun` that the summary and the
entries read (NumPy arrays, leading axis time), built from closed forms: sinusoids whose
standard deviation and extremes are known.
"""

import json
import math
import pickle
import re
from types import SimpleNamespace

import numpy as np
import pytest

from vesselsim import cli
from vesselsim import user_input as ui
from vesselsim.hydro.sea import energy_outside_band, sea_validity, steepness
from vesselsim.hydro.spectrum import jonswap_shape, jonswap_shape_numpy
from vesselsim.json_files import dumps
from vesselsim.reference import reference_scenario
from vesselsim.scenario import Lowering
from vesselsim.studies import case_study, dp_runs, lowering, lowering_io, validity
from vesselsim.winch import WinchParams

WINCH = WinchParams()
DT = 0.5
TP = 8.0


def _strict(text: str):
    """`json.loads` that refuses NaN and Infinity."""

    def refuse(word):
        raise AssertionError(f"{word} in the JSON")

    return json.loads(text, parse_constant=refuse)


@pytest.fixture
def no_solve(monkeypatch):
    """Fails the test if a lowering reaches its solve or a study starts."""

    def reached(*args, **kwargs):
        raise AssertionError("a solve was reached before the input was refused")

    monkeypatch.setattr(lowering, "_solve", reached)
    monkeypatch.setattr(lowering, "run_lowering", reached)
    monkeypatch.setattr(case_study, "run_case_study", reached)
    monkeypatch.setattr(dp_runs, "run_station_keeping", reached)


def _refusal(argv, tmp_path, capsys) -> str:
    """The one stderr line of a command refused with exit 2."""
    code = cli.run([*argv, "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    lines = [x for x in err.splitlines() if x.strip()]
    assert code == ui.EXIT_INPUT and len(lines) == 1, err
    return lines[0]


# --- Up front: the option, its range, before any solve ------------------------------------


@pytest.fixture
def no_model(monkeypatch, no_solve):
    """`no_solve`, and fails the test if the scenario is built."""
    import vesselsim.reference

    def built(*args, **kwargs):
        raise AssertionError("the model was built before the input was refused")

    monkeypatch.setattr(vesselsim.reference, "reference_scenario", built)


# (argv, the start of the message after "error: "): refused with no model built.
UP_FRONT = [
    (["--hold", "1e-9", "--depth", "5"], "--hold must be finite and in [1, 86400] s"),
    (["--speed", "3"], "--speed must be finite and in [0.01, 2.5] m/s"),
    (["--speed", "1e-300"], "--speed must be finite and in [0.01, 2.5] m/s"),
    (["--depth", "1e-300"], "--depth must be finite and in [1, 300] m, got 1e-300; the drum's"),
    (["--depth", "nan"], "--depth must be finite and in [1, 300] m, got nan"),
    (["--start-height", "1e308"], "--start-height must be finite and in [1, 300] m"),
]
# Refused by this vessel's statics, after the scenario is built and before any solve.
BY_STATICS = [
    (["--start-height", "17.3"], "--start-height must be at most "),
    (["--depth", "299.999", "--speed", "2.5"], "--depth 299.999 m needs "),
    (["--payload-mass", "1e6", "--depth", "5"], "--payload-mass 1e+06 kg: "),
]


@pytest.mark.parametrize("argv, start", UP_FRONT)
def test_a_refusal_that_needs_no_model_comes_before_it(argv, start, no_model, tmp_path, capsys):
    line = _refusal(["lowering", *argv], tmp_path, capsys)
    assert line.startswith(f"vesselsim lowering: error: {start}"), line


@pytest.mark.parametrize("argv, start", BY_STATICS)
def test_each_refusal_names_the_option_and_its_range_before_a_solve(
    argv, start, no_solve, tmp_path, capsys
):
    line = _refusal(["lowering", *argv], tmp_path, capsys)
    assert line.startswith(f"vesselsim lowering: error: {start}"), line
    # No field name of the library is left in the message: the options as typed.
    assert "start_height" not in line and "payload_mass" not in line, line
    assert not re.search(r"(?<!-)\b(depth|hold)\b", line), line
    if "--depth 299.999" in line:
        # The wire it needs past the drum, and the range the statics allow.
        assert "capacity 300 m" in line and "--depth must be in [1, " in line
    if "--payload-mass" in line:
        assert "more than the drive holds at --speed 0.5 m/s" in line
        assert "--payload-mass must be at most " in line


@pytest.mark.parametrize("command", ["lowering", "case-study", "station-keeping"])
def test_a_vanishing_peak_period_is_refused_by_its_range(command, no_solve, tmp_path, capsys):
    line = _refusal([command, "--tp", "1e-300"], tmp_path, capsys)
    assert "error: --tp must be finite and in [1, 100] s, got 1e-300" in line, line


def _scenario(**plan):
    return reference_scenario(manoeuvre=False, lowering=Lowering(**plan))


def _bound(message: str, before: str, after: str) -> float:
    return float(message.split(before, 1)[1].split(after, 1)[0])


def test_the_deepest_allowed_depth_fits_the_drum_and_a_deeper_one_is_refused(no_solve):
    with pytest.raises(lowering.PlanError) as err:
        lowering.check_plan(_scenario(depth=float(WINCH.capacity) - 1.0))
    assert err.value.field == "depth"
    high = _bound(str(err.value), "depth must be in [1, ", "] m")
    # The range's end is the statics' own: its wire is within the drum ...
    start, target = lowering.check_plan(_scenario(depth=high))
    assert target.length <= float(WINCH.capacity)
    assert target.payload_z == pytest.approx(high, abs=1e-4)
    # ... and a little deeper is refused, naming the field and the same range.
    with pytest.raises(lowering.PlanError, match=rf"^depth .* must be in \[1, {high:g}\] m"):
        lowering.check_plan(_scenario(depth=high + lowering.RANGE_STEP))
    # Closed form: a vertical wire of the drum's length below the tip reaches the tip's
    # depth plus its length, stretched by at most its top tension (payload and wire in
    # air) over EA.
    model = _scenario().model
    wire, capacity = model.wire, float(WINCH.capacity)
    tip_height = -float(target.tip[2])
    weight = lowering.air_weight(model, capacity)
    stretch = weight * capacity / float(wire.youngs_modulus * wire.area)
    assert capacity - tip_height - 0.2 < high <= capacity - tip_height + stretch + 0.05
    assert start.length >= lowering.MIN_WIRE_OUT


def test_the_heaviest_allowed_payload_is_within_the_drive_and_a_heavier_one_is_refused(no_solve):
    speed = 2.5
    heavy = reference_scenario(manoeuvre=False, payload_mass=5e5, lowering=Lowering(speed=speed))
    with pytest.raises(lowering.PlanError) as err:
        lowering.check_plan(heavy)
    assert err.value.field == "payload_mass"
    most = _bound(str(err.value), "payload_mass must be at most ", " kg")
    ok = reference_scenario(manoeuvre=False, payload_mass=most, lowering=Lowering(speed=speed))
    _, target = lowering.check_plan(ok)
    # Its weight in air with the wire out at depth is within the drive's pull at this speed.
    wire, g = ok.model.wire, float(ok.model.hydro.g)
    pull = min(float(WINCH.max_torque / WINCH.drum_radius), float(WINCH.max_power) / speed)
    assert (most + float(wire.density * wire.area) * target.length) * g <= pull
    assert (most + 200.0 + float(wire.density * wire.area) * target.length) * g > pull


def test_a_plan_error_names_fields_or_options_and_survives_pickling():
    err = lowering.PlanError("depth", "{depth} 5 m at {speed} 2 m/s, {{literal}}")
    assert str(err) == "depth 5 m at speed 2 m/s, {literal}"
    assert err.named(cli.PLAN_OPTIONS) == "--depth 5 m at --speed 2 m/s, {literal}"
    again = pickle.loads(pickle.dumps(err))
    assert again.field == "depth" and str(again) == str(err)
    assert isinstance(err, ValueError)


def test_the_library_states_the_bounds_the_command_help_gives():
    parser = cli.build_parser()
    sub = next(a for a in parser._actions if getattr(a, "choices", None))
    helps = {a.dest: a.help for a in sub.choices["lowering"]._actions}
    assert lowering.MIN_DEPTH == 1.0 and ">= 1" in helps["depth"]
    assert lowering.MIN_START_HEIGHT == 1.0 and ">= 1" in helps["start_height"]
    assert (lowering.MIN_HOLD, lowering.MAX_HOLD) == (1.0, 86_400.0)
    assert "[1, 86400]" in helps["hold"]
    assert f"[{lowering.MIN_SPEED:g}, {float(WINCH.max_line_speed):g}]" in helps["speed"]


# --- Any positive finite Tp: finite spectrum and validity ---------------------------------

EXTREME_TP = [1e-300, 1e-200, 1e-100, 1e-5, 1e5, 1e100, 1e300]


@pytest.mark.parametrize("tp", EXTREME_TP)
def test_the_spectrum_is_finite_and_keeps_its_zeroth_moment_for_any_peak_period(tp):
    # Pierson–Moskowitz (γ = 1): m₀ = 1/16 for Hs = 1 m at any ωp (∫ exp(-1.25 x⁻⁴) ...).
    wp = 2.0 * np.pi / tp
    x = np.concatenate([np.linspace(0.05, 4.0, 40_001), np.geomspace(4.0, 400.0, 20_001)[1:]])
    s = jonswap_shape_numpy(wp * x, tp, 1.0)
    assert np.all(np.isfinite(s)) and np.all(s >= 0.0)
    assert np.trapezoid(s * wp, x) == pytest.approx(1.0 / 16.0, rel=1e-4)
    # Far off the peak, at frequencies a sea of this Tp never has, it is finite too.
    far = jonswap_shape_numpy(np.array([1e-300, 1e-3, 1.0, 1e3, 1e300]), tp, 3.3)
    assert np.all(np.isfinite(far)) and np.all(far >= 0.0)


def test_the_sea_validity_compiles_nothing_and_its_numpy_spectrum_is_jaxs():
    import jax.monitoring

    compiles = []
    event = "/jax/core/compile/backend_compile_duration"  # an XLA compile

    def listen(name, seconds, **kwargs):
        if name == event:
            compiles.append(name)

    jax.monitoring.register_event_duration_secs_listener(listen)
    try:
        sea_validity(1.5, 7.3, 3.1)  # a Tp no other test asks for
    finally:
        jax.monitoring.unregister_event_duration_listener(listen)
    assert compiles == []
    omega = np.geomspace(1e-3, 1e3, 301)
    # The simulation's spectrum (the direct formula) over the seas the options take.
    for tp in (1.0, 8.0, 100.0):
        np.testing.assert_allclose(
            jonswap_shape_numpy(omega, tp, 3.3), np.asarray(jonswap_shape(omega, tp, 3.3)),
            rtol=1e-10, atol=0.0,  # the far tails (1e-143) round apart by 1e-12
        )  # fmt: skip


@pytest.mark.parametrize("tp", EXTREME_TP)
def test_the_sea_validity_speaks_for_any_peak_period_without_overflow(tp):
    share = energy_outside_band(tp, 3.3)
    assert 0.0 <= share <= 1.0
    issues = sea_validity(1.5, tp, 3.3)
    assert any(f"Tp {tp:g} s lies outside the discretised band" in i for i in issues)
    # Nearly all of its energy is outside the band of 1.2–15 s.
    assert share > 0.99
    entry = validity.sea_entries(1.5, tp, 3.3)[0]
    assert not entry["ok"]
    _strict(dumps(entry))
    assert steepness(1.5, tp) >= 0.0


# --- Fabricated runs ------------------------------------------------------------------------


def fabricated(
    *,
    depth=50.0,
    start_height=5.0,
    speed=0.5,
    hold=120.0,
    tip_amplitude=0.3,
    payload_amplitude=0.01,
    speed_ripple=0.02,
    runaway=False,
):
    """A lowering's run and info: the payload from `start_height` above the surface down to
    `depth` at `speed`, a settle of `lowering.SETTLE` s and a hold of `hold` s; the tip and, on the
    hold, the payload heave as sinusoids of period `TP`; the payout speed ripples by
    `speed_ripple` about the set speed. runaway: the drum keeps paying out at 19 m/s past
    the drum's end and the payload goes with it."""
    l0 = 23.0
    lowered = (start_height + depth) / speed
    hold_start = lowered + lowering.SETTLE
    t = np.arange(0.0, hold_start + hold + DT / 2, DT)
    w = 2.0 * np.pi / TP
    paying = t < lowered
    line_speed = np.where(paying, speed + speed_ripple * np.sin(w * t), 0.0)
    reference = np.where(paying, speed, 0.0)
    payout = l0 + np.minimum(t, lowered) * speed
    payload_z = -start_height + np.minimum(t, lowered) * speed
    payload_z = payload_z + np.where(t >= hold_start, payload_amplitude * np.sin(w * t), 0.0)
    if runaway:
        line_speed = np.where(t > 20.0, 19.0, line_speed)
        extra = np.cumsum(np.where(t > 20.0, 19.0 * DT, 0.0))
        payout, payload_z = payout + extra, payload_z + extra
    tip_z = -18.2 + tip_amplitude * np.sin(w * t)
    torque = -0.98e6 * np.ones_like(t)
    drum_speed = line_speed / float(WINCH.drum_radius)
    tension = 0.98e6 + 1e4 * np.sin(w * t)
    n = t.size
    pos = np.zeros((n, 4, 3))
    pos[:, -1, 2] = payload_z
    run = SimpleNamespace(
        t=t,
        state=SimpleNamespace(
            winch=SimpleNamespace(
                length=payout,
                drum_speed=drum_speed,
                torque=torque,
                motor_energy=np.linspace(0.0, 1e6, n),
                regenerated_energy=np.linspace(0.0, 3e6, n),
            ),
            winch_control=SimpleNamespace(speed=reference),
            wire=SimpleNamespace(pos=pos),
            q=np.zeros((n, 9)),
        ),
        signals=SimpleNamespace(
            tension=np.stack([tension] * 4, axis=1),
            tip_position=np.stack([0 * t - 41.8, 0 * t - 6.8, tip_z], axis=1),
            drum_power=torque * drum_speed,
            payout_reference=payout,
        ),
        num_steps=np.asarray(n),
    )
    info = dict(
        initial_length_m=l0,
        target_length_m=l0 + lowered * speed,
        lowered_time_s=lowered,
        hold_start_s=hold_start,
        duration_s=float(t[-1]),
        save_interval_s=DT,
        start_height_m=start_height,
        drum_radius_m=float(WINCH.drum_radius),
        static_tension_n=0.98e6,
        slack_limit_n=1.0e5,
        peak_period_s=TP,
    )
    window = lowering.depth_window(float(t[-1]), hold_start, TP)
    info.update(depth_window_s=window, depth_window_start_s=float(t[-1]) - window)
    return run, info


def test_a_long_hold_gives_the_closed_form_statistics():
    depth, a_tip, a_payload, ripple = 50.0, 0.3, 0.01, 0.02
    run, info = fabricated(tip_amplitude=a_tip, payload_amplitude=a_payload)
    s = lowering.summarise(run, depth, 0.5, info)
    assert s["notes"] == {}
    # A sinusoid of amplitude a over whole periods: standard deviation a / √2.
    assert s["tip_heave_std_m"] == pytest.approx(a_tip / math.sqrt(2), rel=0.01)
    assert s["payload_heave_std_m"] == pytest.approx(a_payload / math.sqrt(2), rel=0.01)
    assert s["heave_reduction"] == pytest.approx(1.0 - a_payload / a_tip, rel=1e-3)
    assert s["payout_speed_error_rms"] == pytest.approx(ripple / math.sqrt(2), rel=0.02)
    assert s["reached_depth_m"] == pytest.approx(depth, abs=a_payload)
    assert s["hold_max_tension_kn"] == pytest.approx(990.0, rel=1e-3)


def test_a_short_hold_has_null_statistics_each_with_its_reason_and_strict_json():
    run, info = fabricated(hold=1.0)
    s = lowering.summarise(run, 50.0, 0.5, info)
    missing = {k for k, v in s.items() if v is None}
    assert missing == {
        "hold_max_tension_kn",
        "hold_dynamic_amplification",
        "reached_depth_m",
        "depth_error_pct",
        "payload_heave_std_m",
        "tip_heave_std_m",
        "heave_reduction",
    }
    assert set(s["notes"]) == missing
    # A hold of 1 s: 3 samples over 1 s, fewer than the samples and the period asked.
    note = s["notes"]["heave_reduction"]
    assert "the hold spans 1 s in 3 samples" in note and f"Tp {TP:g} s" in note
    assert f"at least {lowering.MIN_SAMPLES} samples" in note
    # Strict JSON, round-tripped; NaN nowhere.
    again = _strict(dumps(s))
    assert again["heave_reduction"] is None and again["notes"] == s["notes"]
    assert "n/a" in lowering_io.format_table(s)
    # The statistics over the whole run keep their values.
    assert s["max_tension_kn"] == pytest.approx(990.0, rel=1e-3)


def test_a_payout_of_few_samples_has_no_speed_error_and_says_why():
    # 2 m at 2.5 m/s: 0.8 s of payout, 2 samples; the speed error needs 5, not a period.
    run, info = fabricated(depth=1.0, start_height=1.0, speed=2.5)
    s = lowering.summarise(run, 1.0, 2.5, info)
    assert s["payout_speed_error_rms"] is None
    note = s["notes"]["payout_speed_error_rms"]
    assert "in 2 samples" in note and "at least 5 samples" in note and "Tp" not in note
    longer, info = fabricated(depth=3.0, speed=2.0)  # 4 s, 8 samples: shorter than Tp
    assert lowering.summarise(longer, 3.0, 2.0, info)["payout_speed_error_rms"] > 0.0


def test_a_still_tip_gives_no_heave_reduction_and_says_why():
    run, info = fabricated(tip_amplitude=0.0, payload_amplitude=0.0)
    s = lowering.summarise(run, 50.0, 0.5, info)
    assert s["heave_reduction"] is None and "did not heave" in s["notes"]["heave_reduction"]
    assert s["tip_heave_std_m"] < lowering.STILL_TIP


def _entries(run, info, depth=50.0):
    return validity.lowering_entries(run, WINCH, depth, info["depth_window_start_s"])


def test_a_good_lowering_passes_every_winch_check():
    run, info = fabricated()
    entries = _entries(run, info)
    assert [e["check"] for e in entries] == [
        "drum",
        "line_speed",
        "drive_power",
        "payload_path",
        "depth_reached",
    ]
    assert all(e["ok"] for e in entries), validity.failed(entries)
    assert validity.operation_failed(entries) == []
    by = {e["check"]: e for e in entries}
    assert by["drum"]["value"] == pytest.approx(float(np.max(run.state.winch.length)))
    assert by["line_speed"]["value"] == pytest.approx(0.52, rel=1e-3)
    _strict(dumps(entries))


def test_a_runaway_fails_drum_speed_and_plan_and_the_operation():
    run, info = fabricated(depth=5.0, runaway=True)
    entries = _entries(run, info, depth=5.0)
    by = {e["check"]: e for e in entries}
    for check in ("drum", "line_speed", "payload_path", "depth_reached"):
        assert not by[check]["ok"], by[check]
    assert by["drum"]["value"] > float(WINCH.capacity)
    assert by["line_speed"]["value"] == pytest.approx(19.0)
    assert "more than the 300 m the drum holds" in by["drum"]["message"]
    failed = {e["check"] for e in validity.operation_failed(entries)}
    assert failed == {"drum", "payload_path", "depth_reached"}


def test_the_depth_tolerance_adds_the_tips_heave():
    t = np.arange(0.0, 80.0, 0.25)
    tip = -18.0 + 0.7 * np.sin(2.0 * np.pi * t / 8.0)
    assert validity.depth_tolerance(50.0, tip) == pytest.approx(1.0 + 0.7, abs=1e-3)
    assert validity.depth_tolerance(10.0, tip) == pytest.approx(0.5 + 0.7, abs=1e-3)


def test_drive_power_past_its_limit_fails_and_within_it_passes():
    limit = float(WINCH.max_power)
    omega = np.linspace(0.0, 2.5, 101)
    # On the drive's limit all the way, min(τ_max, P_max / ω) (a hair inside it): its
    # power reaches P_max once ω passes P_max / τ_max.
    at_limit = np.minimum(float(WINCH.max_torque), limit / np.maximum(omega, 1e-9))
    torque = -(1.0 - 1e-9) * at_limit
    ok = validity.drive_power_entry(torque, omega, WINCH)
    assert ok["ok"] and ok["value"] == pytest.approx(limit / 1e3, rel=1e-6)
    assert "at its torque or power limit 100% of the run" in ok["message"]
    over = validity.drive_power_entry(1.1 * torque, omega, WINCH)
    assert not over["ok"] and over["value"] == pytest.approx(1.1 * limit / 1e3, rel=1e-6)


def test_the_report_lists_the_notes_and_the_operation_not_as_asked(tmp_path):
    run, info = fabricated(depth=5.0, runaway=True, hold=1.0)
    s = lowering.summarise(run, 5.0, 0.5, info)
    s.update(ahc=True, payload_mass_kg=1e5, speed_m_s=0.5, depth_m=5.0, hs_m=30.0, tp_s=30.0)
    s.update(heading_deg=0.0, seed=0, validity=_entries(run, info, depth=5.0))
    result = SimpleNamespace(summary=s, info=info)
    text = lowering_io.write_report(result, {}, tmp_path).read_text()
    assert "**The lowering did not happen as asked** (drum, payload_path, depth_reached)" in text
    assert "- `heave_reduction`: the hold spans 1 s in 3 samples" in text
    assert "| heave_reduction | n/a | - |" in text


def test_the_command_exits_3_and_still_writes_when_the_lowering_did_not_happen_as_asked(
    monkeypatch, tmp_path, capsys
):
    monkeypatch.setattr(lowering_io, "write_figures", lambda result, out: {})

    def runaway(scenario, progress):
        run, info = fabricated(depth=5.0, runaway=True)
        s = lowering.summarise(run, 5.0, 0.5, info)
        s.update(ahc=True, payload_mass_kg=1e5, speed_m_s=0.5, depth_m=5.0, hs_m=30.0)
        s.update(tp_s=30.0, heading_deg=0.0, seed=0, duration_s=info["duration_s"], steps=10)
        s.update(stepping_time_s=1.0, compile_time_s=0.0, real_time_factor=1.0)
        s.update(jax_version="-", backend="cpu", cpu="-")
        s["validity"] = _entries(run, info, depth=5.0)
        return lowering.LoweringResult(run, s, info, scenario)

    monkeypatch.setattr(lowering, "run_lowering", runaway)
    out = tmp_path / "low"
    code = cli.run(["lowering", "--depth", "5", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == ui.EXIT_SOLVE, err
    last = err.strip().splitlines()[-1]
    assert last.startswith("vesselsim lowering: error: the lowering did not happen as asked: ")
    assert "more than the 300 m the drum holds" in last
    # The other failed check is a warning, printed once.
    assert "warning: the line speed reached 19.00 m/s" in err and err.count("19.00 m/s") == 1
    summary = _strict((out / "summary.json").read_text())
    assert {e["check"] for e in summary["validity"] if not e["ok"]} >= {"drum", "line_speed"}
    assert (out / "report.md").is_file() and (out / "results.nc").is_file()


# --- One real runaway ------------------------------------------------------------------------


@pytest.mark.slow
def test_a_real_runaway_lowering_exits_3_with_its_failed_checks(tmp_path, capsys):
    out = tmp_path / "runaway"
    argv = ["lowering", "--hs", "30", "--tp", "30", "--force", "--depth", "5"]
    code = cli.run([*argv, "--out", str(out)])
    err = capsys.readouterr().err
    assert code == ui.EXIT_SOLVE, err
    assert "the lowering did not happen as asked" in err
    summary = _strict((out / "summary.json").read_text())
    failed = {e["check"] for e in summary["validity"] if not e["ok"]}
    assert {"drum", "line_speed", "payload_path"} <= failed, failed
    drum = next(e for e in summary["validity"] if e["check"] == "drum")
    assert drum["value"] > float(WINCH.capacity)
