"""Strict numerics for every test: float64 and no implicit rank promotion.

Compiled solves go to a persistent cache shared with the notebooks' kernels (they inherit
VESSELSIM_CACHE_DIR), so a notebook that runs a solve a test already compiled skips it.
As the `vesselsim` command does, the tests run with EQX_ON_ERROR=nan (set before equinox
is imported): JAX caches no program with equinox's host-callback checks
(tests/test_cli_cache.py), and solve failures are read from diffrax's result codes.
The process is pinned to one CPU and the XLA:CPU flags of `vesselsim._xla_flags` are set
first: with two CPUs, jaxlib 0.10.2's batched LAPACK kernels deadlocked a closed-loop test.
"""

import os
import tempfile

os.environ.setdefault("EQX_ON_ERROR", "nan")

from vesselsim._xla_flags import add_safe_cpu_flags, pin_to_one_cpu  # noqa: E402

# Before any computation; notebook kernels inherit both (one CPU: no LAPACK deadlock).
add_safe_cpu_flags()
pin_to_one_cpu()

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_rank_promotion", "raise")

os.environ.setdefault("VESSELSIM_CACHE_DIR", tempfile.mkdtemp(prefix="vesselsim-jax-cache-"))

from vesselsim.cli import enable_compilation_cache  # noqa: E402

enable_compilation_cache()
