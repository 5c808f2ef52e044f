"""The Monte Carlo grid, limits and operability table, on hand-made statistics."""

import numpy as np
import pytest

from tuning.monte_carlo import (
    Limits,
    format_operability,
    operability,
    sea_grid,
    write_results,
)


def _stats(grid, roll, tension, footprint, slack=None):
    n = len(grid["seed"])
    return {
        **grid,
        "max_roll_deg": np.asarray(roll, float),
        "max_tension_kn": np.asarray(tension, float),
        "p95_tension_kn": np.asarray(tension, float) - 1.0,
        "max_footprint_m": np.asarray(footprint, float),
        "p95_footprint_m": np.asarray(footprint, float) / 2,
        "energy_kwh": np.ones(n),
        "min_tension_kn": np.asarray(tension, float) / 2,
        "dynamic_amplification": np.ones(n),
        "slack_events": np.zeros(n) if slack is None else np.asarray(slack, float),
        "ok": np.ones(n, bool),
    }


def test_a_slack_sling_in_any_seed_makes_its_sea_state_not_operable():
    grid = sea_grid(seeds=(0, 1), hs=(1.0, 2.0), tp=(8.0,), relative_deg=(0.0,))
    # Members in order (seed, hs): (0, 1), (0, 2), (1, 1), (1, 2): one slack at Hs 2.
    stats = _stats(grid, [1.0] * 4, [900.0] * 4, [0.5] * 4, slack=[0, 0, 0, 2])
    rows = {r["hs"]: r for r in operability(stats, Limits())}
    assert rows[1.0]["operable"] and rows[1.0]["slack_events"] == 0
    assert not rows[2.0]["operable"] and rows[2.0]["slack_events"] == 2


def test_grid_is_every_combination():
    grid = sea_grid(seeds=(0, 1, 2), hs=(1.0, 2.0), tp=(6.0, 8.0), relative_deg=(0.0, 90.0))
    assert len(grid["seed"]) == 3 * 2 * 2 * 2
    rows = set(zip(grid["seed"], grid["hs"], grid["tp"], grid["relative_deg"], strict=True))
    assert len(rows) == 24


def test_a_sea_state_is_operable_only_if_every_seed_is_inside_every_limit(tmp_path):
    grid = sea_grid(seeds=(0, 1), hs=(1.0, 2.0), tp=(8.0,), relative_deg=(0.0,))
    # Members in order (seed, hs): (0, 1), (0, 2), (1, 1), (1, 2).
    stats = _stats(
        grid,
        roll=[2.0, 2.5, 2.1, 3.5],
        tension=[900, 950, 905, 960],
        footprint=[0.5, 1.0, 0.6, 1.2],
    )
    limits = Limits(max_roll_deg=3.0, max_tension_kn=1000.0, max_footprint_m=2.0)
    rows = {r["hs"]: r for r in operability(stats, limits)}
    assert rows[1.0]["operable"] and not rows[2.0]["operable"]
    assert rows[2.0]["max_roll_deg"] == 3.5 and rows[2.0]["seeds"] == 2
    assert rows[2.0]["utilisation"] == pytest.approx(3.5 / 3.0)
    # A failed solve makes its sea state not operable whatever its figures.
    stats["ok"][0] = False
    assert not {r["hs"]: r for r in operability(stats, limits)}[1.0]["operable"]
    text = format_operability(operability(stats, limits), limits)
    assert "NO" in text and "limits: roll <= 3 deg" in text
    paths = write_results(stats, {"members": 4}, operability(stats, limits), limits, tmp_path)
    assert all(p.exists() and p.stat().st_size > 0 for p in paths)
    header = paths[0].read_text().splitlines()[0].split(",")
    assert header[:4] == ["seed", "hs", "tp", "relative_deg"]


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"hs": (-1.0,)}, "hs must be >= 0"),
        ({"tp": (1.0,)}, "tp must be >= 2"),
        ({"seeds": (1, 1)}, "seeds must be distinct"),
    ],
)
def test_bad_grids(kwargs, message):
    with pytest.raises(ValueError, match=message):
        sea_grid(**kwargs)


def test_bad_limits():
    with pytest.raises(ValueError, match="limit max_roll_deg must be a finite number > 0"):
        Limits(max_roll_deg=0.0)


def test_the_capability_is_the_largest_wind_every_member_holds_at_and_below():
    from tuning.monte_carlo import capability, format_capability

    grid = sea_grid(
        seeds=(0, 1),
        hs=(1.5,),
        tp=(8.0,),
        relative_deg=(0.0,),
        wind_speed=(5.0, 10.0, 15.0),
        wind_relative_deg=(0.0, 90.0),
    )
    # The footprint grows with the wind, faster from the beam; seed 1 loses at 15 m/s
    # head wind, and a beam wind fails at 10 m/s but is back inside at 15 m/s (which
    # must not count: the capability is held at every lower speed too).
    speed, beam = grid["wind_speed"], grid["wind_relative_deg"] == 90.0
    footprint = np.where(beam, np.where(speed == 10.0, 3.0, 1.0), speed / 10.0)
    footprint = np.where((grid["seed"] == 1) & ~beam & (speed == 15.0), 2.5, footprint)
    stats = _stats(grid, np.ones_like(speed), np.full_like(speed, 900.0), footprint)
    rows = {r["wind_relative_deg"]: r for r in capability(stats, Limits(max_footprint_m=2.0))}
    assert rows[0.0]["largest_wind_held_m_s"] == 10.0
    assert rows[0.0]["lowest_wind_lost_m_s"] == 15.0
    assert rows[90.0]["largest_wind_held_m_s"] == 5.0
    assert rows[90.0]["lowest_wind_lost_m_s"] == 10.0
    text = format_capability(list(rows.values()), Limits(max_footprint_m=2.0))
    assert "footprint <= 2 m" in text and len(text.splitlines()) == 4


def test_a_member_that_failed_loses_its_wind_speed():
    from tuning.monte_carlo import capability

    grid = sea_grid(seeds=(0,), hs=(1.5,), tp=(8.0,), relative_deg=(90.0,), wind_speed=(5.0, 10.0))
    stats = _stats(grid, [1.0, 1.0], [900.0, 900.0], [0.5, 0.5])
    stats["ok"] = np.array([False, True])
    (row,) = capability(stats, Limits())
    assert row["largest_wind_held_m_s"] is None and row["lowest_wind_lost_m_s"] == 5.0


def test_the_wind_comes_with_the_waves_unless_it_has_an_axis():
    grid = sea_grid(
        seeds=(0,), hs=(1.0,), tp=(8.0,), relative_deg=(0.0, 90.0), wind_speed=(0.0, 10.0)
    )
    np.testing.assert_array_equal(grid["wind_relative_deg"], grid["relative_deg"])
    assert len(grid["seed"]) == 4
    grid = sea_grid(
        seeds=(0,),
        hs=(1.0,),
        tp=(8.0,),
        relative_deg=(0.0,),
        wind_speed=(10.0,),
        wind_relative_deg=(0.0, 45.0, 90.0),
    )
    assert sorted(grid["wind_relative_deg"]) == [0.0, 45.0, 90.0]
    with pytest.raises(ValueError, match="wind_speed"):
        sea_grid(wind_speed=(-1.0,))


def test_a_wind_grid_writes_the_capability_table_and_polar_plot(tmp_path):
    grid = sea_grid(
        seeds=(0,), hs=(1.5,), tp=(8.0,), relative_deg=(0.0, 90.0), wind_speed=(5.0, 10.0)
    )
    n = len(grid["seed"])
    stats = _stats(grid, [1.0] * n, [900.0] * n, [0.5, 3.0, 0.5, 0.5])
    stats.update(steps=np.ones(n, int), reason=np.array([""] * n, dtype=object))
    rows = operability(stats, Limits())
    paths = write_results(stats, {"members": n}, rows, Limits(), tmp_path)
    names = {p.name for p in paths}
    assert {"capability.csv", "capability.png"} <= names
    lines = (tmp_path / "capability.csv").read_text().splitlines()
    assert lines[0] == "wind_relative_deg,largest_wind_held_m_s,lowest_wind_lost_m_s"
    assert lines[1:] == ["0.0,5.0,10.0", "90.0,10.0,"]
