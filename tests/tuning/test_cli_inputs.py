"""The tuning commands' user surface: every bad command line is one line on stderr and exit
code 2, found before a model is built; a failed solve is exit 3, an interrupt 130.

Every case runs `run_command(prog, module.main, argv)` in-process with the module's
expensive entry points (batch building, tuning, solving) replaced by ones that fail the
test if they are reached, so a check that comes too late shows up as an AssertionError.
"""

import json
import pathlib
import subprocess
import sys
import time

import numpy as np
import pytest

from tuning import cluster, identify, monte_carlo, scenarios, tune_crane, tune_dp
from tuning.members import StudyConfig
from tuning.study_store import MemberStore
from tuning.tune_dp import TuningResult
from vesselsim import cli
from vesselsim.control.design import (
    default_crane_design,
    default_design,
    load_gains,
    save_crane_gains,
    save_gains,
)
from vesselsim.reference import reference_scenario
from vesselsim.studies.common import wetted_surface
from vesselsim.user_input import EXIT_INPUT, EXIT_INTERRUPTED, EXIT_SOLVE, run_command

MODULES = {
    "tune_dp": tune_dp,
    "tune_crane": tune_crane,
    "monte_carlo": monte_carlo,
    "identify": identify,
}
# What each tool would build or solve once its checks are done.
EXPENSIVE = {
    "tune_dp": (tune_dp, ["tune", "evaluate", "make_batch"]),
    "tune_crane": (tune_crane, ["tune", "evaluate", "make_crane_batch"]),
    "monte_carlo": (monte_carlo, ["run_study", "run_monte_carlo", "cluster_client"]),
    "identify": (
        identify,
        ["reference_scenario", "simulate_experiment", "identify", "truth_parameters"],
    ),
}
EXPENSIVE_SHARED = [
    (scenarios, ["make_batch", "quasi_static_load_model"]),
    (cluster, ["cluster_client", "local_cluster", "connect"]),
]


@pytest.fixture
def nothing_built(monkeypatch):
    """Replace every expensive entry point by one that fails the test if called."""

    def forbid(name):
        def fail(*args, **kwargs):
            raise AssertionError(f"{name} was called before the arguments were checked")

        return fail

    for module, names in [*EXPENSIVE.values(), *EXPENSIVE_SHARED]:
        for name in names:
            monkeypatch.setattr(module, name, forbid(f"{module.__name__}.{name}"))


def _gains_file(folder: pathlib.Path, name: str, crane: bool = False, **changes):
    """A gains file (DP, or crane) with `changes` applied to its JSON document; a change
    to None deletes the key. A str value for the whole document: the file's raw text."""
    good = folder / f"good-{name}.json"
    if crane:
        save_crane_gains(default_crane_design(), good)
    else:
        save_gains(default_design(), good, tune_dp.TP)
    doc = json.loads(good.read_text())
    for key, value in changes.items():
        if value is None:
            doc.pop(key)
        else:
            doc[key] = value
    path = folder / f"{name}.json"
    path.write_text(json.dumps(doc))
    return path


class Paths:
    """The paths the cases refer to, made in a fresh tmp folder."""

    def __init__(self, root: pathlib.Path):
        self.root = root
        self.folder = root / "a-folder"
        self.folder.mkdir()
        self.file = root / "a-file.txt"
        self.file.write_text("not a folder\n")
        self.missing = root / "missing.json"
        self.foreign = root / "foreign"
        self.foreign.mkdir()
        (self.foreign / "notes.txt").write_text("mine\n")
        self.bad_csv = root / "bad.csv"
        self.bad_csv.write_text("time,north\n0,0\n")
        self.bad_nc = root / "bad.nc"
        self.bad_nc.write_text("not a NetCDF file\n")
        self.header_only = root / "header-only.csv"
        self.header_only.write_text(",".join(identify.COLUMNS) + "\n")
        self.huge_csv = root / "huge.csv"  # sparse: no disk taken
        with self.huge_csv.open("wb") as f:
            f.truncate(identify.MAX_DATA_BYTES + 1)
        self.not_json = root / "not-json.json"
        self.not_json.write_text("{not json")
        self.binary = root / "binary.json"
        self.binary.write_bytes(b"\xff\xfe\x00\x81")
        self.study = root / "study"  # a Monte Carlo study of one sea state
        MemberStore(self.study).start(
            monte_carlo.sea_grid((0,), (1.0,), (8.0,), (0.0,)), StudyConfig(reference_scenario())
        )

    def gains(self, name, **changes):
        return str(_gains_file(self.root, name, **changes))

    def crane_gains(self, name, **changes):
        return str(_gains_file(self.root, name, crane=True, **changes))


# (prog, argv of the paths, a text the message must name)
CASES = [
    # tune_dp: numbers
    ("tune_dp", lambda p: ["--horizon", "inf"], "--horizon"),
    ("tune_dp", lambda p: ["--horizon", "nan"], "--horizon"),
    ("tune_dp", lambda p: ["--horizon", "1e9"], "86400"),
    ("tune_dp", lambda p: ["--horizon", "0"], "--horizon"),
    ("tune_dp", lambda p: ["--horizon", "-5"], "--horizon"),
    ("tune_dp", lambda p: ["--horizon", "abc"], "--horizon"),
    ("tune_dp", lambda p: ["--dt", "-0.05"], "--dt"),
    ("tune_dp", lambda p: ["--dt", "0"], "--dt"),
    ("tune_dp", lambda p: ["--dt", "inf"], "--dt"),
    ("tune_dp", lambda p: ["--dt", "5"], "--dt"),
    ("tune_dp", lambda p: ["--horizon", "86400", "--dt", "0.01"], "fixed steps"),
    ("tune_dp", lambda p: ["--horizon", "2", "--dt", "1", "--evaluate", "x"], "--evaluate"),
    ("tune_dp", lambda p: ["--iterations", "0"], "--iterations"),
    ("tune_dp", lambda p: ["--iterations", "10000000"], "--iterations"),
    ("tune_dp", lambda p: ["--iterations", "2.5"], "--iterations"),
    ("tune_dp", lambda p: ["--learning-rate", "0"], "--learning-rate"),
    ("tune_dp", lambda p: ["--learning-rate", "nan"], "--learning-rate"),
    ("tune_dp", lambda p: ["--learning-rate", "100"], "--learning-rate"),
    ("tune_dp", lambda p: ["--learning-rate", "1e-300"], "--learning-rate"),
    ("tune_dp", lambda p: ["--learning-rate", "9e-7"], "[1e-06, 1]"),
    ("tune_dp", lambda p: ["--payload-mass", "-1"], "--payload-mass"),
    ("tune_dp", lambda p: ["--payload-mass", "inf"], "--payload-mass"),
    ("tune_dp", lambda p: ["--payload-mass", "1e9"], "--payload-mass"),
    ("tune_dp", lambda p: ["--mode", "bogus"], "--mode"),
    ("tune_dp", lambda p: ["--bogus-option", "1"], "--bogus-option"),
    ("tune_dp", lambda p: ["--cases", "loaded"], "--cases"),
    # tune_dp: seeds
    ("tune_dp", lambda p: ["--seeds", "46116860184273879040"], "--seeds"),
    ("tune_dp", lambda p: ["--seeds", "-1"], "--seeds"),
    ("tune_dp", lambda p: ["--seeds", "4294967296"], "--seeds"),
    ("tune_dp", lambda p: ["--seeds", "3", "3"], "--seeds"),
    ("tune_dp", lambda p: ["--heldout-seeds", "0"], "--heldout-seeds"),
    ("tune_dp", lambda p: ["--heldout-seeds", "-3"], "--heldout-seeds"),
    # tune_dp: paths
    ("tune_dp", lambda p: ["--initial", str(p.folder)], "--initial"),
    ("tune_dp", lambda p: ["--initial", str(p.missing)], "--initial"),
    ("tune_dp", lambda p: ["--initial", str(p.not_json)], "--initial"),
    ("tune_dp", lambda p: ["--initial", str(p.binary)], "--initial"),
    ("tune_dp", lambda p: ["--out", str(p.folder)], "--out"),
    ("tune_dp", lambda p: ["--out", str(p.file / "gains.json")], "--out"),
    ("tune_dp", lambda p: ["--out", str(p.root / "gains.txt")], "--out"),
    ("tune_dp", lambda p: ["--evaluate", str(p.folder)], "--evaluate"),
    ("tune_dp", lambda p: ["--evaluate", str(p.missing)], "--evaluate"),
    # tune_dp: gains files
    ("tune_dp", lambda p: ["--initial", p.gains("typo", omgea_n=[0.06, 0.06, 0.08])], "omgea_n"),
    ("tune_dp", lambda p: ["--initial", p.gains("true", omega_n=True)], "omega_n"),
    ("tune_dp", lambda p: ["--initial", p.gains("obj", omega_n={"N": 0.06})], "omega_n"),
    ("tune_dp", lambda p: ["--initial", p.gains("huge", omega_n=[1e300, 0.06, 0.08])], "omega_n"),
    ("tune_dp", lambda p: ["--initial", p.gains("str", omega_n="fast")], "omega_n"),
    ("tune_dp", lambda p: ["--initial", p.gains("nest", zeta=[[0.9], [0.9], [0.9]])], "zeta"),
    ("tune_dp", lambda p: ["--initial", p.gains("items", zeta=[0.9, "0.9", 0.9])], "zeta"),
    ("tune_dp", lambda p: ["--initial", p.gains("bigint", omega_n=10**400)], "omega_n"),
    ("tune_dp", lambda p: ["--initial", p.gains("zeta", zeta=[1e6, 0.9, 0.9])], "zeta"),
    ("tune_dp", lambda p: ["--initial", p.gains("k4", k4_rate=[1e4, 0.1, 0.1])], "k4_rate"),
    ("tune_dp", lambda p: ["--initial", p.gains("cut", cutoff_ratio=50.0)], "cutoff_ratio"),
    ("tune_dp", lambda p: ["--initial", p.gains("short", k3_ratio=[0.1, 0.1])], "k3_ratio"),
    ("tune_dp", lambda p: ["--initial", p.gains("lack", zeta=None)], "zeta"),
    ("tune_dp", lambda p: ["--initial", p.gains("tp", tp_s="eight")], "tp_s"),
    ("tune_dp", lambda p: ["--initial", p.crane_gains("crane")], "format"),
    ("tune_dp", lambda p: ["--evaluate", p.gains("eval", omgea_n=[0.1, 0.1, 0.1])], "omgea_n"),
    # tune_crane
    ("tune_crane", lambda p: ["--dt", "0"], "--dt"),
    ("tune_crane", lambda p: ["--dt", "nan"], "--dt"),
    ("tune_crane", lambda p: ["--dt", "2"], "--dt"),
    ("tune_crane", lambda p: ["--horizon", "1e9"], "--horizon"),
    ("tune_crane", lambda p: ["--horizon", "inf"], "--horizon"),
    ("tune_crane", lambda p: ["--horizon", "86400"], "--horizon"),
    ("tune_crane", lambda p: ["--iterations", "0"], "--iterations"),
    ("tune_crane", lambda p: ["--learning-rate", "-1"], "--learning-rate"),
    ("tune_crane", lambda p: ["--learning-rate", "1e-300"], "--learning-rate"),
    ("tune_crane", lambda p: ["--seeds", "4294967296"], "--seeds"),
    ("tune_crane", lambda p: ["--heldout-seeds", "1"], "--heldout-seeds"),
    ("tune_crane", lambda p: ["--payload-mass", "nan"], "--payload-mass"),
    ("tune_crane", lambda p: ["--out", str(p.folder)], "--out"),
    ("tune_crane", lambda p: ["--out", str(p.file / "c.json")], "--out"),
    ("tune_crane", lambda p: ["--initial", str(p.folder)], "--initial"),
    ("tune_crane", lambda p: ["--initial", p.gains("dp-for-crane")], "format"),
    (
        "tune_crane",
        lambda p: ["--initial", p.crane_gains("cr-huge", reference_omega=[1e300, 0.5, 0.5])],
        "reference_omega",
    ),
    (
        "tune_crane",
        lambda p: ["--initial", p.crane_gains("cr-typo", omgea_n=[3.0, 3.0, 3.0])],
        "omgea_n",
    ),
    ("tune_crane", lambda p: ["--initial", p.crane_gains("cr-true", zeta=True)], "zeta"),
    # monte_carlo
    ("monte_carlo", lambda p: ["--chunk", "0"], "--chunk"),
    ("monte_carlo", lambda p: ["--scenario", "lowering", "--depth", "-5"], "--depth"),
    ("monte_carlo", lambda p: ["--scenario", "lowering", "--depth", "nan"], "--depth"),
    ("monte_carlo", lambda p: ["--scenario", "lowering", "--depth", "1000"], "--depth"),
    ("monte_carlo", lambda p: ["--scenario", "lowering", "--speed", "0"], "--speed"),
    ("monte_carlo", lambda p: ["--scenario", "lowering", "--speed", "5"], "--speed"),
    ("monte_carlo", lambda p: ["--scenario", "lowering", "--depth", "1e-300"], "--depth"),
    ("monte_carlo", lambda p: ["--scenario", "lowering", "--depth", "0.5"], "[1, 250] m"),
    ("monte_carlo", lambda p: ["--scenario", "lowering", "--speed", "1e-300"], "--speed"),
    ("monte_carlo", lambda p: ["--scenario", "lowering", "--speed", "0.005"], "[0.01, "),
    (
        "monte_carlo",
        lambda p: ["--scenario", "lowering", "--depth", "100", "--horizon", "60", "--settle", "0"],
        "--horizon",
    ),
    ("monte_carlo", lambda p: ["--wind-speed", "-1"], "--wind-speed"),
    ("monte_carlo", lambda p: ["--wind-speed", "5", "nan"], "--wind-speed"),
    ("monte_carlo", lambda p: ["--wind-speed", "80"], "--wind-speed"),
    ("monte_carlo", lambda p: ["--wind-speed", "10", "--wind-relative", "nan"], "--wind-relative"),
    ("monte_carlo", lambda p: ["--chunk", "1000000"], "--chunk"),
    ("monte_carlo", lambda p: ["--horizon", "inf"], "--horizon"),
    ("monte_carlo", lambda p: ["--horizon", "1e9"], "--horizon"),
    ("monte_carlo", lambda p: ["--relative", "nan"], "--relative"),
    ("monte_carlo", lambda p: ["--relative", "1000"], "--relative"),
    ("monte_carlo", lambda p: ["--out", str(p.file)], "--out"),
    ("monte_carlo", lambda p: ["--out", str(p.foreign)], "--out"),
    ("monte_carlo", lambda p: ["--hs", "-1"], "--hs"),
    ("monte_carlo", lambda p: ["--hs", "25"], "--hs"),
    ("monte_carlo", lambda p: ["--hs", "1", "inf"], "--hs"),
    ("monte_carlo", lambda p: ["--tp", "1"], "--tp"),
    ("monte_carlo", lambda p: ["--tp", "100"], "--tp"),
    ("monte_carlo", lambda p: ["--settle", "400"], "--settle"),
    ("monte_carlo", lambda p: ["--settle", "-1"], "--settle"),
    ("monte_carlo", lambda p: ["--max-roll", "0"], "--max-roll"),
    ("monte_carlo", lambda p: ["--max-tension", "inf"], "--max-tension"),
    ("monte_carlo", lambda p: ["--max-footprint", "-2"], "--max-footprint"),
    ("monte_carlo", lambda p: ["--max-roll", "1e-300"], "[0.01, 90] deg"),
    ("monte_carlo", lambda p: ["--max-tension", "0.5"], "[1, 100000] kN"),
    ("monte_carlo", lambda p: ["--max-footprint", "1e-300"], "[0.01, 1000] m"),
    ("monte_carlo", lambda p: ["--seeds", "1", "1"], "--seeds"),
    ("monte_carlo", lambda p: ["--seeds", "-1"], "--seeds"),
    ("monte_carlo", lambda p: ["--payload-mass", "-5"], "--payload-mass"),
    ("monte_carlo", lambda p: ["--wetted", "sides"], "--wetted"),
    ("monte_carlo", lambda p: ["--workers", "0"], "--workers"),
    ("monte_carlo", lambda p: ["--workers", "-1"], "--workers"),
    ("monte_carlo", lambda p: ["--workers", "100000"], "--workers"),
    ("monte_carlo", lambda p: ["--workers", "two"], "--workers"),
    ("monte_carlo", lambda p: ["--scheduler", "not an address"], "--scheduler"),
    ("monte_carlo", lambda p: ["--workers", "1", "--scheduler", "tcp://h:1"], "--scheduler"),
    ("monte_carlo", lambda p: ["--resume", "--out", str(p.root / "new")], "--resume"),
    ("monte_carlo", lambda p: ["--resume", "--out", str(p.study)], "differs in"),
    ("tune_dp", lambda p: ["--workers", "0"], "--workers"),
    ("tune_dp", lambda p: ["--workers", "-1"], "--workers"),
    ("tune_dp", lambda p: ["--scheduler", "10.0.0.1"], "--scheduler"),
    ("tune_dp", lambda p: ["--workers", "1", "--evaluate", "x"], "--evaluate"),
    ("tune_crane", lambda p: ["--workers", "0"], "--workers"),
    ("tune_crane", lambda p: ["--scheduler", "tcp://"], "--scheduler"),
    (
        "monte_carlo",
        lambda p: ["--seeds", *map(str, range(1000)), "--hs", *map(str, range(20))],
        "--seeds x --hs",
    ),
    # identify
    ("identify", lambda p: ["--data", str(p.folder)], "--data"),
    ("identify", lambda p: ["--data", str(p.missing)], "--data"),
    ("identify", lambda p: ["--data", str(p.bad_csv)], "--data"),
    ("identify", lambda p: ["--data", str(p.bad_nc)], "is not a NetCDF file"),
    ("identify", lambda p: ["--data", str(p.header_only)], "no rows"),
    ("identify", lambda p: ["--data", str(p.huge_csv)], "at most 256 MiB"),
    ("identify", lambda p: ["--save-data", str(p.folder)], "--save-data"),
    ("identify", lambda p: ["--save-data", str(p.root / "test.txt")], "--save-data"),
    ("identify", lambda p: ["--save-data", str(p.file / "test.csv")], "--save-data"),
    ("identify", lambda p: ["--data", str(p.bad_csv), "--save-data", "x.csv"], "--save-data"),
    ("identify", lambda p: ["--duration", "inf"], "--duration"),
    ("identify", lambda p: ["--duration", "10"], "--duration"),
    ("identify", lambda p: ["--duration", "1e9"], "--duration"),
    ("identify", lambda p: ["--seed", "-1"], "--seed"),
    ("identify", lambda p: ["--seed", "4294967296"], "--seed"),
    ("identify", lambda p: ["--groups", "bogus"], "--groups"),
]


def _case_id(case):
    prog, argv, _ = case
    shown = " ".join(argv(_Shown()))[:60]
    return f"{prog} {shown}"


class _Shown:
    """Stand-in paths for the test ids."""

    folder, file, missing, foreign, bad_csv = (
        "DIR",
        pathlib.Path("FILE"),
        "MISSING",
        "FOREIGN",
        "CSV",
    )
    bad_nc, header_only, huge_csv = "NC", "HEADER", "HUGE"
    root, not_json, binary, study = pathlib.Path("TMP"), "NOTJSON", "BINARY", "STUDY"

    def gains(self, name, **changes):
        return f"gains:{name}"

    crane_gains = gains


@pytest.mark.parametrize("via", ["module", "vesselsim"])
@pytest.mark.parametrize("prog, argv, named", CASES, ids=[_case_id(c) for c in CASES])
def test_a_bad_command_line_is_one_line_and_exit_2(
    prog, argv, named, via, tmp_path, capsys, nothing_built
):
    """Each case as the module's command line (`python -m tuning.X`) and as `vesselsim X`:
    the same parser and the same checks."""
    paths = Paths(tmp_path)
    args = argv(paths)
    tick = time.perf_counter()
    if via == "vesselsim":
        args, prog = [prog.replace("_", "-"), *args], "vesselsim"
        code = run_command(prog, cli.main, args)
    else:
        code = run_command(prog, MODULES[prog].main, args)
    took = time.perf_counter() - tick
    out, err = capsys.readouterr()
    assert code == EXIT_INPUT, err
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].strip(), err
    assert lines[0].startswith(f"{prog}: error:"), err
    assert named in lines[0], err
    assert "Traceback" not in err
    assert took < 5.0, f"{took:.1f} s"
    # Nothing was written where a path was refused or anywhere else.
    assert not (tmp_path / "gains.txt").exists()
    assert sorted(p.name for p in paths.folder.iterdir()) == []


def test_the_cases_cover_every_tool_many_times():
    progs = [c[0] for c in CASES]
    assert len(CASES) >= 50
    assert all(progs.count(p) >= 10 for p in MODULES)


# --- What a good command line does ------------------------------------------------------


def _fake_tuning(monkeypatch, seen, history=True):
    """tune and evaluate that return at once, recording their arguments."""

    def tune(*args, **kwargs):
        seen["tune"] = (args, kwargs)
        rows = [{"step": 0, "cost": 1.0, "terms": {}, "wall_s": 0.0}] if history else []
        return TuningResult(default_design(), default_design(), rows, [])

    def evaluate(scenario, designs, *args, **kwargs):
        seen["evaluate"] = (args, kwargs)
        terms = {"energy": 1.0, "position": 1.0, "heading": 1.0, "thrust_rate": 1.0}
        return {name: {"cost": 1.0, "terms": terms, "per_member": [1.0]} for name in designs}

    monkeypatch.setattr(tune_dp, "tune", tune)
    monkeypatch.setattr(tune_dp, "evaluate", evaluate)


def test_a_good_tune_dp_run_writes_the_gains_file_whole(tmp_path, monkeypatch, capsys):
    seen = {}
    _fake_tuning(monkeypatch, seen)
    out = tmp_path / "new" / "dp.json"
    assert run_command("tune_dp", tune_dp.main, ["--out", str(out), "--iterations", "3"]) == 0
    assert f"wrote {out}" in capsys.readouterr().out
    load_gains(out, tune_dp.TP)  # a whole file, readable
    assert sorted(p.name for p in out.parent.iterdir()) == ["dp.json"]
    args, kwargs = seen["tune"]
    assert args[3] == 300.0 and args[4] == 3 and kwargs["dt"] == tune_dp.DEFAULT_DT
    # --dt given is used; robust mode defaults to the loaded step.
    assert run_command("tune_dp", tune_dp.main, ["--out", str(out), "--dt", "0.03"]) == 0
    assert seen["tune"][1]["dt"] == 0.03
    assert run_command("tune_dp", tune_dp.main, ["--out", str(out), "--mode", "robust"]) == 0
    assert seen["tune"][1]["dt"] == tune_dp.LOADED_DT


@pytest.mark.parametrize("prog", ["tune_dp", "tune_crane"])
def test_the_tuners_take_their_members_to_the_cluster_of_workers(
    prog, tmp_path, monkeypatch, capsys
):
    seen = {}
    module = MODULES[prog]

    def tune(*args, **kwargs):
        seen["client"] = kwargs["client"]
        rows = [{"step": 0, "cost": 1.0, "terms": {}, "wall_s": 0.0}]
        design = default_design() if prog == "tune_dp" else default_crane_design()
        return TuningResult(design, design, rows, [])

    def evaluate(scenario, designs, *args, **kwargs):
        terms = {
            "energy": 1.0,
            "position": 1.0,
            "heading": 1.0,
            "thrust_rate": 1.0,
            "setpoint": 1.0,
            "tracking": 1.0,
            "torque_rate": 1.0,
        }
        return {name: {"cost": 1.0, "terms": terms, "per_member": [1.0]} for name in designs}

    class Client:
        pass

    opened = []

    def fake_cluster_client(workers=None, scheduler=None, cache_dir=None):
        import contextlib

        @contextlib.contextmanager
        def cm():
            opened.append((workers, scheduler))
            yield Client()

        return cm()

    monkeypatch.setattr(module, "tune", tune)
    monkeypatch.setattr(module, "evaluate", evaluate)
    monkeypatch.setattr(cluster, "cluster_client", fake_cluster_client)
    monkeypatch.setattr(cluster, "worker_count", lambda client: 1)
    out = tmp_path / "gains.json"
    assert run_command(prog, module.main, ["--out", str(out), "--workers", "1"]) == 0
    assert isinstance(seen["client"], Client) and opened == [(1, None)]
    assert "members on a local cluster of 1 Dask worker" in capsys.readouterr().out
    # Without --workers or --scheduler, the tuning runs here.
    assert run_command(prog, module.main, ["--out", str(out)]) == 0
    assert seen["client"] is None and len(opened) == 1


def test_a_failed_gains_write_leaves_no_partial_file(tmp_path, monkeypatch, capsys):
    _fake_tuning(monkeypatch, {})
    out = tmp_path / "dp.json"

    def full_disk(self, *args, **kwargs):
        raise OSError(28, "No space left on device", str(self))

    monkeypatch.setattr(pathlib.Path, "write_text", full_disk)
    assert run_command("tune_dp", tune_dp.main, ["--out", str(out)]) == EXIT_INPUT
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "No space left on device" in err
    assert list(tmp_path.iterdir()) == []  # neither the file nor its temporary


def test_a_failed_tuning_is_exit_3(tmp_path, monkeypatch, capsys):
    _fake_tuning(monkeypatch, {}, history=False)
    out = tmp_path / "dp.json"
    assert run_command("tune_dp", tune_dp.main, ["--out", str(out)]) == EXIT_SOLVE
    err = capsys.readouterr().err
    assert err.startswith("tune_dp: error: the solve failed:") and err.count("\n") == 1
    assert not out.exists()


def test_an_interrupt_is_exit_130_and_a_bug_keeps_its_traceback(tmp_path, monkeypatch, capsys):
    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(tune_dp, "tune", interrupted)
    argv = ["--out", str(tmp_path / "dp.json")]
    assert run_command("tune_dp", tune_dp.main, argv) == EXIT_INTERRUPTED
    assert capsys.readouterr().err == "tune_dp: interrupted (SIGINT)\n"

    def bug(*args, **kwargs):
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(tune_dp, "tune", bug)
    with pytest.raises(ZeroDivisionError):
        run_command("tune_dp", tune_dp.main, argv)


def _fake_study(client, grid, config, store=None, resume=False, **_):
    """run_study at once: every member inside the limits, stored as a real study's."""
    assert wetted_surface(config.scenario.model) in ("bottom", "hull")
    n = len(grid["seed"])
    if not resume:
        store.start(grid, config)
    stats = {
        **grid,
        "max_roll_deg": np.full(n, 1.0),
        "max_tension_kn": np.full(n, 900.0),
        "p95_tension_kn": np.full(n, 800.0),
        "max_footprint_m": np.full(n, 0.5),
        "p95_footprint_m": np.full(n, 0.4),
        "energy_kwh": np.ones(n),
        "min_tension_kn": np.full(n, 700.0),
        "dynamic_amplification": np.full(n, 1.05),
        "slack_events": np.zeros(n),
        "steps": np.full(n, 10),
        "ok": np.ones(n, bool),
        "reason": np.full(n, "", dtype=object),
    }
    for i in range(n):
        store.write({"index": i, **{k: np.asarray(v[i]).item() for k, v in stats.items()}}, config)
    info = {
        "members": n,
        "computed": n,
        "resumed": 0,
        "failed": 0,
        "workers": 1,
        "chunk": config.chunk,
        "startup_time_s": 1.0,
        "wall_time_s": 1.0,
        "compile_time_s": 0.0,
        "aggregate_real_time_factor": 1.0,
        "jax": "x",
        "backend": "cpu",
    }
    return stats, info


class _FakeClient:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


def test_monte_carlo_lists_exactly_the_files_it_leaves(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(monte_carlo, "run_study", _fake_study)
    monkeypatch.setattr(monte_carlo, "cluster_client", lambda *a, **k: _FakeClient())
    monkeypatch.setattr(monte_carlo, "worker_count", lambda client: 1)
    out = tmp_path / "mc"
    argv = ["--seeds", "0", "1", "--hs", "1", "--tp", "8", "--relative", "0", "--out", str(out)]
    for again in ([], ["--overwrite"]):  # the second run replaces the first one's folder
        assert run_command("monte_carlo", monte_carlo.main, [*argv, *again]) == 0
        printed = capsys.readouterr().out.splitlines()[-1]
        assert printed.startswith("wrote ")
        files, members = printed.removeprefix("wrote ").split("; ")
        listed = sorted(files.split(", "))
        present = sorted(
            str(p) for p in out.rglob("*") if p.is_file() and not p.name.startswith(".")
        )
        member_files = [p for p in present if p.startswith(str(out / "members") + "/")]
        assert listed == [p for p in present if p not in member_files] and len(listed) == 6
        assert members == f"2 member files in {out / 'members'}" and len(member_files) == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mc"]  # no temporaries left


def test_an_unreachable_scheduler_is_one_line_and_exit_2_within_seconds(tmp_path, capsys):
    argv = ["--scheduler", "tcp://127.0.0.1:9", "--out", str(tmp_path / "mc")]
    tick = time.perf_counter()
    code = run_command("monte_carlo", monte_carlo.main, argv)
    took = time.perf_counter() - tick
    err = capsys.readouterr().err
    assert code == EXIT_INPUT and err.count("\n") == 1, err
    assert err.startswith("monte_carlo: error: --scheduler tcp://127.0.0.1:9: no Dask scheduler")
    assert took < 10.0, f"{took:.1f} s"
    assert not (tmp_path / "mc").exists()


def test_tune_dp_evaluate_reads_the_files_first_and_uses_dt(tmp_path, monkeypatch, capsys):
    seen = {}
    _fake_tuning(monkeypatch, seen)
    good = _gains_file(tmp_path, "eval-good")
    argv = ["--evaluate", str(good), "--heldout-seeds", "0", "--cases", "loaded", "--dt", "0.01"]
    assert run_command("tune_dp", tune_dp.main, argv) == 0
    args, kwargs = seen["evaluate"]
    assert args[1] == [0] and kwargs["dt"] == 0.01  # only held-out seeds: 0 may repeat --seeds
    assert str(good) in capsys.readouterr().out


# --- The commands of `vesselsim` -------------------------------------------------------------


def test_python_dash_m_stays_an_alias_of_the_vesselsim_command():
    """`python -m tuning.monte_carlo` and `vesselsim monte-carlo` refuse the same bad
    option with the same one line (each under its own name), exit 2."""
    runs = {
        "python -m tuning.monte_carlo": [sys.executable, "-m", "tuning.monte_carlo", "--hs", "-1"],
        "vesselsim monte-carlo": [sys.executable, "-m", "vesselsim", "monte-carlo", "--hs", "-1"],
    }
    lines = {}
    for prog, argv in runs.items():
        done = subprocess.run(argv, capture_output=True, text=True, timeout=120)
        assert done.returncode == EXIT_INPUT, done.stderr
        assert done.stderr.count("\n") == 1, done.stderr
        lines[prog] = done.stderr.strip()
    message = "error: --hs must be finite and in [0, 30] m, got -1.0"
    assert lines == {prog: f"{prog}: {message}" for prog in runs}  # each as typed


def test_the_parsers_numbers_are_the_modules():
    """tuning.commands repeats a few of the modules' numbers so that --help imports no
    model; they must agree."""
    from tuning import commands, cost, members, scenarios, slurm, tune_ahc

    assert commands.MODES == tuple(scenarios.MODES) and commands.CASES == scenarios.CASES
    assert commands.TUNE_DP == {
        "dt_max": tune_dp.DT_MAX,
        "max_fixed_steps": tune_dp.MAX_FIXED_STEPS,
        "loaded_dt": tune_dp.LOADED_DT,
        "default_dt": cost.DEFAULT_DT,
    }
    assert commands.TUNE_CRANE == {
        "horizon": tune_crane.DEFAULT_HORIZON,
        "default_dt": tune_crane.DEFAULT_DT,
        "dt_max": tune_crane.DT_MAX,
        "max_fixed_steps": tune_crane.MAX_FIXED_STEPS,
    }
    assert commands.TUNE_AHC == {
        "horizon": tune_ahc.DEFAULT_HORIZON,
        "settle": tune_ahc.DEFAULT_SETTLE,
        "min_window": tune_ahc.MIN_WINDOW,
        "default_dt": tune_ahc.DEFAULT_DT,
        "dt_max": tune_ahc.DT_MAX,
        "max_fixed_steps": tune_ahc.MAX_FIXED_STEPS,
        "power_weight": tune_ahc.AHCWeights().power,
        "power_weight_max": tune_ahc.POWER_WEIGHT_MAX,
        "hs_min": tune_ahc.HS_MIN,
    }
    assert commands.IDENTIFY == {
        "columns": identify.COLUMNS,
        "groups": identify.GROUPS,
        "duration": identify.DURATION_RANGE,
        "max_data_bytes": identify.MAX_DATA_BYTES,
    }
    assert commands.MONTE_CARLO == {
        "chunk": monte_carlo.CHUNK,
        "chunk_max": monte_carlo.CHUNK_MAX,
        "roll_limit_min": monte_carlo.ROLL_LIMIT_MIN,
        "roll_limit_max": monte_carlo.ROLL_LIMIT_MAX,
        "tension_limit_min": monte_carlo.TENSION_LIMIT_MIN,
        "tension_limit_max": monte_carlo.TENSION_LIMIT_MAX,
        "footprint_limit_min": monte_carlo.FOOTPRINT_LIMIT_MIN,
        "footprint_limit_max": monte_carlo.FOOTPRINT_LIMIT_MAX,
        "depth_min": monte_carlo.DEPTH_MIN,
        "depth_max": monte_carlo.DEPTH_MAX,
        "speed_min": monte_carlo.SPEED_MIN,
        "scenarios": members.SCENARIOS,
    }
    assert slurm.build_parser().parse_args([]).walltime == slurm.WALLTIME
    # The Monte Carlo's --wetted offers the reference model's surfaces.
    from vesselsim.reference import WETTED

    wetted = next(a for a in monte_carlo.build_parser()._actions if a.dest == "wetted")
    assert tuple(wetted.choices) == WETTED
