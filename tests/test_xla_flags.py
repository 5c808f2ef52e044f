"""The XLA:CPU flags vesselsim sets, and the CPU affinity it leaves alone, on import."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from vesselsim.xla_flags import SAFE_CPU_FLAGS, add_safe_cpu_flags

ROOT = Path(__file__).resolve().parents[1]


def test_flags_are_added_to_an_empty_environment():
    env = {}
    flags = add_safe_cpu_flags(env).split()
    assert flags == [f"{k}={v}" for k, v in SAFE_CPU_FLAGS.items()]


def test_a_flag_the_user_set_is_kept_and_others_preserved():
    env = {"XLA_FLAGS": "--xla_cpu_multi_thread_eigen=true --xla_dump_to=somewhere"}
    flags = add_safe_cpu_flags(env).split()
    assert "--xla_cpu_multi_thread_eigen=true" in flags
    assert "--xla_cpu_multi_thread_eigen=false" not in flags
    assert "--xla_dump_to=somewhere" in flags
    assert "--xla_cpu_experimental_ynn_fusion_type=" in flags
    assert add_safe_cpu_flags(env).split() == flags  # idempotent


def test_the_test_process_runs_with_the_flags():
    flags = os.environ["XLA_FLAGS"].split()
    for name in SAFE_CPU_FLAGS:
        assert any(f.split("=", 1)[0] == name for f in flags), name


def cpu_set():
    if not hasattr(os, "sched_getaffinity"):
        pytest.skip("no CPU affinity on this platform")
    cpus = os.sched_getaffinity(0)
    if len(cpus) < 2:
        pytest.skip(f"needs 2 or more CPUs, this process may use {sorted(cpus)}")
    return cpus


IMPORT_AND_COMPUTE = """
import json, os
seen = [sorted(os.sched_getaffinity(0))]
import vesselsim
seen.append(sorted(os.sched_getaffinity(0)))
import tests.conftest  # the test setup neither
seen.append(sorted(os.sched_getaffinity(0)))
import jax.numpy as jnp
float(jnp.sum(jnp.arange(3.0)))  # the CPU backend starts
seen.append(sorted(os.sched_getaffinity(0)))
print(json.dumps(seen))
"""


def test_import_leaves_the_cpu_affinity_unchanged():
    cpus = cpu_set()
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    done = subprocess.run(
        [sys.executable, "-c", IMPORT_AND_COMPUTE],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stdout + done.stderr
    before, after_import, after_conftest, after_backend = json.loads(done.stdout.splitlines()[-1])
    assert before == sorted(cpus)
    assert after_import == before, "import vesselsim changed the CPU affinity"
    assert after_conftest == before, "tests/conftest.py changed the CPU affinity"
    assert after_backend == before, "starting JAX's CPU backend changed the CPU affinity"
