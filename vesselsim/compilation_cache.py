"""The JAX persistent compilation cache of the command line, and what it does when the
cache cannot be written.

`enable_compilation_cache` turns the cache on for a run ($VESSELSIM_CACHE_DIR, else
~/.cache/vesselsim/jax), so that a second run in a new process skips compiling. A cache
folder that cannot be made or written, or that has too little room, is one warning line
and the run goes on without it; a write that fails later (the disk fills during the run)
is one warning line for the whole run, whoever found it (JAX's own cache, or the stored
programs of `vesselsim.programs`). A full cache disk costs the run its cache, never the
run.

This module imports no model code; JAX only when the cache is turned on.
"""

from __future__ import annotations

import os
import pathlib

from . import user_input as ui

#: The free space the compilation cache needs to be turned on [bytes]: a run stores a few
#: MiB of compiled programs (a first lowering, 245 entries: 3.3 MiB), kept across runs.
CACHE_MIN_FREE_BYTES = 256 << 20
#: The starts of JAX's warnings on a failed cache entry (`jax._src.compiler`), one per
#: compiled kernel, and whether it was a write: the run shows each kind as one line.
_CACHE_WARNINGS = {
    "Error writing persistent compilation cache entry": True,
    "Error reading persistent compilation cache entry": False,
}


def cache_dir() -> str:
    """The compilation cache's directory: $VESSELSIM_CACHE_DIR, else ~/.cache/vesselsim/jax."""
    return os.environ.get("VESSELSIM_CACHE_DIR") or str(
        pathlib.Path.home() / ".cache" / "vesselsim" / "jax"
    )


def os_reason(err: OSError) -> str:
    """An OSError as a few words: "no space left on the device", "permission denied"."""
    from .outputs import FULL_DEVICE

    return FULL_DEVICE.get(err.errno) or (err.strerror or str(err)).lower()


def cache_unwritable(path: str) -> str | None:
    """Why the compilation cache `path` cannot be used (it cannot be made, a probe file
    cannot be written, or less than `CACHE_MIN_FREE_BYTES` is free), or None."""
    import shutil
    import tempfile

    folder = pathlib.Path(path)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".probe-") as probe:
            probe.write(b"\0" * 4096)
            probe.flush()
            os.fsync(probe.fileno())  # a delayed allocation fails here, not at write
        free = shutil.disk_usage(folder).free
    except OSError as err:
        return os_reason(err)
    if free < CACHE_MIN_FREE_BYTES:
        return f"{free / 2**20:.0f} MiB free, it needs {CACHE_MIN_FREE_BYTES >> 20} MiB"
    return None


def cache_failed(path: str, reason: str, during: bool = False, write: bool = True) -> None:
    """The one warning line of a compilation cache that cannot be written (write) or read,
    for the whole run: `during`: the run found it out while storing or loading a program."""
    if not write:
        rest = "this run compiles what it cannot read"
        ui.warn(f"the compilation cache {path!r} cannot be read ({reason}); {rest}", "cache-read")
        return
    rest = "this run goes on without storing to it" if during else "this run compiles without it"
    ui.warn(f"the compilation cache {path!r} cannot be written ({reason}); {rest}", once="cache")


def _one_cache_warning(path: str) -> None:
    """Show JAX's warnings of failed cache entries (one per kernel, hundreds a run) as
    `cache_failed`'s one line; other warnings as before."""
    import warnings

    shown = warnings.showwarning
    if getattr(shown, "vesselsim_cache", None) == path:
        return

    def show(message, category, filename, lineno, file=None, line=None):
        text = str(message)
        write = next((w for start, w in _CACHE_WARNINGS.items() if text.startswith(start)), None)
        if write is not None:
            # "Error writing ... for 'jit_f': OSError: [Errno 28] No space left on device: ..."
            reason = text.split(": ", 2)[-1] if text.count(": ") >= 2 else text
            if "No space left" in reason:
                reason = "no space left on the device"
            cache_failed(path, reason, during=True, write=write)
            return
        shown(message, category, filename, lineno, file, line)

    show.vesselsim_cache = path
    warnings.showwarning = show


def enable_compilation_cache() -> str | None:
    """Keep compiled solves on disk so that a second run in a new process skips compiling;
    returns the directory (`cache_dir`), or None where it cannot be written.

    A cache that cannot be made, written or has less than `CACHE_MIN_FREE_BYTES` free is
    one warning line and stays off: a full cache disk costs the run its cache, never the
    run. A write that fails later (the disk fills during the run) is JAX's warning, one
    per kernel, shown as one line for the whole run.
    """
    path = cache_dir()
    reason = cache_unwritable(path)
    if reason is not None:
        cache_failed(path, reason)
        return None
    import jax

    jax.config.update("jax_compilation_cache_dir", path)
    # Small kernels too: a run compiles hundreds of them.
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    _one_cache_warning(path)
    return path
