"""The CPU pinning and XLA:CPU flags vesselsim sets against the jaxlib 0.10.2 deadlock."""

import os

import pytest

from vesselsim._xla_flags import SAFE_CPU_FLAGS, add_safe_cpu_flags, pin_to_one_cpu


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


def test_the_test_process_runs_on_one_cpu():
    """A pool of one XLA thread cannot deadlock in the batched LAPACK kernels."""
    if not hasattr(os, "sched_getaffinity"):
        pytest.skip("no CPU affinity on this platform")
    assert len(os.sched_getaffinity(0)) == 1


def test_pinning_respects_the_opt_out():
    if not hasattr(os, "sched_getaffinity"):
        pytest.skip("no CPU affinity on this platform")
    before = os.sched_getaffinity(0)
    assert pin_to_one_cpu({"VESSELSIM_ALL_CPUS": "1"}) == before
