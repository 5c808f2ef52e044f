"""The case study's figures (MODEL.md §13; the paper's Fig. 15–21) as PNG files.

Inputs are a `CaseStudyResult` whose runs hold NumPy arrays with a leading time axis.
Angles are radians in the runs and degrees on the figures; power is W in the runs and kW
on the figures, forces N and kN. Positions are NED [m] (D positive down), velocities and
the wind's load body axes. The wind figure (`fig_wind`, not in the paper) is drawn for a
run with a wind.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..analysis import wrap
from ..scenario import Layout
from .case_study import CASES, ROLL_BAND
from .common import layout_names

#: Window of the wire-shape snapshots [s] (MODEL.md §13: during the northward move).
WIRE_WINDOW = (500.0, 650.0)
#: Number of wire-shape snapshots in Fig. 21.
WIRE_SNAPSHOTS = 6
CASE_COLOURS = {"loaded": "C0", "unloaded": "C1"}

#: name -> (paper figure, one-line caption); the order of the report.
FIGURES = {
    "fig15_positions": (
        "Fig. 15",
        "North, East and heading (actual, estimated, reference) and roll",
    ),
    "fig16_velocities": ("Fig. 16", "Surge u, sway v and yaw rate r, actual against estimated"),
    "fig17_power": ("Fig. 17", "Power per thruster, total power and cumulative energy"),
    "fig18_differences": (
        "Fig. 18",
        "Loaded minus unloaded: crane joint angles, North, East, heading and roll",
    ),
    "fig19_roll_spectrum": (
        "Fig. 19",
        "Amplitude spectrum of roll over the analysis window, 0.1–0.5 Hz band shaded",
    ),
    "fig20_tension": ("Fig. 20", "Wire tension of the loaded case, top element and all elements"),
    "fig21_wire_shape": ("Fig. 21", "Wire shape in N-E-D, tip (node 0) to payload, snapshots"),
    # Not in the paper (None): the paper's runs have no wind.
    "fig_wind": (
        None,
        "Wind speed at 10 m, and the wind's force and moment on hull and crane (body axes) "
        "against the DP's feed-forward, where it has one",
    ),
}


def pyplot():
    """matplotlib's pyplot on the file-only Agg backend (no display needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _runs(result) -> dict:
    """The runs by case name: a `CaseStudyResult`'s, or a mapping name -> run (one run of
    `vesselsim station-keeping` is {"station keeping": run})."""
    return result.runs if hasattr(result, "runs") else dict(result)


def layout_of(result, layout: Layout | None = None) -> Layout:
    """The names of the thrusters and crane joints: `layout` if given, else the result's
    (`CaseStudyResult.layout`), else numbered from the first run's shapes (thrust columns;
    the coordinates past the vessel's six)."""
    if layout is not None:
        return layout
    own = getattr(result, "layout", None)
    if own is not None:
        return own
    run = _runs(result)[case_names(result)[0]]
    thrust = getattr(run.signals, "thrust", None)
    m = 0 if thrust is None else int(np.shape(thrust)[-1])
    return Layout.numbered(m, int(np.shape(run.state.q)[-1]) - 6)


def case_names(result) -> list[str]:
    """The cases present, in the canonical order."""
    runs = _runs(result)
    return [c for c in CASES if c in runs] + [c for c in runs if c not in CASES]


def _has_wire(run) -> bool:
    wire = getattr(run.state, "wire", None)
    return (
        wire is not None
        and getattr(run.signals, "tension", None) is not None
        and getattr(run.signals, "tip_position", None) is not None
    )


def has_wind(run) -> bool:
    """Whether the run blew a wind (its signals hold the wind's speed and load)."""
    signals = run.signals
    return (
        getattr(signals, "wind_speed", None) is not None
        and getattr(signals, "wind_force", None) is not None
    )


def skipped_figures(result) -> dict[str, str]:
    """name -> why the figure is not drawn for this result (empty when all are drawn)."""
    skipped = {}
    cases = case_names(result)
    if not all(c in cases for c in ("loaded", "unloaded")):
        skipped["fig18_differences"] = (
            f"needs both the loaded and the unloaded case; this run has only {', '.join(cases)}"
        )
    if "loaded" not in cases or not _has_wire(result.runs["loaded"]):
        for name in ("fig20_tension", "fig21_wire_shape"):
            skipped[name] = "needs the loaded case with its wire signals"
    if not any(has_wind(_runs(result)[c]) for c in cases):
        skipped["fig_wind"] = "the run has no wind"
    return skipped


def _save(fig, path: Path) -> Path:
    plt = pyplot()
    try:
        fig.savefig(path, dpi=110)
    finally:
        # Figures hold their data: close each one so a long run's figures do not pile up.
        plt.close(fig)
    return path


def _grid(ax):
    ax.grid(True, alpha=0.3)


def figure_positions(result):
    """Fig. 15: N, E, ψ (actual, estimated, reference) and roll φ; one column per case."""
    plt = pyplot()
    cases = case_names(result)
    fig, axes = plt.subplots(4, len(cases), figsize=(6.5 * len(cases), 10), squeeze=False)
    for col, case in enumerate(cases):
        run = _runs(result)[case]
        t = np.asarray(run.t)
        q = np.asarray(run.state.q)
        eta_hat = np.asarray(run.signals.eta_hat)
        eta_d = np.asarray(run.signals.eta_d)
        rows = [("North [m]", q[:, 0], eta_hat[:, 0], eta_d[:, 0])]
        rows.append(("East [m]", q[:, 1], eta_hat[:, 1], eta_d[:, 1]))
        rows.append(
            ("Heading ψ [deg]", *(np.rad2deg(x) for x in (q[:, 5], eta_hat[:, 2], eta_d[:, 2])))
        )
        for row, (label, actual, estimated, reference) in enumerate(rows):
            ax = axes[row, col]
            ax.plot(t, actual, lw=1.2, label="actual")
            ax.plot(t, estimated, "--", lw=1.0, label="estimated")
            ax.plot(t, reference, "k:", lw=1.2, label="reference")
            ax.set_ylabel(label)
            _grid(ax)
        axes[0, col].legend(loc="best", fontsize=8)
        axes[0, col].set_title(case)
        axes[3, col].plot(t, np.rad2deg(q[:, 3]), lw=0.8, color=CASE_COLOURS.get(case, "C0"))
        axes[3, col].set_ylabel("Roll φ [deg]")
        axes[3, col].set_xlabel("Time [s]")
        _grid(axes[3, col])
    _share_rows(axes)
    fig.suptitle("Position, heading and roll (cf. paper Fig. 15)")
    fig.tight_layout()
    return fig


def _share_rows(axes):
    """Same y-limits along each row, so the cases compare at a glance."""
    for row in axes:
        lows, highs = zip(*(ax.get_ylim() for ax in row), strict=True)
        for ax in row:
            ax.set_ylim(min(lows), max(highs))


def figure_velocities(result):
    """Fig. 16: body-axes u, v [m/s] and r [deg/s], actual against estimated; per case."""
    plt = pyplot()
    cases = case_names(result)
    fig, axes = plt.subplots(3, len(cases), figsize=(6.5 * len(cases), 8), squeeze=False)
    rows = [("Surge u [m/s]", 0, 0, 1.0), ("Sway v [m/s]", 1, 1, 1.0)]
    rows.append(("Yaw rate r [deg/s]", 5, 2, float(np.rad2deg(1.0))))
    for col, case in enumerate(cases):
        run = _runs(result)[case]
        t = np.asarray(run.t)
        omega = np.asarray(run.signals.omega)
        nu_hat = np.asarray(run.signals.nu_hat)
        for row, (label, i_actual, i_est, scale) in enumerate(rows):
            ax = axes[row, col]
            ax.plot(t, omega[:, i_actual] * scale, lw=0.8, label="actual")
            ax.plot(t, nu_hat[:, i_est] * scale, "--", lw=1.0, label="estimated")
            ax.set_ylabel(label)
            _grid(ax)
        axes[0, col].set_title(case)
        axes[0, col].legend(loc="best", fontsize=8)
        axes[-1, col].set_xlabel("Time [s]")
    _share_rows(axes)
    fig.suptitle("Body-axes velocities, actual and estimated (cf. paper Fig. 16)")
    fig.tight_layout()
    return fig


def figure_power(result, layout: Layout | None = None):
    """Fig. 17: |P| per thruster (per case), total |P| and cumulative energy (overlaid);
    the thrusters named by `layout_of(result, layout)`."""
    plt = pyplot()
    cases = case_names(result)
    names = layout_names(layout_of(result, layout).thrusters)
    fig = plt.figure(figsize=(6.5 * len(cases), 9))
    grid = fig.add_gridspec(3, len(cases))
    top = [fig.add_subplot(grid[0, i]) for i in range(len(cases))]
    total_ax = fig.add_subplot(grid[1, :])
    energy_ax = fig.add_subplot(grid[2, :], sharex=total_ax)
    for ax, case in zip(top, cases, strict=True):
        run = _runs(result)[case]
        t = np.asarray(run.t)
        power = np.abs(np.asarray(run.signals.power)) / 1e3
        for i in range(power.shape[1]):
            name = names[i] if i < len(names) else f"thruster {i + 1}"
            ax.plot(t, power[:, i], lw=0.8, label=name)
        ax.set_title(f"{case}: power per thruster")
        ax.set_ylabel("|P| [kW]")
        ax.set_xlabel("Time [s]")
        ax.legend(loc="best", fontsize=8)
        _grid(ax)
        colour = CASE_COLOURS.get(case)
        total_ax.plot(t, power.sum(axis=1), lw=0.8, color=colour, label=case)
        energy = np.asarray(run.state.energy) / 3.6e6
        energy_ax.plot(t, energy, color=colour, label=f"{case}: {energy[-1]:.4g} kWh")
    _share_rows([top])
    total_ax.set_ylabel("Total |P| [kW]")
    total_ax.legend(loc="best", fontsize=8)
    energy_ax.set_ylabel("Energy [kWh]")
    energy_ax.set_xlabel("Time [s]")
    energy_ax.legend(loc="best", fontsize=8)
    for ax in (total_ax, energy_ax):
        _grid(ax)
    fig.suptitle("Thruster power and energy (cf. paper Fig. 17)")
    fig.tight_layout()
    return fig


def case_differences(result) -> dict[str, np.ndarray]:
    """Loaded minus unloaded, on the loaded case's time grid.

    Returns t (T,) [s], joints (T, k) [rad], north, east (T,) [m], yaw, roll (T,) [rad];
    yaw wrapped to (−π, π]. The unloaded run is interpolated when the grids differ.
    """
    loaded, unloaded = result.runs["loaded"], result.runs["unloaded"]
    t = np.asarray(loaded.t)
    t_u = np.asarray(unloaded.t)
    q_l = np.asarray(loaded.state.q)
    q_u = np.asarray(unloaded.state.q)
    if t_u.shape != t.shape or not np.allclose(t_u, t):
        q_u = np.stack([np.interp(t, t_u, q_u[:, i]) for i in range(q_u.shape[1])], axis=1)
    d = q_l - q_u
    return {
        "t": t,
        "joints": d[:, 6:],
        "north": d[:, 0],
        "east": d[:, 1],
        "yaw": wrap(d[:, 5]),
        "roll": d[:, 3],
    }


def figure_differences(result, layout: Layout | None = None):
    """Fig. 18: loaded − unloaded of the crane joints (named by `layout_of(result,
    layout)`), N, E, ψ and φ."""
    plt = pyplot()
    d = case_differences(result)
    t = d["t"]
    fig, axes = plt.subplots(4, 1, figsize=(9, 10), sharex=True)
    names = layout_names(layout_of(result, layout).joints)
    for i in range(d["joints"].shape[1]):
        name = names[i] if i < len(names) else f"joint {i + 1}"
        axes[0].plot(t, np.rad2deg(d["joints"][:, i]), lw=0.8, label=name)
    axes[0].set_ylabel("Δ joint angle [deg]")
    axes[0].legend(loc="best", fontsize=8)
    axes[1].plot(t, d["north"], lw=0.8, label="ΔN")
    axes[1].plot(t, d["east"], lw=0.8, label="ΔE")
    axes[1].set_ylabel("Δ position [m]")
    axes[1].legend(loc="best", fontsize=8)
    axes[2].plot(t, np.rad2deg(d["yaw"]), lw=0.8)
    axes[2].set_ylabel("Δ heading ψ [deg]")
    axes[3].plot(t, np.rad2deg(d["roll"]), lw=0.8)
    axes[3].set_ylabel("Δ roll φ [deg]")
    axes[3].set_xlabel("Time [s]")
    for ax in axes:
        _grid(ax)
    fig.suptitle("Loaded minus unloaded (cf. paper Fig. 18)")
    fig.tight_layout()
    return fig


def roll_amplitude_spectrum(t, roll, window):
    """(frequency [Hz], single-sided amplitude [same unit as roll]) over `window` [s].

    Mean removed, Hann-windowed and amplitude-corrected (a sine of amplitude a shows a
    peak ≈ a). t (T,) [s] on a uniform grid, roll (T,).
    """
    t, roll = np.asarray(t), np.asarray(roll, dtype=float)
    keep = (t >= window[0]) & (t <= window[1])
    x = roll[keep]
    if x.size < 4:
        return np.zeros(0), np.zeros(0)
    dt = float(np.median(np.diff(t[keep])))
    w = np.hanning(x.size)
    amplitude = 2.0 * np.abs(np.fft.rfft((x - x.mean()) * w)) / np.sum(w)
    return np.fft.rfftfreq(x.size, dt), amplitude


def figure_roll_spectrum(result):
    """Fig. 19: roll amplitude spectrum [deg] per case over its summary window."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(9, 5))
    top = 0.0
    for case in case_names(result):
        run = _runs(result)[case]
        window = result.summary.get(case, {}).get("window_s") or [run.t[0], run.t[-1]]
        f, a = roll_amplitude_spectrum(run.t, np.rad2deg(np.asarray(run.state.q)[:, 3]), window)
        if f.size:
            ax.plot(f, a, lw=1.0, color=CASE_COLOURS.get(case), label=_window_label(case, window))
            top = max(top, float(f[-1]))
    ax.axvspan(*ROLL_BAND, color="0.85", zorder=0, label=f"{ROLL_BAND[0]}–{ROLL_BAND[1]} Hz band")
    ax.set_xlim(0.0, min(top, 1.0) if top > 0 else 1.0)
    ax.set_xlabel("Frequency [Hz]")
    ax.set_ylabel("Roll amplitude [deg]")
    ax.legend(loc="best", fontsize=8)
    _grid(ax)
    ax.set_title("Roll amplitude spectrum (cf. paper Fig. 19)")
    fig.tight_layout()
    return fig


def _window_label(case, window):
    return f"{case}, {float(window[0]):.0f}–{float(window[1]):.0f} s"


def figure_tension(result):
    """Fig. 20: loaded-case wire tension, top element with |tip force|, and all elements."""
    plt = pyplot()
    run = result.runs["loaded"]
    t = np.asarray(run.t)
    tension = np.asarray(run.signals.tension) / 1e3
    tip = np.linalg.norm(np.asarray(run.signals.tip_force), axis=1) / 1e3
    fig, axes = plt.subplots(2, 1, figsize=(9, 7), sharex=True)
    axes[0].plot(t, tension[:, 0], lw=0.8, label="top element T₁")
    axes[0].plot(t, tip, "--", lw=0.8, label="|force on the crane tip|")
    axes[0].set_ylabel("Tension [kN]")
    axes[0].legend(loc="best", fontsize=8)
    for i in range(tension.shape[1]):
        axes[1].plot(t, tension[:, i], lw=0.8, label=f"element {i + 1}")
    axes[1].set_ylabel("Tension [kN]")
    axes[1].set_xlabel("Time [s]")
    axes[1].legend(loc="best", fontsize=8, ncol=min(tension.shape[1], 5))
    for ax in axes:
        _grid(ax)
    fig.suptitle("Wire tension, loaded case (cf. paper Fig. 20; element 1 at the tip)")
    fig.tight_layout()
    return fig


def wire_window(t, window=WIRE_WINDOW) -> tuple[float, float]:
    """`window` [s] clipped to the run; the run's last 150 s where the clip is too short."""
    t = np.asarray(t)
    lo, hi = max(window[0], float(t[0])), min(window[1], float(t[-1]))
    dt = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    if hi - lo < 10 * dt or hi <= lo:
        length = window[1] - window[0]
        lo, hi = max(float(t[0]), float(t[-1]) - length), float(t[-1])
    return lo, hi


def wire_nodes(run) -> np.ndarray:
    """Wire nodes 0..N_e, NED [m], (T, N_e + 1, 3): the crane tip, then the wire nodes."""
    tip = np.asarray(run.signals.tip_position)[:, None, :]
    return np.concatenate([tip, np.asarray(run.state.wire.pos)], axis=1)


def figure_wire_shape(result, window=WIRE_WINDOW, snapshots: int = WIRE_SNAPSHOTS):
    """Fig. 21: loaded-case wire shape in N-E-D at `snapshots` times over `window` [s].

    3-D view with D down, and the N-D and E-D projections; node 0 is the crane tip, the
    last node carries the payload.
    """
    plt = pyplot()
    run = result.runs["loaded"]
    t = np.asarray(run.t)
    lo, hi = wire_window(t, window)
    index = np.unique(np.searchsorted(t, np.linspace(lo, hi, snapshots)).clip(0, t.size - 1))
    nodes = wire_nodes(run)
    colours = plt.get_cmap("viridis")(np.linspace(0.0, 0.9, index.size))
    fig = plt.figure(figsize=(15, 5.5))
    ax3 = fig.add_subplot(1, 3, 1, projection="3d")
    ax_nd = fig.add_subplot(1, 3, 2)
    ax_ed = fig.add_subplot(1, 3, 3, sharey=ax_nd)
    for colour, i in zip(colours, index, strict=True):
        n, e, d = nodes[i].T
        label = f"t = {t[i]:.1f} s"
        ax3.plot(n, e, d, "-o", color=colour, ms=3, label=label)
        ax3.scatter(n[0], e[0], d[0], color=colour, marker="^", s=40)
        ax3.scatter(n[-1], e[-1], d[-1], color=colour, marker="s", s=40)
        for ax, x in ((ax_nd, n), (ax_ed, e)):
            ax.plot(x, d, "-o", color=colour, ms=3, label=label)
            ax.plot(x[0], d[0], "^", color=colour, ms=7)
            ax.plot(x[-1], d[-1], "s", color=colour, ms=7)
    ax3.set_xlabel("North [m]")
    ax3.set_ylabel("East [m]")
    ax3.set_zlabel("Down [m]", labelpad=10)
    ax3.invert_zaxis()  # D is positive down: deeper nodes drawn lower
    ax3.set_title("3-D (▲ tip, ■ payload)")
    ax_nd.set_xlabel("North [m]")
    ax_ed.set_xlabel("East [m]")
    ax_nd.set_ylabel("Down [m]")
    ax_nd.invert_yaxis()
    ax_nd.set_title("North-Down projection")
    ax_ed.set_title("East-Down projection")
    ax_ed.legend(loc="best", fontsize=8)
    for ax in (ax_nd, ax_ed):
        _grid(ax)
    fig.suptitle(
        f"Wire shape, loaded case, {lo:.0f}–{hi:.0f} s (cf. paper Fig. 21; axes not to scale)"
    )
    fig.tight_layout()
    return fig


#: The wind figure's load rows: (label, column of the (X, Y, N) signals, scale).
WIND_ROWS = (
    ("Wind force X [kN]", 0, 1e-3),
    ("Wind force Y [kN]", 1, 1e-3),
    ("Wind moment N [kN·m]", 2, 1e-3),
)


def figure_wind(result):
    """Wind speed at 10 m [m/s] and the wind's load on hull and crane, body X, Y [kN] and
    N [kN·m]; with a feed-forward, minus its command (dashed: it overlays the load it
    cancels) and the speed of the DP's filtered anemometer reading. One column per case
    with a wind."""
    plt = pyplot()
    cases = [c for c in case_names(result) if has_wind(_runs(result)[c])]
    fig, axes = plt.subplots(
        1 + len(WIND_ROWS), len(cases), figsize=(6.5 * len(cases), 9), sharex=True, squeeze=False
    )
    for col, case in enumerate(cases):
        run = _runs(result)[case]
        t = np.asarray(run.t)
        signals = run.signals
        ax = axes[0, col]
        ax.plot(t, np.asarray(signals.wind_speed), lw=0.8, label="true, gusts included")
        measured = getattr(signals, "measured_wind", None)
        if measured is not None:
            speed = np.linalg.norm(np.asarray(measured), axis=1)
            ax.plot(t, speed, "--", lw=1.0, label="DP's filtered anemometer")
        ax.set_ylabel("Wind speed at 10 m [m/s]")
        ax.set_title(case)
        ax.legend(loc="best", fontsize=8)
        _grid(ax)
        load = np.asarray(signals.wind_force)
        feedforward = getattr(signals, "wind_feedforward", None)
        for row, (label, i, scale) in enumerate(WIND_ROWS, start=1):
            ax = axes[row, col]
            ax.plot(t, load[:, i] * scale, lw=0.8, label="wind on hull + crane")
            if feedforward is not None:
                ax.plot(
                    t, -np.asarray(feedforward)[:, i] * scale, "--", lw=1.0, label="− feed-forward"
                )
            ax.set_ylabel(label)
            _grid(ax)
        if feedforward is not None:
            axes[1, col].legend(loc="best", fontsize=8)
        axes[-1, col].set_xlabel("Time [s]")
    _share_rows(axes)
    fig.suptitle("Wind at 10 m and its load on the vessel, body axes")
    fig.tight_layout()
    return fig


_DRAW = {
    "fig15_positions": figure_positions,
    "fig16_velocities": figure_velocities,
    "fig17_power": figure_power,
    "fig18_differences": figure_differences,
    "fig19_roll_spectrum": figure_roll_spectrum,
    "fig20_tension": figure_tension,
    "fig21_wire_shape": figure_wire_shape,
    "fig_wind": figure_wind,
}


def write_figures(result, out_dir) -> dict[str, Path]:
    """Draw the figures of `FIGURES` into `out_dir` as `<name>.png`; returns name -> path.

    Figures that need a case or a wind this run lacks are left out (see `skipped_figures`).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    skipped = skipped_figures(result)
    paths = {}
    for name, draw in _DRAW.items():
        if name not in skipped:
            paths[name] = _save(draw(result), out / f"{name}.png")
    return paths
