"""Strict numerics for every test: float64 and no implicit rank promotion.

Compiled solves go to a persistent cache shared with the notebooks' kernels (they inherit
VESSELSIM_CACHE_DIR), so a notebook that runs a solve a test already compiled skips it.
As the `vesselsim` command does, the tests run with EQX_ON_ERROR=nan (set before equinox
is imported): JAX caches no program with equinox's host-callback checks
(tests/test_cli_cache.py), and solve failures are read from diffrax's result codes.
The XLA:CPU flags of `vesselsim.xla_flags` are set first. The tests run on every CPU the
process may use: the batched LAPACK kernels that once deadlocked a closed-loop test on two
CPUs (jaxlib 0.10.2) are gone from the closed loop (`vesselsim.linalg`), and
tests/test_cpu_stress.py checks that on two CPUs.
"""

import atexit
import os
import shutil
import tempfile

os.environ.setdefault("EQX_ON_ERROR", "nan")

from vesselsim.xla_flags import add_safe_cpu_flags  # noqa: E402

# Before any computation; notebook kernels inherit the flags through XLA_FLAGS.
add_safe_cpu_flags()

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_rank_promotion", "raise")

if "VESSELSIM_CACHE_DIR" not in os.environ:
    # The session's own cache (the subprocesses it starts share it), gone when it ends.
    os.environ["VESSELSIM_CACHE_DIR"] = tempfile.mkdtemp(prefix="vesselsim-jax-cache-")
    atexit.register(shutil.rmtree, os.environ["VESSELSIM_CACHE_DIR"], ignore_errors=True)

from vesselsim.cli import enable_compilation_cache  # noqa: E402

enable_compilation_cache()
