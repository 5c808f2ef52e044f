"""XLA:CPU runtime flags that vesselsim sets before JAX starts its backend.

jaxlib 0.10.2 on Linux x86-64 can wedge its CPU runtime: a compiled solve that ran a
moment before never returns, every thread parked on a futex and no CPU used. We saw it
intermittently in the closed-loop tests. Two upstream reports match the symptom:

- the multithreaded Eigen intra-op pool wedging on vmapped graphs, avoided by
  `--xla_cpu_multi_thread_eigen=false` (about 7 % slower on one of our 400 s DP runs);
- the YNN fusion path that jaxlib 0.10.2 enabled by default, hanging or crashing on some
  reductions, avoided by `--xla_cpu_experimental_ynn_fusion_type=` (empty: off).

XLA reads XLA_FLAGS once, when the backend starts (the first computation), not when jax
is imported; so this works as long as nothing has computed yet. A flag the user set in
XLA_FLAGS is left as the user set it.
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
