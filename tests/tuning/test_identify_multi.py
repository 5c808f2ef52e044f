"""Identification from several experiments, with their blocks on a Dask cluster.

Two short thruster tests at the truth, each with its own time grid and noise (61 samples
each, so that a process compiles one block program for both). One local cluster of two
workers serves the module. The compiles (about a minute each on one core) dominate the
module's time: the workers compile their block while this process simulates the
experiments and compiles the independent reference, so that they run side by side.
"""

import contextlib
import functools
import pathlib
import types

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tests.finite_differences import assert_jvp_matches_central_differences
from tuning import cluster
from tuning import identify as idf
from tuning.identify import (
    FIT_DT,
    Fit,
    Measurements,
    distributed_blocks,
    experiment_block,
    experiment_residuals,
    fixed_parameters,
    parameter_vector,
    residuals_and_jacobian,
    save_measurements,
    simulate_experiment,
    truth_parameters,
)
from vesselsim.reference import reference_scenario
from vesselsim.user_input import EXIT_INPUT, run_command

SCENARIO = reference_scenario()  # the paper's vessel, load and current
GROUPS = ("damping",)  # three parameters: a cheap Jacobian, and identifiable in 60 s
SAMPLES = 61  # in each experiment


@pytest.fixture(scope="module")
def client():
    with cluster.cluster_client(2) as c:
        yield c


def _worker_addresses(client) -> list[str]:
    return sorted(client.scheduler_info(n_workers=-1)["workers"])


@pytest.fixture(scope="module")
def warm_workers(client, fixed):
    """Each worker compiles the block for SAMPLES samples, on placeholder data, without
    waiting: the futures, gathered before the blocks are compared."""
    t = np.arange(SAMPLES, dtype=float)
    placeholder = Measurements(t, np.zeros((SAMPLES, 4)), np.zeros((SAMPLES, 3)))
    x = parameter_vector(truth_parameters(SCENARIO), GROUPS)
    return [
        client.submit(
            experiment_block, SCENARIO, x, GROUPS, fixed, placeholder, workers=[w], pure=False
        )
        for w in _worker_addresses(client)
    ]


@pytest.fixture(scope="module")
def experiments():
    """60 s sampled every second and 120 s every 2 s, with different noise."""
    pair = (
        simulate_experiment(SCENARIO, 60.0, sample=1.0, seed=1),
        simulate_experiment(SCENARIO, 120.0, sample=2.0, seed=2),
    )
    assert [d.t.shape[0] for d in pair] == [SAMPLES, SAMPLES]
    return pair


@pytest.fixture(scope="module")
def fixed():
    return fixed_parameters(SCENARIO, GROUPS)


@pytest.fixture(scope="module")
def x0():
    """The fit's parameter vector with the damping 20 % low: residuals well above noise."""
    return parameter_vector({"damping": truth_parameters(SCENARIO)["damping"] * 0.8}, GROUPS)


@functools.cache
def _own_program(fixed):
    """One experiment's (r, J) by the single-experiment path alone: its residual function,
    and `jax.jacfwd` of it (the residuals as its aux), compiled in this process, the data
    as arguments so that both experiments share the compile."""

    def residuals(x, t, outputs, inputs):
        data = Measurements(t, outputs, inputs)
        r = experiment_residuals(SCENARIO, x, GROUPS, fixed, data, FIT_DT)
        return r, r

    return jax.jit(jax.jacfwd(residuals, has_aux=True))


def _own_block(x, data, fixed):
    jac, r = _own_program(fixed)(jnp.asarray(x), data.t, data.outputs, data.inputs)
    return np.asarray(r), np.asarray(jac)


@pytest.fixture(scope="module")
def blocks(client, warm_workers, experiments, fixed, x0):
    """The blocks at x0: the reference in this process, every experiment on the first
    worker (what a one-worker cluster computes), and `distributed_blocks` on both."""
    reference = [_own_block(x0, d, fixed) for d in experiments]
    client.gather(warm_workers)
    before = client.run(_blocks_computed)
    first = _worker_addresses(client)[0]
    pinned = [
        client.submit(experiment_block, SCENARIO, x0, GROUPS, fixed, d, workers=[first], pure=False)
        for d in experiments
    ]
    one = client.gather(pinned)
    between = client.run(_blocks_computed)
    two = distributed_blocks(client, SCENARIO, x0, GROUPS, fixed, experiments)
    after = client.run(_blocks_computed)
    ran = {w: (between[w] - before[w], after[w] - between[w]) for w in before}
    return types.SimpleNamespace(reference=reference, one=one, two=two, ran=ran)


def _blocks_computed() -> int:
    """On a worker: the calls of its compiled block programs so far."""
    info = idf.block_program.cache_info()
    return info.hits + info.misses


def _assert_close(actual, expected, rel):
    """|actual − expected| ≤ rel · max |expected|, column by column for a matrix (each
    parameter's sensitivities have a scale of their own)."""
    expected = np.asarray(expected)
    scale = np.max(np.abs(expected), axis=0)
    assert np.all(scale > 0)
    assert np.all(np.abs(actual - expected) <= rel * scale), np.max(np.abs(actual - expected))


@pytest.mark.slow  # a two-worker cluster compiling beside this process: minutes on two cores
def test_the_stacked_blocks_are_each_experiments_own_in_order(blocks):
    r, jac = blocks.two
    assert r.shape == (2 * 4 * SAMPLES,) and jac.shape == (2 * 4 * SAMPLES, 3)
    (r_a, jac_a), (r_b, jac_b) = blocks.reference
    # The experiments differ (grid, noise), so a swapped or repeated block would show.
    assert not np.allclose(r_a, r_b) and not np.allclose(jac_a, jac_b)
    # To 1e-10 only: the reference is another program, which XLA may fuse and order
    # differently (on x86_64 with jaxlib 0.10.2 they agree bit for bit).
    _assert_close(r, np.concatenate([r_a, r_b]), 1e-10)
    _assert_close(jac, np.concatenate([jac_a, jac_b]), 1e-10)


@pytest.mark.slow  # the module's cluster (see above)
def test_the_blocks_are_the_same_bit_for_bit_on_one_worker_and_on_two(blocks):
    first, second = sorted(blocks.ran)
    # (blocks in the one-worker run, blocks in the two-worker run) on each worker.
    assert blocks.ran == {first: (2, 1), second: (0, 1)}
    r_one = np.concatenate([r for r, _ in blocks.one])
    jac_one = np.concatenate([jac for _, jac in blocks.one])
    r_two, jac_two = blocks.two
    # One compiled program, one thread on either worker: the same bits.
    assert np.array_equal(r_two, r_one) and np.array_equal(jac_two, jac_one)
    r_here = np.concatenate([r for r, _ in blocks.reference])
    jac_here = np.concatenate([jac for _, jac in blocks.reference])
    _assert_close(r_two, r_here, 1e-10)
    _assert_close(jac_two, jac_here, 1e-10)


@pytest.mark.slow  # the module's cluster (see above)
def test_the_distributed_jacobian_is_the_derivative_of_the_residuals(
    client, experiments, fixed, x0
):
    """Through `jax.pure_callback` and the custom JVP, as Levenberg–Marquardt sees them:
    the JVP of a weighted sum of the residuals (J @ e_i from the workers) against central
    differences of the workers' residuals, in every damping parameter (log scale)."""
    evaluate = residuals_and_jacobian(SCENARIO, GROUPS, fixed, experiments, client=client)
    n = sum(4 * d.t.shape[0] for d in experiments)
    weights = jnp.asarray(np.random.default_rng(0).normal(size=n))
    cost = lambda x: weights @ evaluate(x)[0]
    assert_jvp_matches_central_differences(cost, jnp.asarray(x0), [1e-4, 1e-4, 1e-4], 1e-7)


@pytest.mark.slow  # the module's cluster (see above)
def test_a_fit_of_two_experiments_on_the_cluster_finds_the_damping(client, experiments):
    """From 30 % low (identify's default start), the data being the truth plus noise of
    the fit's own σ: each estimate within three of its standard errors of the truth."""
    fit = idf.identify(SCENARIO, experiments, GROUPS, client=client, max_steps=30, progress=False)
    assert fit.success
    truth = np.asarray(truth_parameters(SCENARIO)["damping"])
    z = (fit.estimate - truth) / fit.std_error
    assert np.all(np.abs(z) < 3.0), z
    assert fit.dof == 2 * 4 * SAMPLES - 3
    # The noise model is right: the residual variance is about 1 per degree of freedom.
    assert 0.75 < fit.rss / fit.dof < 1.25


def _synthetic(n: int, sample: float) -> Measurements:
    """n samples every `sample` s of a steady drift, pushed by the test programme."""
    t = np.arange(n) * sample
    outputs = np.column_stack([0.1 * t, -0.05 * t, 0.01 * t, np.full(n, -2.0)])
    return Measurements(t, outputs, np.asarray(idf.excitation(t)))


def test_a_bad_experiment_in_the_sequence_is_named_before_any_solve():
    with pytest.raises(ValueError, match=r"experiment 1: t_s must be 1-D with at least 50"):
        idf.identify(SCENARIO, [_synthetic(120, 1.0), _synthetic(10, 1.0)], GROUPS)
    with pytest.raises(ValueError, match="no experiments"):
        idf.identify(SCENARIO, [], GROUPS)


# --- The command line -----------------------------------------------------------------


def _file(folder: pathlib.Path, name: str, n: int, sample: float) -> pathlib.Path:
    return save_measurements(_synthetic(n, sample), folder / name)


def _fake_fit(groups):
    names = [n for g in groups for n in idf.NAMES[g][0]]
    units = [u for g in groups for u in idf.NAMES[g][1]]
    ones = np.ones(len(names))
    return Fit(names, units, ones, ones, 1.0, 1, True)


@pytest.fixture
def seen(monkeypatch):
    """identify replaced by a fake that records its arguments and returns at once."""
    calls = {}

    def fake(scenario, data, groups, **kwargs):
        calls["data"], calls["groups"], calls["kwargs"] = data, groups, kwargs
        return _fake_fit(groups)

    monkeypatch.setattr(idf, "identify", fake)
    return calls


def test_two_data_files_are_two_experiments_in_order(tmp_path, seen, capsys):
    a = _file(tmp_path, "a.csv", 120, 1.0)
    b = _file(tmp_path, "b.nc", 80, 0.5)
    argv = ["--data", str(a), str(b), "--groups", "damping"]
    assert run_command("identify", idf.main, argv) == 0
    data = seen["data"]
    assert len(data) == 2 and all(isinstance(d, Measurements) for d in data)
    assert [d.t.shape[0] for d in data] == [120, 80]
    np.testing.assert_allclose(data[1].t, np.arange(80) * 0.5)
    np.testing.assert_allclose(data[1].inputs, idf.excitation(np.arange(80) * 0.5), rtol=1e-9)
    assert seen["groups"] == ["damping"] and seen["kwargs"] == {}
    out = capsys.readouterr().out
    assert "200 samples of 2 experiments" in out
    assert "2 experiments' blocks in this process" in out


def test_a_bad_second_data_file_names_data_and_the_file(tmp_path, seen, capsys):
    good = _file(tmp_path, "good.csv", 120, 1.0)
    bad = tmp_path / "bad.csv"
    bad.write_text(good.read_text().replace("heading_deg", "heading_rad", 1))
    code = run_command("identify", idf.main, ["--data", str(good), str(bad)])
    err = capsys.readouterr().err
    assert code == EXIT_INPUT and "data" not in seen
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("identify: error: --data"), err
    assert str(bad) in lines[0] and "heading_rad" in lines[0]


def test_with_workers_the_fit_gets_the_clusters_client(tmp_path, seen, capsys, monkeypatch):
    made = {}

    class FakeClient:
        pass

    def fake_cluster_client(workers=None, scheduler=None, cache_dir=None):
        made["args"] = (workers, scheduler)
        made["client"] = FakeClient()
        return contextlib.nullcontext(made["client"])

    monkeypatch.setattr(cluster, "cluster_client", fake_cluster_client)
    monkeypatch.setattr(cluster, "worker_count", lambda client: 1)
    argv = ["--data", str(_file(tmp_path, "a.csv", 120, 1.0)), "--workers", "1"]
    assert run_command("identify", idf.main, argv) == 0
    assert made["args"] == (1, None) and seen["kwargs"] == {"client": made["client"]}
    assert "1 experiment's block on 1 Dask worker of a local cluster" in capsys.readouterr().out


@pytest.mark.parametrize(
    "argv, named",
    [
        (["--workers", "0"], "--workers"),
        (["--workers", "100000"], "--workers"),
        (["--scheduler", "not an address"], "--scheduler"),
        (["--workers", "1", "--scheduler", "tcp://127.0.0.1:8786"], "--scheduler"),
    ],
)
def test_a_bad_cluster_option_is_one_line_and_exit_2(argv, named, seen, capsys, monkeypatch):
    def no_cluster(*args, **kwargs):
        raise AssertionError("a cluster was started before the options were checked")

    monkeypatch.setattr(cluster, "cluster_client", no_cluster)
    monkeypatch.setattr(idf, "simulate_experiment", no_cluster)
    assert run_command("identify", idf.main, argv) == EXIT_INPUT
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("identify: error:"), lines
    assert named in lines[0]
