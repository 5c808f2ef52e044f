"""The user surface's checks, exit codes and signals, shared by `vesselsim` and the
`tuning` commands.

Every command checks its arguments here, up front, before a model is built or a solve
compiled: numbers finite and in range (`number`, `integer`, `seed`), paths readable or
writable (`input_file`, `output_file`, `output_folder`). A failed check is a `ValueError`
that names the argument, its allowed range and unit, and the value given. The options
several commands share, and their one table of ranges, are `vesselsim.options`'; output
folders (ownership by manifest, the lock of a run, the swap of a whole set) are
`vesselsim.outputs`'.

`run_command` turns every expected failure into one line on stderr, prefixed with the
command as typed ("vesselsim case-study: error: ..."), and an exit code:

* `EXIT_INPUT` (2): bad input (`ValueError`, or an `OSError` on a path the user gave, a
  full disk among them);
* `EXIT_SOLVE` (3): a solve failed or diverged (`vesselsim.errors.SimulationError`);
* `EXIT_INTERRUPTED` (130): SIGINT (Ctrl-C);
* `EXIT_TERMINATED` (143): SIGTERM (kill, a batch system's time limit).

Anything else is a bug and keeps its traceback. The installed commands take SIGINT and
SIGTERM on a watcher thread from their first instant (`watch_signals`, before any heavy
import), so that a signal at any moment, inside a compiled solve or an import, ends the
process within a second with one line and no traceback: the watcher waits for a commit
under way (`COMMIT_LOCK`), removes the partial outputs registered with `partial_output`
and the run's lock files, and exits. Files are written whole or not at all
(`written_atomically`, `write_file_atomically`).
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import pathlib
import shutil
import signal
import sys
import tempfile
import threading

from .errors import SimulationError

EXIT_OK = 0
EXIT_INPUT = 2
EXIT_SOLVE = 3
EXIT_INTERRUPTED = 130
EXIT_TERMINATED = 143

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
    --help still prints the help and exits 0. Subcommands' parsers are of the same class.

    An option given twice is refused (argparse would keep the last silently): under one
    spelling or two (--waves-from 10 --heading 20), abbreviated (--dur 5 --duration 6) or
    as a --x/--no-x pair. One option with several values (--hs 1 2 3) is given once;
    options meant to repeat (argparse's count and append actions) may."""

    #: Actions meant to be given more than once (-v -v, --tag a --tag b), and --help and
    #: --version, which end the parse.
    REPEATABLE = (
        argparse._CountAction,
        argparse._AppendAction,  # and argparse's extend, its subclass
        argparse._AppendConstAction,
        argparse._HelpAction,
        argparse._VersionAction,
    )
    #: Action class -> its subclass that reports each time it is taken (`_report_takes`).
    _reporting: dict[type, type] = {}

    def error(self, message):
        raise ValueError(message)

    def parse_known_args(self, args=None, namespace=None):
        """argparse's parse, each option taken at most once (`_take`)."""
        for action in self._actions:
            self._report_takes(action)
        self._taken: dict[argparse.Action, tuple[str | None, object]] = {}
        return super().parse_known_args(args, namespace)

    @classmethod
    def _report_takes(cls, action: argparse.Action) -> None:
        """Make `action` report to the parser each time argparse takes it.

        The action is the one place where argparse says which option was taken, under
        which spelling (an alias, a --no- form; an abbreviation as the option it stands
        for) and with which values, whichever way it was added (a group, a parent parser,
        a class or a registered name); its class becomes a subclass that reports first."""
        kind = type(action)
        if (
            not action.option_strings
            or isinstance(action, cls.REPEATABLE)
            or kind in cls._reporting.values()
        ):
            return
        if kind not in cls._reporting:

            def __call__(self, parser, namespace, values, option_string=None):
                take = getattr(parser, "_take", None)
                if take is not None:
                    take(self, option_string, values)
                kind.__call__(self, parser, namespace, values, option_string)

            attrs = {"__call__": __call__, "__doc__": kind.__doc__}
            cls._reporting[kind] = type(kind.__name__, (kind,), attrs)
        action.__class__ = cls._reporting[kind]

    @staticmethod
    def _shown(values) -> str:
        """An option's values as the user wrote them, near enough: floats as %g."""
        items = values if isinstance(values, list) else [] if values is None else [values]
        return " ".join(f"{v:g}" if isinstance(v, float) else str(v) for v in items)

    def _take(self, action, option_string, values) -> None:
        """Note that `action` was given (as `option_string`, with `values`); a second time
        is an error naming the option as typed and both values."""
        if action not in self._taken:
            self._taken[action] = (option_string, values)
            return
        first, before = self._taken[action]
        if first == option_string:
            name = option_string
            both = f"{self._shown(before)}, then {self._shown(values)}"
        else:
            name = "/".join(action.option_strings)
            both = f"{first} {self._shown(before)}".strip() + ", then "
            both += f"{option_string} {self._shown(values)}".strip()
        given = f" ({both})" if both != ", then " else ""
        self.error(f"{name} is given twice{given}; give it once")


# --- Messages ------------------------------------------------------------------------------

_PROG = ["vesselsim"]
_SAID: set[str] = set()


def prog() -> str:
    """The running command as the user typed it ("vesselsim case-study"): the prefix of
    every message (`run_command` sets it)."""
    return _PROG[0]


def set_prog(name: str) -> None:
    """Make `name` the prefix of the messages (`prog`)."""
    _PROG[0] = name


def warn(message: str, once: str | None = None) -> None:
    """One warning line on stderr, "<prog>: warning: <message>"; once: a key, and a second
    warning of the same key in this process is not printed (a failure that repeats per
    kernel, say)."""
    if once is not None:
        if once in _SAID:
            return
        _SAID.add(once)
    print(f"{prog()}: warning: {message}", file=sys.stderr, flush=True)


# --- Partial outputs and signals -----------------------------------------------------------

_PARTIAL: set[pathlib.Path] = set()
_PARTIAL_LOCK = threading.Lock()
#: Held while an output is made, registered or committed (a folder swapped in by renames):
#: the signal watcher takes it before it cleans up, so that a signal waits for a commit to
#: finish and never finds an output half made or half swapped.
COMMIT_LOCK = threading.Lock()
#: What the watcher runs after the partial outputs are gone (`at_signal_exit`).
_AT_SIGNAL: list = []
#: Set once the watcher ends the process: the main thread then stays quiet.
_ENDING = threading.Event()
_WATCHING = [False]


def _remove(path: pathlib.Path) -> None:
    if path.is_dir() and not path.is_symlink():
        # The main thread may still be writing into it while the signal watcher removes it.
        for _ in range(10):
            shutil.rmtree(path, ignore_errors=True)
            if not path.exists():
                break
    else:
        with contextlib.suppress(OSError):
            path.unlink()


def _remove_partial() -> None:
    """Remove every registered partial output (the signal watcher's cleanup)."""
    with _PARTIAL_LOCK:
        for path in list(_PARTIAL):
            _remove(path)
        _PARTIAL.clear()


def at_signal_exit(callback) -> None:
    """Run `callback()` when a signal ends the process, after the partial outputs are
    removed and under `COMMIT_LOCK` (`vesselsim.outputs` removes its lock files so)."""
    _AT_SIGNAL.append(callback)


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
    stack = contextlib.ExitStack()
    # Made and registered in one step: a signal in between would leave it behind.
    with COMMIT_LOCK:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".partial", dir=path.parent)
        os.close(fd)
        tmp_path = stack.enter_context(partial_output(pathlib.Path(tmp)))
    with stack:
        # mkstemp makes the file private (0600); the output gets the usual permissions.
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp_path, 0o666 & ~umask)
        yield tmp_path
        os.replace(tmp_path, path)


def write_file_atomically(path: pathlib.Path, text: str) -> pathlib.Path:
    """Write `text` (UTF-8) to `path` whole or not at all (`written_atomically`)."""
    with written_atomically(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return pathlib.Path(path)


#: The signals that end a command: SIGINT (Ctrl-C) exits 130, SIGTERM (kill, a batch
#: system's time limit) 143, 128 + the signal's number as a shell reports it.
SIGNALS = (signal.SIGINT, signal.SIGTERM)


def _end(signum: int) -> None:
    """The watcher's last act: one line, the partial outputs and lock files removed once
    no commit is under way, then the process ends with 128 + signum."""
    _ENDING.set()
    # What the run printed so far stays printed (os._exit flushes nothing).
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    line = f"{prog()}: interrupted ({signal.Signals(signum).name})\n"
    with contextlib.suppress(OSError):
        os.write(2, line.encode())  # not through sys.stderr, whose lock a writer may hold
    # A commit in progress finishes first; none starts after (it waits on the lock).
    COMMIT_LOCK.acquire()
    _remove_partial()
    for callback in _AT_SIGNAL:
        with contextlib.suppress(Exception):
            callback()
    os._exit(128 + signum)


def watch_signals(name: str | None = None) -> bool:
    """Take SIGINT and SIGTERM on a watcher thread, which removes the partial outputs and
    the lock files and exits at once (130, 143); name: the messages' prefix (`set_prog`).
    Install it first thing: from then on a signal at any moment, imports included, ends
    the command with one line and no traceback. Installing it again only sets the name.

    Python runs its signal handlers in the main thread only, between bytecodes; during a
    compiled solve the main thread waits inside XLA, so a KeyboardInterrupt would come only
    when the solve returns (minutes, for a slow sea), and during an import it can be
    swallowed by a library's bare `except`. The C-level handler, though, writes every
    caught signal's number to the wakeup fd (`signal.set_wakeup_fd`) in whatever thread
    receives it; the watcher blocks on that pipe, and the Python-level handlers do
    nothing. False (Python's usual behaviour) off the main thread, or where both signals
    are ignored (a background job's SIGINT); an ignored signal stays ignored.
    """
    if name is not None:
        set_prog(name)
    if _WATCHING[0]:
        return True
    if threading.current_thread() is not threading.main_thread():
        return False
    taken = [s for s in SIGNALS if signal.getsignal(s) is not signal.SIG_IGN]
    if not taken:
        return False
    read_end, write_end = os.pipe()
    os.set_blocking(write_end, False)

    def watch():
        while True:
            caught = os.read(read_end, 64)
            for signum in taken:
                if signum in caught:
                    _end(signum)

    signal.set_wakeup_fd(write_end, warn_on_full_buffer=False)
    # The watcher ends the process; the main thread must not race it with a
    # KeyboardInterrupt of its own (a second message, half-done cleanup).
    for signum in taken:
        signal.signal(signum, lambda signum, frame: None)
    threading.Thread(target=watch, name="signal-watcher", daemon=True).start()
    _WATCHING[0] = True
    return True


def _quiet_if_ending() -> None:
    """Once the watcher ends the process, the main thread waits for it: a write failing
    under its cleanup must not print an error of its own, nor exit with another code."""
    if _ENDING.is_set():
        threading.Event().wait()


def run_command(prog: str, main, argv=None, *, interrupt: bool = False) -> int:
    """Run `main(argv)` and map its expected failures to one line and an exit code (see
    the module docstring); `prog` (the command as typed, "vesselsim case-study") prefixes
    every message. interrupt: watch for SIGINT and SIGTERM on a thread (installed commands
    only: it changes the process's signal handling; `watch_signals`). The output folders
    the run claimed (`vesselsim.outputs.claim`) are released when it returns."""
    set_prog(prog)
    if interrupt:
        watch_signals(prog)
    from . import outputs

    claimed = set(outputs.claimed())
    try:
        return main(argv)
    except KeyboardInterrupt:
        _quiet_if_ending()
        _remove_partial()
        print(f"{prog}: interrupted (SIGINT)", file=sys.stderr)
        return EXIT_INTERRUPTED
    except SimulationError as err:
        _quiet_if_ending()
        print(f"{prog}: error: the solve failed: {err}", file=sys.stderr)
        return EXIT_SOLVE
    except ValueError as err:
        _quiet_if_ending()
        print(f"{prog}: error: {err}", file=sys.stderr)
        return EXIT_INPUT
    except OSError as err:
        _quiet_if_ending()
        where = f" {err.filename!r}" if err.filename else ""
        print(f"{prog}: error:{where} {err.strerror or err}", file=sys.stderr)
        return EXIT_INPUT
    except BaseException:
        _quiet_if_ending()
        raise
    finally:
        _quiet_if_ending()
        for folder in set(outputs.claimed()) - claimed:
            outputs.release(folder)
