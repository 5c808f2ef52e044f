"""Which CPUs a local cluster's workers take: the idlest ones, read from /proc/stat."""

import pytest

from tuning.cluster import busy_fractions, idlest_cpus

BEFORE = """cpu  300 0 100 1600 0 0 0 0 0 0
cpu0 100 0 50 800 0 0 0 0 0 0
cpu1 200 0 50 800 0 0 0 0 0 0
intr 12345
"""
# Over the interval cpu0 spent 90 of 100 ticks busy (user + system), cpu1 10 of 100
# (the rest idle or waiting on I/O).
AFTER = """cpu  400 0 100 1700 0 0 0 0 0 0
cpu0 180 0 60 810 0 0 0 0 0 0
cpu1 210 0 50 880 10 0 0 0 0 0
intr 23456
"""


def test_busy_fractions_are_each_cpus_busy_share_of_the_interval():
    assert busy_fractions(BEFORE, AFTER) == pytest.approx({0: 0.9, 1: 0.1})


def test_a_worker_takes_the_cpu_another_process_leaves_idle():
    texts = iter([BEFORE, AFTER])
    assert idlest_cpus([0, 1], 1, sample_s=0.0, read=lambda: next(texts)) == [1]
    texts = iter([BEFORE, AFTER])
    assert idlest_cpus([0, 1], 2, sample_s=0.0, read=lambda: next(texts)) == [0, 1]


def test_without_counters_the_first_cpus_are_taken():
    assert idlest_cpus([3, 1, 2], 2, read=lambda: None) == [3, 1]
    assert idlest_cpus([3, 1, 2], 3) == [3, 1, 2]


def test_the_live_counters_name_every_cpu_the_process_may_use():
    from tuning.cluster import available_cpus, proc_stat

    text = proc_stat()
    if text is None:
        pytest.skip("no /proc/stat here")
    fractions = busy_fractions(text, proc_stat())
    assert set(available_cpus()) <= set(fractions)
    assert all(0.0 <= f <= 1.0 for f in fractions.values())
