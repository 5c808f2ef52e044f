"""JSON as the project writes it (strict: NaN and infinities as null, NumPy as plain
numbers) and as it reads a user's (bounded in size and depth, NaN refused, every failure a
ValueError naming the option)."""

import json
import math
import types

import numpy as np
import pytest

from vesselsim import cli, json_files
from vesselsim import user_input as ui
from vesselsim.control.design import (
    default_crane_design,
    default_design,
    load_crane_gains,
    load_gains,
    save_crane_gains,
    save_gains,
)
from vesselsim.studies import io as case_study_io


def strict(text: str):
    """`text` parsed as RFC 8259 JSON: NaN, Infinity and -Infinity refused."""

    def refuse(word):
        raise AssertionError(f"{word} in JSON")

    return json.loads(text, parse_constant=refuse)


# --- Writing ----------------------------------------------------------------------------


def test_dumps_writes_non_finite_numbers_as_null_and_numpy_as_plain_numbers():
    value = {
        "nan": math.nan,
        "inf": np.float64(np.inf),
        "list": [1.0, -math.inf, np.int64(3)],
        "array": np.array([[0.5, np.nan]]),
        "tuple": (np.float32(2.0), True),
        7: "a key made a string",
    }
    text = json_files.dumps(value)
    assert text.endswith("}\n") and "NaN" not in text and "Infinity" not in text
    assert strict(text) == {
        "nan": None,
        "inf": None,
        "list": [1.0, None, 3],
        "array": [[0.5, None]],
        "tuple": [2.0, True],
        "7": "a key made a string",
    }
    assert json_files.dumps([math.nan], indent=None) == "[null]"


def test_dumps_refuses_what_json_cannot_hold():
    with pytest.raises(TypeError):
        json_files.dumps({"a": {1, 2}})


def test_the_gains_writers_write_strict_json_and_read_it_back(tmp_path):
    info = {"history": [{"cost": math.nan}, {"cost": np.float64(0.5)}], "worst": math.inf}
    path = save_gains(default_design(), tmp_path / "dp.json", 8.0, info)
    assert strict(path.read_text())["info"] == {
        "history": [{"cost": None}, {"cost": 0.5}],
        "worst": None,
    }
    np.testing.assert_array_equal(load_gains(path, 8.0).omega_n, default_design().omega_n)
    crane = save_crane_gains(default_crane_design(), tmp_path / "crane.json", {"x": math.nan})
    assert strict(crane.read_text())["info"] == {"x": None}
    assert load_crane_gains(crane).omega_n.shape == (3,)


def test_the_case_studys_netcdf_attributes_are_strict_json():
    assert case_study_io.netcdf_attribute({"band": [1.0, math.nan]}) == '{"band": [1.0, null]}'
    assert case_study_io.netcdf_attribute(np.array([np.inf, 2.0])) == "[null, 2.0]"


def test_the_dp_commands_summary_is_strict_json(monkeypatch, tmp_path):
    """`station-keeping`'s summary.json with a statistic that has no value: null, not NaN
    (the run, its scenario and its figures stand-ins: only the writing is under test)."""
    from vesselsim.studies import dp_runs, figures, validity

    hull = object()
    scenario = types.SimpleNamespace(
        sea=types.SimpleNamespace(hs=1.5, tp=8.0, gamma=3.3, waves_from_deg=0.0, seed=0),
        wind=None,
        model=types.SimpleNamespace(hydro=types.SimpleNamespace(hull=hull)),
        layout=None,
    )
    run = types.SimpleNamespace(num_steps=np.int64(12))
    summary = {"band_ratio": math.nan, "offsets_m": [0.1, math.nan]}

    class Figure:
        def savefig(self, path, dpi):
            path.write_bytes(b"png")

    monkeypatch.setattr(cli, "_dp_scenario", lambda args, manoeuvre: scenario)
    monkeypatch.setattr(dp_runs, "run_station_keeping", lambda **kw: (run, dict(summary)))
    monkeypatch.setattr(validity, "sea_entries", lambda hs, tp, gamma: [])
    monkeypatch.setattr(validity, "run_entries", lambda run, hull: [])
    for name in ("figure_positions", "figure_velocities", "figure_power"):
        monkeypatch.setattr(figures, name, lambda *args: Figure())
    monkeypatch.setattr(figures, "has_wind", lambda run: False)
    monkeypatch.setattr(figures, "pyplot", lambda: types.SimpleNamespace(close=lambda fig: None))
    out = tmp_path / "sk"
    argv = ["station-keeping", "--duration", "10", "--out", str(out)]
    assert ui.run_command("vesselsim", cli.main, argv) == ui.EXIT_OK
    written = strict((out / "summary.json").read_text())
    assert written["band_ratio"] is None and written["offsets_m"] == [0.1, None]
    assert written["steps"] == 12


# --- Reading ----------------------------------------------------------------------------


def test_read_json_reads_a_document(tmp_path):
    path = tmp_path / "ok.json"
    path.write_text('{"a": [1, 2.5, "[[[{{"], "b": {"c": null}}', encoding="utf-8")
    assert json_files.read_json("--gains", path) == {"a": [1, 2.5, "[[[{{"], "b": {"c": None}}
    # Brackets in strings, escaped quotes among them, are no nesting.
    path.write_text(json.dumps(["[" * 100, '\\"{' * 50, [[{}]]]), encoding="utf-8")
    assert json_files.read_json("--gains", path)[2] == [[{}]]


def _refusal(tmp_path, content: bytes | None, **limits) -> str:
    """The message of `read_json("--gains", ...)` on a file of `content` (None: no file)."""
    path = tmp_path / "given.json"
    if content is not None:
        path.write_bytes(content)
    with pytest.raises(ValueError) as err:
        json_files.read_json("--gains", path, **limits)
    message = str(err.value)
    assert message.startswith("--gains ") and "\n" not in message
    return message


@pytest.mark.parametrize(
    "content, expected",
    [
        (None, "does not exist"),
        (b"", "is not JSON: Expecting value"),
        (b"{not json", "is not JSON"),
        (b'{"a": NaN}', "NaN is not a JSON value"),
        (b"[Infinity]", "Infinity is not a JSON value"),
        (b"[-Infinity]", "-Infinity is not a JSON value"),
        (b"\xff\xfe{}", "not UTF-8"),
        (
            b"[" * 10_000 + b"]" * 10_000,
            "nests more than 32 levels deep; a JSON file of this project",
        ),
    ],
)
def test_read_json_refuses_by_name(tmp_path, content, expected):
    assert expected in _refusal(tmp_path, content)


def test_read_json_refuses_a_folder(tmp_path):
    (tmp_path / "given.json").mkdir()
    assert "is not a file" in _refusal(tmp_path, None)


def test_read_json_bounds_size_and_depth_at_their_limits(tmp_path):
    assert "nests more than 32 levels" in _refusal(tmp_path, b"[" * 33 + b"]" * 33)
    (tmp_path / "deep.json").write_bytes(b"[" * 32 + b"]" * 32)
    assert json_files.read_json("--gains", tmp_path / "deep.json") is not None
    message = _refusal(tmp_path, b" " * 2**20 + b"{}", max_bytes=2**20)
    assert "is 1.0 MiB; a JSON file of this project is at most 1 MiB" in message
