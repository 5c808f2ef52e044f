"""Metrics and the paper's figures (Fig. 15–17) from a closed-loop run.

Inputs are NumPy arrays or a `ClosedLoopRun`; outputs are plain floats (SI units unless a
name says `_deg`) and matplotlib figures.
"""

from __future__ import annotations

import numpy as np


def wrap(angle):
    """Wrap angles [rad] to (−π, π]."""
    return np.angle(np.exp(1j * np.asarray(angle)))


def rms(x, axis=0):
    return np.sqrt(np.mean(np.square(x), axis=axis))


def welch_psd(x, dt: float, segments: int = 4):
    """(frequency [Hz], one-sided power spectral density) by Hann-windowed Welch averaging."""
    x = np.asarray(x, dtype=float)
    n = x.size // segments
    parts = x[: n * segments].reshape(segments, n)
    parts = (parts - parts.mean(axis=1, keepdims=True)) * np.hanning(n)
    spec = np.mean(np.abs(np.fft.rfft(parts, axis=1)) ** 2, axis=0) * 2 * dt / n
    return np.fft.rfftfreq(n, dt), spec


def band_power(x, dt: float, band: tuple[float, float], segments: int = 4) -> float:
    """Power of x in the frequency band [f_low, f_high] Hz (integral of the Welch PSD)."""
    f, s = welch_psd(x, dt, segments)
    keep = (f >= band[0]) & (f <= band[1])
    return float(np.sum(s[keep]) * (f[1] - f[0]))


def step_metrics(t, x, target, start_time: float, tolerance: float):
    """Overshoot past `target` (in the step's direction) and the settling time.

    Settling time: from `start_time`, when |x − target| last enters `tolerance` for good.
    Both are NaN for a step the run does not reach (no sample from `start_time` on).
    """
    t, x = np.asarray(t), np.asarray(x)
    after = t >= start_time
    t, x = t[after], x[after]
    if t.size == 0:
        return float("nan"), float("nan")
    direction = np.sign(target - x[0]) or 1.0
    overshoot = max(0.0, float(np.max(direction * (x - target))))
    outside = np.nonzero(np.abs(x - target) > tolerance)[0]
    if outside.size == 0:
        settling = 0.0
    elif outside[-1] == t.size - 1:
        settling = float("inf")
    else:
        settling = float(t[outside[-1] + 1] - start_time)
    return overshoot, settling


def settled(t, after: float) -> np.ndarray:
    """Mask of the samples of `t` [s] from `after` on, or of the second half of a run
    shorter than 2 × `after` (a short run still gets statistics, over its later half)."""
    t = np.asarray(t)
    return t >= min(after, t[0] + 0.5 * (t[-1] - t[0]))


def station_keeping_summary(run, start, after: float = 200.0) -> dict:
    """RMS and maximum N, E [m] and yaw [deg] errors of the true pose after `after` s
    (see `settled`)."""
    t = np.asarray(run.t)
    q = np.asarray(run.state.q)
    keep = settled(t, after)
    err = q[keep][:, [0, 1, 5]] - np.asarray(start)
    err[:, 2] = wrap(err[:, 2])
    energy = float(np.asarray(run.state.energy)[-1])
    return {
        "north_error_rms_m": float(rms(err[:, 0])),
        "east_error_rms_m": float(rms(err[:, 1])),
        "yaw_error_rms_deg": float(np.rad2deg(rms(err[:, 2]))),
        "north_error_max_m": float(np.max(np.abs(err[:, 0]))),
        "east_error_max_m": float(np.max(np.abs(err[:, 1]))),
        "yaw_error_max_deg": float(np.rad2deg(np.max(np.abs(err[:, 2])))),
        "energy_kwh": energy / 3.6e6,
        "peak_power_kw": float(np.max(np.sum(np.abs(np.asarray(run.signals.power)), axis=1))) / 1e3,
        "saturated_time_s": [float(x) for x in np.asarray(run.state.saturated_time)[-1]],
    }
