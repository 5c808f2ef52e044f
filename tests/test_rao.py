"""`response_amplitudes`: the free vessel's RAOs against long-wave limits and closed forms."""

import csv

import numpy as np
import pytest

from vesselsim.reference import reference_model
from vesselsim.studies.rao import (
    fitted_amplitude,
    plot_response_amplitudes,
    response_amplitudes,
)


@pytest.fixture(scope="module")
def bottom_only():
    model = reference_model(crane=False, wetted="bottom")
    return model, response_amplitudes(model, [30.0], [0.0, 90.0])


def test_heave_follows_a_long_wave(bottom_only):
    """A 30 s wave is 1400 m long against a 107 m hull: heave tends to the wave amplitude."""
    _, rao = bottom_only
    assert rao.heave.shape == (1, 2)
    np.testing.assert_allclose(rao.heave[0], 1.0, atol=0.03)


def test_bottom_only_sway_is_the_added_mass_share(bottom_only):
    """With the pressure on the bottom alone the only first-order sway force is the
    diffraction term A22 a, so (m + A22) ÿ = A22 a and the sway RAO is A22 / (m + A22)."""
    model, rao = bottom_only
    mass = float(model.multibody.body(0).mass)
    a22 = float(model.added_mass()[1, 1])
    np.testing.assert_allclose(rao.sway[0, 1], a22 / (mass + a22), rtol=0.03)
    assert rao.sway[0, 0] < 1e-3 and rao.roll[0, 0] < 1e-3  # head seas: no sway, no roll


@pytest.fixture(scope="module")
def whole_hull():
    return response_amplitudes(reference_model(crane=False, wetted="hull"), [25.0, 30.0])


def test_whole_hull_reaches_the_long_wave_limits(whole_hull):
    """Issue 15's limits in 25 s and 30 s waves: heave (head and beam), sway (beam, per
    particle displacement) and roll (beam, per wave slope) within 10 % of 1."""
    rao = whole_hull
    head, beam = 0, 1
    np.testing.assert_allclose(rao.heave[:, head], 1.0, atol=0.1)
    np.testing.assert_allclose(rao.heave[:, beam], 1.0, atol=0.1)
    np.testing.assert_allclose(rao.sway[:, beam], 1.0, atol=0.1)
    np.testing.assert_allclose(rao.roll[:, beam], 1.0, atol=0.1)
    np.testing.assert_allclose(rao.pitch[:, head], 1.0, atol=0.1)


def test_bottom_only_roll_overshoots_the_wave_slope():
    """Without the side walls the Froude–Krylov roll moment about the waterline is about
    1.5× that of the whole wetted surface (the walls' sway force acts at mid-draught)."""
    rao = response_amplitudes(reference_model(crane=False, wetted="bottom"), [25.0], [90.0])
    assert rao.roll[0, 0] > 1.3


def test_fit_recovers_a_sinusoid_on_a_trend():
    t = np.linspace(0.0, 100.0, 401)
    omega = 2 * np.pi / 25.0
    x = 0.3 * np.sin(omega * t + 0.7) + 2.0 + 0.01 * t
    assert fitted_amplitude(t, x, omega) == pytest.approx(0.3, rel=1e-12)


def test_table_and_figure_are_written(bottom_only, tmp_path):
    _, rao = bottom_only
    path = rao.to_csv(tmp_path / "rao.csv")
    with path.open() as f:
        rows = list(csv.DictReader(f))
    assert [r["waves_from_deg"] for r in rows] == ["0", "90"]
    assert float(rows[1]["sway_m_per_m"]) == pytest.approx(rao.sway[0, 1], rel=1e-5)
    plot_response_amplitudes(rao, tmp_path / "rao.png")
    assert (tmp_path / "rao.png").stat().st_size > 10_000


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"periods_s": [0.0]}, "periods_s"),
        ({"periods_s": [float("nan")]}, "periods_s"),
        ({"waves_from_deg": [float("inf")]}, "waves_from_deg"),
        ({"wave_amplitude_m": -0.1}, "wave_amplitude_m"),
        ({"settle": 0}, "settle"),
        ({"cycles": 1.5}, "cycles"),
        ({"samples_per_period": 4}, "samples_per_period"),
    ],
)
def test_bad_arguments_are_named(kwargs, message):
    args = {"periods_s": [20.0], **kwargs}
    with pytest.raises(ValueError, match=message):
        response_amplitudes(reference_model(crane=False), **args)
