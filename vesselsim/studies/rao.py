"""Response amplitude operators of the free vessel, measured by simulation in regular waves.

For each wave period and direction, the vessel floats free (no DP, no thrusters, no
current, no drift force, the crane joints held) from its static equilibrium in one
regular wave of small amplitude ζ; after `settle` periods the last `cycles` periods of
heave, sway, roll and pitch are fitted, by least squares, with a sinusoid at the wave
frequency plus an offset and a trend. The amplitudes are returned per unit wave:

* heave and sway [m/m]: per ζ, the particle displacement amplitude at the surface
  (deep water), so 1 means the vessel moves with the water;
* roll and pitch [rad/rad]: per the wave slope k ζ, so 1 means it follows the surface.

These are what users compare with their own vessel's data (and what the long-wave limits
of a floating body fix: all four tend to 1 as the wave grows long against the hull).
"""

from __future__ import annotations

import csv
import math
import pathlib
from dataclasses import dataclass

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from ..hydro.model import Environment
from ..hydro.sea import sea_state_from_components
from ..simulate import simulate_free_floating
from ..system import VesselModel, static_equilibrium

MOTIONS = ("heave", "sway", "roll", "pitch")
_COORDINATE = {"heave": 2, "sway": 1, "roll": 3, "pitch": 4}


@dataclass(frozen=True)
class ResponseAmplitudes:
    """Amplitudes per unit wave, each (P, H) over periods_s (P,) and waves_from_deg (H,).

    heave, sway [m/m] per wave amplitude; roll, pitch [rad/rad] per wave slope k ζ.
    wave_amplitude_m: the ζ of every run [m].
    """

    periods_s: np.ndarray
    waves_from_deg: np.ndarray
    heave: np.ndarray
    sway: np.ndarray
    roll: np.ndarray
    pitch: np.ndarray
    wave_amplitude_m: float

    def to_csv(self, path) -> pathlib.Path:
        """One row per (period, direction): period_s, waves_from_deg and the four RAOs."""
        path = pathlib.Path(path)
        with path.open("w", newline="") as f:
            out = csv.writer(f)
            out.writerow(
                ["period_s", "waves_from_deg", "heave_m_per_m", "sway_m_per_m"]
                + ["roll_rad_per_rad", "pitch_rad_per_rad"]
            )
            for i, period in enumerate(self.periods_s):
                for j, heading in enumerate(self.waves_from_deg):
                    values = [getattr(self, m)[i, j] for m in MOTIONS]
                    out.writerow([f"{period:g}", f"{heading:g}"] + [f"{v:.6g}" for v in values])
        return path


def _check_positive(name: str, values, unit: str) -> np.ndarray:
    values = np.atleast_1d(np.asarray(values, dtype=float))
    if values.ndim != 1 or values.size == 0 or not np.all(np.isfinite(values) & (values > 0)):
        raise ValueError(f"{name} must be finite numbers > 0 {unit}, got {values.tolist()}")
    return values


def fitted_amplitude(t, x, omega: float) -> float:
    """|a| of the least-squares fit x ≈ a₁ sin ωt + a₂ cos ωt + c + d t over the samples."""
    t, x = np.asarray(t, dtype=float), np.asarray(x, dtype=float)
    basis = np.stack([np.sin(omega * t), np.cos(omega * t), np.ones_like(t), t - t.mean()], 1)
    coeffs, *_ = np.linalg.lstsq(basis, x, rcond=None)
    return float(math.hypot(coeffs[0], coeffs[1]))


def response_amplitudes(
    model: VesselModel,
    periods_s,
    waves_from_deg=(0.0, 90.0),
    *,
    wave_amplitude_m: float = 0.05,
    settle: int = 6,
    cycles: int = 4,
    samples_per_period: int = 24,
    rtol: float = 1e-8,
    progress: bool = False,
) -> ResponseAmplitudes:
    """Heave, sway, roll and pitch amplitudes of the free `model` in regular waves.

    periods_s: wave periods [s] (> 0); waves_from_deg: directions the waves come from
    [deg, compass] with the vessel heading north (0: head seas, 90: beam seas from
    starboard); wave_amplitude_m: ζ [m] (> 0, small: the response is meant linear);
    settle, cycles: periods left to the start-up transient, and fitted; rtol: the
    adaptive solver's tolerance. Each run has the same number of save times, so one
    compiled solve serves all of them. Returns a `ResponseAmplitudes`.
    """
    periods = _check_positive("periods_s", periods_s, "s")
    headings = np.atleast_1d(np.asarray(waves_from_deg, dtype=float))
    if headings.ndim != 1 or headings.size == 0 or not np.all(np.isfinite(headings)):
        raise ValueError(f"waves_from_deg must be finite degrees, got {headings.tolist()}")
    (zeta,) = _check_positive("wave_amplitude_m", wave_amplitude_m, "m")
    for name, value in (("settle", settle), ("cycles", cycles)):
        if int(value) != value or value < 1:
            raise ValueError(f"{name} must be a whole number of periods >= 1, got {value}")
    if int(samples_per_period) != samples_per_period or samples_per_period < 8:
        raise ValueError(f"samples_per_period must be an integer >= 8, got {samples_per_period}")

    # No drift force, no current: the linear, first-order response alone.
    free = eqx.tree_at(
        lambda m: m.hydro.drift_coefficients, model, jnp.zeros_like(model.hydro.drift_coefficients)
    )
    q0 = static_equilibrium(free)
    g = float(free.hydro.g)
    n_periods = settle + cycles
    fraction = np.linspace(0.0, 1.0, n_periods * samples_per_period + 1)
    runs = [(i, j) for i in range(periods.size) for j in range(headings.size)]
    if progress:
        from tqdm.auto import tqdm

        runs = tqdm(runs, desc="RAO runs", unit="run")
    out = {m: np.zeros((periods.size, headings.size)) for m in MOTIONS}
    for i, j in runs:
        period = float(periods[i])
        omega = 2.0 * math.pi / period
        towards = math.radians(headings[j] + 180.0)
        sea = sea_state_from_components([omega], [zeta], [0.0], towards, omega_range=None, g=g)
        ts = fraction * n_periods * period
        traj = simulate_free_floating(free, Environment(sea), ts, q0=q0, rtol=rtol, atol=rtol)
        t, q = np.asarray(traj.t), np.asarray(traj.q)
        window = t >= settle * period - 1e-9
        slope = omega**2 / g * zeta
        for motion, column in _COORDINATE.items():
            scale = zeta if motion in ("heave", "sway") else slope
            amplitude = fitted_amplitude(t[window], q[window, column], omega)
            out[motion][i, j] = amplitude / scale
    return ResponseAmplitudes(periods, headings, wave_amplitude_m=float(zeta), **out)


def plot_response_amplitudes(rao: ResponseAmplitudes, path=None):
    """The four RAOs against wave period, one line per wave direction; saved to `path`
    (PNG, PDF, … by its suffix) if given. Returns the matplotlib Figure."""
    import matplotlib

    if path is not None:
        matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(9, 6.5), sharex=True)
    labels = {
        "heave": "heave [m/m]",
        "sway": "sway [m/m]",
        "roll": "roll [rad/rad of slope kζ]",
        "pitch": "pitch [rad/rad of slope kζ]",
    }
    for ax, motion in zip(axes.flat, MOTIONS, strict=True):
        for j, heading in enumerate(rao.waves_from_deg):
            ax.plot(rao.periods_s, getattr(rao, motion)[:, j], "o-", label=f"from {heading:g}°")
        ax.axhline(1.0, color="0.6", lw=0.8, ls="--")
        ax.set_ylabel(labels[motion])
        ax.grid(alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("wave period [s]")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(f"Response amplitudes, free vessel, ζ = {rao.wave_amplitude_m:g} m")
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=120)
    return fig
