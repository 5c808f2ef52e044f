"""Batched closed-loop solves on two CPUs, repeated: they finish, agree from call to call, and
the compiled program calls no LAPACK.

jaxlib 0.10.0–0.10.2 split batched LAPACK kernels (LU, `eigh`) over XLA:CPU's intra-op
thread pool and wait inside it; with two or more CPUs a vmapped closed-loop solve could
deadlock (`vesselsim.xla_flags`). vesselsim no longer pins itself to one CPU, because the
closed loop's small solves are closed forms and unrolled factorisations (`vesselsim.linalg`,
the allocation's Gram solve). The hang was intermittent, so the deterministic guard is the
grep of the compiled program for LAPACK custom calls; the repeated solves check that the
runtime, with its full thread pool, gets through them.

Everything runs in a subprocess with a timeout: a deadlocked XLA runtime cannot be
interrupted from Python, and a hung test must fail rather than stall the suite.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TIMEOUT_S = 240
LAPACK_NAMES = ("lapack", "getrf", "getrs", "potrf", "syevd", "gesdd", "gesvd", "geqrf", "trsm")

# Reference vessel and crane, no wire: Tsit5 at a fixed 0.1 s step (inside the thruster
# loop's explicit stability limit), 5 s simulated, 50 steps a solve.
SCRIPT = r"""
import faulthandler, json, os, re, sys, time
faulthandler.dump_traceback_later(TIMEOUT - 20, exit=False)  # Python stacks, if it hangs

import vesselsim  # must leave both CPUs
cpus = sorted(os.sched_getaffinity(0))
assert len(cpus) >= 2, f"the stress run needs 2 or more CPUs, it may use {cpus}"

import diffrax
import jax
import jax.numpy as jnp
import numpy as np

from vesselsim.reference import (
    default_dp_controller, reference_crane_controller, reference_environment, reference_model,
)
from vesselsim.simulate import canonical, solve_closed_loop
from vesselsim.system import initial_closed_loop_state

start = time.perf_counter()
model = reference_model()
ctrl = default_dp_controller()
crane = reference_crane_controller(model)
# At rest with D, roll and pitch zero rather than in static equilibrium: the Newton solve
# for it costs more than all the stress calls, and 5 s of heave transient is harmless.
q0 = jnp.zeros(model.n).at[jnp.array([0, 1, 5])].set(ctrl.start).at[6:].set(model.crane_pose)
state0 = initial_closed_loop_state(model, ctrl, q0, crane)
envs = [reference_environment(seed) for seed in range(BATCH)]
model, ctrl, crane, state0, envs = canonical((model, ctrl, crane, state0, envs))
batch = jax.tree.map(lambda *leaves: jnp.stack(leaves), *envs)
ts = jnp.linspace(0.0, 5.0, 11)
build = time.perf_counter() - start


def run(env):
    out = solve_closed_loop(model, env, ctrl, state0, ts, crane, solver=diffrax.Tsit5(), dt=0.1)
    return out.state.q, out.signals.thrust_command, out.result == diffrax.RESULTS.successful


# Batched only: the deadlock was in batched LAPACK kernels (a batch of one runs inline).
lowered = jax.jit(jax.vmap(run)).lower(batch)
text = lowered.as_text()
targets = set(re.findall(r"custom_call\s*@([\w.]+)", text))
found = sorted(c for c in targets if any(k in c.lower() for k in LAPACK))
if not found and any(k in text.lower() for k in LAPACK):
    found = [k for k in LAPACK if k in text.lower()]  # another spelling of a call
batched = lowered.compile()
print("LAPACK " + json.dumps(found), flush=True)
compile_time = time.perf_counter() - start - build

start = time.perf_counter()
first = [np.asarray(x) for x in jax.block_until_ready(batched(batch))]
for _ in range(BATCHED_CALLS - 1):
    out = jax.block_until_ready(batched(batch))
calls = time.perf_counter() - start

q, thrust, ok = (np.asarray(x) for x in out)
assert np.all(ok), ok
assert np.all(np.isfinite(q)) and np.all(np.isfinite(thrust))
# The members differ (their seas do), and every call gives the first call's numbers: the
# runtime's thread pool neither reorders nor races the work.
assert not np.allclose(q[0], q[1]), "the batch's members should differ"
np.testing.assert_array_equal(q, first[0])
np.testing.assert_array_equal(thrust, first[1])
times = {"build_s": build, "compile_s": compile_time, "calls_s": calls}
print("RESULT " + json.dumps({"cpus": cpus, "lapack": found} | times))
"""

BATCH = 4
BATCHED_CALLS = 60  # 240 solves in batches of 4


def as_text(output) -> str:
    """What a timed-out subprocess wrote so far (bytes or str, depending on the platform)."""
    if isinstance(output, bytes):
        return output.decode(errors="replace")
    return output or ""


@pytest.fixture(scope="module")
def stress_run():
    if not hasattr(os, "sched_getaffinity"):
        pytest.skip("no CPU affinity on this platform")
    cpus = os.sched_getaffinity(0)
    if len(cpus) < 2:
        pytest.skip(f"needs 2 or more CPUs, this process may use {sorted(cpus)}")
    constants = (
        f"TIMEOUT = {TIMEOUT_S}\nBATCH = {BATCH}\n"
        f"BATCHED_CALLS = {BATCHED_CALLS}\nLAPACK = {LAPACK_NAMES!r}\n"
    )
    try:
        done = subprocess.run(
            [sys.executable, "-c", constants + SCRIPT],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=TIMEOUT_S,
        )
    except subprocess.TimeoutExpired as err:
        pytest.fail(
            f"closed-loop solves on {len(cpus)} CPUs hung: no result within {TIMEOUT_S} s "
            f"(a deadlock of the XLA:CPU runtime?)\nstdout:\n{as_text(err.stdout)}\n"
            f"stderr (tail, with the Python stacks):\n{as_text(err.stderr)[-6000:]}"
        )
    lines = [line for line in done.stdout.splitlines() if line.startswith(("LAPACK ", "RESULT "))]
    report = {line.split(" ", 1)[0]: json.loads(line.split(" ", 1)[1]) for line in lines}
    print(report)  # with -s: the CPUs, setup and call times
    return done, report


def test_compiled_closed_loop_calls_no_lapack(stress_run):
    done, report = stress_run
    assert "LAPACK" in report, f"the stress run failed before compiling:\n{done.stderr[-6000:]}"
    found = report["LAPACK"]
    assert found == [], (
        f"LAPACK custom calls in the compiled closed loop: {found}; batched LAPACK kernels can "
        "deadlock jaxlib 0.10.x's CPU runtime (use vesselsim.linalg)"
    )


def test_repeated_closed_loop_solves_on_two_cpus_finish(stress_run):
    done, report = stress_run
    assert done.returncode == 0 and "RESULT" in report, done.stdout + done.stderr[-6000:]
    assert len(report["RESULT"]["cpus"]) >= 2
