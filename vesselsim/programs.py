"""Compiled programs kept across processes, tracing included (`jax.export`).

JAX's persistent compilation cache skips XLA's compile in a second process, but not the
tracing that comes before it: for the case study's solve that is seconds of Python per
program (the solver's stage, the model in it, diffrax's loop), and the start-up's static
equilibrium is another few. `stored_program(fn, name)` traces `fn` once, exports the
lowered program with `jax.export`, and keeps it next to the compilation cache; a later
process with the same package source, JAX version and argument structure loads it and
only looks up its compiled form.

What keys a stored program: `name`, the JAX version, a digest of the package's source
files (and of the file defining `fn`, where that is outside the package), the tree
structure and static (non-array) leaves of the arguments, and the shape and dtype of
every array leaf. Array values are arguments, never baked in.

It is active only where a compilation cache directory is set (`vesselsim.cli.
enable_compilation_cache`, or `jax_compilation_cache_dir`); elsewhere, and for any
program `jax.export` cannot serialise (one with host callbacks: equinox's runtime checks
unless EQX_ON_ERROR=nan), it is `equinox.filter_jit` of `fn`.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import inspect
import os
import pathlib
import pickle
from collections.abc import Callable

import equinox as eqx
import jax
from jax import export

_PACKAGE = pathlib.Path(__file__).parent


@functools.cache
def _source_digest() -> str:
    """sha256 over the package's Python sources (a changed file is a new program)."""
    digest = hashlib.sha256()
    for path in sorted(_PACKAGE.rglob("*.py")):
        digest.update(str(path.relative_to(_PACKAGE)).encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def _store() -> pathlib.Path | None:
    root = jax.config.jax_compilation_cache_dir
    return None if not root else pathlib.Path(root) / "programs"


def _key(name: str, treedef, static, leaves) -> str:
    static_leaves, static_treedef = jax.tree_util.tree_flatten(static)
    signature = (
        name,
        jax.__version__,
        jax.config.jax_enable_x64,
        jax.config.jax_numpy_rank_promotion,
        jax.config.jax_default_matmul_precision,
        _source_digest(),
        str(treedef),
        str(static_treedef),
        repr(static_leaves),
        [(tuple(x.shape), str(x.dtype)) for x in leaves],
    )
    return hashlib.sha256(repr(signature).encode()).hexdigest()


def _export(fn, treedef, static, leaves):
    """(serialised program, output structure) of fn at these arguments."""
    out_structure = {}

    def flat(*arrays):
        args = eqx.combine(jax.tree_util.tree_unflatten(treedef, arrays), static)
        out = fn(*args)
        # The output as a picklable skeleton (arrays as their shapes): a pickled treedef
        # of equinox modules does not unflatten in another process.
        out_structure["value"] = jax.tree_util.tree_map(
            lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype) if eqx.is_array(x) else x, out
        )
        return jax.tree_util.tree_leaves(eqx.filter(out, eqx.is_array))

    exported = export.export(jax.jit(flat))(*leaves)
    return exported.serialize(), out_structure["value"]


def _load_or_export(fn, name, key, store, treedef, static, leaves):
    """(program, output structure) from the store, else exported and stored; None where
    the program cannot be serialised (a host callback, an unpicklable static leaf): the
    in-process compilation is then all there is."""
    path = store / f"{name}-{key[:32]}.pkl"
    if path.exists():
        serialised, out_structure = pickle.loads(path.read_bytes())
    else:
        try:
            serialised, out_structure = _export(fn, treedef, static, leaves)
            blob = pickle.dumps((serialised, out_structure))
        except (ValueError, NotImplementedError, TypeError, AttributeError, pickle.PicklingError):
            return None
        _store_blob(store, path, blob)
    return export.deserialize(serialised), out_structure


def _store_blob(store: pathlib.Path, path: pathlib.Path, blob: bytes) -> None:
    """Keep `blob` at `path`, whole or not at all; a store that cannot take it (a full
    disk) costs this run only the store: one warning for the run, no partial file."""
    partial = path.with_suffix(f".{os.getpid()}.tmp")
    try:
        store.mkdir(parents=True, exist_ok=True)
        partial.write_bytes(blob)
        partial.replace(path)  # atomic: a concurrent reader sees all or nothing
    except OSError as err:
        with contextlib.suppress(OSError):
            partial.unlink()
        from .compilation_cache import cache_failed, os_reason

        cache_failed(str(store.parent), os_reason(err), during=True)


def stored_program(fn: Callable, name: str) -> Callable:
    """`fn` (a pure function of pytrees, equinox modules included), compiled once per
    argument structure and kept across processes where a cache directory is set (see the
    module docstring). `name` names the program in its key."""
    jitted = eqx.filter_jit(fn)
    loaded: dict[str, tuple] = {}
    # A program defined outside the package (a workflow's) is keyed by its own file too:
    # the package's digest would not see it change.
    where = inspect.getsourcefile(fn)
    if where is not None and _PACKAGE not in pathlib.Path(where).resolve().parents:
        name = f"{name}-{hashlib.sha256(pathlib.Path(where).read_bytes()).hexdigest()[:16]}"

    @functools.wraps(fn)
    def call(*args):
        store = _store()
        if store is None or os.environ.get("EQX_ON_ERROR", "raise") != "nan":
            return jitted(*args)
        dynamic, static = eqx.partition(args, eqx.is_array)
        leaves, treedef = jax.tree_util.tree_flatten(dynamic)
        if any(isinstance(x, jax.core.Tracer) for x in leaves):
            # Inside a transformation (jit, vmap, grad): a stored program has no batching
            # or derivative rules, and the outer program compiles it in anyway.
            return jitted(*args)
        key = _key(name, treedef, static, leaves)
        if key not in loaded:
            loaded[key] = _load_or_export(fn, name, key, store, treedef, static, leaves)
        if loaded[key] is None:
            return jitted(*args)
        program, skeleton = loaded[key]
        out_leaves = iter(program.call(*leaves))
        return jax.tree_util.tree_map(
            lambda x: next(out_leaves) if isinstance(x, jax.ShapeDtypeStruct) else x, skeleton
        )

    return call
