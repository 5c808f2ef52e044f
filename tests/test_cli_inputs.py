"""The `vesselsim` command's user surface: every bad input one line and exit 2 before
anything is built, a failed solve exit 3, SIGINT exit 130 within seconds, and the sea
state's range of validity refused or warned about.

The tuning commands' bad inputs are in tests/tuning/test_cli_inputs.py.
"""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from vesselsim import cli
from vesselsim import user_input as ui
from vesselsim.hydro.sea import (
    OMEGA_MAX,
    OMEGA_MIN,
    energy_outside_band,
    sea_validity,
    steepness_limit,
)
from vesselsim.simulate import SimulationError
from vesselsim.studies import case_study, dp_runs, lowering


@pytest.fixture
def nothing_runs(monkeypatch):
    """Every entry point that builds a model fails the test if it is reached."""

    def reached(*args, **kwargs):
        raise AssertionError("a model was built before the input was refused")

    monkeypatch.setattr(case_study, "run_case_study", reached)
    monkeypatch.setattr(dp_runs, "run_station_keeping", reached)
    monkeypatch.setattr(dp_runs, "run_manoeuvre", reached)
    monkeypatch.setattr(lowering, "run_lowering", reached)
    monkeypatch.setattr(cli, "run_demo", reached)


@pytest.fixture
def paths(tmp_path):
    (tmp_path / "afile").write_text("x")
    (tmp_path / "adir").mkdir()
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    (tmp_path / "bad.json").write_text("{not json")
    (tmp_path / "misspelt.json").write_text(
        json.dumps({"format": "vesselsim-dp-gains/1", "omgea_n": [0.1, 0.1, 0.1]})
    )
    return tmp_path


SIMULATIONS = ["case-study", "station-keeping", "manoeuvre"]

# (argv after the command, the option the message must name)
COMMON = [
    (["--duration", "inf"], "--duration"),
    (["--duration", "nan"], "--duration"),
    (["--duration", "-5"], "--duration"),
    (["--duration", "0"], "--duration"),
    (["--duration", "1e9"], "--duration"),
    (["--hs", "inf"], "--hs"),
    (["--hs", "nan"], "--hs"),
    (["--hs", "-1"], "--hs"),
    (["--hs", "31"], "--hs"),
    (["--tp", "0"], "--tp"),
    (["--tp", "-8"], "--tp"),
    (["--tp", "inf"], "--tp"),
    (["--tp", "0.1"], "Tp 0.1 s"),
    (["--tp", "100"], "Tp 100 s"),
    (["--hs", "30"], "too steep"),
    (["--heading", "nan"], "--waves-from"),
    (["--heading", "inf"], "--waves-from"),
    (["--waves-from", "1000"], "--waves-from"),
    (["--seed", "46116860184273879040"], "--seed"),
    (["--seed", "-1"], "--seed"),
    (["--seed", "4294967296"], "--seed"),
    (["--out", "{afile}"], "--out"),
    (["--out", "{afile}/sub"], "--out"),
    (["--out", "{foreign}"], "--out"),
    (["--duration", "abc"], "--duration"),
    (["--seed", "1.5"], "--seed"),
]
CASE_ONLY = [
    (["--case", "heavy"], "--case"),
    (["--case", "loadedd"], "--case"),
    (["--payload-mass", "-1"], "--payload-mass"),
    (["--payload-mass", "inf"], "--payload-mass"),
    (["--payload-mass", "nan"], "--payload-mass"),
    (["--payload-mass", "1e12"], "--payload-mass"),
    (["--wire-length", "0"], "--wire-length"),
    (["--wire-length", "inf"], "--wire-length"),
    (["--wire-length", "1e6"], "--wire-length"),
    (["--gains", "{adir}"], "--gains"),
    (["--gains", "{tmp}/missing.json"], "--gains"),
    (["--gains", "{bad.json}"], "--gains"),
    (["--gains", "{misspelt.json}"], "omgea_n"),
    (["--crane-gains", "{adir}"], "--crane-gains"),
    (["--crane-gains", "{tmp}/missing.json"], "--crane-gains"),
    (["--wetted", "sides"], "--wetted"),
    (["--unknown-option"], "--unknown-option"),
]
SPEED_RANGE = "--wind-speed must be finite and in [0, 70] m/s"
WIND = [
    (["--wind-speed", "-1"], SPEED_RANGE),
    (["--wind-speed", "nan"], SPEED_RANGE),
    (["--wind-speed", "inf"], SPEED_RANGE),
    (["--wind-speed", "80"], SPEED_RANGE),
    (["--wind-speed", "abc"], "--wind-speed"),
    (["--wind-speed", "12", "--wind-from", "nan"], "--wind-from must be finite"),
    (["--wind-speed", "12", "--wind-from=-inf"], "--wind-from must be finite"),
    (["--wind-from", "nan"], "--wind-from must be finite"),
]
WIND_COMMANDS = ["case-study", "station-keeping", "manoeuvre", "lowering"]
DEMO = [
    (["--duration", "nan"], "--duration"),
    (["--duration", "inf"], "--duration"),
    (["--duration", "-1"], "--duration"),
]
CASES = (
    [(cmd, argv, name) for cmd in SIMULATIONS for argv, name in COMMON]
    + [("case-study", argv, name) for argv, name in CASE_ONLY]
    + [(cmd, argv, name) for cmd in WIND_COMMANDS for argv, name in WIND]
    + [("demo", argv, name) for argv, name in DEMO]
)


def _fill(argv, tmp):
    def one(a):
        if a.startswith("{") and "}" in a:
            key, rest = a[1:].split("}", 1)
            return str(tmp if key == "tmp" else tmp / key) + rest
        return a

    return [one(a) for a in argv]


@pytest.mark.parametrize("command, argv, names", CASES)
def test_bad_input_is_one_line_and_exit_2_before_anything_is_built(
    command, argv, names, paths, nothing_runs, capsys
):
    tick = time.perf_counter()
    try:
        code = ui.run_command("vesselsim", cli.main, [command, *_fill(argv, paths)])
    except SystemExit as exit_:  # argparse's own errors (a malformed number, an unknown flag)
        code = exit_.code
    took = time.perf_counter() - tick
    err = capsys.readouterr().err
    assert code == ui.EXIT_INPUT
    lines = [x for x in err.splitlines() if x.strip() and not x.startswith("usage:")]
    assert len(lines) == 1, err
    assert "error:" in lines[0] and names in lines[0], err
    assert "Traceback" not in err
    assert took < 5.0


def test_a_failed_solve_is_exit_3_and_one_line(monkeypatch, capsys):
    def diverged(*args, **kwargs):
        raise SimulationError("the solve stopped at t = 3.1 s: step size collapsed")

    monkeypatch.setattr(case_study, "run_case_study", diverged)
    code = ui.run_command("vesselsim", cli.main, ["case-study", "--duration", "20"])
    err = capsys.readouterr().err
    assert code == ui.EXIT_SOLVE
    assert err.strip().splitlines() == [
        "vesselsim: error: the solve failed: the solve stopped at t = 3.1 s: step size collapsed"
    ]


def test_a_bug_keeps_its_traceback(monkeypatch):
    def bug(*args, **kwargs):
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(case_study, "run_case_study", bug)
    with pytest.raises(ZeroDivisionError):
        ui.run_command("vesselsim", cli.main, ["case-study", "--duration", "20"])


def test_sigint_during_a_slow_solve_ends_the_process_within_5_s(tmp_path):
    """The Hs 30 m run (forced past the steepness check) crawls; SIGINT while its compiled
    solve runs must still end the process at once, with exit 130 and no partial files."""
    out = tmp_path / "h30"
    env = dict(os.environ, VESSELSIM_CACHE_DIR=str(tmp_path / "cache"))
    argv = ["case-study", "--hs", "30", "--force", "--duration", "20", "--out", str(out)]
    proc = subprocess.Popen(
        [sys.executable, "-m", "vesselsim", *argv],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        env=env,
        cwd=tmp_path,
    )
    try:
        # Wait until the solve is under way: the progress bar is on stderr.
        seen = b""
        deadline = time.monotonic() + 240.0
        while b"0/20 s" not in seen and time.monotonic() < deadline:
            seen += os.read(proc.stderr.fileno(), 4096)
        assert b"0/20 s" in seen, seen
        time.sleep(3.0)  # well inside the first compiled chunk
        tick = time.monotonic()
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=30)
        took = time.monotonic() - tick
    finally:
        proc.kill()
    rest = proc.stderr.read()
    assert proc.returncode == ui.EXIT_INTERRUPTED
    assert took < 5.0
    assert b"vesselsim: interrupted" in seen + rest and b"Traceback" not in seen + rest
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cache"]


# --- The sea state's range of validity -----------------------------------------------------


def test_band_energy_share_matches_the_pierson_moskowitz_closed_form():
    """γ = 1: ∫₀^ω S dω / m₀ = exp(−1.25 (ωp/ω)⁴), so the share outside [ω_a, ω_b] is
    1 − exp(−1.25 (ωp/ω_b)⁴) + exp(−1.25 (ωp/ω_a)⁴)."""
    for tp in (1.0, 2.0, 8.0, 14.0, 16.0, 25.0, 100.0):
        wp = 2.0 * np.pi / tp
        share = 1.0 - np.exp(-1.25 * (wp / OMEGA_MAX) ** 4) + np.exp(-1.25 * (wp / OMEGA_MIN) ** 4)
        assert energy_outside_band(tp, 1.0) == pytest.approx(share, abs=1e-6)
        issues = [i for i in sea_validity(0.1, tp, 1.0) if "energy" in i]
        assert len(issues) == (1 if share > 0.05 else 0)


def test_steepness_limit_and_the_reference_sea():
    assert sea_validity(1.5, 8.0, 3.0) == []
    assert sea_validity(6.0, 12.0, 3.0) == []
    assert steepness_limit(5.0) == pytest.approx(1 / 15)
    assert steepness_limit(20.0) == pytest.approx(1 / 25)
    # Hs/λp at the limit: S_p = 2π Hs/(g Tp²) = 1/15 at Tp 8 s is Hs = 6.66 m.
    hs_limit = 9.81 * 64.0 / (15.0 * 2.0 * np.pi)
    assert not [i for i in sea_validity(0.99 * hs_limit, 8.0, 3.0) if "steep" in i]
    assert [i for i in sea_validity(1.01 * hs_limit, 8.0, 3.0) if "steep" in i]


def test_forced_sea_prints_its_warning(monkeypatch, capsys, tmp_path):
    seen = {}

    def run(*args, **kwargs):
        seen["called"] = True
        raise SimulationError("stopped here")

    monkeypatch.setattr(case_study, "run_case_study", run)
    argv = ["case-study", "--tp", "0.1", "--force", "--duration", "20", "--out", str(tmp_path)]
    code = ui.run_command("vesselsim", cli.main, argv)
    err = capsys.readouterr().err
    assert seen and code == ui.EXIT_SOLVE
    assert "vesselsim: warning: Tp 0.1 s lies outside the discretised band" in err


# --- Output folders --------------------------------------------------------------------------


def test_replaced_folder_swaps_the_whole_set_and_keeps_it_on_failure(tmp_path):
    out = tmp_path / "out"
    with ui.replaced_folder("--out", out) as tmp:
        (tmp / "summary.json").write_text("1")
        (tmp / "fig18_differences.png").write_bytes(b"png")
    assert ui.written_files(out) == ["fig18_differences.png", "summary.json"]
    with pytest.raises(RuntimeError), ui.replaced_folder("--out", out) as tmp:
        (tmp / "summary.json").write_text("2")
        raise RuntimeError("the run failed")
    assert (out / "summary.json").read_text() == "1"  # the earlier set, whole
    with ui.replaced_folder("--out", out) as tmp:
        (tmp / "summary.json").write_text("3")
    assert sorted(p.name for p in out.iterdir()) == [".vesselsim-outputs", "summary.json"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # no temporary left


def test_an_earlier_releases_output_folder_is_replaced_and_a_foreign_one_refused(tmp_path):
    old = tmp_path / "old"
    old.mkdir()
    for name in ("results.nc", "summary.json", "report.md", "fig20_tension.png"):
        (old / name).write_text("from a run without a manifest")
    assert ui.check_replaceable("--out", old) == old
    (old / "thesis.tex").write_text("mine")
    with pytest.raises(ValueError, match="thesis.tex"):
        ui.check_replaceable("--out", old)


# --- Arguments that used to be silently wrong -----------------------------------------------


@pytest.mark.parametrize("command", ["manoeuvre", "station-keeping"])
def test_dp_commands_pass_the_sea_state_on(command, monkeypatch, tmp_path):
    seen = {}

    def run(duration, seed, hs, tp, waves_from, progress):
        seen.update(duration=duration, seed=seed, hs=hs, tp=tp, waves_from=waves_from)
        raise SimulationError("stopped here")

    name = "run_manoeuvre" if command == "manoeuvre" else "run_station_keeping"
    monkeypatch.setattr(dp_runs, name, run)
    argv = [command, "--duration", "30", "--seed", "7", "--hs", "2.5", "--tp", "9"]
    argv += ["--heading", "45", "--out", str(tmp_path / "o")]
    assert ui.run_command("vesselsim", cli.main, argv) == ui.EXIT_SOLVE
    assert seen == dict(duration=30.0, seed=7, hs=2.5, tp=9.0, waves_from=45.0)


# --- The wind -------------------------------------------------------------------------------

#: command -> (the module of its run, the run's name)
RUNS = {
    "case-study": (case_study, "run_case_study"),
    "station-keeping": (dp_runs, "run_station_keeping"),
    "manoeuvre": (dp_runs, "run_manoeuvre"),
    "lowering": (lowering, "run_lowering"),
}


def _wind_run(command, argv, monkeypatch, tmp_path, capsys):
    """(the run's keyword arguments, the command's first line) of `command argv`, stopped
    at its run."""
    seen = {}

    def stop(*args, **kwargs):
        seen.update(kwargs)
        raise SimulationError("stopped here")

    monkeypatch.setattr(*RUNS[command], stop)
    argv = [command, *argv, "--duration", "20", "--out", str(tmp_path / command)]
    if command == "lowering":
        argv.remove("--duration"), argv.remove("20")
    assert ui.run_command("vesselsim", cli.main, argv) == ui.EXIT_SOLVE
    return seen, capsys.readouterr().out.splitlines()[0]


@pytest.mark.parametrize("command", list(RUNS))
def test_the_wind_from_is_wrapped_and_reaches_the_run(command, monkeypatch, tmp_path, capsys):
    argv = ["--wind-speed", "12", "--wind-from", "-90"]
    seen, first = _wind_run(command, argv, monkeypatch, tmp_path, capsys)
    assert "wind 12 m/s from 270° (gusts, DP feed-forward on)" in first, first
    assert {k: seen[k] for k in ("wind_speed", "wind_from_deg", "wind_feedforward", "gusts")} == (
        dict(wind_speed=12.0, wind_from_deg=270.0, wind_feedforward=True, gusts=True)
    )
    # Without --wind-from the wind comes from where the waves do, wrapped the same way.
    argv = ["--wind-speed", "5", "--waves-from", "-45", "--no-wind-feedforward", "--no-gusts"]
    seen, first = _wind_run(command, argv, monkeypatch, tmp_path, capsys)
    assert "wind 5 m/s from 315° (no gusts, DP feed-forward off)" in first, first
    assert seen["wind_from_deg"] == 315.0
    assert seen["wind_feedforward"] is False and seen["gusts"] is False
    # No wind (the default): the run gets the library's defaults, and says so.
    seen, first = _wind_run(command, ["--wind-from", "30"], monkeypatch, tmp_path, capsys)
    assert first.endswith("; no wind"), first
    assert not {"wind_speed", "wind_from_deg", "wind_feedforward", "gusts"} & set(seen)


@pytest.mark.parametrize("feedforward", [True, False])
def test_a_gains_files_dp_gets_the_wind_feedforward_as_asked(
    feedforward, monkeypatch, tmp_path, capsys
):
    from vesselsim.control.design import default_design, save_gains

    gains = save_gains(default_design(), tmp_path / "gains.json", 8.0)
    argv = ["--wind-speed", "12", "--gains", str(gains)]
    argv += [] if feedforward else ["--no-wind-feedforward"]
    seen, _ = _wind_run("case-study", argv, monkeypatch, tmp_path, capsys)
    assert (seen["dp"].wind is not None) is feedforward


def test_the_wind_options_parse_and_wrap_without_a_run():
    parser = cli.build_parser()
    args = parser.parse_args(["case-study", "--wind-speed", "12", "--wind-from", "-90"])
    cli._check_wind_arguments(args)
    assert cli._wind_from(args) == 270.0
    assert (args.wind_feedforward, args.gusts) == (True, True)
    for deg, wrapped in ((720.0, 0.0), (-1e-20, 0.0), (359.5, 359.5), (-370.0, 350.0)):
        assert ui.compass(deg) == wrapped
    args = parser.parse_args(["lowering", "--heading", "400", "--wind-speed", "3"])
    assert cli._wind_from(args) == 40.0
    args = parser.parse_args(["manoeuvre", "--no-wind-feedforward", "--no-gusts"])
    assert (args.wind_speed, args.wind_from, args.wind_feedforward, args.gusts) == (
        0.0,
        None,
        False,
        False,
    )
    assert cli._wind_keywords(args) == {}


def test_the_library_refuses_a_bad_wind_by_name():
    with pytest.raises(ValueError, match="^wind_speed must be"):
        case_study.run_case_study("unloaded", duration=1.0, wind_speed=-1.0)
    with pytest.raises(ValueError, match="^wind_from_deg must be finite"):
        case_study.run_case_study("unloaded", duration=1.0, wind_speed=5.0, wind_from_deg=np.nan)
    with pytest.raises(ValueError, match="^wind_speed must be"):
        lowering.run_lowering(wind_speed=np.nan, progress=False)


def test_a_case_name_is_not_split_into_letters(monkeypatch):
    with pytest.raises(ValueError, match="cases must be"):
        case_study.run_case_study("heavy", duration=1.0)
    seen = {}

    def stop(cases, *args, **kwargs):
        seen["cases"] = cases
        raise SimulationError("stopped here")

    monkeypatch.setattr(case_study, "_check_inputs", stop)
    with pytest.raises(SimulationError):
        case_study.run_case_study("loaded", duration=1.0)
    assert seen["cases"] == ("loaded",)


def test_the_wetted_surface_reaches_the_model_and_is_checked(monkeypatch, tmp_path):
    """--wetted offers exactly the reference model's surfaces, reaches `run_case_study`, and
    a bad surface given to the library is refused by name."""
    from vesselsim.reference import WETTED

    action = next(
        a
        for a in cli.build_parser()._subparsers._group_actions[0].choices["case-study"]._actions
        if a.dest == "wetted"
    )
    assert tuple(action.choices) == WETTED
    seen = {}

    def stop(*args, **kwargs):
        seen.update(kwargs)
        raise SimulationError("stopped here")

    monkeypatch.setattr(case_study, "run_case_study", stop)
    argv = ["case-study", "--wetted", "hull", "--duration", "20", "--out", str(tmp_path / "o")]
    assert ui.run_command("vesselsim", cli.main, argv) == ui.EXIT_SOLVE
    assert seen["wetted"] == "hull"
    monkeypatch.undo()
    with pytest.raises(ValueError, match="wetted must be one of"):
        case_study.run_case_study("loaded", duration=1.0, wetted="sides")


def test_a_nan_pose_is_refused_by_the_mass_matrix():
    import jax.numpy as jnp

    import vesselsim as vs

    mb = vs.reference_multibody()
    with pytest.raises(ValueError, match="q contains NaN"):
        vs.mass_matrix(mb, jnp.full(mb.n, jnp.nan))
    with pytest.raises(ValueError, match="q must be finite"):
        vs.mass_matrix(mb, jnp.zeros(mb.n).at[7].set(jnp.inf))


def test_a_short_station_keeping_run_reports_no_wave_band_ratio_rather_than_failing():
    """20 s cannot resolve the 0.1–0.3 Hz band (the ratio's Welch segments need 80 s): the
    summary says None per axis (null in JSON) instead of dividing by a zero band power. A
    long run gets finite ratios, and a white-noise estimate equal to the measurement gives
    exactly 1."""
    from types import SimpleNamespace

    rng = np.random.default_rng(0)

    def run(duration):
        t = np.arange(0.0, duration + 0.125, 0.25)
        y = rng.normal(size=(t.size, 3))
        return SimpleNamespace(t=t, signals=SimpleNamespace(measurement=y, eta_hat=y))

    assert dp_runs.observer_wave_ratio(run(20.0), 0.25) == [None, None, None]
    assert dp_runs.observer_wave_ratio(run(600.0), 0.25) == pytest.approx([1.0, 1.0, 1.0])
