"""SIGINT and SIGTERM at any moment of a command: exit 130 or 143, one line on stderr and
no traceback, no partial folder or lock file beside --out, its earlier contents intact;
a signal during a commit waits for it, leaving the complete new folder.

Each case is a subprocess: `python -m vesselsim case-study` signalled from its start-up
(imports) to its model build, and a small script that writes through
`vesselsim.outputs.replaced_folder` under `run_command(..., interrupt=True)`, signalled
while it writes and while it commits.
"""

import hashlib
import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from vesselsim import outputs
from vesselsim import user_input as ui

CODES = {signal.SIGINT: ui.EXIT_INTERRUPTED, signal.SIGTERM: ui.EXIT_TERMINATED}


def _sums(folder) -> dict[str, str]:
    """sha256 of every file under `folder`, by relative path."""
    return {
        p.relative_to(folder).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


def _earlier_run(folder) -> dict[str, str]:
    """An earlier run's outputs in `folder`, with their manifest; their checksums."""
    with outputs.replaced_folder("--out", folder) as tmp:
        (tmp / "results.nc").write_bytes(b"\x89HDF" + os.urandom(4000))
        (tmp / "summary.json").write_text('{"earlier": true}\n')
    return _sums(folder)


def _beside(folder) -> list[str]:
    """Staging (.partial), set-aside (.old) and lock files beside `folder`."""
    return sorted(p.name for p in folder.parent.iterdir() if p.name.startswith(f".{folder.name}."))


def _signalled(argv, signum, at: float, cwd, env=None, marker=None):
    """Run `argv`, send `signum` `at` s after the start (or after `marker` appears);
    (exit code, stderr)."""
    proc = subprocess.Popen(
        argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, cwd=cwd, env=env
    )
    start = time.monotonic()
    try:
        if marker is not None:
            while not marker.exists():
                assert proc.poll() is None, proc.stderr.read()
                assert time.monotonic() - start < 60, "the marker never appeared"
                time.sleep(0.01)
        time.sleep(max(0.0, start + at - time.monotonic()) if marker is None else at)
        proc.send_signal(signum)
        _, err = proc.communicate(timeout=30)
    finally:
        proc.kill()
    return proc.returncode, err


def _interpreter_start(cwd) -> float:
    """The bare interpreter's start-up here and now [s] (`python -c pass`, site included):
    a signal inside it comes before any code of vesselsim's can run, and a busy machine
    (the test run's other workers) stretches it."""
    times = []
    for _ in range(3):
        tick = time.monotonic()
        subprocess.run([sys.executable, "-c", "pass"], check=True, cwd=cwd)
        times.append(time.monotonic() - tick)
    return max(times)


@pytest.mark.parametrize("at", [0.2, 0.5, 1.0, 5.0])
def test_case_study_signalled_at_any_moment(at, tmp_path):
    """From the imports (0.2 s after the interpreter's own start-up) to the model's build
    (5 s): SIGINT and SIGTERM alike."""
    runs = tmp_path / "runs"
    runs.mkdir()
    out = runs / "D"
    before = _earlier_run(out)
    env = dict(os.environ, VESSELSIM_CACHE_DIR=str(tmp_path / "cache"))
    argv = [sys.executable, "-m", "vesselsim", "case-study", "--duration", "60", "--out", str(out)]
    start = _interpreter_start(tmp_path)
    for signum in (signal.SIGINT, signal.SIGTERM):
        code, err = _signalled(argv, signum, start + at, tmp_path, env)
        assert code == CODES[signum], err
        assert err == f"vesselsim case-study: interrupted ({signum.name})\n", err
        assert _beside(out) == []
        assert _sums(out) == before


_WRITER = """
    import pathlib, sys, time
    from vesselsim import outputs, user_input as ui

    out, marker, during = pathlib.Path(sys.argv[1]), pathlib.Path(sys.argv[2]), sys.argv[3]
    commit = outputs._commit

    def slow_commit(tmp, real):
        marker.touch()  # the commit lock is held from here to the swap's end
        time.sleep(1.0)
        commit(tmp, real)

    def main(argv):
        outputs.claim("--out", out)
        if during == "commit":
            outputs._commit = slow_commit
        with outputs.replaced_folder("--out", out) as tmp:
            (tmp / "results.nc").write_bytes(b"the new run")
            if during == "writing":
                marker.touch()
                for i in range(3000):  # written slowly: the signal comes in here
                    (tmp / f"part{i}.bin").write_bytes(b"x" * 1000)
                    time.sleep(0.01)
        return 0

    sys.exit(ui.run_command("vesselsim writer", main, [], interrupt=True))
"""


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_while_writing_leaves_the_earlier_folder(signum, tmp_path):
    out = tmp_path / "D"
    before = _earlier_run(out)
    script = tmp_path / "writer.py"
    script.write_text(textwrap.dedent(_WRITER))
    marker = tmp_path / "writing"
    argv = [sys.executable, str(script), str(out), str(marker), "writing"]
    code, err = _signalled(argv, signum, 0.2, tmp_path, marker=marker)
    assert code == CODES[signum], err
    assert err == f"vesselsim writer: interrupted ({signum.name})\n"
    assert _beside(out) == []
    assert _sums(out) == before


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_during_the_commit_waits_for_it(signum, tmp_path):
    out = tmp_path / "D"
    _earlier_run(out)
    script = tmp_path / "writer.py"
    script.write_text(textwrap.dedent(_WRITER))
    marker = tmp_path / "committing"
    argv = [sys.executable, str(script), str(out), str(marker), "commit"]
    tick = time.monotonic()
    code, err = _signalled(argv, signum, 0.1, tmp_path, marker=marker)
    assert code == CODES[signum], err
    assert err == f"vesselsim writer: interrupted ({signum.name})\n"
    assert time.monotonic() - tick > 1.0  # it waited for the commit's 1 s
    # The complete new folder, nothing of the earlier one, nothing beside it.
    assert sorted(_sums(out)) == [".vesselsim-outputs", "results.nc"]
    assert (out / "results.nc").read_bytes() == b"the new run"
    assert outputs.written_files(out) == ["results.nc"]
    assert _beside(out) == []


_LONG_SOLVE = """
    import pathlib, sys
    from vesselsim import user_input as ui

    marker = pathlib.Path(sys.argv[1])

    def main(argv):
        import jax
        import jax.numpy as jnp

        # A compiled loop of minutes: the main thread stays inside XLA, where Python's own
        # signal handlers cannot run until it returns.
        f = jax.jit(lambda n: jax.lax.fori_loop(0, n, lambda i, x: jnp.sin(x) + 1.0, 0.0))
        f(10).block_until_ready()
        marker.touch()
        f(10**11).block_until_ready()
        return 0

    sys.exit(ui.run_command("vesselsim solve", main, [], interrupt=True))
"""


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_inside_a_compiled_solve_ends_it_at_once(signum, tmp_path):
    script = tmp_path / "solve.py"
    script.write_text(textwrap.dedent(_LONG_SOLVE))
    marker = tmp_path / "solving"
    tick = time.monotonic()
    code, err = _signalled([sys.executable, str(script), str(marker)], signum, 0.5, tmp_path,
                           marker=marker)  # fmt: skip
    assert code == CODES[signum], err
    assert err == f"vesselsim solve: interrupted ({signum.name})\n"
    assert time.monotonic() - tick < 30.0  # the loop alone runs for minutes
