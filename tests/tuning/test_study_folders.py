"""A Monte Carlo study's folder: never lost, never mixed with another, its member files
carrying their own check, and the tuning commands' messages under the command as typed.

No member is solved: `solve_members` is a stub that makes each member's record from its
grid values at once (and, on request, stops the run after a few members the way Ctrl-C
does), and the study runs in this process (`run_study` with no cluster). What is real is
the folder logic: the claim, the refusal, the staging folder of `--overwrite`, the member
files and their checks, the results.
"""

import errno
import hashlib
import json
import math
import os
import pathlib

import numpy as np
import pytest

from tuning import commands, members, monte_carlo
from tuning.members import GRID_COLUMNS, STATS, StudyConfig
from tuning.study_store import CHECK, MemberStore
from vesselsim import cli, outputs
from vesselsim.reference import reference_scenario
from vesselsim.user_input import EXIT_INPUT, EXIT_INTERRUPTED, run_command

# Four members, one a task: seeds 0, 1 × Hs 1, 2 m; short, so the results stay small.
GRID = ["--seeds", "0", "1", "--hs", "1", "2", "--tp", "8", "--relative", "0"]
QUICK = ["--horizon", "20", "--settle", "5", "--chunk", "1"]
#: Hs of a member the stub fails (its statistics NaN), where a test asks for one.
FAILING_HS = 2.0


class Solver:
    """The stub of `solve_members`: a record from each member's grid values; after
    `stop_after` members, Ctrl-C (KeyboardInterrupt) instead; `fail` makes the members of
    Hs `FAILING_HS` fail. `solved` lists the indices it computed."""

    def __init__(self):
        self.solved: list[int] = []
        self.stop_after: int | None = None
        self.fail = False

    def __call__(self, config, chunk, prog=None):
        records = []
        for member in chunk:
            if self.stop_after is not None and len(self.solved) >= self.stop_after:
                raise KeyboardInterrupt
            self.solved.append(member["index"])
            records.append(self.record(member))
        return records

    def record(self, member) -> dict:
        failed = self.fail and member["hs"] == FAILING_HS
        value = member["hs"] + member["seed"] / 10.0
        record = {"index": member["index"], **{c: member[c] for c in GRID_COLUMNS}}
        record.update({k: math.nan if failed else value for k in STATS})
        reason = "solver: the maximum number of solver steps was reached" if failed else ""
        record.update(steps=10, ok=not failed, reason=reason)
        record.update(wall_s=0.01, compile_s=0.0, pid=1, backend="cpu")
        return record


class _NoCluster:
    """`cluster_client`'s stand-in: the study runs in this process (client None)."""

    def __enter__(self):
        return None

    def __exit__(self, *exc):
        return False


@pytest.fixture
def solver(monkeypatch):
    stub = Solver()
    monkeypatch.setattr(monte_carlo, "solve_members", stub)
    monkeypatch.setattr(monte_carlo, "cluster_client", lambda *a, **k: _NoCluster())
    monkeypatch.setattr(monte_carlo, "enable_compilation_cache", lambda: None)
    return stub


def vesselsim(*argv) -> tuple[int, str]:
    """`vesselsim monte-carlo ARGV` in this process, as the installed command runs it
    (`vesselsim.cli.run`); its exit code and stderr. Its claim of --out ends with it, as
    a process's would."""
    import sys
    from io import StringIO

    err, before = StringIO(), sys.stderr
    sys.stderr = err
    try:
        code = cli.run(["monte-carlo", *argv])
    finally:
        sys.stderr = before
    for folder in outputs.claimed():
        outputs.release(folder)
    return code, err.getvalue()


def hashes(folder: pathlib.Path) -> dict[str, str]:
    """{relative path: sha256} of every file in `folder`."""
    return {
        p.relative_to(folder).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


def beside(folder: pathlib.Path) -> list[str]:
    """What lies beside `folder` in its parent (a staging folder or lock left behind)."""
    return sorted(p.name for p in folder.parent.iterdir())


def test_a_new_study_over_a_finished_one_is_refused_and_changes_nothing(tmp_path, solver):
    out = tmp_path / "mc"
    assert vesselsim(*GRID, *QUICK, "--out", str(out))[0] == 0
    before = hashes(out)
    solver.solved.clear()
    code, err = vesselsim("--seeds", "5", "--hs", "1", "--tp", "8", *QUICK, "--out", str(out))
    assert code == EXIT_INPUT and err.count("\n") == 1, err
    assert err.startswith(
        f"vesselsim monte-carlo: error: --out {str(out)!r} holds a study of 4 members "
        "(4 finished); give --resume to go on with it (same grid), --overwrite to replace "
        "it, or another folder"
    ), err
    assert hashes(out) == before and solver.solved == []
    assert beside(out) == ["mc"]


def test_an_interrupted_overwrite_leaves_the_earlier_study_and_a_whole_one_replaces_it(
    tmp_path, solver
):
    out = tmp_path / "mc"
    assert vesselsim(*GRID, *QUICK, "--out", str(out))[0] == 0
    before = hashes(out)
    new = ["--seeds", "7", "--hs", "1", "--tp", "8", "10", "--relative", "0", *QUICK]
    solver.stop_after = len(solver.solved) + 1  # Ctrl-C after one of the new members
    code, err = vesselsim(*new, "--overwrite", "--out", str(out))
    assert code == EXIT_INTERRUPTED, err
    assert hashes(out) == before  # byte for byte the earlier study
    assert beside(out) == ["mc"]  # no staging folder, no lock left
    solver.stop_after = None
    assert vesselsim(*new, "--overwrite", "--out", str(out))[0] == 0
    after = hashes(out)
    study = json.loads((out / "study.json").read_text())
    assert study["grid"]["seed"] == [7, 7] and study["grid"]["tp"] == [8.0, 10.0]
    # Replaced as a set: only the new study's members, results of the new study alone.
    assert sorted(p for p in after if p.startswith("members/")) == [
        "members/000000.json",
        "members/000001.json",
    ]
    assert json.loads((out / "summary.json").read_text())["members"] == 2
    assert beside(out) == ["mc"]


def test_an_interrupted_resume_keeps_every_earlier_member_byte_for_byte(tmp_path, solver):
    out = tmp_path / "mc"
    solver.stop_after = 2
    assert vesselsim(*GRID, *QUICK, "--out", str(out))[0] == EXIT_INTERRUPTED
    first = {k: v for k, v in hashes(out).items() if k.startswith("members/")}
    assert len(first) == 2
    # Written in place, the folder the study's from its first file: resumable.
    assert outputs.written_files(out) == ["study.json", "members/"]
    # Without --resume the interrupted study is refused, not mixed with a new one.
    code, err = vesselsim(*GRID, *QUICK, "--out", str(out))
    assert code == EXIT_INPUT and "holds a study of 4 members (2 finished)" in err, err
    solver.stop_after = 3
    assert vesselsim(*GRID, *QUICK, "--resume", "--out", str(out))[0] == EXIT_INTERRUPTED
    second = hashes(out)
    assert all(second[k] == v for k, v in first.items())
    assert len([k for k in second if k.startswith("members/")]) == 3
    solver.stop_after = None
    code, err = vesselsim(*GRID, *QUICK, "--resume", "--out", str(out))
    assert code == 0 and "did not match" not in err, err
    done = hashes(out)
    assert all(done[k] == v for k, v in second.items() if k.startswith("members/"))
    assert sorted(solver.solved) == [0, 1, 2, 3]  # each member computed once
    summary = json.loads((out / "summary.json").read_text())
    assert (summary["computed"], summary["resumed"]) == (1, 3)


def test_a_member_file_that_does_not_match_its_check_is_computed_again(tmp_path, solver):
    out = tmp_path / "mc"
    assert vesselsim(*GRID, *QUICK, "--out", str(out))[0] == 0
    kept = hashes(out)
    store = MemberStore(out)
    edited = json.loads(store.path(1).read_text())
    edited["max_roll_deg"] += 0.5  # a false value, the file still valid JSON
    store.path(1).write_text(json.dumps(edited) + "\n")
    store.path(2).write_text(store.path(2).read_text()[:40])  # truncated
    old_format = json.loads(store.path(3).read_text())
    del old_format[CHECK]  # a file of the format before the check
    store.path(3).write_text(json.dumps(old_format) + "\n")
    solver.solved.clear()
    code, err = vesselsim(*GRID, *QUICK, "--resume", "--out", str(out))
    assert code == 0, err
    assert (
        f"vesselsim monte-carlo: warning: 3 member files in {str(out / 'members')} did not "
        "match their check" in err
    ), err
    assert sorted(solver.solved) == [1, 2, 3]
    after = hashes(out)
    for i in range(4):  # the computed members are the true ones again
        name = f"members/{i:06d}.json"
        assert after[name] == kept[name], name
    assert json.loads((out / "summary.json").read_text())["mismatched"] == 3


def test_every_json_file_of_a_study_with_a_failed_member_is_strict(tmp_path, solver):
    solver.fail = True
    out = tmp_path / "mc"
    # A steep sea run anyway (--force) warns under the command's name too.
    steep = ["--hs", "1", "2", "--tp", "4", "--relative", "0", "--seeds", "0", "--force"]
    code, err = vesselsim(*steep, *QUICK, "--out", str(out))
    assert code == 0, err
    warnings = [line for line in err.splitlines() if "warning" in line]  # not the bar
    assert len(warnings) == 2, err
    assert all(w.startswith("vesselsim monte-carlo: warning: ") for w in warnings), err
    assert "--hs 2 m, --tp 4 s: the sea is too steep" in warnings[0], err
    assert "1 member failed (solver: " in warnings[1], err

    def refuse(word):
        raise AssertionError(f"{word} in a JSON file")

    files = sorted(out.rglob("*.json"))
    assert len(files) == 4  # study.json, summary.json, two members
    for path in files:
        json.loads(path.read_text(), parse_constant=refuse)
    failed = json.loads(MemberStore(out).path(1).read_text())
    assert failed["ok"] is False and failed["max_roll_deg"] is None
    # Read back, the nulls match the member's check: a resume computes nothing again.
    solver.solved.clear()
    code, err = vesselsim(*steep, *QUICK, "--resume", "--out", str(out))
    assert code == 0 and solver.solved == [] and "did not match" not in err, err
    summary = json.loads((out / "summary.json").read_text(), parse_constant=refuse)
    assert summary["failed"] == 1 and summary["resumed"] == 2


def test_a_study_that_does_not_fit_on_the_disk_is_refused_up_front(tmp_path, solver, monkeypatch):
    import collections

    usage = collections.namedtuple("usage", "total used free")
    monkeypatch.setattr(outputs.shutil, "disk_usage", lambda path: usage(2**30, 2**30, 2**20))
    out = tmp_path / "mc"
    code, err = vesselsim(*GRID, *QUICK, "--series", "--out", str(out))
    assert code == EXIT_INPUT and err.count("\n") == 1, err
    assert err.startswith(f"vesselsim monte-carlo: error: --out {str(out)!r}: 1.0 MiB free"), err
    assert solver.solved == [] and not out.exists()


def test_a_new_study_never_deletes_another_ones_members(tmp_path, solver):
    out = tmp_path / "mc"
    assert vesselsim(*GRID, *QUICK, "--out", str(out))[0] == 0
    before = hashes(out)
    config = StudyConfig(reference_scenario(manoeuvre=False), 20.0, 5.0, 1)
    grid = monte_carlo.sea_grid((9,), (1.0,), (8.0,), (0.0,))
    with pytest.raises(ValueError, match="holds a study of 4 members"):
        MemberStore(out).start(grid, config)
    assert hashes(out) == before


def test_a_changed_series_file_fails_its_members_check(tmp_path):
    config = StudyConfig(reference_scenario(manoeuvre=False), 20.0, 5.0, 1, series=True)
    grid = monte_carlo.sea_grid((0,), (1.0,), (8.0,), (0.0,))
    store = MemberStore(tmp_path / "mc")
    store.start(grid, config)
    record = Solver().record(monte_carlo._members(grid, [0])[0])
    samples = len(np.arange(0.0, config.horizon + config.dt / 2, config.dt))
    record["series"] = {k: np.linspace(0.0, 1.0, samples) for k in members.SERIES}
    store.write(record, config)
    assert sorted(store.finished(grid, config)) == [0]
    nc = store.path(0).with_suffix(".nc")
    nc.write_bytes(nc.read_bytes() + b"\0")
    assert store.check_members(grid, config) == ({}, [0])


@pytest.mark.parametrize(
    "command, argv, named",
    [
        ("tune-dp", ["--iterations", "0"], "--iterations"),
        ("tune-crane", ["--dt", "0"], "--dt"),
        ("tune-ahc", ["--dt", "0"], "--dt"),
        ("identify", ["--duration", "10"], "--duration"),
        ("monte-carlo", ["--chunk", "0"], "--chunk"),
        ("monte-carlo", ["--resume", "--overwrite"], "--resume and --overwrite"),
        ("slurm", ["--jobs", "0"], "--jobs"),
    ],
)
def test_a_tuning_commands_error_names_the_command_as_typed(command, argv, named, capsys):
    assert cli.run([command, *argv]) == EXIT_INPUT
    err = capsys.readouterr().err
    assert err.startswith(f"vesselsim {command}: error: {named}") and err.count("\n") == 1, err
    module = command.replace("-", "_")
    typed = f"python -m tuning.{module}"
    main = __import__(f"tuning.{module}", fromlist=["main"]).main
    assert run_command(typed, main, argv) == EXIT_INPUT
    err = capsys.readouterr().err
    assert err.startswith(f"{typed}: error: {named}"), err


def test_the_parsers_record_the_command_as_typed():
    assert monte_carlo.build_parser().parse_args([]).typed_as == "python -m tuning.monte_carlo"
    args = cli.build_parser().parse_args(["monte-carlo"])
    assert args.typed_as == "vesselsim monte-carlo"


def test_a_program_cache_that_cannot_be_written_warns_once_and_goes_on(monkeypatch, capsys):
    def full_disk(*args):
        raise OSError(errno.ENOSPC, "No space left on device", "cache/programs/x.pkl")

    monkeypatch.setattr(members, "_stored_chunk_stats", full_disk)
    monkeypatch.setattr(members, "_jitted_chunk_stats", lambda *args: ("solved", len(args)))
    monkeypatch.setattr(members, "_store_failed", [])
    with commands.running_as("vesselsim monte-carlo"):
        assert members.chunk_stats(1, 2) == ("solved", 2)
        assert members.chunk_stats(3, 4) == ("solved", 2)
    err = capsys.readouterr().err
    assert err == (
        "vesselsim monte-carlo: warning: the compiled-program cache 'cache/programs/x.pkl' "
        "cannot be written (No space left on device); going on without it\n"
    )


def test_a_workers_compilation_cache_that_fills_up_is_one_warning(monkeypatch, capsys):
    """JAX warns once per kernel whose cache entry it cannot write; a worker shows one
    line for them all (`tuning.cluster.one_cache_warning`), other warnings as before."""
    import warnings

    from tuning import cluster
    from vesselsim import user_input

    monkeypatch.setattr(user_input, "_SAID", set())
    full = "OSError: [Errno 28] No space left on device"
    with warnings.catch_warnings(record=True) as others, commands.running_as("vesselsim mc"):
        warnings.simplefilter("always")
        cluster.one_cache_warning("cache-dir")
        for kernel in ("jit_a", "jit_b", "jit_c"):
            entry = f"Error writing persistent compilation cache entry for '{kernel}': {full}"
            warnings.warn(entry, stacklevel=1)
        warnings.warn("something else", stacklevel=1)
    err = capsys.readouterr().err
    assert err == (
        "vesselsim mc: warning: the compilation cache 'cache-dir' cannot be written "
        f"({full}); worker process {os.getpid()} goes on without storing to it\n"
    )
    assert [str(w.message) for w in others] == ["something else"]
