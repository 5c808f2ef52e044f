"""Measurement files for identification: what is accepted and what is refused."""

import numpy as np
import pytest

from tuning.identify import (
    COLUMNS,
    Measurements,
    check_measurements,
    excitation,
    load_measurements,
    save_measurements,
)


def _data(n=120, dt=1.0):
    t = np.arange(n) * dt
    outputs = np.column_stack([0.1 * t, -0.05 * t, 0.01 * t, np.full(n, -2.0)])
    return Measurements(t, outputs, np.asarray(excitation(t)))


@pytest.mark.parametrize("suffix", [".csv", ".nc"])
def test_round_trip(tmp_path, suffix):
    data = _data()
    back = load_measurements(save_measurements(data, tmp_path / f"test{suffix}"))
    np.testing.assert_allclose(back.t, data.t)
    np.testing.assert_allclose(back.outputs, data.outputs, rtol=1e-9)
    np.testing.assert_allclose(back.inputs, data.inputs, rtol=1e-9)


def test_columns_in_any_order(tmp_path):
    data = _data()
    table = np.column_stack([data.t, data.outputs, data.inputs])[:, ::-1]
    path = tmp_path / "rev.csv"
    np.savetxt(path, table, delimiter=",", header=",".join(COLUMNS[::-1]), comments="")
    np.testing.assert_allclose(load_measurements(path).outputs, data.outputs)


def test_wrong_columns_and_units_are_refused(tmp_path):
    data = _data()
    table = np.column_stack([data.t, data.outputs, data.inputs])
    path = tmp_path / "rad.csv"
    header = ",".join(c.replace("heading_deg", "heading_rad") for c in COLUMNS)
    np.savetxt(path, table, delimiter=",", header=header, comments="")
    with pytest.raises(ValueError, match=r"missing columns \['heading_deg'\].*heading_rad given"):
        load_measurements(path)
    import xarray as xr

    ds = xr.Dataset({c: ("time", table[:, i], {"units": "m"}) for i, c in enumerate(COLUMNS)})
    ds.to_netcdf(tmp_path / "units.nc")
    with pytest.raises(ValueError, match="t_s has units 'm', expected 's'"):
        load_measurements(tmp_path / "units.nc")
    with pytest.raises(ValueError, match="does not exist"):
        load_measurements(tmp_path / "none.csv")


def test_unreadable_and_oversized_files_are_refused_in_one_line(tmp_path, monkeypatch):
    import tuning.identify as identify

    (tmp_path / "bad.nc").write_text("not a NetCDF file")
    (tmp_path / "header.csv").write_text(",".join(COLUMNS) + "\n")
    (tmp_path / "binary.csv").write_bytes(b"\xff\xfe\x00\x81")
    (tmp_path / "wide.csv").write_text("t_s" + ",x" * 3000 + "\n")
    for name, message in [
        ("bad.nc", "is not a NetCDF file xarray can read"),
        ("header.csv", "no rows of values after the header"),
        ("binary.csv", "is not a CSV file"),
        ("wide.csv", "header line is longer than"),
    ]:
        with pytest.raises(ValueError, match=message) as err:
            load_measurements(tmp_path / name)
        assert "\n" not in str(err.value) and str(tmp_path / name) in str(err.value)
    save_measurements(_data(), tmp_path / "good.csv")
    monkeypatch.setattr(identify, "MAX_DATA_BYTES", 1000)
    with pytest.raises(ValueError, match="MiB; a measurement file is at most"):
        load_measurements(tmp_path / "good.csv")


def _heading_in_radians_wrapped(d):
    """A heading that wraps at ±180° between samples (not unwrapped)."""
    heading = np.where(np.arange(d.t.shape[0]) % 2, 179.0, -179.0)
    return Measurements(d.t, d.outputs * [1, 1, 0, 1] + heading[:, None] * [0, 0, 1, 0], d.inputs)


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda d: Measurements(d.t[:10], d.outputs[:10], d.inputs[:10]), "at least 50"),
        (lambda d: Measurements(d.t**1.01, d.outputs, d.inputs), "uniformly sampled"),
        (lambda d: Measurements(d.t * 0.01, d.outputs, d.inputs), r"interval must lie in"),
        (lambda d: Measurements(d.t + 5.0, d.outputs, d.inputs), "must start at 0"),
        (lambda d: Measurements(d.t, d.outputs[:, :3], d.inputs), r"outputs must have shape"),
        (lambda d: Measurements(d.t, d.outputs * np.nan, d.inputs), "NaN or inf"),
        (_heading_in_radians_wrapped, "jumps by more than 90"),
        (
            lambda d: Measurements(d.t, d.outputs * [1, 1, 1, 50], d.inputs),
            "roll_deg exceeds 45",
        ),
    ],
)
def test_bad_sampling_and_values_are_refused(change, message):
    with pytest.raises(ValueError, match=message):
        check_measurements(change(_data()))


def test_an_identified_tip_load_maps_back_onto_the_payload():
    """The quasi-static load of the reference wire and payload maps back to the 100 t
    payload, and a load 40 t lighter to a payload 40 t lighter at the same volume (the
    tip load grows one-for-one with the dry mass of a submerged payload)."""
    import vesselsim as vs
    from tuning.identify import identified_payload, truth_parameters
    from vesselsim.reference import reference_scenario

    scenario = reference_scenario()
    truth = truth_parameters(scenario)
    payload = identified_payload(scenario, truth)
    np.testing.assert_allclose(float(payload.mass), 100e3, rtol=1e-9)
    lighter = identified_payload(scenario, {"payload": truth["payload"] - 40e3})
    np.testing.assert_allclose(float(lighter.mass), 60e3, rtol=1e-6)
    np.testing.assert_allclose(float(lighter.volume), 100e3 / vs.STEEL_DENSITY, rtol=1e-12)
    assert isinstance(lighter, vs.PayloadParams)
