"""The case study end to end (MODEL.md §13), shortened: batch, summary, CLI, exit codes.

Every run here has the same duration and save interval, so they share one compiled solve
(and, through the persistent cache, with notebooks/01_case_study.ipynb).
"""

import json

import numpy as np
import pytest

from vesselsim import cli
from vesselsim.reference import reference_scenario
from vesselsim.studies.case_study import run_case_study

DURATION = 20.0  # s; the notebook uses the same, to share the compiled solve


@pytest.fixture(scope="module")
def two_runs():
    scenario = reference_scenario().with_sea(seed=4)
    first = run_case_study(scenario, duration=DURATION, progress=False)
    second = run_case_study(scenario, duration=DURATION, progress=False)
    return first, second


TIMING = {"wall_time_s", "compile_time_s", "stepping_time_s", "real_time_factor", "steps", "solver"}


def test_same_seed_gives_identical_summary(two_runs):
    first, second = two_runs
    for case in ("loaded", "unloaded"):
        a = {k: v for k, v in first.summary[case].items() if k not in TIMING}
        b = {k: v for k, v in second.summary[case].items() if k not in TIMING}
        assert a == b
    assert first.summary["loaded"]["steps"] == second.summary["loaded"]["steps"]


def test_batch_holds_both_cases_with_the_summary_keys(two_runs):
    result, _ = two_runs
    keys = {
        "roll_mean_deg", "roll_std_deg", "yaw_error_std_deg", "yaw_rate_std_deg_s",
        "north_error_rms_m", "east_error_rms_m", "energy_kwh", "peak_power_kw",
        "roll_band_power_0p1_0p5hz", "crane_joint_error_rms_deg", "wall_time_s",
        "compile_time_s", "real_time_factor", "solver", "steps",
    }  # fmt: skip
    assert keys <= set(result.summary["unloaded"])
    assert keys | {"tension_mean_kn", "tension_std_kn"} <= set(result.summary["loaded"])
    loaded, unloaded = result.runs["loaded"], result.runs["unloaded"]
    assert loaded.t.shape == unloaded.t.shape == (int(DURATION / 0.5) + 1,)
    # The load heels the vessel to port from the first instant; the unloaded crane barely.
    assert result.summary["loaded"]["roll_mean_deg"] < -1.5
    assert abs(result.summary["unloaded"]["roll_mean_deg"]) < 0.5
    # The loaded top tension is the payload's submerged weight (MODEL.md §12: 852.9 kN
    # plus the wire) give or take its dynamics; unloaded, the wire is detached.
    assert 800.0 < result.summary["loaded"]["tension_mean_kn"] < 920.0
    assert np.all(np.asarray(unloaded.signals.tension) == 0.0)
    # The crane holds its references in both cases (a few tenths of a degree).
    for case in ("loaded", "unloaded"):
        assert max(result.summary[case]["crane_joint_error_rms_deg"]) < 1.0


def test_cli_writes_every_output(two_runs, tmp_path, capsys):
    out = tmp_path / "cs"
    code = cli.main(["case-study", "--duration", str(DURATION), "--seed", "4", "--out", str(out)])
    assert code == 0
    names = {p.name for p in out.iterdir()}
    assert {"results.nc", "summary.json", "report.md"} <= names
    assert sum(n.endswith(".png") for n in names) == 7
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary) == {"loaded", "unloaded"}
    printed = capsys.readouterr().out
    assert "roll_mean_deg" in printed and "real-time factor" in printed
    report = (out / "report.md").read_text()
    assert "| dp_gains | default |" in report and "| crane_gains | default |" in report


def test_a_rerun_into_the_same_folder_leaves_only_its_own_files(two_runs, tmp_path, capsys):
    """case-study --out D, then case-study --case unloaded --out D: the loaded case's
    figures go, and the printed list is exactly the folder's files."""
    out = tmp_path / "cs"
    base = ["case-study", "--duration", str(DURATION), "--seed", "4", "--out", str(out)]
    assert cli.main(base) == 0
    assert (out / "fig20_tension.png").exists()
    capsys.readouterr()
    assert cli.main([*base, "--case", "unloaded"]) == 0
    names = sorted(p.name for p in out.iterdir() if p.name != ".vesselsim-outputs")
    assert "fig18_differences.png" not in names and "fig20_tension.png" not in names
    assert set(json.loads((out / "summary.json").read_text())) == {"unloaded"}
    printed = capsys.readouterr().out
    line = next(x for x in printed.splitlines() if "wrote" in x)
    assert line.split(": ", 1)[1].split(", ") == names
    assert f"wrote {len(names)} files" in line


def test_summary_has_validity_entries_and_they_pass_in_the_reference_sea(two_runs):
    result, _ = two_runs
    for case in ("loaded", "unloaded"):
        entries = result.summary[case]["validity"]
        assert [e["check"] for e in entries] == [
            "sea",
            "roll",
            "speed",
            "position_hold",
            "thrust_saturation",
        ]
        assert all(e["ok"] for e in entries), entries
