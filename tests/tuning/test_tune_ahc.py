"""The heave-compensation tuner (`tuning.tune_ahc`): its cost against the physics of a
compensated and an uncompensated hold, jax.grad of the batch cost against central
differences, a short descent, the command's outputs, and bad command lines.

The real solves share two compiled programs: the forward batch cost (one member, seed 1,
`SHORT` s) and the value and gradient (one member, seed 0, `SHORT` s); the command's run
below tunes and evaluates exactly those batches, so it compiles nothing new. Compiling
the gradient takes about two minutes on a 2-core machine: those tests are slow.
"""

import csv
import dataclasses
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from tuning import cluster, tune_ahc
from vesselsim.control.design import WINCH_GAINS_FIELDS, load_winch_gains, save_winch_gains
from vesselsim.control.winch import WinchGains
from vesselsim.reference import reference_scenario
from vesselsim.user_input import EXIT_INPUT, run_command
from vesselsim.wire import static_tip_force

SHORT = 15.0  # s: the shortest horizon the command takes (the 10 s window after 5 s)
SEA = dict(hs=(1.5,), tp=(8.0,), headings=(0.0,))
SCENARIO = reference_scenario(manoeuvre=False)  # the paper's vessel, holding its station


@pytest.fixture(scope="module")
def tuning_batch():
    return tune_ahc.make_ahc_batch(SCENARIO, (0,), **SEA, horizon=SHORT)


@pytest.fixture(scope="module")
def heldout_batch():
    return tune_ahc.make_ahc_batch(SCENARIO, (1,), **SEA, horizon=SHORT)


# --- The cost -----------------------------------------------------------------------------


def test_compensation_takes_the_tips_heave_out_of_the_payloads(heldout_batch):
    """Off, the payload rides the crane tip: the wire's axial mode (≈ 1 s) is far above
    the 8 s sea, so the payload heaves as the tip does, to a few percent. On, the drum
    pays out the tip's heave and the payload keeps still to better than a tenth of the
    tip's amplitude (a hundredth of its variance)."""
    # The window starts at the settle time, on the save grid.
    assert float(heldout_batch.ts[heldout_batch.window]) == tune_ahc.DEFAULT_SETTLE
    assert heldout_batch.size == 1
    off = WinchGains(compensation=0.0)
    on = WinchGains(compensation=1.0)
    _, aux_off = tune_ahc.batch_cost(off, heldout_batch)
    _, aux_on = tune_ahc.batch_cost(on, heldout_batch)
    assert bool(aux_off["ok"][0]) and bool(aux_on["ok"][0])
    t_off, t_on = aux_off["terms"], aux_on["terms"]
    # The tip moves by decimetres in a 1.5 m sea (a variance of 1e-3 m² or more).
    assert float(t_off["tip_variance"][0]) > 1e-3
    assert 0.8 < float(t_off["heave"][0]) < 1.25
    assert float(t_on["heave"][0]) < 1e-2
    # A compensating drum lifts and lowers the load against the tip's heave: its power is
    # about the wet weight W times the tip's heave rate, rms(ż) ≈ (2π / Tp) std(z) for a
    # narrow-banded sea; a drum that holds does almost no work.
    model, hydro = heldout_batch.model, heldout_batch.model.hydro
    tip = model.tip_position(heldout_batch.state.q)
    weight = float(np.linalg.norm(static_tip_force(model.wire, tip, hydro.rho, hydro.g)))
    rate = 2.0 * np.pi / 8.0 * math.sqrt(float(t_on["tip_variance"][0]))
    assert 0.5 < float(t_on["power_rms"][0]) / (weight * rate) < 2.0
    assert float(t_on["power_rms"][0]) > 10.0 * float(t_off["power_rms"][0])


def test_the_tuned_leaves_map_to_positive_gains_and_back():
    gains = WinchGains(kp=7e5, ki=3e6, payout_feedback=0.4, washout_time=90.0)
    theta = tune_ahc.to_params(gains, washout=True)
    assert set(theta) == {"log_payout_feedback", "log_kp", "log_ki", "log_washout_time"}
    back = tune_ahc.from_params(theta, WinchGains())
    for name in ("kp", "ki", "payout_feedback", "washout_time"):
        assert float(getattr(back, name)) == pytest.approx(float(getattr(gains, name)), 1e-12)
    # The untuned gains are the base's, not `gains`'.
    assert float(back.anti_windup) == float(WinchGains().anti_windup)
    shifted = tune_ahc.from_params({k: v - 50.0 for k, v in theta.items()}, WinchGains())
    assert all(float(getattr(shifted, n)) > 0 for n in ("kp", "ki", "payout_feedback"))
    with pytest.raises(ValueError, match="payout_feedback"):
        tune_ahc.to_params(WinchGains(payout_feedback=0.0))


def test_a_winch_gains_file_round_trips_and_refuses_bad_numbers(tmp_path):
    # The file holds every gain the controller has, no more.
    assert set(WINCH_GAINS_FIELDS) == {f.name for f in dataclasses.fields(WinchGains)}
    gains = WinchGains(kp=7.5e5, ki=2.5e6, payout_feedback=0.3)
    path = save_winch_gains(gains, tmp_path / "g.json", {"note": 1})
    doc = json.loads(path.read_text())
    assert set(WINCH_GAINS_FIELDS) <= set(doc) and doc["kp"] == 7.5e5
    back = load_winch_gains(path)
    assert all(float(getattr(back, n)) == float(getattr(gains, n)) for n in WINCH_GAINS_FIELDS)
    for key, value in (("kp", -1.0), ("compensation", 2.0), ("ki", 1e300), ("kp", "big")):
        bad = dict(doc, **{key: value})
        (tmp_path / "bad.json").write_text(json.dumps(bad))
        with pytest.raises(ValueError, match=key):
            load_winch_gains(tmp_path / "bad.json")


class _RecordingClient:
    """A stand-in Dask client: records each task's function and member, and answers
    each with a quadratic cost in θ (minimum at θ = log of twice the default gains)."""

    def __init__(self):
        self.calls = []

    def submit(self, fn, theta, spec, **options):
        self.calls.append((fn, spec))
        return theta

    def gather(self, futures):
        out = []
        for theta in futures:
            target = {k: np.log(2.0 * float(getattr(WinchGains(), k[4:]))) for k in theta}
            cost = sum(float((theta[k] - target[k]) ** 2) for k in theta)
            grad = {k: 2.0 * (np.asarray(theta[k]) - target[k]) for k in theta}
            aux = {"cost": np.array([cost]), "terms": {"heave": np.array([cost])}}
            out.append(((np.asarray(cost), {**aux, "ok": np.array([True])}), grad))
        return out


def test_on_a_cluster_each_sea_state_is_one_task_in_the_batchs_order():
    client = _RecordingClient()
    initial = WinchGains(anti_windup=3.0)
    result = tune_ahc.tune(
        SCENARIO, seeds=(4, 5), hs=(1.0, 2.0), headings=(0.0, 90.0), horizon=30.0, iterations=3,
        learning_rate=0.2, initial=initial, progress=False, client=client,
    )  # fmt: skip
    assert len(client.calls) == 3 * 8
    assert all(fn is tune_ahc.member_value_and_grad for fn, _ in client.calls)
    specs = [spec for _, spec in client.calls[:8]]
    seas = [(s.seed, s.hs, s.heading) for s in specs]
    assert seas == [(s, h, d) for s in (4, 5) for h in (1.0, 2.0) for d in (0.0, 90.0)]
    # Each worker rebuilds the member from its spec: horizon, step and initial gains.
    assert {(s.horizon, s.dt, s.tp) for s in specs} == {(30.0, tune_ahc.DEFAULT_DT, 8.0)}
    assert dict(specs[0].initial)["anti_windup"] == 3.0
    # The descent moved towards the minimum of the members' cost.
    assert result.history[-1]["cost"] < result.history[0]["cost"]
    assert float(result.design.kp) > float(initial.kp)


# --- Gradients and the descent (slow: the gradient compiles for minutes) -------------------


@pytest.mark.slow
def test_the_gradient_matches_central_differences(tuning_batch):
    """jax.grad of the batch cost w.r.t. the four tuned log-gains against central
    differences of the same cost (step 1e-4 in θ: a relative change of 1e-4 in a gain)."""
    theta0 = tune_ahc.to_params(tuning_batch.gains, washout=True)
    weights, dt = tune_ahc.AHCWeights(), tune_ahc.DEFAULT_DT

    def value_and_grad(theta):
        return tune_ahc.value_and_grad(theta, tuning_batch, weights, dt)

    (cost, aux), grad = value_and_grad(theta0)
    assert bool(np.all(aux["ok"]))
    assert float(cost) > 0
    scale = max(abs(float(g)) for g in grad.values())
    assert scale > 0
    h = 1e-4
    for name in theta0:
        plus = dict(theta0, **{name: theta0[name] + h})
        minus = dict(theta0, **{name: theta0[name] - h})
        fd = (float(value_and_grad(plus)[0][0]) - float(value_and_grad(minus)[0][0])) / (2 * h)
        g = float(grad[name])
        # A floor at 1e-4 of the largest component: for a gain the cost barely depends on,
        # the difference's own rounding dominates.
        rel = abs(g - fd) / max(abs(fd), 1e-4 * scale)
        print(f"{name}: grad {g:+.6e}  central difference {fd:+.6e}  rel {rel:.1e}")
        assert rel <= 1e-3, name


@pytest.mark.slow
def test_a_few_descent_steps_lower_the_cost(tuning_batch):
    result = tune_ahc.tune(
        SCENARIO, iterations=3, learning_rate=0.1, washout=True, progress=False, batch=tuning_batch
    )
    costs = [r["cost"] for r in result.history]
    assert not result.rejected and len(costs) == 3
    assert costs[-1] < costs[0]
    # The returned gains are the best seen, and better than the initial ones.
    theta = tune_ahc.to_params(result.design, washout=True)
    (cost, aux), _ = tune_ahc.value_and_grad(
        theta, tuning_batch, tune_ahc.AHCWeights(), tune_ahc.DEFAULT_DT
    )
    assert bool(np.all(aux["ok"]))
    assert float(cost) == pytest.approx(min(costs), rel=1e-9)
    assert float(cost) < costs[0]
    assert float(result.design.kp) != float(result.initial.kp)


@pytest.mark.slow
def test_the_command_writes_loadable_gains_a_history_and_its_plot(tmp_path, capsys):
    out = tmp_path / "ahc"
    argv = ["--iterations", "2", "--seeds", "0", "--heldout-seeds", "1", "--horizon", "15"]
    argv += ["--hs", "1.5", "--tp", "8", "--heading", "0", "--washout", "--out", str(out)]
    assert run_command("tune_ahc", tune_ahc.main, argv) == 0
    printed = capsys.readouterr().out
    assert "held-out seeds [1]" in printed
    gains = load_winch_gains(out / "winch_gains.json")
    doc = json.loads((out / "winch_gains.json").read_text())
    assert doc["info"]["tuned"] == ["payout_feedback", "kp", "ki", "washout_time"]
    assert doc["info"]["heldout"]["tuned"]["cost"] > 0
    with open(out / "history.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [int(r["step"]) for r in rows] == [0, 1]
    assert all(math.isfinite(float(r["cost"])) for r in rows)
    # The first step is at the initial gains; the file's gains are the best step's.
    assert float(rows[0]["kp_N_m_s_per_rad"]) == pytest.approx(float(WinchGains().kp))
    best = min(rows, key=lambda r: float(r["cost"]))
    assert float(gains.kp) == pytest.approx(float(best["kp_N_m_s_per_rad"]), rel=1e-9)
    assert (out / "history.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


# --- Bad command lines --------------------------------------------------------------------


@pytest.fixture
def nothing_built(monkeypatch):
    """Fail the test if the tuning, a batch or a cluster is reached."""

    def forbid(name):
        def fail(*args, **kwargs):
            raise AssertionError(f"{name} was called before the arguments were checked")

        return fail

    for module, name in [
        (tune_ahc, "tune"),
        (tune_ahc, "make_ahc_batch"),
        (tune_ahc, "evaluate"),
        (cluster, "cluster_client"),
        (cluster, "local_cluster"),
    ]:
        monkeypatch.setattr(module, name, forbid(f"{module.__name__}.{name}"))


BAD = [
    (["--iterations", "0"], "--iterations"),
    (["--iterations", "2.5"], "--iterations"),
    (["--learning-rate", "0"], "--learning-rate"),
    (["--learning-rate", "1e-300"], "--learning-rate"),
    (["--hs", "-1"], "--hs"),
    (["--hs", "0"], "--hs"),
    (["--hs", "1e-300"], "--hs"),
    (["--hs", "1.5", "0.05"], "[0.1, 30] m"),
    (["--hs", "1.5", "nan"], "--hs"),
    (["--hs", "25"], "--hs"),
    (["--tp", "1"], "--tp"),
    (["--tp", "inf"], "--tp"),
    (["--heading", "400"], "--heading"),
    (["--heading", "north"], "--heading"),
    (["--seeds", "-1"], "--seeds"),
    (["--seeds", "3", "3"], "--seeds"),
    (["--heldout-seeds", "0"], "--heldout-seeds"),
    (["--horizon", "5"], "--horizon"),
    (["--horizon", "1e9"], "--horizon"),
    (["--horizon", "40", "--settle", "35"], "--settle"),
    (["--settle", "-1"], "--settle"),
    (["--dt", "0"], "--dt"),
    (["--dt", "1"], "--dt"),
    (["--horizon", "80000", "--dt", "0.5", "--settle", "0"], "fixed steps"),
    (["--horizon", "20000", "--dt", "0.01"], "fixed steps"),
    (["--power-weight", "-1"], "--power-weight"),
    (["--wire-length", "1"], "--wire-length"),
    (["--wire-length", "400"], "--wire-length"),
    (["--payload-mass", "-5"], "--payload-mass"),
    (["--workers", "0"], "--workers"),
    (["--scheduler", "not an address"], "--scheduler"),
    (
        ["--seeds", *map(str, range(40)), "--hs", *map(str, range(1, 21)), "--tp", "6", "8"],
        "sea states",
    ),  # fmt: skip
    (["--bogus", "1"], "--bogus"),
]


@pytest.mark.parametrize("argv, named", BAD, ids=[" ".join(a)[:50] for a, _ in BAD])
def test_a_bad_command_line_is_one_line_naming_the_option_and_exit_2(
    argv, named, capsys, nothing_built, tmp_path
):
    code = run_command("tune_ahc", tune_ahc.main, [*argv, "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == EXIT_INPUT, err
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("tune_ahc: error:"), err
    assert named in lines[0], err
    assert not (tmp_path / "out").exists()


def test_bad_paths_are_named(capsys, nothing_built, tmp_path):
    a_file = tmp_path / "a-file"
    a_file.write_text("x\n")
    gains = save_winch_gains(WinchGains(), tmp_path / "g.json")
    doc = json.loads(gains.read_text())
    (tmp_path / "typo.json").write_text(json.dumps({**doc, "kpp": 1.0}))
    (tmp_path / "zero.json").write_text(json.dumps({**doc, "payout_feedback": 0.0}))
    cases = [
        (["--out", str(a_file)], "--out"),
        (["--initial", str(tmp_path / "missing.json")], "--initial"),
        (["--initial", str(tmp_path)], "--initial"),
        (["--initial", str(tmp_path / "typo.json")], "kpp"),
        # A gain the descent moves by its log must be > 0.
        (["--initial", str(tmp_path / "zero.json")], "payout_feedback"),
    ]
    for argv, named in cases:
        code = run_command("tune_ahc", tune_ahc.main, argv)
        err = capsys.readouterr().err
        assert code == EXIT_INPUT, err
        lines = err.splitlines()
        assert len(lines) == 1 and named in lines[0] and "--" in lines[0], err


def test_the_module_exits_2_on_a_negative_wave_height():
    done = subprocess.run(
        [sys.executable, "-m", "tuning.tune_ahc", "--hs", "-1.5"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == EXIT_INPUT, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "--hs" in lines[0] and "-1.5" in lines[0], done.stderr
