"""XLA:CPU flags vesselsim sets before JAX starts its CPU backend (jaxlib 0.10.2).

**No CPU pinning.** jaxlib 0.10.0–0.10.2 split batched LAPACK kernels (LU for
`jnp.linalg.solve`, `eigh`/`pinv`, on vmapped batches) over XLA:CPU's intra-op thread
pool and wait inside that pool (`jax::ParallelBatchMap`); when every pool thread waits,
the work they wait for is queued behind them and a compiled solve deadlocks. It showed on
the 2-core CI machine: both pool threads in `ParallelBatchMap`, one in `LuDecomposition`
(ω = B⁻¹p), one in `EigenvalueDecompositionSymmetric` (the allocation's `pinv`).
vesselsim once worked around it by restricting the process to one CPU at import (XLA
sizes its pool from the CPUs the process may run on). It no longer does: the small
solves of the closed loop are closed forms and unrolled Cholesky factorisations
(`vesselsim.linalg`, the allocation's Gram solve in `vesselsim.control.allocation`), so
the closed-loop model makes no LAPACK call, batched or not, and `import vesselsim`
leaves the process's CPU affinity as it found it. A LAPACK call that comes back into a
vmapped solve brings the hazard back with it (a library's implicit solver factoring its
Newton matrix with `jnp.linalg` is one way): tests/test_cpu_stress.py runs batched
closed-loop solves on two CPUs and fails on LAPACK custom calls in their compiled
programs. To time on one core, run under `taskset -c 1`.

**`--xla_cpu_use_fusion_emitters=false`**: XLA:CPU then emits its fusions with the
classic elemental emitters, not the MLIR fusion emitters. On the loaded case study's
solve (`benchmarks/compile_case_study.py`: 60 s, one core of the 2-core x86_64 machine,
no persistent cache, a fresh process each) the backend compile fell from 35–48 s to
19–22 s and a step from 1272–1460 µs to 1032–1080 µs (one run of five: 1468 µs; the
host's noise); the whole case study went from 165/306× to 201/370× real time
(loaded/unloaded) with the same summary to the last printed digit.
`--xla_backend_optimization_level=1` cut a further 4–6 s of compile, at a step cost that
this host's noise did not resolve; it is not set.

**Two XLA flags** from upstream reports against jaxlib 0.10.2:
`--xla_cpu_multi_thread_eigen=false` (the Eigen pool wedging on vmapped graphs) and
`--xla_cpu_experimental_ynn_fusion_type=` (the YNN fusion path hanging or crashing on
some reductions). They did not prevent the deadlock above; they are kept because they
cost little (about 7 % on a 400 s DP run). A flag the user set in XLA_FLAGS is left as
set.

XLA reads them when the backend starts (the first computation), not when jax is
imported.
"""

import os

SAFE_CPU_FLAGS = {
    "--xla_cpu_multi_thread_eigen": "false",
    "--xla_cpu_experimental_ynn_fusion_type": "",
    "--xla_cpu_use_fusion_emitters": "false",
}


def add_safe_cpu_flags(environ=os.environ) -> str:
    """Append each flag of SAFE_CPU_FLAGS that XLA_FLAGS does not name; returns XLA_FLAGS."""
    flags = environ.get("XLA_FLAGS", "").split()
    named = {f.split("=", 1)[0] for f in flags}
    flags += [f"{name}={value}" for name, value in SAFE_CPU_FLAGS.items() if name not in named]
    environ["XLA_FLAGS"] = " ".join(flags)
    return environ["XLA_FLAGS"]
