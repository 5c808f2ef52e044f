"""Settings vesselsim applies before JAX starts its CPU backend (jaxlib 0.10.2).

**One CPU for the XLA runtime.** With two or more CPUs, a compiled solve can deadlock:
XLA:CPU runs independent thunks side by side on its intra-op thread pool, and jaxlib's
batched LAPACK kernels (LU for `jnp.linalg.solve`, `eigh`, on vmapped batches) split
their batch over that same pool and wait for it (`jax::ParallelBatchMap`). When every
pool thread sits inside such a kernel, the work they wait for is queued behind them and
never runs. We caught it in the closed-loop tests on the 2-core CI machine: a native
stack of the hung process showed both pool threads in `ParallelBatchMap` (one in
`LuDecomposition`, one in `EigenvalueDecompositionSymmetric`) and every other thread
idle, with no CPU used. A pool of one thread runs those batches inline and cannot
deadlock. XLA sizes its pool from the CPUs the process may run on, so `pin_to_one_cpu`
restricts the process to one of them before the backend starts. Our solves are
sequential time-stepping loops and gain little from a second core; every timing in the
README was taken pinned to one core. Set VESSELSIM_ALL_CPUS=1 to keep all CPUs (and the
risk).

**Two XLA flags** from upstream reports against jaxlib 0.10.2:
`--xla_cpu_multi_thread_eigen=false` (the Eigen pool wedging on vmapped graphs) and
`--xla_cpu_experimental_ynn_fusion_type=` (the YNN fusion path hanging or crashing on
some reductions). They did not prevent the deadlock above; they are kept because they
cost little (about 7 % on a 400 s DP run). A flag the user set in XLA_FLAGS is left as
set.

XLA reads both when the backend starts (the first computation), not when jax is
imported.
"""

import os

SAFE_CPU_FLAGS = {
    "--xla_cpu_multi_thread_eigen": "false",
    "--xla_cpu_experimental_ynn_fusion_type": "",
}


def add_safe_cpu_flags(environ=os.environ) -> str:
    """Append each flag of SAFE_CPU_FLAGS that XLA_FLAGS does not name; returns XLA_FLAGS."""
    flags = environ.get("XLA_FLAGS", "").split()
    named = {f.split("=", 1)[0] for f in flags}
    flags += [f"{name}={value}" for name, value in SAFE_CPU_FLAGS.items() if name not in named]
    environ["XLA_FLAGS"] = " ".join(flags)
    return environ["XLA_FLAGS"]


def pin_to_one_cpu(environ=os.environ) -> set[int] | None:
    """Restrict this process (and the processes it starts) to the lowest CPU it may use,
    unless VESSELSIM_ALL_CPUS is set or the platform cannot; returns the CPU set in force
    (None where affinity is not supported)."""
    if not hasattr(os, "sched_setaffinity"):
        return None
    cpus = os.sched_getaffinity(0)
    if environ.get("VESSELSIM_ALL_CPUS") or len(cpus) <= 1:
        return cpus
    os.sched_setaffinity(0, {min(cpus)})
    return os.sched_getaffinity(0)
