"""Output folders that are never lost, never mixed and never half written.

A run writes its outputs into one folder (`--out DIR`), which holds exactly that run's
files:

* **Ownership only by manifest.** A folder is the program's only through its manifest,
  `MANIFEST` (`.vesselsim-outputs`): one relative file path a line, and a line ending in
  "/" owns that whole subtree (the Monte Carlo's `members/`). Anything else in the folder
  is the user's, and the run is refused up front naming it (`check_replaceable`): no run
  deletes or mixes with files it did not write. A command that writes in place marks the
  folder as its own from the start (`write_manifest`).
* **A lock for the run's whole life.** `claim` takes an exclusive lock on the folder,
  held until the process ends: a second run into the same folder is refused at once,
  naming the run that holds it. The lock file lies beside the folder (`.<name>.lock`,
  since the folder itself is replaced by a rename) and records the holder's process,
  host, command line and start. A lock whose process died, even by SIGKILL, is free
  (`fcntl.flock` ends with its process); the next claim takes it over and sweeps what the
  dead run left: its staging folders, and the earlier folder when it died between the
  two renames of a commit.
* **A whole set or nothing.** `replaced_folder` yields a staging folder beside the
  folder; on success it replaces the folder as a set (with a manifest of its files), on
  failure, a full disk or a signal the folder is left exactly as it was. The commit runs
  under `vesselsim.user_input.COMMIT_LOCK`, which the signal watcher takes before it
  cleans up: a signal during a commit waits for it to finish.
* **Room up front.** `check_free_space` refuses a run whose outputs (`estimated_bytes`)
  do not fit on the folder's disk before anything is built.

This module imports no model code.
"""

from __future__ import annotations

import atexit
import contextlib
import datetime
import errno
import fcntl
import json
import os
import pathlib
import re
import secrets
import shlex
import shutil
import socket
import sys
import time
from dataclasses import dataclass

from . import user_input as ui

#: The file in an output folder that lists what the runs wrote there: one relative path a
#: line; a line ending in "/" owns that whole subtree.
MANIFEST = ".vesselsim-outputs"
#: How many foreign files a refusal names (then a count of the rest).
SHOWN = 3
#: A figure's size at most [bytes]: the case study's PNGs are 0.05–0.5 MB at 110 dpi.
FIGURE_BYTES = 1 << 20
#: The summary, the report and the manifest together, at most [bytes].
TEXT_BYTES = 1 << 20
MIB = 1 << 20
#: The errors of a device that cannot take the outputs, as the messages name them.
FULL_DEVICE = {
    errno.ENOSPC: "no space left on the device",
    errno.EDQUOT: "the disk quota is exceeded",
    errno.EROFS: "the device is read-only",
}


# --- Ownership ------------------------------------------------------------------------------


def _real(folder) -> pathlib.Path:
    """The folder's real path: the renames act on it, and it keys the claims."""
    return pathlib.Path(os.path.realpath(folder))


def _manifest_lines(name: str, folder: pathlib.Path) -> list[str]:
    manifest = folder / MANIFEST
    if not manifest.exists():
        return []
    try:
        text = manifest.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        reason = err.strerror if isinstance(err, OSError) else "not text"
        raise ValueError(
            f"{name} {str(folder)!r}: its manifest {MANIFEST} cannot be read ({reason})"
        ) from None
    return [line for line in text.splitlines() if line]


def _owned(rel: str, files: set[str], trees: tuple[str, ...]) -> bool:
    """Whether the relative path `rel` (a file, or a folder given with a trailing "/") is
    the manifest's: listed, or inside a listed subtree."""
    return rel == MANIFEST or rel in files or rel.startswith(trees)


def foreign_files(name: str, folder, limit: int = 1000) -> list[str]:
    """The relative paths in `folder` that its manifest does not own (every file, where it
    has none), sorted; empty folders count as files, owned subtrees are not walked. The
    walk stops past `limit` of them (a home folder given by mistake)."""
    folder = pathlib.Path(folder)
    if not folder.is_dir():
        return []
    lines = _manifest_lines(name, folder)
    files = {line for line in lines if not line.endswith("/")}
    trees = tuple(line for line in lines if line.endswith("/"))
    # A folder on the way to a listed file is the manifest's too.
    parents = {str(pathlib.PurePosixPath(f).parent) + "/" for f in files}
    foreign = []
    for root, dirs, names in os.walk(folder):
        base = pathlib.Path(root).relative_to(folder).as_posix()
        base = "" if base == "." else base + "/"
        kept = []
        for d in dirs:
            rel = base + d + "/"
            if os.path.islink(os.path.join(root, d)):
                names.append(d)  # a link is an entry of its own, never followed
            elif not _owned(rel, files, trees):
                kept.append(d)
        dirs[:] = kept
        if not names and not dirs and base and base not in parents:
            foreign.append(base)  # an empty folder of the user's
        foreign += [base + n for n in names if not _owned(base + n, files, trees)]
        if len(foreign) > limit:
            break
    return sorted(foreign)


def _shown(paths: list[str], limit: int) -> str:
    shown = ", ".join(paths[:SHOWN])
    more = len(paths) - SHOWN
    if more > 0:
        shown += f" and {'over ' if len(paths) > limit else ''}{more} more"
    return shown


def check_replaceable(name: str, folder) -> pathlib.Path:
    """An output folder a run may replace: absent, empty, or owned by its `MANIFEST`
    (`foreign_files` empty); `folder` as a path. ValueError naming `name` (the option,
    "--out"), the folder and its foreign files otherwise: they are the user's, and they
    are left untouched."""
    folder = ui.output_folder(name, folder)
    limit = 1000
    foreign = foreign_files(name, folder, limit)
    if foreign:
        count = f"over {limit}" if len(foreign) > limit else str(len(foreign))
        has = "has a manifest" if (folder / MANIFEST).exists() else f"has no {MANIFEST} manifest"
        many = len(foreign) > 1
        raise ValueError(
            f"{name} {str(folder)!r} holds {count} file{'s' if many else ''} that no vesselsim "
            f"run wrote ({_shown(foreign, limit)}; the folder {has}); "
            f"{'they were' if many else 'it was'} left untouched: give an empty or new folder"
        )
    return folder


def write_manifest(folder, entries) -> pathlib.Path:
    """Write `folder`'s `MANIFEST` atomically: `entries` (relative paths; one ending in "/"
    owns that subtree) become the folder's, so that a command writing in place can mark
    the folder as its own before its first file; returns the manifest's path."""
    lines = [str(e) for e in entries]
    bad = [e for e in lines if not e or "\n" in e or e.startswith("/") or ".." in e.split("/")]
    if bad:
        raise ValueError(f"manifest entries must be relative paths inside the folder, got {bad}")
    return ui.write_file_atomically(
        pathlib.Path(folder) / MANIFEST, "".join(f"{e}\n" for e in lines)
    )


def written_files(folder) -> list[str]:
    """The entries of `folder`'s `MANIFEST` (relative names), in its order."""
    return _manifest_lines("the output folder", pathlib.Path(folder))


def _listing(folder: pathlib.Path) -> list[str]:
    return sorted(
        p.relative_to(folder).as_posix()
        for p in folder.rglob("*")
        if (p.is_file() or p.is_symlink()) and p.name != MANIFEST
    )


# --- Where a folder can be -------------------------------------------------------------------


def _nearest_existing(path: pathlib.Path) -> pathlib.Path:
    while not path.exists() and path.parent != path:
        path = path.parent
    return path


def check_place(name: str, folder) -> pathlib.Path:
    """`folder` as an output folder whose parent can hold its staging folder and lock file:
    not the root, not a file, in a folder that exists or can be made and is writable;
    ValueError naming `name` otherwise."""
    folder = ui.output_folder(name, folder)
    real = _real(folder)
    if real.parent == real:
        raise ValueError(
            f"{name} {str(folder)!r} is the root folder: a run writes its outputs beside the "
            "folder and then swaps them in; give a folder inside one you can write"
        )
    parent = _nearest_existing(real.parent)
    if not parent.is_dir() or not os.access(parent, os.W_OK | os.X_OK):
        raise ValueError(
            f"{name} {str(folder)!r}: its parent folder {str(parent)!r} cannot be written (a "
            "run writes its outputs beside the folder, then swaps them in); give another folder"
        )
    return folder


def estimated_bytes(samples: int, values_per_sample: int, figures: int) -> int:
    """The bytes a run's outputs take at most, with a factor of 2 for margin: results.nc
    ≈ saved samples × values per sample × 8 bytes (float64, uncompressed), plus
    `FIGURE_BYTES` per figure and `TEXT_BYTES` for the summary and the report."""
    data = max(int(samples), 0) * max(int(values_per_sample), 0) * 8
    return 2 * (data + max(int(figures), 0) * FIGURE_BYTES + TEXT_BYTES)


def check_free_space(name: str, folder, needed_bytes: int) -> int:
    """Refuse, before anything is built, a run whose outputs (`needed_bytes`, see
    `estimated_bytes`) do not fit on the disk of `folder` (its nearest existing folder's):
    ValueError naming `name`, the free and the needed MiB. Returns the free bytes."""
    probe = _nearest_existing(_real(folder))
    try:
        free = shutil.disk_usage(probe).free
    except OSError as err:
        raise ValueError(
            f"{name} {str(folder)!r}: the free space of {str(probe)!r} cannot be read "
            f"({err.strerror or err})"
        ) from None
    if free < needed_bytes:
        raise ValueError(
            f"{name} {str(folder)!r}: {free / MIB:.1f} MiB free on its disk, the run needs "
            f"about {needed_bytes / MIB:.1f} MiB; free some space or give another folder"
        )
    return free


# --- The lock of a run -----------------------------------------------------------------------


@dataclass
class _Claim:
    name: str  # the option as the user types it, for the messages
    fd: int
    lock: pathlib.Path
    pid: int


_CLAIMS: dict[pathlib.Path, _Claim] = {}


def _lock_path(real: pathlib.Path) -> pathlib.Path:
    return real.parent / f".{real.name}.lock"


def _leftover(real: pathlib.Path) -> re.Pattern:
    """The names of this folder's staging (".partial") and set-aside (".old") folders."""
    return re.compile(rf"^\.{re.escape(real.name)}\.[0-9]+-[0-9a-f]{{8}}\.(partial|old)$")


def _command_line() -> str:
    """This process's command line, as a user would type it (for the lock's record)."""
    argv = list(sys.argv) or ["python"]
    first = pathlib.Path(argv[0])
    if first.name == "__main__.py":
        argv[:1] = ["python", "-m", first.parent.name]
    elif argv[0] == "-c":
        argv[:1] = ["python", "-c"]
    else:
        argv[0] = first.name
    text = shlex.join(argv)
    return text if len(text) <= 120 else text[:117] + "..."


def _record() -> str:
    return json.dumps(
        {
            "pid": os.getpid(),
            "host": socket.gethostname(),
            "command": _command_line(),
            "started": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        }
    )


def _holder(lock: pathlib.Path) -> str:
    """The running holder of `lock`, from its record: "process 1234 on host, `vesselsim
    case-study ...`, since 13:02:11 UTC"."""
    for _ in range(20):  # a holder writes its record just after it takes the lock
        try:
            record = json.loads(lock.read_text(encoding="utf-8"))
            break
        except (OSError, ValueError):
            time.sleep(0.01)
    else:
        return "a run that is starting"
    try:
        started = datetime.datetime.fromisoformat(record["started"])
        today = started.date() == datetime.datetime.now(datetime.UTC).date()
        since = started.strftime("%H:%M:%S UTC" if today else "%Y-%m-%d %H:%M:%S UTC")
        return f"process {record['pid']} on {record['host']}, `{record['command']}`, since {since}"
    except (KeyError, TypeError, ValueError):
        return "a run whose record cannot be read"


def _take_lock(name: str, folder, real: pathlib.Path) -> tuple[int, pathlib.Path]:
    """An open fd holding the exclusive flock of `real`'s lock file, its record written.
    ValueError naming the holder when another process holds it."""
    lock = _lock_path(real)
    while True:
        try:
            fd = os.open(lock, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        except OSError as err:
            raise ValueError(
                f"{name} {str(folder)!r}: its lock file {str(lock)!r} cannot be made "
                f"({err.strerror or err})"
            ) from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise ValueError(
                f"{name} {str(folder)!r} is in use by another vesselsim run ({_holder(lock)}); "
                "wait for it to end or give another folder"
            ) from None
        # The holder before us may have removed the file between our open and our lock:
        # ours is then a lock on a file nobody else sees, so take the one at the path.
        try:
            same = os.path.samestat(os.fstat(fd), os.stat(lock))
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)
    # The record only informs a refused run; the lock works without it (a full disk).
    with contextlib.suppress(OSError):
        os.ftruncate(fd, 0)
        os.pwrite(fd, (_record() + "\n").encode(), 0)
    return fd, lock


def _sweep(real: pathlib.Path) -> None:
    """Remove what dead runs left beside `real` (their staging and set-aside folders); a
    folder missing beside a set-aside one (a run killed between the two renames of its
    commit) is restored first. Only the holder of the lock calls it: no live run owns
    them."""
    pattern = _leftover(real)
    try:
        found = [p for p in real.parent.iterdir() if pattern.match(p.name)]
    except OSError:
        return
    old = sorted((p for p in found if p.name.endswith(".old")), key=lambda p: p.stat().st_mtime)
    if old and not os.path.lexists(real):
        os.rename(old[-1], real)
        found.remove(old[-1])
    for path in found:
        ui._remove(path)


def claim(name: str, folder) -> pathlib.Path:
    """Make `folder` this run's output folder for the process's whole life; returns it as
    a path. It must be replaceable (`check_replaceable`) and in a writable place
    (`check_place`); its lock must be free: ValueError naming `name` ("--out") and the run
    that holds it otherwise. A stale lock (its process died) is taken over and the dead
    run's leftovers swept (`_sweep`). Claiming a folder again in the same process does
    nothing. The lock is released at exit, by the signal watcher, or by `release`."""
    path = pathlib.Path(folder)
    real = _real(path)
    if real in _CLAIMS:
        return path
    check_place(name, path)
    check_replaceable(name, path)  # the user's files refused before anything is made
    try:
        real.parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ValueError(
            f"{name} {str(path)!r}: its parent folder cannot be made ({err.strerror or err})"
        ) from None
    # Taken and registered in one step: the watcher's cleanup sees every lock file.
    with ui.COMMIT_LOCK:
        fd, lock = _take_lock(name, path, real)
        _CLAIMS[real] = _Claim(name, fd, lock, os.getpid())
        try:
            _sweep(real)
        except BaseException:
            release(path)
            raise
    try:
        check_replaceable(name, path)  # a restored folder, or files added since the check
    except BaseException:
        release(path)
        raise
    return path


def claimed() -> list[pathlib.Path]:
    """The folders this process holds (real paths)."""
    return list(_CLAIMS)


def claim_name(folder) -> str | None:
    """The option `folder` was claimed under ("--out"), None if it is not claimed."""
    held = _CLAIMS.get(_real(folder))
    return None if held is None else held.name


def release(folder) -> None:
    """Give up the claim of `folder`: its lock file removed, then its lock released (a
    waiting claimant then sees the file gone and makes a new one). Nothing if unclaimed;
    a forked child never removes its parent's lock."""
    held = _CLAIMS.pop(_real(folder), None)
    if held is None or held.pid != os.getpid():
        return
    with contextlib.suppress(OSError):
        os.unlink(held.lock)
    with contextlib.suppress(OSError):
        os.close(held.fd)


def _release_all() -> None:
    for real in list(_CLAIMS):
        release(real)


atexit.register(_release_all)
ui.at_signal_exit(_release_all)


# --- The swap of a whole set -----------------------------------------------------------------


def _full_device(err: BaseException) -> int | None:
    """The errno of a device that cannot take the outputs, where `err` or its causes say
    so (libraries wrap the OSError, or only say it in words)."""
    seen = set()
    while err is not None and id(err) not in seen:
        seen.add(id(err))
        if isinstance(err, OSError) and err.errno in FULL_DEVICE:
            return err.errno
        if "No space left on device" in str(err):
            return errno.ENOSPC
        err = err.__cause__ or err.__context__
    return None


def _being_written(err: BaseException, tmp: pathlib.Path) -> pathlib.Path | None:
    """The file a failed write was writing, inside the staging folder `tmp`: the error's
    own file name, else the staging folder's newest file."""
    name = getattr(err, "filename", None)
    if name:
        return pathlib.Path(name)
    files = [p for p in tmp.rglob("*") if p.is_file()]
    # Ties of the file system's coarse clock go to the later inode, most often the later file.
    return max(files, key=lambda p: (p.stat().st_mtime_ns, p.stat().st_ino)) if files else None


def _device_error(name: str, folder: pathlib.Path, tmp, err: BaseException, code: int):
    """One message for a full (or read-only) device: the option, the file being written
    (where it would have gone in `folder`), and that `folder` is as it was."""
    path = _being_written(err, tmp)
    if path is not None:
        with contextlib.suppress(ValueError):
            path = folder / pathlib.Path(os.path.abspath(path)).relative_to(tmp)
    where = f" while writing {str(path)!r}" if path is not None else ""
    return OSError(
        code,
        f"{FULL_DEVICE[code]}{where}; nothing was written to {name} {str(folder)!r}, its "
        "earlier contents are as they were",
    )


def _commit(tmp: pathlib.Path, real: pathlib.Path) -> None:
    """Swap the staging folder `tmp` in as `real`: the earlier folder set aside, the new
    one renamed in, the earlier one removed. Called under `user_input.COMMIT_LOCK`."""
    old = None
    if os.path.lexists(real):
        old = tmp.with_name(tmp.name.removesuffix(".partial") + ".old")
        os.rename(real, old)
    os.rename(tmp, real)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


@contextlib.contextmanager
def replaced_folder(name: str, folder):
    """Yield a fresh staging folder beside `folder` to write a run's outputs into; on
    success it replaces `folder` as a whole (with a `MANIFEST` of its files), so the folder
    holds exactly this run's files. On failure, a full disk or a signal the staging folder
    goes and `folder` is left exactly as it was. Claims `folder` (`claim`) unless this
    process holds it, and then releases it when the block ends (a command claims its
    folder up front and holds it to its end); the messages name the option it was claimed
    under. A full, over-quota or read-only device while writing is one `OSError` naming
    the option and the file being written."""
    out = pathlib.Path(folder)
    if claim_name(out) is None:
        claim(name, out)
        with contextlib.ExitStack() as own:
            own.callback(release, out)
            with replaced_folder(name, out) as tmp:
                yield tmp
        return
    name = claim_name(out)
    real = _real(out)
    stack = contextlib.ExitStack()
    # Made and registered in one step: a signal in between would leave it behind.
    with ui.COMMIT_LOCK:
        tmp = real.parent / f".{real.name}.{os.getpid()}-{secrets.token_hex(4)}.partial"
        try:
            tmp.mkdir()  # mode 0777 less the umask: the usual permissions
        except OSError as err:
            code = _full_device(err)
            if code is None:
                raise
            raise _device_error(name, out, tmp, err, code) from err
        stack.enter_context(ui.partial_output(tmp))
    with stack:
        try:
            yield tmp
            write_manifest(tmp, _listing(tmp))
        except Exception as err:
            code = _full_device(err)
            if code is None:
                raise
            raise _device_error(name, out, tmp, err, code) from err
        check_replaceable(name, out)  # files the user put there during the run stay theirs
        with ui.COMMIT_LOCK:
            _commit(tmp, real)
