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
    """
    t, x = np.asarray(t), np.asarray(x)
    after = t >= start_time
    t, x = t[after], x[after]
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


def station_keeping_summary(run, start, after: float = 200.0) -> dict:
    """RMS and maximum N, E [m] and yaw [deg] errors of the true pose after `after` s."""
    t = np.asarray(run.t)
    q = np.asarray(run.state.q)
    keep = t >= after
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


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def figure_positions(run, title: str = ""):
    """Fig. 15: N, E, ψ (true, estimated, reference) and roll φ."""
    plt = _plt()
    t = np.asarray(run.t)
    q = np.asarray(run.state.q)
    eta_hat = np.asarray(run.signals.eta_hat)
    eta_d = np.asarray(run.signals.eta_d)
    fig, axes = plt.subplots(4, 1, figsize=(9, 10), sharex=True)
    labels = [("North [m]", 0, 0, 1.0), ("East [m]", 1, 1, 1.0), ("Heading [deg]", 5, 2, None)]
    for ax, (label, iq, ie, scale) in zip(axes, labels, strict=False):
        conv = (lambda a: np.rad2deg(a)) if scale is None else (lambda a: a)
        ax.plot(t, conv(q[:, iq]), label="actual")
        ax.plot(t, conv(eta_hat[:, ie]), "--", label="estimated")
        ax.plot(t, conv(eta_d[:, ie]), ":", label="reference")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="best")
    axes[3].plot(t, np.rad2deg(q[:, 3]))
    axes[3].set_ylabel("Roll [deg]")
    axes[3].set_xlabel("Time [s]")
    axes[3].grid(True, alpha=0.3)
    fig.suptitle(title or "Position, heading and roll (cf. Fig. 15)")
    fig.tight_layout()
    return fig


def figure_velocities(run, title: str = ""):
    """Fig. 16: surge u, sway v, yaw rate r, actual against estimated."""
    plt = _plt()
    t = np.asarray(run.t)
    omega = np.asarray(run.signals.omega)
    nu_hat = np.asarray(run.signals.nu_hat)
    fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    for ax, (label, iw, ie, scale) in zip(
        axes,
        [("u [m/s]", 0, 0, 1.0), ("v [m/s]", 1, 1, 1.0), ("r [deg/s]", 5, 2, np.rad2deg(1.0))],
        strict=True,
    ):
        ax.plot(t, omega[:, iw] * scale, label="actual", lw=0.8)
        ax.plot(t, nu_hat[:, ie] * scale, "--", label="estimated")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="best")
    axes[-1].set_xlabel("Time [s]")
    fig.suptitle(title or "Velocities, actual and estimated (cf. Fig. 16)")
    fig.tight_layout()
    return fig


def figure_power(run, names=("main stbd", "main port", "tunnel"), title: str = ""):
    """Fig. 17: power per thruster, total power and consumed energy."""
    plt = _plt()
    t = np.asarray(run.t)
    power = np.abs(np.asarray(run.signals.power)) / 1e3
    fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    for i in range(power.shape[1]):
        axes[0].plot(t, power[:, i], label=names[i] if i < len(names) else f"thruster {i}")
    axes[0].set_ylabel("Power [kW]")
    axes[0].legend(loc="best")
    axes[1].plot(t, power.sum(axis=1))
    axes[1].set_ylabel("Total power [kW]")
    axes[2].plot(t, np.asarray(run.state.energy) / 3.6e6)
    axes[2].set_ylabel("Energy [kWh]")
    axes[2].set_xlabel("Time [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    fig.suptitle(title or "Thruster power and energy (cf. Fig. 17)")
    fig.tight_layout()
    return fig
