"""The Monte Carlo on a Dask cluster: members as tasks, written as they finish; a killed
worker, an interrupted study and a diverging sea.

One local cluster of two workers serves the module, with the tests' compilation cache, so
that a worker the nanny restarts after a kill loads the compiled solve instead of
compiling it again. The members are short (30 s of the loaded lift) so the whole file stays
within a minute or two once the first worker has compiled.
"""

import os
import pathlib
import signal
import time

import numpy as np
import pytest

from tuning.cluster import cluster_client, worker_count
from tuning.members import GRID_COLUMNS, STATS, StudyConfig, solve_members
from tuning.monte_carlo import run_study, sea_grid, write_results
from tuning.study_store import MemberStore
from vesselsim.reference import reference_scenario
from vesselsim.scenario import Lowering, Solver

# The notebook 04's study: its compiled solve is then shared through the cache.
SCENARIO = reference_scenario(manoeuvre=False, solver=Solver(1e-4, 1e-4, 0.5))
CONFIG = StudyConfig(SCENARIO, horizon=30.0, settle=10.0)
GRID = sea_grid(seeds=(0, 1, 2), hs=(1.0, 2.0), tp=(8.0,), relative_deg=(0.0, 90.0))
ROOT = pathlib.Path(__file__).resolve().parents[2]

# Two worker processes compiling beside the test run: minutes of CPU on a two-core machine.
# The default run keeps a study on a local Dask cluster through notebooks/04_monte_carlo
# and the study folder's resume, overwrite and member checks (tests/tuning/
# test_study_folders.py); these run with the slow checks.
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def cache():
    """The tests' compilation cache (tests/conftest.py), which the notebooks share."""
    return os.environ["VESSELSIM_CACHE_DIR"]


@pytest.fixture(scope="module")
def client(cache):
    with cluster_client(2, cache_dir=cache) as c:
        yield c


@pytest.fixture(scope="module")
def reference(client, tmp_path_factory):
    """The grid, uninterrupted, and its members.csv text."""
    stats, info = run_study(client, GRID, CONFIG, progress=False)
    return stats, info, _csv(stats, info, tmp_path_factory.mktemp("reference"))


def _csv(stats, info, folder) -> str:
    from tuning.monte_carlo import Limits, operability

    limits = Limits()
    write_results(stats, info, operability(stats, limits), limits, folder)
    return (pathlib.Path(folder) / "members.csv").read_text()


def test_the_local_workers_are_single_threaded_on_cpus_of_their_own(client):
    def setting():
        import sys

        import jax

        return (
            sorted(os.sched_getaffinity(0)),
            os.environ["OMP_NUM_THREADS"],
            jax.config.jax_enable_x64,
            # Spawned, not forked: a fork would hold this test process's modules.
            "_pytest" not in sys.modules,
        )

    seen = list(client.run(setting).values())
    cpus = [tuple(s[0]) for s in seen]
    assert all(len(c) == 1 for c in cpus) and len(set(cpus)) == len(cpus) == 2
    assert all(s[1] == "1" and s[2] and s[3] for s in seen)


def test_every_member_solves_once_on_the_cluster(reference):
    stats, info, _ = reference
    assert np.all(stats["ok"]) and info["computed"] == len(GRID["seed"]) == info["members"]
    assert info["workers"] == 2 and info["aggregate_real_time_factor"] > 0
    assert np.all(stats["steps"] > 0) and np.all(stats["max_tension_kn"] > stats["p95_tension_kn"])


@pytest.mark.slow  # a compile of the solve in this process besides the workers' (~1 min)
def test_the_cluster_matches_this_process(reference):
    stats = reference[0]
    rows = [dict(index=i, **{c: GRID[c][i].item() for c in GRID_COLUMNS}) for i in (0, 5)]
    # The same members solved here: equinox's checks raise here, not NaN as on the
    # workers, so the programs differ in their error paths only.
    for record in [r for row in rows for r in solve_members(CONFIG, [row])]:
        for k in STATS:
            np.testing.assert_allclose(stats[k][record["index"]], record[k], rtol=1e-9)


def test_a_killed_worker_loses_no_member(client, reference, tmp_path):
    _, _, expected = reference
    seen = []

    def kill_the_first(record):
        seen.append(record["index"])
        if len(seen) == 1:  # the worker that ran it has more members waiting
            os.kill(record["pid"], signal.SIGKILL)

    store = MemberStore(tmp_path)
    stats, info = run_study(client, GRID, CONFIG, store, progress=False, on_record=kill_the_first)
    assert sorted(seen) == list(range(len(GRID["seed"])))  # each member once
    assert sorted(store.finished(GRID, CONFIG)) == list(range(len(GRID["seed"])))
    assert _csv(stats, info, tmp_path / "out") == expected
    deadline = time.time() + 60  # the nanny brings the killed worker back
    while worker_count(client) < 2 and time.time() < deadline:
        time.sleep(0.5)
    assert worker_count(client) == 2


def test_an_interrupted_study_resumes_without_computing_a_member_twice(client, reference, tmp_path):
    _, _, expected = reference
    first = []

    def interrupt(record):
        first.append(record["index"])
        if len(first) == 3:
            raise KeyboardInterrupt

    store = MemberStore(tmp_path)
    with pytest.raises(KeyboardInterrupt):
        run_study(client, GRID, CONFIG, store, progress=False, on_record=interrupt)
    kept = {i: store.path(i).stat().st_mtime_ns for i in store.finished(GRID, CONFIG)}
    assert sorted(kept) == sorted(first)
    second = []
    store.check_resumable("--resume", GRID, CONFIG)
    stats, info = run_study(
        client,
        GRID,
        CONFIG,
        store,
        resume=True,
        progress=False,
        on_record=lambda r: second.append(r["index"]),
    )
    assert set(second).isdisjoint(kept) and sorted([*kept, *second]) == list(range(12))
    assert info["resumed"] == len(kept) and info["computed"] == 12 - len(kept)
    assert {i: store.path(i).stat().st_mtime_ns for i in kept} == kept  # not rewritten
    assert _csv(stats, info, tmp_path / "out") == expected


def test_a_resume_of_another_grid_is_refused(tmp_path):
    store = MemberStore(tmp_path)
    with pytest.raises(ValueError, match="--resume: .* holds no study to resume"):
        store.check_resumable("--resume", GRID, CONFIG)
    store.start(GRID, CONFIG)
    other = sea_grid(seeds=(0, 1, 2), hs=(1.0, 3.0), tp=(8.0,), relative_deg=(0.0, 90.0))
    with pytest.raises(ValueError, match="differs in hs"):
        store.check_resumable("--resume", other, CONFIG)
    with pytest.raises(ValueError, match="differs in horizon"):
        store.check_resumable("--resume", GRID, StudyConfig(SCENARIO, horizon=31.0, settle=10.0))


def test_a_diverging_sea_is_flagged_and_the_others_go_on(client, reference, tmp_path):
    stats_ref = reference[0]
    grid = sea_grid(seeds=(0,), hs=(1.0, 25.0), tp=(8.0,), relative_deg=(90.0,))
    stats, info = run_study(client, grid, CONFIG, MemberStore(tmp_path), progress=False)
    assert stats["ok"].tolist() == [True, False] and info["failed"] == 1
    assert stats["reason"][1].startswith("solver: ") or "non-finite" in stats["reason"][1]
    assert all(np.isnan(stats[k][1]) for k in STATS)
    # The calm member is the reference study's own (seed 0, Hs 1 m, 90°), bit for bit.
    i = int(
        np.flatnonzero((GRID["seed"] == 0) & (GRID["hs"] == 1.0) & (GRID["relative_deg"] == 90.0))[
            0
        ]
    )
    assert all(stats[k][0] == stats_ref[k][i] for k in STATS)


def test_a_member_keeps_its_time_series_on_request(client, reference, tmp_path):
    import dataclasses

    import xarray as xr

    stats_ref = reference[0]
    config = dataclasses.replace(CONFIG, series=True)
    grid = {c: v[:2] for c, v in GRID.items()}
    store = MemberStore(tmp_path)
    stats, _ = run_study(client, grid, config, store, progress=False)
    for i in range(2):
        with xr.open_dataset(store.path(i).with_suffix(".nc"), engine="h5netcdf") as ds:
            window = ds.where(ds.t_s >= config.settle, drop=True)
            assert float(abs(window.roll_deg).max()) == stats["max_roll_deg"][i]
            assert float(window.top_tension_kn.max()) == stats["max_tension_kn"][i]
            assert ds.roll_deg.attrs["units"] == "deg" and ds.attrs["seed"] == grid["seed"][i]
        # The series change nothing of the statistics: the same members, bit for bit.
        assert all(stats[k][i] == stats_ref[k][i] for k in STATS)


@pytest.mark.slow  # a lowering's solve compiles for about a minute
def test_a_lowering_member_reaches_its_depth_and_reports_its_slack_sling_figures():
    lowering = SCENARIO.replace(lowering=Lowering(depth=10.0, speed=1.0))
    config = StudyConfig(lowering, horizon=40.0, settle=0.0)
    member = dict(index=0, seed=0, hs=1.0, tp=8.0, relative_deg=0.0)
    member.update(wind_speed=0.0, wind_relative_deg=0.0)  # a member of a grid without wind
    (record,) = solve_members(config, [member])
    assert record["ok"], record["reason"]
    # In air at the start, wet at depth: the top tension falls by the payload's buoyancy
    # (1025 kg/m³ × 100 t / 7850 kg/m³ × g ≈ 128 kN) and never near the slack line.
    assert record["max_tension_kn"] - record["min_tension_kn"] > 100.0
    assert record["slack_events"] == 0 and record["min_tension_kn"] > 98.1
    assert 1.0 < record["dynamic_amplification"] < 1.5
