"""The case-study output files (NetCDF, summary.json, report.md, figures) on synthetic runs.

No simulation: the runs are NumPy arrays with the shapes of `run_case_study`'s output.
"""

import copy
import json
from types import SimpleNamespace

import numpy as np
import pytest
import xarray as xr

from vesselsim.reference import REFERENCE_LAYOUT
from vesselsim.studies import figures, io
from vesselsim.studies.case_study import CaseStudyResult, summarise

DT = 0.5
T = 121  # 60 s


def _run(loaded: bool, seed: int, yaw_noise: float = 0.0, wind: bool = False):
    """A synthetic `ClosedLoopRun` look-alike: distinct random signals, plausible poses;
    with `wind`, a 12 m/s gusty wind's signals and the DP's feed-forward against it."""
    rng = np.random.default_rng(seed)
    t = np.arange(T) * DT
    q = np.zeros((T, 9))
    q[:, 0] = 0.05 * t
    q[:, 1] = 0.02 * t
    q[:, 2] = 0.01 * np.sin(t)
    q[:, 3] = np.deg2rad(-2.3 if loaded else 0.0) + np.deg2rad(0.2) * np.sin(2 * np.pi * 0.2 * t)
    q[:, 4] = 0.001 * np.cos(t)
    q[:, 5] = np.deg2rad(-25.0) + np.deg2rad(0.5) * np.sin(0.1 * t)
    q[:, 5] += yaw_noise * rng.standard_normal(T)
    q[:, 6:] = np.deg2rad([90.0, 30.0, 30.0])
    tip = q[:, None, :3] + np.array([-35.0, -23.0, -19.4])
    wire = tip + np.arange(1, 6)[None, :, None] * np.array([0.0, 0.0, 8.0])
    tension = 850e3 + 1e3 * rng.standard_normal((T, 5)) if loaded else np.zeros((T, 5))
    tip_force = (
        np.array([0.0, 0.0, 851e3]) + 1e3 * rng.standard_normal((T, 3))
        if loaded
        else np.zeros((T, 3))
    )
    signals = SimpleNamespace(
        omega=rng.standard_normal((T, 9)) * 0.01,
        eta_d=np.column_stack([0.05 * t, 0.02 * t, np.full(T, np.deg2rad(-25.0))]),
        eta_hat=q[:, [0, 1, 5]] + 0.01 * rng.standard_normal((T, 3)),
        nu_hat=rng.standard_normal((T, 3)) * 0.01,
        measurement=q[:, [0, 1, 5]] + 0.02 * rng.standard_normal((T, 3)),
        tau_command=rng.standard_normal((T, 3)) * 1e5,
        thrust=rng.standard_normal((T, 3)) * 1e5,
        power=rng.standard_normal((T, 3)) * 1e6,
        crane_reference=q[:, 6:] + 1e-3 * rng.standard_normal((T, 3)),
        crane_torque=rng.standard_normal((T, 3)) * 1e6,
        tip_position=tip[:, 0, :],
        tip_force=tip_force,
        tension=tension,
    )
    if wind:
        signals.wind_speed = 12.0 + rng.standard_normal(T)
        signals.wind_force = np.array([-50e3, 120e3, 2e6]) + 5e3 * rng.standard_normal((T, 3))
        signals.wind_feedforward = -0.9 * signals.wind_force
        signals.measured_wind = np.tile([-6.0, -10.4], (T, 1))
    power = np.sum(np.abs(signals.power), axis=1)
    energy = np.concatenate([[0.0], np.cumsum(0.5 * (power[1:] + power[:-1]) * DT)])
    state = SimpleNamespace(
        q=q, energy=energy, wire=SimpleNamespace(pos=wire, vel=np.zeros_like(wire))
    )
    return SimpleNamespace(t=t, state=state, signals=signals, num_steps=np.array(T))


def _result(cases=("loaded", "unloaded"), wind: bool = False) -> CaseStudyResult:
    runs = {
        c: _run(c == "loaded", seed=i, yaw_noise=1e-3 if c == "loaded" else 0.0, wind=wind)
        for i, c in enumerate(cases)
    }
    # The loaded case follows the unloaded closely, as in the paper: same N, E, ψ plus a
    # small offset.
    if "unloaded" in runs and "loaded" in runs:
        runs["loaded"].state.q[:, [0, 1]] = runs["unloaded"].state.q[:, [0, 1]] + 0.001
    summary = {c: summarise(runs[c], loaded=(c == "loaded"), dt=DT) for c in cases}
    info = dict(
        cases=list(cases),
        duration_s=float((T - 1) * DT),
        seed=0,
        hs_m=1.5,
        tp_s=8.0,
        waves_from_deg=0.0,
        save_interval_s=DT,
        solver="KenCarp4 IMEX (wire implicit)",
        rtol=1e-4,
        atol=1e-4,
        wall_time_s=10.0,
        compile_time_s=float("nan"),
        real_time_factor=12.0,
        steps={c: 100 + i for i, c in enumerate(cases)},
        jax_version="0.0",
        backend="cpu",
    )
    return CaseStudyResult(runs, summary, info, layout=REFERENCE_LAYOUT)


@pytest.fixture
def no_figures(monkeypatch):
    """Skip the (slow) drawing where a test is about the data files."""
    monkeypatch.setattr(figures, "write_figures", lambda result, out_dir: {})


def _verdicts(result) -> dict[str, str]:
    return {f["finding"]: f["verdict"] for f in io.paper_findings(result)}


def _verdict(result, word: str) -> str:
    (verdict,) = [v for k, v in _verdicts(result).items() if word in k]
    return verdict


# --- NetCDF and summary.json ------------------------------------------------------------


def test_netcdf_reopens_with_the_inputs(tmp_path, no_figures):
    result = _result()
    paths = io.write_results(result, tmp_path)
    with xr.open_dataset(paths["results"], engine="h5netcdf") as ds:
        assert list(ds["case"].values) == ["loaded", "unloaded"]
        assert list(ds["thruster"].values) == ["main_stbd", "main_port", "tunnel"]
        assert list(ds["joint"].values) == ["slew", "luff", "jib"]
        assert list(ds["node"].values) == [1, 2, 3, 4, 5]
        for i, case in enumerate(["loaded", "unloaded"]):
            run = result.runs[case]
            q, s = run.state.q, run.signals
            np.testing.assert_array_equal(ds["time"].values, run.t)
            np.testing.assert_array_equal(ds["position"].values[i], q[:, :3])
            np.testing.assert_array_equal(ds["attitude"].values[i], q[:, 3:6])
            np.testing.assert_array_equal(ds["joint_angle"].values[i], q[:, 6:])
            np.testing.assert_array_equal(ds["roll"].values[i], q[:, 3])
            np.testing.assert_array_equal(ds["linear_velocity"].values[i], s.omega[:, :3])
            np.testing.assert_array_equal(ds["angular_velocity"].values[i], s.omega[:, 3:6])
            np.testing.assert_array_equal(ds["joint_rate"].values[i], s.omega[:, 6:])
            np.testing.assert_array_equal(ds["energy"].values[i], run.state.energy)
            np.testing.assert_array_equal(ds["wire_position"].values[i], run.state.wire.pos)
            for name in (
                "eta_d",
                "eta_hat",
                "nu_hat",
                "measurement",
                "tau_command",
                "thrust",
                "power",
                "crane_reference",
                "crane_torque",
                "tip_position",
                "tip_force",
                "tension",
            ):
                np.testing.assert_array_equal(ds[name].values[i], getattr(s, name), err_msg=name)
            np.testing.assert_allclose(ds["total_power"].values[i], np.abs(s.power).sum(axis=1))
            np.testing.assert_allclose(
                ds["top_tension"].values[i], np.linalg.norm(s.tip_force, axis=1)
            )
            np.testing.assert_allclose(
                ds["crane_joint_error"].values[i], q[:, 6:] - s.crane_reference
            )
        for name, var in ds.data_vars.items():
            assert var.attrs.get("units"), name
            assert var.attrs.get("long_name"), name
        assert ds["attitude"].attrs["units"] == "rad"
        assert ds["power"].attrs["units"] == "W"
        assert json.loads(ds.attrs["steps"]) == result.info["steps"]
        assert json.loads(ds.attrs["cases"]) == ["loaded", "unloaded"]
        assert ds.attrs["duration_s"] == result.info["duration_s"]
        assert ds.attrs["solver"] == result.info["solver"]
        assert np.isnan(ds.attrs["compile_time_s"])
        assert "NED" in ds.attrs["conventions"] and "§13" in ds.attrs["references"]
        assert ds.attrs["title"]


def test_summary_json_round_trips(tmp_path, no_figures):
    result = _result()
    paths = io.write_results(result, tmp_path)
    assert json.loads(paths["summary"].read_text()) == result.summary
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        ".vesselsim-outputs",
        "report.md",
        "results.nc",
        "summary.json",
    ]


def test_a_run_with_a_wind_writes_it_and_its_figure_and_one_without_has_neither(
    tmp_path, monkeypatch
):
    # Only the wind figure is drawn: the others are the report test's.
    monkeypatch.setattr(figures, "_DRAW", {"fig_wind": figures.figure_wind})
    windy = _result(wind=True)
    paths = io.write_results(windy, tmp_path / "wind")
    assert paths["fig_wind"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "](fig_wind.png)" in paths["report"].read_text()
    assert windy.summary["loaded"]["wind_speed_mean_m_s"] == pytest.approx(12.0, abs=0.5)
    with xr.open_dataset(paths["results"], engine="h5netcdf") as ds:
        assert ds["wind_speed"].dims == ("case", "time")
        assert ds["wind_speed"].attrs["units"] == "m s-1"
        assert ds["wind_force"].dims == ("case", "time", "dp_body")
        assert ds["wind_force"].attrs["units"] == "N, N, N m"
        assert "body axes" in ds["wind_force"].attrs["long_name"]
        assert ds["wind_feedforward"].dims == ("case", "time", "dp_body")
        assert ds["measured_wind"].dims == ("case", "time", "horizontal")
        assert list(ds["horizontal"].values) == ["N", "E"]
        assert ds["measured_wind"].attrs["units"] == "m s-1"
        for i, case in enumerate(["loaded", "unloaded"]):
            s = windy.runs[case].signals
            np.testing.assert_array_equal(ds["wind_speed"].values[i], s.wind_speed)
            np.testing.assert_array_equal(ds["wind_force"].values[i], s.wind_force)
            np.testing.assert_array_equal(ds["wind_feedforward"].values[i], s.wind_feedforward)
            np.testing.assert_array_equal(ds["measured_wind"].values[i], s.measured_wind)

    calm = _result()
    assert set(figures.skipped_figures(calm)) == {"fig_wind"}
    paths = io.write_results(calm, tmp_path / "calm")
    assert "fig_wind" not in paths and not (tmp_path / "calm" / "fig_wind.png").exists()
    assert "not drawn: the run has no wind" in paths["report"].read_text()
    assert "wind_speed_mean_m_s" not in calm.summary["loaded"]
    with xr.open_dataset(paths["results"], engine="h5netcdf") as ds:
        for name in ("wind_speed", "wind_force", "wind_feedforward", "measured_wind"):
            assert name not in ds, name
        assert "horizontal" not in ds.coords


def test_time_grids_must_match():
    result = _result()
    result.runs["unloaded"].t = result.runs["unloaded"].t + 1.0
    with pytest.raises(ValueError, match="time grid"):
        io.to_dataset(result)


# --- Interruptions ----------------------------------------------------------------------


def test_interrupted_netcdf_write_leaves_no_results(tmp_path, monkeypatch):
    def interrupted(self, path, **kwargs):
        with open(path, "wb") as f:
            f.write(b"\x89HDF partial")  # a started file, as a real interruption leaves
        raise KeyboardInterrupt

    monkeypatch.setattr(xr.Dataset, "to_netcdf", interrupted)
    with pytest.raises(KeyboardInterrupt):
        io.write_results(_result(), tmp_path)
    assert list(tmp_path.iterdir()) == []


def test_interrupted_figures_leave_no_results(tmp_path, monkeypatch):
    def interrupted(result, out_dir):
        raise KeyboardInterrupt

    out = tmp_path / "out"
    monkeypatch.setattr(figures, "write_figures", lambda result, out_dir: {})
    io.write_results(_result(), out)  # an earlier, complete run
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    monkeypatch.setattr(figures, "write_figures", interrupted)
    with pytest.raises(KeyboardInterrupt):
        io.write_results(_result(("unloaded",)), out)
    # The earlier run's files are untouched; no temporary folder is left beside them.
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert [p.name for p in tmp_path.iterdir()] == ["out"]


# --- Report and table -------------------------------------------------------------------


def test_report_has_table_figures_and_one_line_per_finding(tmp_path):
    result = _result(wind=True)  # every figure drawn, the wind's too
    paths = io.write_results(result, tmp_path)
    report = paths["report"].read_text()
    assert "| metric | loaded | unloaded |" in report
    energy_row = [line for line in report.splitlines() if line.startswith("| energy_kwh |")]
    assert len(energy_row) == 1
    assert f"{result.summary['loaded']['energy_kwh']:.4g}" in energy_row[0]
    for name in figures.FIGURES:
        assert f"]({name}.png)" in report, name
        assert (tmp_path / f"{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    findings = io.paper_findings(result)
    lines = [line for line in report.split("## Against the paper")[1].splitlines() if line]
    assert len(lines) == len(findings) == 6
    for line, f in zip(lines, findings, strict=True):
        assert line.startswith(f"- **{f['finding']}.**")
        assert f"Verdict: **{f['verdict']}**" in line
    assert str(tmp_path) not in report  # relative figure links only


def test_format_summary_table_is_aligned():
    summary = _result().summary
    text = io.format_summary_table(summary)
    lines = text.splitlines()
    assert lines[0].split() == ["metric", "loaded", "unloaded"]
    assert set(lines[1]) <= {"-", " "}
    body = lines[2:]
    assert [line.split()[0] for line in body] == list(summary["loaded"])
    # Right-aligned value columns: every full row ends at the same column.
    full = [line for line in body if not line.rstrip().endswith("–")]
    assert len({len(line) for line in full}) == 1
    (row,) = [line for line in body if line.startswith("roll_mean_deg")]
    assert f"{summary['loaded']['roll_mean_deg']:.4g}" in row


# --- Verdicts follow the numbers --------------------------------------------------------


def test_energy_verdict_flips():
    result = _result()
    unloaded = result.summary["unloaded"]["energy_kwh"]
    result.summary["loaded"]["energy_kwh"] = 1.01 * unloaded
    assert _verdict(result, "energy") == "agrees"
    result.summary["loaded"]["energy_kwh"] = 0.99 * unloaded
    assert _verdict(result, "energy") == "differs"
    result.summary["loaded"]["energy_kwh"] = 1.5 * unloaded
    assert _verdict(result, "energy") == "differs"


def test_roll_offset_verdict_flips():
    result = _result()
    result.summary["loaded"]["roll_mean_deg"] = -2.4
    result.summary["unloaded"]["roll_mean_deg"] = 0.05
    assert _verdict(result, "roll offset") == "agrees"
    result.summary["loaded"]["roll_mean_deg"] = 0.1
    assert _verdict(result, "roll offset") == "differs"
    result.summary["loaded"]["roll_mean_deg"] = -2.4
    result.summary["unloaded"]["roll_mean_deg"] = -2.0
    assert _verdict(result, "roll offset") == "differs"


def test_yaw_verdict_flips():
    result = _result()
    s = result.summary
    s["loaded"].update(yaw_error_std_deg=0.2, yaw_rate_std_deg_s=0.02)
    s["unloaded"].update(yaw_error_std_deg=0.1, yaw_rate_std_deg_s=0.01)
    assert _verdict(result, "yaw") == "agrees"
    s["loaded"]["yaw_rate_std_deg_s"] = 0.005
    assert _verdict(result, "yaw") == "differs"


def test_roll_damping_verdict_flips():
    result = _result()
    s = result.summary
    s["unloaded"]["roll_band_power_0p1_0p5hz"] = 1e-5
    s["loaded"]["roll_band_power_0p1_0p5hz"] = 0.5e-5
    assert _verdict(result, "damps roll") == "agrees"
    s["loaded"]["roll_band_power_0p1_0p5hz"] = 2e-5
    assert _verdict(result, "damps roll") == "differs"


def test_overlap_verdict_flips():
    result = _result()
    assert _verdict(result, "overlap") == "agrees"
    far = copy.deepcopy(result)
    far.runs["loaded"].state.q[:, 1] += np.linspace(0.0, 5.0, T)  # drifts 5 m east
    assert _verdict(far, "overlap") == "differs"
    (line,) = [f for f in io.paper_findings(far) if "overlap" in f["finding"]]
    assert line["why"].startswith("E ")


def test_real_time_verdict_flips():
    result = _result()
    assert _verdict(result, "real time") == "agrees"
    result.info["real_time_factor"] = 0.5
    assert _verdict(result, "real time") == "differs"


def test_single_case_says_the_comparison_needs_both(tmp_path):
    result = _result(cases=("loaded",))
    findings = io.paper_findings(result)
    compared = [f for f in findings if f["finding"] != "Faster than real time"]
    assert all(f["verdict"] == "not compared" for f in compared)
    assert all("needs both cases" in f["why"] for f in compared)
    assert set(figures.skipped_figures(result)) == {"fig18_differences", "fig_wind"}
    paths = io.write_results(result, tmp_path)
    assert "fig18_differences" not in paths and "fig21_wire_shape" in paths
    report = paths["report"].read_text()
    assert "Fig. 18 (" in report and "not drawn: needs both" in report
    with xr.open_dataset(paths["results"], engine="h5netcdf") as ds:
        assert list(ds["case"].values) == ["loaded"]


def test_unloaded_only_skips_the_wire_figures():
    result = _result(cases=("unloaded",))
    assert set(figures.skipped_figures(result)) == {
        "fig18_differences",
        "fig20_tension",
        "fig21_wire_shape",
        "fig_wind",
    }


def test_wire_window_clips_and_falls_back():
    t = np.arange(0.0, 3000.5, 0.5)
    assert figures.wire_window(t) == (500.0, 650.0)
    assert figures.wire_window(t[t <= 600]) == (500.0, 600.0)
    assert figures.wire_window(t[t <= 20]) == (0.0, 20.0)
    assert figures.wire_window(t[t <= 400]) == (250.0, 400.0)


def test_roll_spectrum_peak_at_the_sine():
    t = np.arange(0.0, 500.0, 0.5)
    f, a = figures.roll_amplitude_spectrum(t, 2.0 + 0.3 * np.sin(2 * np.pi * 0.2 * t), (0, 500))
    assert f[np.argmax(a)] == pytest.approx(0.2, abs=0.003)
    assert np.max(a) == pytest.approx(0.3, rel=0.05)
