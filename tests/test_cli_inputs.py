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

from vesselsim import cli, outputs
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
    (["--tp", "1.1"], "Tp 1.1 s"),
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


# A minute of compile before the solve it interrupts: the default run signals a compiled
# XLA loop instead (tests/test_signals.py), the same path of the watcher.
@pytest.mark.slow
def test_sigint_during_a_slow_solve_ends_the_process_within_5_s(tmp_path):
    """The Hs 30 m run (forced past the steepness check) crawls; SIGINT while its compiled
    solve runs must still end the process at once, with exit 130 and no partial files."""
    out = tmp_path / "h30"
    # The tests' shared compilation cache: the case study's programs, where another test
    # compiled them first, load instead of compiling again.
    env = dict(os.environ)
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
    assert b"vesselsim case-study: interrupted (SIGINT)" in seen + rest
    assert b"Traceback" not in seen + rest
    assert list(tmp_path.iterdir()) == []  # no partial folder, no lock left beside --out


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
    argv = ["case-study", "--tp", "1.1", "--force", "--duration", "20", "--out", str(tmp_path)]
    code = ui.run_command("vesselsim", cli.main, argv)
    err = capsys.readouterr().err
    assert seen and code == ui.EXIT_SOLVE
    assert "vesselsim: warning: Tp 1.1 s lies outside the discretised band" in err


# --- Output folders --------------------------------------------------------------------------


def test_replaced_folder_swaps_the_whole_set_and_keeps_it_on_failure(tmp_path):
    out = tmp_path / "out"
    with outputs.replaced_folder("--out", out) as tmp:
        (tmp / "summary.json").write_text("1")
        (tmp / "fig18_differences.png").write_bytes(b"png")
    assert outputs.written_files(out) == ["fig18_differences.png", "summary.json"]
    with pytest.raises(RuntimeError), outputs.replaced_folder("--out", out) as tmp:
        (tmp / "summary.json").write_text("2")
        raise RuntimeError("the run failed")
    assert (out / "summary.json").read_text() == "1"  # the earlier set, whole
    with outputs.replaced_folder("--out", out) as tmp:
        (tmp / "summary.json").write_text("3")
    assert sorted(p.name for p in out.iterdir()) == [".vesselsim-outputs", "summary.json"]
    # No temporary left, and no lock: the folder was claimed for each write only.
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_a_folder_without_a_manifest_is_the_users_even_with_a_runs_file_names(tmp_path):
    old = tmp_path / "old"
    old.mkdir()
    for name in ("results.nc", "summary.json", "report.md", "fig20_tension.png"):
        (old / name).write_text("the user's, under a run's names")
    with pytest.raises(ValueError, match="holds 4 files that no vesselsim run wrote"):
        outputs.check_replaceable("--out", old)
    outputs.write_manifest(old, ["results.nc", "summary.json", "report.md", "fig20_tension.png"])
    assert outputs.check_replaceable("--out", old) == old
    (old / "thesis.tex").write_text("mine")
    with pytest.raises(ValueError, match="thesis.tex"):
        outputs.check_replaceable("--out", old)


# --- Arguments that used to be silently wrong -----------------------------------------------


@pytest.mark.parametrize("command", ["manoeuvre", "station-keeping"])
def test_dp_commands_pass_the_sea_state_on(command, monkeypatch, tmp_path):
    seen = {}

    def run(scenario, duration, progress):
        sea = scenario.sea
        seen.update(duration=duration, seed=sea.seed, hs=sea.hs, tp=sea.tp)
        seen.update(waves_from=sea.waves_from_deg)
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
    at its run; the scenario's wind as the studies' former keywords (absent: no wind)."""
    seen = {}

    def stop(*args, **kwargs):
        seen.update(kwargs)
        scenario = kwargs["scenario"]
        if scenario.wind is not None:
            wind = scenario.wind
            seen.update(wind_speed=wind.speed, wind_from_deg=scenario.wind_from_deg)
            seen.update(wind_feedforward=wind.feedforward, gusts=wind.gusts)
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
    assert (seen["scenario"].dp.wind is not None) is feedforward


def test_the_wind_options_parse_and_wrap_without_a_run():
    from vesselsim import options
    from vesselsim.scenario import WindSpec

    parser = cli.build_parser()
    args = parser.parse_args(["case-study", "--wind-speed", "12", "--wind-from", "-90"])
    assert options.wind(args) == WindSpec(12.0, 270.0, gusts=True, feedforward=True)
    assert (args.wind_feedforward, args.gusts) == (True, True)
    for deg, wrapped in ((720.0, 0.0), (-1e-20, 0.0), (359.5, 359.5), (-370.0, 350.0)):
        assert ui.compass(deg) == wrapped
    args = parser.parse_args(["lowering", "--heading", "-320", "--wind-speed", "3"])
    # The wind comes from where the waves do: the sea's direction, wrapped once.
    assert options.sea(args).waves_from_deg == 40.0 and options.wind(args).from_deg is None
    args = parser.parse_args(["manoeuvre", "--no-wind-feedforward", "--no-gusts"])
    assert (args.wind_speed, args.wind_from, args.wind_feedforward, args.gusts) == (
        0.0,
        None,
        False,
        False,
    )
    assert options.wind(args) is None


def test_the_library_refuses_a_bad_wind_by_name():
    from vesselsim.reference import reference_scenario
    from vesselsim.scenario import Lowering, WindSpec

    with pytest.raises(ValueError, match="^wind_speed must be"):
        case_study.run_case_study(reference_scenario(wind=WindSpec(-1.0)), "unloaded", 1.0)
    with pytest.raises(ValueError, match="^wind_from_deg must be finite"):
        scenario = reference_scenario(wind=WindSpec(5.0, from_deg=np.nan))
        case_study.run_case_study(scenario, "unloaded", duration=1.0)
    with pytest.raises(ValueError, match="^wind_speed must be"):
        scenario = reference_scenario(wind=WindSpec(np.nan), lowering=Lowering())
        lowering.run_lowering(scenario, progress=False)


def test_a_case_name_is_not_split_into_letters(monkeypatch):
    from vesselsim.reference import reference_scenario

    scenario = reference_scenario()
    with pytest.raises(ValueError, match="cases must be"):
        case_study.run_case_study(scenario, "heavy", duration=1.0)
    seen = {}

    def stop(cases, *args, **kwargs):
        seen["cases"] = cases
        raise SimulationError("stopped here")

    monkeypatch.setattr(case_study, "_check_inputs", stop)
    with pytest.raises(SimulationError):
        case_study.run_case_study(scenario, "loaded", duration=1.0)
    assert seen["cases"] == ("loaded",)


def test_the_wetted_surface_reaches_the_model_and_is_checked(monkeypatch, tmp_path):
    """--wetted offers exactly the reference model's surfaces, reaches `run_case_study`'s
    scenario, and a bad surface given to the library is refused by name."""
    from vesselsim.reference import WETTED, reference_scenario
    from vesselsim.studies.common import wetted_surface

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
    assert wetted_surface(seen["scenario"].model) == "hull"
    monkeypatch.undo()
    with pytest.raises(ValueError, match="wetted must be one of"):
        reference_scenario(wetted="sides")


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


# --- One command, one table ------------------------------------------------------------------

#: Every workflow's subcommand, this library's and tuning's (entry points).
SUBCOMMANDS = [
    "case-study",
    "lowering",
    "demo",
    "station-keeping",
    "manoeuvre",
    "tune-dp",
    "tune-crane",
    "tune-ahc",
    "identify",
    "monte-carlo",
    "slurm",
]
#: What a --help must not import: the model's and the workflows' heavy modules.
HEAVY = ("equinox", "diffrax", "optax", "optimistix", "distributed", "xarray", "matplotlib")

_HELPS = """
import contextlib, io, json, sys
from vesselsim import cli
codes, texts = {}, {}
for argv in [[]] + [[c.name] for c in cli.commands()]:
    text = io.StringIO()
    try:
        with contextlib.redirect_stdout(text):
            cli.main([*argv, "--help"])
    except SystemExit as exit_:
        codes[" ".join(argv)] = exit_.code
    texts[" ".join(argv)] = text.getvalue()
heavy = sorted(m for m in sys.modules if m.split(".")[0] in HEAVY or m.startswith("tuning.")
               or m.startswith("vesselsim.studies"))
print(json.dumps({"codes": codes, "texts": texts, "heavy": heavy}))
""".replace("HEAVY", repr(HEAVY))


def test_vesselsim_help_lists_every_workflow_and_every_help_is_quick():
    """`vesselsim --help` names every subcommand with its one line; each `vesselsim X
    --help` exits 0; none of them imports the model's or the workflows' modules."""
    done = subprocess.run(
        [sys.executable, "-c", _HELPS], capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr
    assert "warning" not in done.stderr, done.stderr
    got = json.loads(done.stdout)
    assert got["codes"] == {"": 0, **{c: 0 for c in SUBCOMMANDS}}
    top = " ".join(got["texts"][""].split())
    for command in cli.commands():
        assert f"{command.name} {' '.join(command.help.split())}" in top, command.name
        assert got["texts"][command.name].startswith(f"usage: vesselsim {command.name}")
    assert [c.name for c in cli.commands()][:5] == SUBCOMMANDS[:5]
    assert sorted(c.name for c in cli.commands()) == sorted(SUBCOMMANDS)
    # Only the parsers' modules: tuning.commands (and tuning.slurm, which imports no model).
    assert set(got["heavy"]) <= {"tuning.commands", "tuning.slurm"}, got["heavy"]


def test_the_installed_command_answers_help():
    done = subprocess.run(
        [sys.executable, "-m", "vesselsim", "--help"], capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0 and not done.stderr, done.stderr
    assert all(name in done.stdout for name in SUBCOMMANDS)


def test_the_tuning_commands_are_entry_points_of_tuning_and_the_library_imports_no_tuning():
    """The tuning subcommands come from entry points (pyproject.toml), and no module under
    vesselsim/ imports tuning: not by an import statement, not by importlib."""
    import ast
    import pathlib
    from importlib.metadata import entry_points

    points = {p.name: p for p in entry_points(group=cli.COMMANDS_GROUP)}
    assert sorted(points) == sorted(SUBCOMMANDS[5:])
    for name, point in points.items():
        assert point.value.startswith("tuning.") and point.load().name == name
    root = pathlib.Path(cli.__file__).parent
    found = []
    for path in sorted(root.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                names = [node.module or ""]
            elif isinstance(node, ast.Call) and node.args:
                arg = node.args[0]
                if isinstance(arg, ast.Constant) and isinstance(arg.value, str):
                    names = [arg.value] if "import" in ast.unparse(node.func) else []
            found += [
                f"{path.relative_to(root)}: {n}" for n in names if n.split(".")[0] == "tuning"
            ]
    assert found == []
    assert len(list(root.rglob("*.py"))) > 20  # the scan saw the library


@pytest.fixture
def nothing_runs_anywhere(nothing_runs, monkeypatch):
    """`nothing_runs`, and the tuning workflows' runs too."""
    from tuning import identify, monte_carlo, tune_ahc, tune_crane, tune_dp

    def reached(*args, **kwargs):
        raise AssertionError("a workflow ran before the input was refused")

    for module, name in [
        (tune_dp, "tune"),
        (tune_crane, "tune"),
        (tune_ahc, "tune"),
        (monte_carlo, "run_study"),
        (monte_carlo, "cluster_client"),
        (identify, "simulate_experiment"),
    ]:
        monkeypatch.setattr(module, name, reached)


def _takes(command, option: str) -> bool:
    parser = command.parser()
    return any(option in action.option_strings for action in parser._actions)


#: (option, value, the one message every command that takes the option gives)
ONE_TABLE = [
    ("--hs", "31", "--hs must be finite and in [0, 30] m, got 31.0"),
    ("--hs", "-1", "--hs must be finite and in [0, 30] m, got -1.0"),
    ("--tp", "0", "--tp must be finite and in [1, 100] s, got 0.0"),
    ("--heading", "400", "--waves-from/--heading must be finite and in [-360, 360] deg, got 400.0"),
    ("--payload-mass", "0", "--payload-mass must be finite and in [10, 1e+06] kg, got 0.0"),
    ("--payload-mass", "2e6", "--payload-mass must be finite and in [10, 1e+06] kg, got 2000000.0"),
    ("--wire-length", "1", "--wire-length must be finite and in [5, 250] m, got 1.0"),
    ("--wind-speed", "71", "--wind-speed must be finite and in [0, 70] m/s, got 71.0"),
    ("--workers", "0", "--workers must be an integer in [1, "),
]


@pytest.mark.parametrize("option, value, message", ONE_TABLE)
def test_one_table_checks_an_option_alike_on_every_command_that_takes_it(
    option, value, message, nothing_runs_anywhere, tmp_path, capsys
):
    takers = [c for c in cli.commands() if _takes(c, option)]
    names = {c.name for c in takers}
    if option in ("--hs", "--tp", "--payload-mass"):
        assert {"case-study", "lowering", "monte-carlo", "tune-ahc"} <= names, names
    for command in takers:
        argv = [command.name, option, value]
        if _takes(command, "--out"):
            argv += ["--out", str(tmp_path / command.name)]
        code = cli.run(argv)
        err = capsys.readouterr().err
        assert code == ui.EXIT_INPUT, (command.name, err)
        prefix = f"vesselsim {command.name}: error: "  # the command as typed
        assert err.startswith(prefix + message) and err.count("\n") == 1, (
            command.name,
            err,
        )
    assert len(takers) >= 2


def test_the_sea_validity_is_one_check_and_force_runs_it_on_lists_too(
    nothing_runs_anywhere, tmp_path, capsys
):
    """A steep sea is refused alike by a one-sea command and a grid command, naming --hs
    and --tp; --force lets both go on with the same warning (then the stub stops them)."""
    for argv in (
        ["case-study", "--hs", "20", "--tp", "8"],
        ["monte-carlo", "--hs", "20", "--tp", "8"],
        ["tune-ahc", "--hs", "20", "--tp", "8"],
    ):
        argv += ["--out", str(tmp_path / argv[0])]
        code = cli.run(argv)
        err = capsys.readouterr().err
        prog = f"vesselsim {argv[0]}"  # the command as typed
        assert code == ui.EXIT_INPUT, err
        assert err.startswith(f"{prog}: error: --hs 20 m, --tp 8 s is outside the model's range")
        assert "too steep" in err and "--force" in err and err.count("\n") == 1
        with pytest.raises(AssertionError, match="before the input was refused"):
            cli.run([*argv, "--force"])
        assert f"{prog}: warning:" in capsys.readouterr().err


def test_the_options_defaults_are_the_reference_scenarios():
    from vesselsim import options, reference

    assert (options.HS, options.TP, options.WAVES_FROM) == (
        reference.SEA_HS,
        reference.SEA_TP,
        reference.SEA_FROM_DEG,
    )
    assert (options.PAYLOAD_MASS, options.WIRE_LENGTH) == (
        reference.PAYLOAD_MASS,
        reference.WIRE_LENGTH,
    )
    assert options.RANGES["--wire-length"].check(reference.WIRE_LENGTH) == reference.WIRE_LENGTH
