"""Output folders (`vesselsim.outputs`): ownership only by manifest, one run per folder at
a time, a dead run's leftovers swept, a full disk refused up front or reported naming
--out with the earlier outputs intact, and a compilation cache that cannot be written
costing only the cache.

Processes that hold a folder run as `sys.executable -c` subprocesses; a real 1 MiB tmpfs
(in a private mount namespace, `unshare`) where the sandbox allows it.
"""

import errno
import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
import warnings

import pytest

from vesselsim import cli, compilation_cache, outputs
from vesselsim import user_input as ui


@pytest.fixture(autouse=True)
def _messages(monkeypatch):
    """Each test starts with the messages' prefix and once-only warnings unset."""
    monkeypatch.setattr(ui, "_PROG", ["vesselsim"])
    monkeypatch.setattr(ui, "_SAID", set())


def _sums(folder) -> dict[str, str]:
    """sha256 of every file under `folder`, by relative path."""
    return {
        p.relative_to(folder).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


def _earlier_run(folder, files=None) -> dict[str, str]:
    """An earlier run's outputs in `folder` (with their manifest); their checksums."""
    files = files or {"results.nc": b"\x89HDF" + b"x" * 4000, "summary.json": b"{}\n"}
    with outputs.replaced_folder("--out", folder) as tmp:
        for name, data in files.items():
            (tmp / name).parent.mkdir(parents=True, exist_ok=True)
            (tmp / name).write_bytes(data)
    return _sums(folder)


def _beside(folder) -> list[str]:
    """What lies beside `folder` in its parent: staging, set-aside and lock files."""
    return sorted(p.name for p in folder.parent.iterdir() if p.name.startswith(f".{folder.name}"))


def _fail_if_built(monkeypatch):
    def built(*args, **kwargs):
        raise AssertionError("a model was built before the output folder was refused")

    for name in ("case_study_scenario", "lowering_scenario", "_dp_scenario", "run_demo"):
        monkeypatch.setattr(cli, name, built)


# --- Ownership ---------------------------------------------------------------------------------


def test_the_users_files_are_refused_named_and_kept(tmp_path, monkeypatch, capsys):
    """A folder holding the user's report.md, summary.json and figure (names a run also
    writes) and no manifest: refused up front, every file kept byte for byte."""
    mine = tmp_path / "mine"
    (mine / "notes").mkdir(parents=True)
    for name in ("report.md", "summary.json", "fig_holiday.png", "notes/todo.txt"):
        (mine / name).write_text(f"the user's {name}")
    before = _sums(mine)
    _fail_if_built(monkeypatch)
    for command in ("lowering", "case-study", "station-keeping", "manoeuvre"):
        code = cli.run([command, "--out", str(mine)])
        err = capsys.readouterr().err
        assert code == ui.EXIT_INPUT, err
        assert err.count("\n") == 1, err
        assert err.startswith(f"vesselsim {command}: error: --out {str(mine)!r} holds 4 files")
        assert "fig_holiday.png, notes/todo.txt, report.md and 1 more" in err
        assert "left untouched" in err
    assert _sums(mine) == before
    assert _beside(mine) == []  # no lock, no staging folder left


def test_a_manifest_owned_folder_is_replaced_as_a_set(tmp_path):
    out = tmp_path / "out"
    _earlier_run(out, {"results.nc": b"1", "fig1.png": b"2", "sub/extra.json": b"3"})
    with outputs.replaced_folder("--out", out) as tmp:
        (tmp / "summary.json").write_text("new")
    assert _sums(out).keys() == {".vesselsim-outputs", "summary.json"}
    assert outputs.written_files(out) == ["summary.json"]
    assert _beside(out) == []


def test_a_subtree_entry_owns_everything_under_it_and_nothing_beside(tmp_path):
    out = tmp_path / "study"
    (out / "members" / "deep").mkdir(parents=True)
    (out / "members" / "a.json").write_text("1")
    (out / "members" / "deep" / "b.nc").write_text("2")
    (out / "study.json").write_text("3")
    outputs.write_manifest(out, ["members/", "study.json"])
    assert outputs.check_replaceable("--out", out) == out
    (out / "members.txt").write_text("the user's")  # "members" without the slash
    (out / "membersX").mkdir()
    with pytest.raises(ValueError, match=r"holds 2 files .*members\.txt, membersX/"):
        outputs.check_replaceable("--out", out)
    with pytest.raises(ValueError, match="relative paths"):
        outputs.write_manifest(out, ["../outside"])


def test_out_root_and_a_parent_that_is_a_file_are_refused_naming_out(tmp_path, monkeypatch, capsys):
    _fail_if_built(monkeypatch)
    assert cli.run(["case-study", "--out", "/"]) == ui.EXIT_INPUT
    err = capsys.readouterr().err
    assert err.startswith("vesselsim case-study: error: --out '/' is the root folder")
    assert "Permission denied" not in err and err.count("\n") == 1
    (tmp_path / "afile").write_text("x")
    assert cli.run(["lowering", "--out", str(tmp_path / "afile" / "out")]) == ui.EXIT_INPUT
    err = capsys.readouterr().err
    assert err.startswith("vesselsim lowering: error: --out") and "is a file" in err


# --- The lock of a run -------------------------------------------------------------------------

_HOLDER = """
    import sys, time
    from vesselsim import outputs
    outputs.claim("--out", sys.argv[1])
    print("claimed", flush=True)
    sys.stdin.readline()  # held until the test closes stdin, then a normal exit
"""


def _start(code: str, *argv, cwd) -> subprocess.Popen:
    proc = subprocess.Popen(
        [sys.executable, "-c", textwrap.dedent(code), *map(str, argv)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=cwd,
    )
    line = proc.stdout.readline()
    assert line.strip() in ("claimed", "between"), proc.stderr.read()
    return proc


def test_a_second_run_is_refused_naming_the_first_and_may_go_once_it_ends(tmp_path):
    out = tmp_path / "out"
    holder = _start(_HOLDER, out, cwd=tmp_path)
    try:
        record = json.loads((tmp_path / ".out.lock").read_text())
        assert record["pid"] == holder.pid
        with pytest.raises(ValueError) as refused:
            outputs.claim("--out", out)
        message = str(refused.value)
        assert message.startswith(f"--out {str(out)!r} is in use by another vesselsim run")
        assert f"process {holder.pid} on " in message and "UTC); wait for it to end" in message
    finally:
        holder.communicate("\n", timeout=30)
    assert holder.returncode == 0
    assert _beside(out) == []  # its lock went at its exit
    assert outputs.claim("--out", out) == out
    assert outputs.claim("--out", out) == out  # again in one process: nothing to do
    outputs.release(out)
    assert _beside(out) == []


_KILLED_IN_COMMIT = """
    import os, sys, time
    from vesselsim import outputs
    out = sys.argv[1]
    outputs.claim("--out", out)
    rename = os.rename

    def first_rename_then_hang(source, target):
        rename(source, target)  # the earlier folder set aside ...
        print("between", flush=True)
        time.sleep(600)  # ... and the new one never renamed in: SIGKILL comes here

    os.rename = first_rename_then_hang
    with outputs.replaced_folder("--out", out) as tmp:
        (tmp / "results.nc").write_bytes(b"the new run's, never committed")
"""


def test_a_killed_runs_lock_is_taken_over_and_its_leftovers_swept(tmp_path):
    """SIGKILL between the two renames of a commit: the folder is missing, its earlier
    contents set aside as .old, the new set staged as .partial, the lock file left. The
    next claim takes the lock, restores the folder and removes the rest."""
    out = tmp_path / "out"
    before = _earlier_run(out)
    killed = _start(_KILLED_IN_COMMIT, out, cwd=tmp_path)
    killed.send_signal(signal.SIGKILL)
    killed.wait(timeout=30)
    left = _beside(out)
    assert not out.exists()
    assert ".out.lock" in left
    assert any(n.endswith(".partial") for n in left) and any(n.endswith(".old") for n in left)
    assert outputs.claim("--out", out) == out
    assert _sums(out) == before
    assert _beside(out) == [".out.lock"]  # ours now
    assert json.loads((tmp_path / ".out.lock").read_text())["pid"] == os.getpid()
    outputs.release(out)
    assert _beside(out) == []


# --- Room on the disk ----------------------------------------------------------------------------


def _disk_full(*args, **kwargs):
    raise OSError(errno.ENOSPC, "No space left on device")


def test_a_full_output_disk_is_one_line_naming_out_and_the_file(tmp_path, capsys):
    out = tmp_path / "out"
    before = _earlier_run(out)

    def run(argv):
        with outputs.replaced_folder("--out", out) as tmp:
            (tmp / "results.nc").write_bytes(b"written")
            time.sleep(0.05)  # the file system's clock ticks: the figure is the newest file
            with open(tmp / "fig15_positions.png", "wb") as figure:
                figure.write(b"\x89PNG")
                _disk_full()  # as a library's write to an open file fails: no file name

    assert ui.run_command("vesselsim case-study", run, []) == ui.EXIT_INPUT
    err = capsys.readouterr().err
    assert err == (
        "vesselsim case-study: error: no space left on the device while writing "
        f"{str(out / 'fig15_positions.png')!r}; nothing was written to --out {str(out)!r}, "
        "its earlier contents are as they were\n"
    )
    assert _sums(out) == before
    assert _beside(out) == []


def test_too_little_free_space_is_refused_before_anything_is_built(tmp_path, monkeypatch, capsys):
    out = tmp_path / "out"
    _fail_if_built(monkeypatch)
    free = shutil.disk_usage(tmp_path)._replace(free=3 << 20)
    monkeypatch.setattr(outputs.shutil, "disk_usage", lambda path: free)
    assert cli.run(["case-study", "--duration", "3000", "--out", str(out)]) == ui.EXIT_INPUT
    err = capsys.readouterr().err
    assert err.startswith(f"vesselsim case-study: error: --out {str(out)!r}: 3.0 MiB free")
    assert "the run needs about" in err and err.count("\n") == 1
    assert not out.exists() and _beside(out) == []
    # The estimate: results.nc of 2 cases x 6001 samples x 100 values, 8 figures, x 2.
    assert cli.case_study_bytes(3000.0, 2) == 2 * (6001 * 200 * 8 + 9 * 2**20)
    assert cli.lowering_bytes(50.0, 5.0, float("nan"), 120.0) is None


def test_the_estimates_save_interval_and_settle_are_the_studies(tmp_path):
    from vesselsim.scenario import Solver
    from vesselsim.studies import dp_runs, lowering

    assert cli.SAVE_INTERVAL == Solver().dt == dp_runs.MANOEUVRE_DT
    assert cli.LOWERING_SETTLE == lowering.SETTLE


# --- The compilation cache ---------------------------------------------------------------------


def test_a_cache_that_cannot_be_written_is_one_warning_and_stays_off(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("VESSELSIM_CACHE_DIR", str(tmp_path / "cache"))
    fsync = os.fsync
    monkeypatch.setattr(cli.os, "fsync", _disk_full)
    ui.set_prog("vesselsim case-study")
    assert cli.enable_compilation_cache() is None
    assert capsys.readouterr().err == (
        f"vesselsim case-study: warning: the compilation cache {str(tmp_path / 'cache')!r} "
        "cannot be written (no space left on the device); this run compiles without it\n"
    )
    assert list((tmp_path / "cache").iterdir()) == []  # the probe went too
    monkeypatch.setattr(cli.os, "fsync", fsync)
    little = shutil.disk_usage(tmp_path)._replace(free=10 << 20)
    monkeypatch.setattr(shutil, "disk_usage", lambda path: little)
    assert cli.cache_unwritable(str(tmp_path / "cache")) == "10 MiB free, it needs 256 MiB"


def test_failed_cache_writes_during_a_run_are_one_warning_line(tmp_path, capsys):
    """JAX warns once per kernel whose cache entry fails to write; the run shows one line
    and goes on (`_one_cache_warning`), other warnings as before."""
    ui.set_prog("vesselsim lowering")
    passed_on = []
    with warnings.catch_warnings():
        warnings.simplefilter("default")
        warnings.showwarning = lambda message, *rest, **kw: passed_on.append(str(message))
        compilation_cache._one_cache_warning("the-cache")
        for i in range(200):
            warnings.warn(
                f"Error writing persistent compilation cache entry for 'jit_f{i}': OSError: "
                "[Errno 28] No space left on device: 'the-cache/x'",
                stacklevel=1,
            )
        warnings.warn("another warning", stacklevel=1)
    err = capsys.readouterr().err
    lines = err.splitlines()
    assert lines[0] == (
        "vesselsim lowering: warning: the compilation cache 'the-cache' cannot be written (no "
        "space left on the device); this run goes on without storing to it"
    )
    assert len(lines) == 1
    assert passed_on == ["another warning"]


_CACHE_FILLS = """
    import errno, json, os, sys
    import jax, jax.numpy as jnp
    from jax._src import lru_cache
    from vesselsim import cli, programs, user_input as ui

    ui.set_prog("vesselsim case-study")
    assert cli.enable_compilation_cache() == os.environ["VESSELSIM_CACHE_DIR"]

    def full(path):
        raise OSError(errno.ENOSPC, "No space left on device", str(path))

    # The disk fills after the start-up's check.
    lru_cache.LRUCache.put = lambda self, key, value: full(self.path / key)
    values = [float(jax.jit(lambda x, k=k: jnp.sin(x) * k)(1.0)) for k in range(5)]
    # A stored program's write fails alike, half written, and leaves no partial file.
    store = programs._store()
    write = type(store).write_bytes
    type(store).write_bytes = lambda self, data: (write(self, data[:10]), full(self))
    programs._store_blob(store, store / "p.pkl", b"x" * 100)
    print(json.dumps({"values": values, "left": sorted(os.listdir(store))}))
"""


def test_a_cache_disk_that_fills_during_the_run_costs_only_the_cache(tmp_path):
    env = dict(os.environ, VESSELSIM_CACHE_DIR=str(tmp_path / "cache"))
    done = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(_CACHE_FILLS)],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    out = json.loads(done.stdout.splitlines()[-1])
    assert out["values"] == pytest.approx([0.0, 0.841471, 1.682942, 2.524413, 3.365884], abs=1e-6)
    assert out["left"] == []
    assert done.stderr.splitlines() == [
        f"vesselsim case-study: warning: the compilation cache {str(tmp_path / 'cache')!r} "
        "cannot be written (no space left on the device); this run goes on without storing "
        "to it"
    ]


# --- A real full disk: a 1 MiB tmpfs -----------------------------------------------------------

_ON_TMPFS = """
    import json, sys, pathlib
    from vesselsim import cli, outputs, user_input as ui

    disk = pathlib.Path(sys.argv[1])
    out = disk / "out"
    with outputs.replaced_folder("--out", out) as tmp:
        (tmp / "summary.json").write_text("the earlier run")

    def big_run(argv):
        with outputs.replaced_folder("--out", out) as tmp:
            (tmp / "results.nc").write_bytes(b"x" * (2 << 20))  # 2 MiB on a 1 MiB disk
        return 0

    code = ui.run_command("vesselsim case-study", big_run, [])
    try:
        outputs.check_free_space("--out", out, 10 << 20)
        space = None
    except ValueError as err:
        space = str(err)
    ui.set_prog("vesselsim case-study")
    cache = cli.enable_compilation_cache()
    print(json.dumps({"code": code, "space": space, "cache": cache,
                      "left": sorted(p.name for p in disk.iterdir()),
                      "summary": (out / "summary.json").read_text()}))
"""


def _tmpfs_allowed(tmp_path) -> bool:
    probe = tmp_path / "probe"
    probe.mkdir()
    try:
        done = subprocess.run(
            ["unshare", "-Urm", "sh", "-c", f"mount -t tmpfs -o size=1m tmpfs '{probe}'"],
            capture_output=True,
            timeout=30,
        )
    except (OSError, subprocess.TimeoutExpired):
        return False
    finally:
        probe.rmdir()
    return done.returncode == 0


def test_a_real_full_disk(tmp_path):
    if not _tmpfs_allowed(tmp_path):
        pytest.skip("this sandbox cannot mount a tmpfs (unshare -Urm, mount -t tmpfs)")
    disk = tmp_path / "disk"
    disk.mkdir()
    script = tmp_path / "on_tmpfs.py"
    script.write_text(textwrap.dedent(_ON_TMPFS))
    env = dict(os.environ, VESSELSIM_CACHE_DIR=str(disk / "cache"))
    mount = (
        f"mount -t tmpfs -o size=1m tmpfs '{disk}' && exec '{sys.executable}' '{script}' '{disk}'"
    )
    done = subprocess.run(
        ["unshare", "-Urm", "sh", "-c", mount], env=env, capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr
    out = json.loads(done.stdout.splitlines()[-1])
    assert out["code"] == ui.EXIT_INPUT
    assert out["summary"] == "the earlier run"
    assert out["left"] == ["cache", "out"]  # no staging folder, no lock
    assert "--out" in out["space"] and "MiB free on its disk" in out["space"]
    assert out["cache"] is None
    lines = done.stderr.splitlines()
    assert lines[0] == (
        "vesselsim case-study: error: no space left on the device while writing "
        f"{str(disk / 'out' / 'results.nc')!r}; nothing was written to --out "
        f"{str(disk / 'out')!r}, its earlier contents are as they were"
    )
    assert lines[1].startswith("vesselsim case-study: warning: the compilation cache")
    assert "MiB free, it needs 256 MiB); this run compiles without it" in lines[1]
    assert len(lines) == 2
    assert list(disk.iterdir()) == []  # the tmpfs went with its namespace
