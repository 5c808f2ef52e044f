"""The user surface's checks, exit codes and interrupts, shared by `vesselsim` and the
`tuning` commands.

Every command checks its arguments here, up front, before a model is built or a solve
compiled: numbers finite and in range (`number`, `integer`, `seed`), paths readable or
writable (`input_file`, `output_file`, `output_folder`). A failed check is a `ValueError`
that names the argument, its allowed range and unit, and the value given. The options
several commands share, and their one table of ranges, are `vesselsim.options`'.

`run_command` turns every expected failure into one line on stderr and an exit code:

* `EXIT_INPUT` (2): bad input (`ValueError`, or an `OSError` on a path the user gave);
* `EXIT_SOLVE` (3): a solve failed or diverged (`vesselsim.simulate.SimulationError`);
* `EXIT_INTERRUPTED` (130): SIGINT (Ctrl-C).

Anything else is a bug and keeps its traceback. With `interrupt=True` (the installed
commands) SIGINT is taken by a watcher thread, so a long compiled solve, which holds the
main thread inside XLA where Python's own handler cannot run, still ends within a second:
the watcher removes the partial outputs registered with `partial_output` and exits.
"""

from __future__ import annotations

import argparse
import contextlib
import fnmatch
import math
import os
import pathlib
import shutil
import signal
import sys
import tempfile
import threading

EXIT_OK = 0
EXIT_INPUT = 2
EXIT_SOLVE = 3
EXIT_INTERRUPTED = 130

#: Seeds are unsigned 32-bit integers, the range `jax.random.key` and NumPy both take.
SEED_MAX = 2**32 - 1


def _text(x) -> str:
    return str(x) if isinstance(x, int) else f"{x:g}"


def range_text(low, high, low_open=False, high_open=False, unit="") -> str:
    """A range as the messages and --help state it: "in [0, 30] m", "> 0 s", "finite"."""
    unit = f" {unit}" if unit else ""
    if low is not None and high is not None:
        left, right = "(" if low_open else "[", ")" if high_open else "]"
        return f"in {left}{_text(low)}, {_text(high)}{right}{unit}"
    if low is not None:
        return f"{'>' if low_open else '>='} {_text(low)}{unit}"
    if high is not None:
        return f"{'<' if high_open else '<='} {_text(high)}{unit}"
    return "finite"


def number(
    name: str,
    value,
    *,
    low: float | None = None,
    high: float | None = None,
    low_open: bool = False,
    high_open: bool = False,
    unit: str = "",
) -> float:
    """`value` as a finite float inside the given bounds; ValueError naming `name`, the
    range and the unit otherwise (NaN and ±inf are never in range)."""
    if isinstance(value, bool):
        raise ValueError(f"{name} must be a number, got {value!r}")
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    inside = math.isfinite(x)
    if inside and low is not None:
        inside = x > low if low_open else x >= low
    if inside and high is not None:
        inside = x < high if high_open else x <= high
    if not inside:
        want = range_text(low, high, low_open, high_open, unit)
        raise ValueError(
            f"{name} must be {'finite and ' if want != 'finite' else ''}{want}, got {value!r}"
        )
    return x


def compass(deg: float) -> float:
    """A direction [deg] wrapped into [0, 360) (−90 is 270)."""
    wrapped = float(deg) % 360.0
    # A tiny negative angle rounds to 360 itself.
    return 0.0 if wrapped >= 360.0 else wrapped


def integer(name: str, value, *, low: int | None = None, high: int | None = None) -> int:
    """`value` as an int in [low, high]; ValueError naming `name` otherwise."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise ValueError(f"{name} must be an integer, got {value!r}")
    if (low is not None and value < low) or (high is not None and value > high):
        raise ValueError(
            f"{name} must be an integer {range_text(low, high, False, False, '')}, got {value}"
        )
    return value


def seed(name: str, value) -> int:
    """A random seed: an integer in [0, 2³² − 1]."""
    return integer(name, value, low=0, high=SEED_MAX)


def input_file(name: str, path) -> pathlib.Path:
    """An existing, readable regular file; ValueError naming `name` otherwise."""
    p = pathlib.Path(path)
    if not p.exists():
        raise ValueError(f"{name} {str(p)!r} does not exist")
    if not p.is_file():
        raise ValueError(f"{name} {str(p)!r} is not a file (a folder?)")
    if not os.access(p, os.R_OK):
        raise ValueError(f"{name} {str(p)!r} cannot be read")
    return p


def _creatable_folder(name: str, folder: pathlib.Path) -> None:
    """`folder` exists as a writable folder, or can be made in a writable one."""
    probe = folder
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if not probe.is_dir():
        raise ValueError(f"{name}: {str(probe)!r} is a file, not a folder")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise ValueError(f"{name}: {str(probe)!r} cannot be written")


def output_file(name: str, path, suffix: str | None = None) -> pathlib.Path:
    """A file path that can be written: not a folder, in a folder that exists or can be
    made and that is writable; `suffix` (".json") required if given."""
    p = pathlib.Path(path)
    if str(path).endswith(os.sep) or p.is_dir():
        raise ValueError(f"{name} {str(p)!r} is a folder; give a file name")
    if suffix is not None and p.suffix.lower() != suffix:
        raise ValueError(f"{name} {str(p)!r} must end in {suffix}")
    if p.exists() and not os.access(p, os.W_OK):
        raise ValueError(f"{name} {str(p)!r} cannot be written")
    _creatable_folder(name, p.parent)
    return p


def output_folder(name: str, path) -> pathlib.Path:
    """A folder path that can be written: an existing writable folder, or one that can be
    made; not a file."""
    p = pathlib.Path(path)
    if p.exists() and not p.is_dir():
        raise ValueError(f"{name} {str(p)!r} is a file, not a folder")
    _creatable_folder(name, p)
    return p


class ArgumentParser(argparse.ArgumentParser):
    """An `argparse.ArgumentParser` whose errors (an unknown option, a value that is not a
    number, a choice not offered) are a `ValueError` naming the argument, so that
    `run_command` prints them as its one line and exits 2, not argparse's usage text.
    --help still prints the help and exits 0. Subcommands' parsers are of the same class."""

    def error(self, message):
        raise ValueError(message)


# --- Partial outputs and interrupts ------------------------------------------------------

_PARTIAL: set[pathlib.Path] = set()
_PARTIAL_LOCK = threading.Lock()


def _remove(path: pathlib.Path) -> None:
    if path.is_dir():
        shutil.rmtree(path, ignore_errors=True)
    else:
        with contextlib.suppress(OSError):
            path.unlink()


def _remove_partial() -> None:
    """Remove every registered partial output (the interrupt watcher's last act)."""
    with _PARTIAL_LOCK:
        for path in list(_PARTIAL):
            _remove(path)
        _PARTIAL.clear()


@contextlib.contextmanager
def partial_output(path: pathlib.Path):
    """Register `path` (a temporary file or folder) as partial output while the block
    runs: removed if the block fails or the process is interrupted."""
    with _PARTIAL_LOCK:
        _PARTIAL.add(path)
    try:
        yield path
    except BaseException:
        _remove(path)
        raise
    finally:
        with _PARTIAL_LOCK:
            _PARTIAL.discard(path)


@contextlib.contextmanager
def written_atomically(path):
    """A temporary path beside `path` to write to, renamed to `path` when the block ends and
    removed if it fails or the process is interrupted (`partial_output`), so that `path` is
    never a partial file; for outputs that a library writes to a path (a figure, a NetCDF
    file). The folder is made if need be; yields the temporary path."""
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".partial", dir=path.parent)
    os.close(fd)
    # mkstemp makes the file private (0600); the output gets the usual permissions.
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)
    with partial_output(pathlib.Path(tmp)) as tmp_path:
        yield tmp_path
        os.replace(tmp_path, path)


def write_file_atomically(path: pathlib.Path, text: str) -> pathlib.Path:
    """Write `text` (UTF-8) to `path` whole or not at all (`written_atomically`)."""
    with written_atomically(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return pathlib.Path(path)


def _watch_interrupts(prog: str) -> bool:
    """Take SIGINT on a watcher thread, which removes the partial outputs and exits at once.

    Python runs its signal handlers in the main thread only, between bytecodes; during a
    compiled solve the main thread waits inside XLA, so a KeyboardInterrupt would come only
    when the solve returns (minutes, for a slow sea). The C-level handler, though, writes
    every caught signal's number to the wakeup fd (`signal.set_wakeup_fd`) in whatever
    thread receives it; the watcher blocks on that pipe. False (and Python's usual
    KeyboardInterrupt) where SIGINT is ignored (a background job) or off the main thread.
    """
    if threading.current_thread() is not threading.main_thread():
        return False
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        return False
    read_end, write_end = os.pipe()
    os.set_blocking(write_end, False)

    def watch():
        while True:
            if signal.SIGINT in os.read(read_end, 64):
                print(f"{prog}: interrupted", file=sys.stderr, flush=True)
                _remove_partial()
                os._exit(EXIT_INTERRUPTED)

    signal.set_wakeup_fd(write_end, warn_on_full_buffer=False)
    # The watcher ends the process; the main thread must not race it with a
    # KeyboardInterrupt of its own (a second message, half-done cleanup).
    signal.signal(signal.SIGINT, lambda signum, frame: None)
    threading.Thread(target=watch, name="sigint-watcher", daemon=True).start()
    return True


def run_command(prog: str, main, argv=None, *, interrupt: bool = False) -> int:
    """Run `main(argv)` and map its expected failures to one line and an exit code (see
    the module docstring). interrupt: watch for SIGINT on a thread (installed commands
    only: it changes the process's signal mask)."""
    from .simulate import SimulationError

    if interrupt:
        _watch_interrupts(prog)
    try:
        return main(argv)
    except KeyboardInterrupt:
        _remove_partial()
        print(f"{prog}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except SimulationError as err:
        print(f"{prog}: error: the solve failed: {err}", file=sys.stderr)
        return EXIT_SOLVE
    except ValueError as err:
        print(f"{prog}: error: {err}", file=sys.stderr)
        return EXIT_INPUT
    except OSError as err:
        where = f" {err.filename!r}" if err.filename else ""
        print(f"{prog}: error:{where} {err.strerror or err}", file=sys.stderr)
        return EXIT_INPUT


#: The file in an output folder that lists what the run wrote there (one name a line).
MANIFEST = ".vesselsim-outputs"
#: What the commands write into their output folders: a folder holding only such files
#: (an earlier release's run, from before the manifest) counts as an earlier run too.
RUN_FILES = (
    "results.nc",
    "summary.json",
    "report.md",
    "fig*.png",
    "members.csv",
    "members.nc",
    "study.json",
    "members/*.json",
    "members/*.nc",
    # What a killed study (SIGKILL, a lost machine) can leave of a member being written.
    "members/.*.partial",
    "members/*.nc.partial",
    "operability.csv",
    "operability.png",
)


def _listing(folder: pathlib.Path) -> list[str]:
    return sorted(
        str(p.relative_to(folder)) for p in folder.rglob("*") if p.is_file() and p.name != MANIFEST
    )


def check_replaceable(name: str, folder) -> pathlib.Path:
    """An output folder a run may fill: absent, empty, or holding only what an earlier run
    wrote (its `MANIFEST`, or only `RUN_FILES` names), which the new run replaces as a
    set. A folder with other files is refused, so that no run deletes or mixes with files
    it did not write."""
    folder = output_folder(name, folder)
    if not folder.exists():
        return folder
    present = _listing(folder)
    if not present:
        return folder
    manifest = folder / MANIFEST
    listed = set(manifest.read_text().split("\n")) if manifest.is_file() else set()
    foreign = [
        f
        for f in present
        if f not in listed and not any(fnmatch.fnmatchcase(f, pattern) for pattern in RUN_FILES)
    ]
    if foreign:
        shown = ", ".join(foreign[:3]) + (" …" if len(foreign) > 3 else "")
        raise ValueError(
            f"{name} {str(folder)!r} holds files that no vesselsim run wrote ({shown}); "
            "give an empty or new folder"
        )
    return folder


@contextlib.contextmanager
def replaced_folder(name: str, folder):
    """Yield a fresh temporary folder beside `folder` to write a run's outputs into; on
    success it replaces `folder` as a whole (with a `MANIFEST` of its files), so the folder
    holds exactly this run's files. On failure or interrupt the temporary folder goes and
    `folder` is left as it was."""
    folder = check_replaceable(name, folder)
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = pathlib.Path(
        tempfile.mkdtemp(prefix=f".{folder.name}.", suffix=".partial", dir=folder.parent)
    )
    # mkdtemp makes the folder private (0700); the results get the usual permissions.
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o777 & ~umask)
    with partial_output(tmp):
        yield tmp
        check_replaceable(name, folder)
        (tmp / MANIFEST).write_text("\n".join(_listing(tmp)) + "\n")
        old = None
        if folder.exists():
            old = tmp.with_name(tmp.name.replace(".partial", ".old"))
            os.rename(folder, old)
        os.rename(tmp, folder)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)


def written_files(folder) -> list[str]:
    """The files a run left in `folder`, from its `MANIFEST` (relative names)."""
    manifest = pathlib.Path(folder) / MANIFEST
    return [line for line in manifest.read_text().split("\n") if line]
