"""Files of a lowering run (`studies.lowering`): results.nc, summary.json, figures, report.md.

Frames and units: NED [m] (z down, the calm surface at z = 0: the payload's depth is its
z), angles in radians in results.nc and degrees in the report, power W in the file and
kW on the figures, tension N in the file and kN on the figures and in the summary. A run
with a wind adds its speed and its load on the vessel (body axes) and the wind figure.
summary.json and the JSON in results.nc are strict JSON (`vesselsim.json_files.dumps`): a
statistic without a value is null, its reason in the summary's "notes", and the table and
report show it as n/a.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..json_files import dumps
from ..outputs import replaced_folder
from ..user_input import write_file_atomically
from .figures import figure_wind, has_wind, pyplot
from .io import format_value, markdown_table, netcdf_attribute
from .validity import operation_failed

TITLE = "vesselsim lowering: a payload lowered through the splash zone by the crane's winch"
CONVENTIONS = (
    "Positions NED [m] (N north, E east, D down; the calm surface at D = 0, so a depth "
    "below the surface is positive); vessel attitude as ZYX Euler angles roll, pitch, "
    "heading [rad]; the winch's payout is the unstretched wire out of the drum [m], its "
    "drum speed and torque positive paying out; all angles in radians."
)

#: name -> (one-line caption) of the figures, in the report's order.
FIGURES = {
    "fig1_tension": "Top tension of the wire, its static value at depth and the slack line "
    "(10 % of the static weight in air, DNV-RP-H103's slack-sling criterion)",
    "fig2_payout_depth": "Payout against its compensated reference, and the payload's depth",
    "fig3_heave": "Heave of the crane tip and of the payload about their means over the hold",
    "fig4_drum_power": "Power of the winch drive (positive motoring, negative regenerating) "
    "and its motor and regenerated energy",
    "fig_wind": "Wind speed at 10 m, and the wind's force and moment on hull and crane "
    "(body axes) against the DP's feed-forward, where it has one",
}

#: Units of the summary's entries (the rest carry theirs in the name or have none).
UNITS = {
    "dynamic_amplification": "-",
    "hold_dynamic_amplification": "-",
    "slack_events": "-",
    "payout_speed_error_rms": "m/s",
    "wind_force_mean_kn": "kN, kN, kN·m",
    "heave_reduction": "-",
    "real_time_factor": "sim s / wall s",
    "steps": "-",
}
_SUFFIXES = (
    ("_m_s", "m/s"),
    ("_kwh", "kWh"),
    ("_kw", "kW"),
    ("_kn", "kN"),
    ("_pct", "%"),
    ("_deg", "deg"),
    ("_kg", "kg"),
    ("_m", "m"),
    ("_s", "s"),
)


def unit_of(key: str) -> str:
    """The unit of summary entry `key` ("" where it has none)."""
    if key in UNITS:
        return UNITS[key]
    return next((unit for suffix, unit in _SUFFIXES if key.endswith(suffix)), "")


# --- The series ---------------------------------------------------------------------------


def series(result) -> dict[str, tuple[np.ndarray, str, str]]:
    """name -> (values over time (T,), units, long_name) of results.nc."""
    run = result.run
    winch, q = run.state.winch, np.asarray(run.state.q)
    radius = result.info["drum_radius_m"]
    out = {
        "payout": (winch.length, "m", "wire paid out of the drum (unstretched length)"),
        "payout_reference": (
            run.signals.payout_reference,
            "m",
            "compensated payout reference l_r - h",
        ),
        "payout_speed": (radius * np.asarray(winch.drum_speed), "m s-1", "payout speed r ω"),
        "drum_speed": (winch.drum_speed, "rad s-1", "drum speed ω, positive paying out"),
        "drum_torque": (winch.torque, "N m", "drive torque on the drum, positive paying out"),
        "drum_power": (run.signals.drum_power, "W", "drive power τ ω, positive motoring"),
        "top_tension": (
            np.asarray(run.signals.tension)[:, 0],
            "N",
            "tension of the wire's top element",
        ),
        "tip_z": (np.asarray(run.signals.tip_position)[:, 2], "m", "crane tip z, NED (down)"),
        "payload_depth": (
            np.asarray(run.state.wire.pos)[:, -1, 2],
            "m",
            "payload depth below the calm surface (the payload node's NED z; negative in air)",
        ),
        "vessel_north": (q[:, 0], "m", "vessel position north"),
        "vessel_east": (q[:, 1], "m", "vessel position east"),
        "vessel_heave": (q[:, 2], "m", "vessel heave, NED down"),
        "vessel_roll": (q[:, 3], "rad", "vessel roll angle φ"),
        "vessel_pitch": (q[:, 4], "rad", "vessel pitch angle θ"),
        "vessel_heading": (q[:, 5], "rad", "vessel heading ψ (yaw)"),
    }
    if has_wind(run):
        force = np.asarray(run.signals.wind_force)
        out.update(
            wind_speed=(run.signals.wind_speed, "m s-1", "true wind speed at 10 m, gusts included"),
            wind_force_surge=(force[:, 0], "N", "wind force on hull and crane, body x (surge)"),
            wind_force_sway=(force[:, 1], "N", "wind force on hull and crane, body y (sway)"),
            wind_moment_yaw=(force[:, 2], "N m", "wind yaw moment on hull and crane, body z"),
        )
    return {k: (np.asarray(v, dtype=float), u, n) for k, (v, u, n) in out.items()}


def to_dataset(result):
    """The run as an `xarray.Dataset` over "time" [s]: every series of `series` with its
    `units` and `long_name`; attrs: the summary's scalars, title, conventions and the
    whole summary as JSON."""
    import xarray as xr

    data = {
        name: xr.Variable(("time",), values, {"units": units, "long_name": long_name})
        for name, (values, units, long_name) in series(result).items()
    }
    coords = {"time": ("time", np.asarray(result.run.t, dtype=float), {"units": "s"})}
    scalars = {k: v for k, v in result.summary.items() if not isinstance(v, list | dict)}
    attrs = {k: netcdf_attribute(v) for k, v in scalars.items()}
    attrs.update(
        title=TITLE,
        conventions=CONVENTIONS,
        summary_json=dumps(result.summary, indent=None),
        plan_json=dumps(result.info, indent=None),
    )
    return xr.Dataset(data, coords=coords, attrs=attrs)


# --- Figures ------------------------------------------------------------------------------


def _marks(ax, info) -> None:
    """The payout's nominal end and the hold's start as dotted lines."""
    for t in (info["lowered_time_s"], info["hold_start_s"]):
        ax.axvline(t, color="0.6", lw=0.8, ls=":")


def figure_tension(result):
    plt = pyplot()
    s, info = series(result), result.info
    t = np.asarray(result.run.t)
    fig, ax = plt.subplots(figsize=(8, 3.5), layout="constrained")
    ax.plot(t, s["top_tension"][0] / 1e3, lw=0.8, label="top tension")
    ax.axhline(info["static_tension_n"] / 1e3, color="C2", ls="--", lw=1, label="static at depth")
    ax.axhline(info["slack_limit_n"] / 1e3, color="C3", ls="--", lw=1, label="slack line (10 %)")
    _marks(ax, info)
    ax.set(xlabel="time [s]", ylabel="tension [kN]")
    ax.legend(loc="lower right", fontsize=8)
    return fig


def figure_payout_depth(result):
    plt = pyplot()
    s, info = series(result), result.info
    t = np.asarray(result.run.t)
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 5), sharex=True, layout="constrained")
    top.plot(t, s["payout"][0], lw=1, label="payout l")
    top.plot(t, s["payout_reference"][0], lw=0.8, ls="--", label="reference l_r − h")
    top.set(ylabel="wire out [m]")
    top.legend(fontsize=8)
    bottom.plot(t, s["payload_depth"][0], lw=1, color="C1", label="payload")
    bottom.axhline(result.summary["depth_m"], color="C2", ls="--", lw=1, label="set depth")
    bottom.axhline(0.0, color="C0", lw=0.6, label="calm surface")
    bottom.invert_yaxis()  # depth down, as the payload goes
    bottom.set(xlabel="time [s]", ylabel="depth [m]")
    bottom.legend(fontsize=8)
    for ax in (top, bottom):
        _marks(ax, info)
    return fig


def figure_heave(result):
    plt = pyplot()
    s, info = series(result), result.info
    t = np.asarray(result.run.t)
    hold = t >= info["hold_start_s"] - 1e-9
    fig, ax = plt.subplots(figsize=(8, 3.5), layout="constrained")
    for name, label in (("tip_z", "crane tip"), ("payload_depth", "payload")):
        z = s[name][0][hold]
        ax.plot(t[hold], z - np.mean(z), lw=0.9, label=label)
    ax.invert_yaxis()  # NED: up on the page is up
    ax.set(xlabel="time [s]", ylabel="z about its mean [m] (down)")
    ax.legend(fontsize=8)
    return fig


def figure_drum_power(result):
    plt = pyplot()
    s, info = series(result), result.info
    t = np.asarray(result.run.t)
    winch = result.run.state.winch
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 5), sharex=True, layout="constrained")
    top.plot(t, s["drum_power"][0] / 1e3, lw=0.8)
    top.axhline(0.0, color="0.5", lw=0.6)
    top.set(ylabel="drive power [kW]")
    bottom.plot(t, np.asarray(winch.motor_energy) / 3.6e6, label="motor")
    bottom.plot(t, np.asarray(winch.regenerated_energy) / 3.6e6, label="regenerated")
    bottom.set(xlabel="time [s]", ylabel="energy [kWh]")
    bottom.legend(fontsize=8)
    for ax in (top, bottom):
        _marks(ax, info)
    return fig


def _figure_wind(result):
    return figure_wind({"lowering": result.run})


_DRAW = {
    "fig1_tension": figure_tension,
    "fig2_payout_depth": figure_payout_depth,
    "fig3_heave": figure_heave,
    "fig4_drum_power": figure_drum_power,
    "fig_wind": _figure_wind,
}


def write_figures(result, out_dir) -> dict[str, Path]:
    """The PNG figures of `FIGURES` into `out_dir` (the wind's only with a wind); name ->
    path."""
    plt = pyplot()
    paths = {}
    for name, draw in _DRAW.items():
        if name == "fig_wind" and not has_wind(result.run):
            continue
        fig = draw(result)
        paths[name] = Path(out_dir) / f"{name}.png"
        fig.savefig(paths[name], dpi=110)
        plt.close(fig)
    return paths


# --- Summary table and report ---------------------------------------------------------------


def value_text(value) -> str:
    """A summary value as the table and report show it: n/a for a statistic without a
    value (None: the summary's "notes" say why)."""
    return "n/a" if value is None else format_value(value)


def summary_rows(summary: dict) -> list[list[str]]:
    """[metric, value, unit] of every scalar entry of the summary."""
    return [
        [k, value_text(v), unit_of(k)] for k, v in summary.items() if not isinstance(v, list | dict)
    ]


#: The entries of the printed table (the rest are in summary.json and report.md).
TABLE = (
    "max_tension_kn",
    "min_tension_kn",
    "static_tension_kn",
    "dynamic_amplification",
    "hold_max_tension_kn",
    "hold_dynamic_amplification",
    "slack_limit_kn",
    "slack_events",
    "slack_sling_ok",
    "reached_depth_m",
    "depth_error_pct",
    "payout_speed_error_rms",
    "payload_heave_std_m",
    "tip_heave_std_m",
    "heave_reduction",
    "drum_power_rms_kw",
    "motor_energy_kwh",
    "regenerated_energy_kwh",
    "wind_speed_mean_m_s",
    "wind_force_mean_kn",
)


def format_table(summary: dict, keys=TABLE) -> str:
    """Plain-text table of the summary's `keys`: metric, value, unit, aligned."""
    rows = [[k, value_text(summary[k]), unit_of(k)] for k in keys if k in summary]
    width = [max(len(r[i]) for r in rows) for i in range(3)]
    return "\n".join(
        f"  {k.ljust(width[0])}  {v.rjust(width[1])}  {u}".rstrip() for k, v, u in rows
    )


def write_report(result, figure_paths: dict, out_dir) -> Path:
    """`report.md` in `out_dir`: the settings and plan, the summary table, the figures
    (links relative to `out_dir`) and the validity checks. Returns its path."""
    out = Path(out_dir)
    s, info = result.summary, result.info
    on = "on" if s["ahc"] else "off"
    lines = [f"# {TITLE}", ""]
    lines += [
        f"The payload ({s['payload_mass_kg'] / 1e3:g} t of steel) starts at rest "
        f"{info['start_height_m']:g} m above the calm surface on {info['initial_length_m']:.2f} m "
        f"of wire; the winch pays out at {s['speed_m_s']:g} m/s to "
        f"{info['target_length_m']:.2f} m, the length that puts it {s['depth_m']:g} m deep at "
        f"rest (static stretch included), with heave compensation {on}. The payout ends "
        f"nominally at {info['lowered_time_s']:.1f} s; the hold window runs from "
        f"{info['hold_start_s']:.1f} s to {info['duration_s']:.1f} s. Sea: JONSWAP Hs "
        f"{s['hs_m']:g} m, Tp {s['tp_s']:g} s, waves from {s['heading_deg']:g}°, seed "
        f"{s['seed']}.",
        "",
        "## Summary",
        "",
        "Tensions are the wire's top element over the whole run; heave statistics over the "
        "hold window; the reached depth is the payload's mean depth over the last "
        f"{_depth_window(info):g} s. The slack line is "
        "10 % of the static weight in air of the payload and the wire out (DNV-RP-H103's "
        "slack-sling criterion: the minimum tension stays above it).",
        "",
        markdown_table(["metric", "value", "unit"], summary_rows(s)),
        "",
        *_notes_lines(s.get("notes", {})),
        "## Figures",
        "",
    ]
    for name, caption in FIGURES.items():
        if name in figure_paths:
            rel = Path(os.path.relpath(Path(figure_paths[name]), out)).as_posix()
            lines += [f"![{name}]({rel})", "", f"*{caption}.*", ""]
    lines += ["## Range of validity", "", *_operation_lines(s.get("validity", []))]
    lines += [
        f"- {e['check']}: {'ok' if e['ok'] else '**outside**'}: {e['message']}."
        for e in s.get("validity", [])
    ]
    lines.append("")
    return write_file_atomically(out / "report.md", "\n".join(lines))


def _depth_window(info: dict) -> float:
    """The span [s] of the reached depth's mean (`lowering.depth_window`; a result from
    before it was recorded: the last 30 s of the hold)."""
    return info.get("depth_window_s", min(30.0, info["duration_s"] - info["hold_start_s"]))


def _notes_lines(notes: dict) -> list[str]:
    """The report's lines on the statistics without a value (n/a) and why."""
    if not notes:
        return []
    lines = ["Statistics without a value (n/a in the table, null in summary.json):", ""]
    return lines + [f"- `{key}`: {why}." for key, why in notes.items()] + [""]


def _operation_lines(entries: list[dict]) -> list[str]:
    """The report's line where the lowering did not happen as asked (a failed
    `validity.OPERATION_CHECKS` entry), else none."""
    failed = [e["check"] for e in operation_failed(entries)]
    if not failed:
        return []
    return [
        f"**The lowering did not happen as asked** ({', '.join(failed)}): `vesselsim "
        "lowering` exits 3. The run is written as it went.",
        "",
    ]


def write_lowering(result, out_dir) -> dict[str, Path]:
    """Write `results.nc`, `summary.json`, the figures and `report.md` as the contents of
    `out_dir`, replacing it as a whole (`vesselsim.outputs.replaced_folder`: the folder
    then holds exactly this run's files, and an error leaves it as it was; a folder with
    files no run wrote is refused, ValueError). Returns name -> path: "results",
    "summary", "report" and the names of `FIGURES`."""
    out = Path(out_dir)
    with replaced_folder("out_dir", out) as tmp:
        to_dataset(result).to_netcdf(tmp / "results.nc", engine="h5netcdf")
        (tmp / "summary.json").write_text(dumps(result.summary), encoding="utf-8")
        paths = dict(write_figures(result, tmp))
        paths["report"] = write_report(result, paths, tmp)
        paths["summary"] = tmp / "summary.json"
        paths["results"] = tmp / "results.nc"
    return {name: out / Path(path).relative_to(tmp) for name, path in paths.items()}
