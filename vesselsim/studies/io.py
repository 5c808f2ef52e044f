"""Files of a case-study run (MODEL.md §13): NetCDF time series, summary.json, report.md.

`write_results` writes an output directory: `results.nc` (every saved signal, dims
("case", "time", component)), `summary.json` (`CaseStudyResult.summary`, strict JSON: a
statistic without a value is null), the figures of `studies.figures` and `report.md`.
Frames: positions NED [m] (D positive down), velocities and the wind's load in body axes
(x forward, y starboard, z down), the measured wind NED. Angles are radians in the files
and degrees in the report and figures.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from ..analysis import rms, wrap
from ..json_files import dumps
from ..outputs import replaced_folder
from ..user_input import write_file_atomically
from . import figures
from .case_study import ROLL_BAND

TITLE = "vesselsim case study: DP manoeuvre of the crane vessel, loaded and unloaded"
CONVENTIONS = (
    "Positions NED [m] (N north, E east, D down) of the body origin; attitude as ZYX Euler "
    "angles roll, pitch, yaw [rad]; linear and angular velocities in body axes (x forward, "
    "y starboard, z down); thrust and power per thruster; all angles in radians."
)
REFERENCES = (
    "MODEL.md §12 (reference configuration, Tables I-II) and §13 (case-study scenario, "
    "section VI; paper Fig. 15-21)"
)

DOF = ("N", "E", "D", "roll", "pitch", "yaw")
AXES = ("N", "E", "D")
BODY_AXES = ("x", "y", "z")
DP_NED = ("N", "E", "yaw")
DP_BODY = ("surge", "sway", "yaw")
HORIZONTAL = ("N", "E")

#: Paper's static heel of the loaded case [deg] and MODEL.md §12's hydrostatic value of
#: the reconstructed 100 t payload [deg].
PAPER_ROLL_OFFSET_DEG = -2.5
MODEL_ROLL_OFFSET_DEG = -2.1
#: Criteria of the comparison with the paper (stated in the report's lines).
OVERLAP_TOLERANCE = 0.05  # RMS(loaded − unloaded) / range, each of N, E, ψ
ROLL_OFFSET_TOLERANCE_DEG = 1.0  # |loaded mean − (−2.5°)|
UNLOADED_ROLL_TOLERANCE_DEG = 0.5  # |unloaded mean|
ENERGY_INCREASE_MAX = 0.05  # "slightly more": 0 < E_loaded / E_unloaded − 1 ≤ 5 %


# --- NetCDF -----------------------------------------------------------------------------


def _cases(result) -> list[str]:
    return figures.case_names(result)


def _get(obj, path: str):
    """Attribute chain `a.b.c` of `obj`; None where a link is missing or None."""
    for name in path.split("."):
        obj = getattr(obj, name, None)
        if obj is None:
            return None
    return obj


# name -> (source attribute path, column slice or None, component dim and labels or None
#          (None: the layout's names, or numbered), units, long_name)
_VARIABLES = {
    "position": ("state.q", slice(0, 3), ("axis", AXES), "m", "vessel position, NED"),
    "attitude": (
        "state.q",
        slice(3, 6),
        ("angle", DOF[3:]),
        "rad",
        "vessel attitude, ZYX Euler angles roll φ, pitch θ, yaw ψ",
    ),
    "joint_angle": ("state.q", slice(6, None), ("joint", None), "rad", "crane joint angles"),
    "linear_velocity": (
        "signals.omega",
        slice(0, 3),
        ("body_axis", BODY_AXES),
        "m s-1",
        "vessel linear velocity in body axes (u, v, w)",
    ),
    "angular_velocity": (
        "signals.omega",
        slice(3, 6),
        ("body_axis", BODY_AXES),
        "rad s-1",
        "vessel angular velocity in body axes (p, q, r)",
    ),
    "joint_rate": (
        "signals.omega",
        slice(6, None),
        ("joint", None),
        "rad s-1",
        "crane joint rates",
    ),
    "energy": ("state.energy", None, None, "J", "thruster energy, integral of sum |P_i| dt"),
    "eta_d": (
        "signals.eta_d",
        None,
        ("dp_ned", DP_NED),
        "m, m, rad",
        "DP reference x_d (N, E, yaw ψ)",
    ),
    "eta_hat": (
        "signals.eta_hat",
        None,
        ("dp_ned", DP_NED),
        "m, m, rad",
        "observer estimate of N, E, yaw ψ",
    ),
    "measurement": (
        "signals.measurement",
        None,
        ("dp_ned", DP_NED),
        "m, m, rad",
        "measured N, E, yaw ψ (with sensor noise)",
    ),
    "nu_hat": (
        "signals.nu_hat",
        None,
        ("dp_body", DP_BODY),
        "m s-1, m s-1, rad s-1",
        "observer estimate of the body velocities u, v, r",
    ),
    "tau_command": (
        "signals.tau_command",
        None,
        ("dp_body", DP_BODY),
        "N, N, N m",
        "commanded DP force and moment, body axes (X, Y, N)",
    ),
    "thrust": ("signals.thrust", None, ("thruster", None), "N", "thrust per thruster"),
    "power": (
        "signals.power",
        None,
        ("thruster", None),
        "W",
        "shaft power per thruster, P = Q_m ω_p",
    ),
    "crane_reference": (
        "signals.crane_reference",
        None,
        ("joint", None),
        "rad",
        "crane joint reference q_cd",
    ),
    "crane_torque": (
        "signals.crane_torque",
        None,
        ("joint", None),
        "N m",
        "crane drive torques, feed-forward included",
    ),
    "tip_position": (
        "signals.tip_position",
        None,
        ("axis", AXES),
        "m",
        "crane tip position (wire node 0), NED",
    ),
    "tip_force": (
        "signals.tip_force",
        None,
        ("axis", AXES),
        "N",
        "force of the wire on the crane tip, NED",
    ),
    "tension": (
        "signals.tension",
        None,
        ("element", None),
        "N",
        "wire element tensions, element 1 at the crane tip",
    ),
    "wire_position": (
        "state.wire.pos",
        None,
        ("node", None),
        "m",
        "wire node positions 1..N_e, NED (the last node carries the payload)",
    ),
    # The wind's, in a run with a wind (the feed-forward's with one).
    "wind_speed": (
        "signals.wind_speed",
        None,
        None,
        "m s-1",
        "true wind speed at 10 m, gusts included",
    ),
    "wind_force": (
        "signals.wind_force",
        None,
        ("dp_body", DP_BODY),
        "N, N, N m",
        "wind force and moment on hull and crane, body axes (X, Y, N)",
    ),
    "wind_feedforward": (
        "signals.wind_feedforward",
        None,
        ("dp_body", DP_BODY),
        "N, N, N m",
        "DP wind feed-forward command, body axes (X, Y, N)",
    ),
    "measured_wind": (
        "signals.measured_wind",
        None,
        ("horizontal", HORIZONTAL),
        "m s-1",
        "the DP's low-passed anemometer wind velocity, NED north and east",
    ),
}


def _stack(result, cases, path, columns):
    """(case, time, ...) array of `path` over the cases; None if no case has it.

    A case lacking the signal (an older run without a wire) is filled with NaN.
    """
    arrays = [_get(result.runs[c], path) for c in cases]
    present = [np.asarray(a, dtype=float) for a in arrays if a is not None]
    if not present:
        return None
    shape = present[0].shape
    out = []
    for a in arrays:
        a = np.full(shape, np.nan) if a is None else np.asarray(a, dtype=float)
        if a.shape != shape:
            raise ValueError(f"{path}: shape {a.shape} differs between cases ({shape})")
        out.append(a if columns is None else a[:, columns])
    return np.stack(out)


def netcdf_attribute(value):
    """A NetCDF-legal attribute value: str, float or int; containers as strict JSON
    strings (`json_files.dumps`: NaN as null)."""
    if isinstance(value, bool | np.bool_):
        return int(value)
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        return float(value)
    if isinstance(value, str):
        return value
    if value is None:
        return "none"
    return dumps(value, indent=None)


def to_dataset(result):
    """The runs of a `CaseStudyResult` as an `xarray.Dataset`.

    Dims ("case", "time") or ("case", "time", component); every variable has `units` and
    `long_name` (vectors of mixed units, such as (N, E, yaw), list them per component in
    order). Derived: `roll` [rad], `total_power` = Σ|P_i| [W], `top_tension` =
    |tip_force| [N], `crane_joint_error` = q_c − q_cd [rad]. The "thruster" and "joint"
    coordinates are the result's layout's names (`figures.layout_of`). Dataset attrs:
    `result.info` flattened (dicts and lists as JSON strings), title, conventions,
    references.
    """
    import xarray as xr

    cases = _cases(result)
    layout = figures.layout_of(result)
    t = np.asarray(result.runs[cases[0]].t, dtype=float)
    for c in cases[1:]:
        tc = np.asarray(result.runs[c].t, dtype=float)
        if tc.shape != t.shape or not np.allclose(tc, t):
            raise ValueError(f"case {c!r} is saved on a different time grid than {cases[0]!r}")
    data = {}
    for name, (path, columns, component, units, long_name) in _VARIABLES.items():
        values = _stack(result, cases, path, columns)
        if values is None:
            continue
        dims = ("case", "time")
        if component is not None:
            dims += (component[0],)
            if name == "wire_position":
                dims += ("axis",)
        data[name] = xr.Variable(dims, values, {"units": units, "long_name": long_name})
    q = data["attitude"].values
    data["roll"] = xr.Variable(
        ("case", "time"), q[..., 0], {"units": "rad", "long_name": "roll angle φ"}
    )
    if "power" in data:
        data["total_power"] = xr.Variable(
            ("case", "time"),
            np.sum(np.abs(data["power"].values), axis=-1),
            {"units": "W", "long_name": "total thruster power, sum of |P_i|"},
        )
    if "tip_force" in data:
        data["top_tension"] = xr.Variable(
            ("case", "time"),
            np.linalg.norm(data["tip_force"].values, axis=-1),
            {"units": "N", "long_name": "top tension, magnitude of the force on the crane tip"},
        )
    if "crane_reference" in data:
        data["crane_joint_error"] = xr.Variable(
            ("case", "time", "joint"),
            data["joint_angle"].values - data["crane_reference"].values,
            {"units": "rad", "long_name": "crane joint error q_c - q_cd"},
        )
    coords = {
        "case": ("case", list(cases), {"long_name": "case (wire attached or detached)"}),
        "time": ("time", t, {"units": "s", "long_name": "simulation time"}),
        "axis": ("axis", list(AXES), {"long_name": "NED axis"}),
        "angle": ("angle", list(DOF[3:]), {"long_name": "Euler angle"}),
        "joint": ("joint", list(layout.joints), {"long_name": "crane joint"}),
        "body_axis": ("body_axis", list(BODY_AXES), {"long_name": "body axis"}),
        "dp_ned": ("dp_ned", list(DP_NED), {"long_name": "DP degree of freedom, NED"}),
        "dp_body": ("dp_body", list(DP_BODY), {"long_name": "DP degree of freedom, body"}),
        "thruster": ("thruster", list(layout.thrusters), {"long_name": "thruster"}),
    }
    if "tension" in data:
        n = data["tension"].shape[-1]
        coords["element"] = ("element", np.arange(1, n + 1), {"long_name": "wire element"})
    if "wire_position" in data:
        n = data["wire_position"].shape[2]
        coords["node"] = ("node", np.arange(1, n + 1), {"long_name": "wire node (0 is the tip)"})
    if "measured_wind" in data:
        coords["horizontal"] = ("horizontal", list(HORIZONTAL), {"long_name": "NED axis"})
    attrs = {k: netcdf_attribute(v) for k, v in result.info.items()}
    attrs.update(
        title=TITLE,
        conventions=CONVENTIONS,
        references=references(result),
        angle_units="rad (radians) throughout this file",
        summary_json=dumps(result.summary, indent=None),
    )
    return xr.Dataset(data, coords=coords, attrs=attrs)


# --- Writing ----------------------------------------------------------------------------


def write_results(result, out_dir) -> dict[str, Path]:
    """Write `results.nc`, `summary.json`, the figures and `report.md` as the contents of
    `out_dir`.

    Everything is written into a fresh temporary folder beside `out_dir`, which then
    replaces `out_dir` as a whole (`vesselsim.outputs.replaced_folder`): the folder holds
    exactly this run's files, never a mix with an earlier run's (a loaded case's figures
    beside an unloaded rerun, say), and an interruption or error leaves `out_dir` as it was.
    A folder holding files that no run wrote is refused (ValueError) before anything is
    written. Returns name -> path: "results", "summary", "report" and the figure names of
    `studies.figures.FIGURES`.
    """
    out = Path(out_dir)
    with replaced_folder("out_dir", out) as tmp:
        to_dataset(result).to_netcdf(tmp / "results.nc", engine="h5netcdf")
        (tmp / "summary.json").write_text(dumps(result.summary), encoding="utf-8")
        paths = dict(figures.write_figures(result, tmp))
        paths["report"] = write_report(result, paths, tmp)
        paths["summary"] = tmp / "summary.json"
        paths["results"] = tmp / "results.nc"
    return {name: out / Path(path).relative_to(tmp) for name, path in paths.items()}


# --- Summary table and report -----------------------------------------------------------


def format_value(value) -> str:
    if isinstance(value, bool):
        return str(value)
    if isinstance(value, int | np.integer):
        return str(int(value))
    if isinstance(value, float | np.floating):
        return f"{float(value):.4g}"
    if isinstance(value, list | tuple | np.ndarray):
        return ", ".join(format_value(v) for v in value)
    if isinstance(value, dict):
        return ", ".join(f"{k}: {format_value(v)}" for k, v in value.items())
    return str(value)


def _metrics(summary: dict) -> list[str]:
    """Metric names in first-seen order over the cases."""
    names = []
    for values in summary.values():
        names += [k for k in values if k not in names and k != "validity"]
    return names


def _rows(summary: dict) -> tuple[list[str], list[list[str]]]:
    cases = list(summary)
    rows = [
        [m] + [format_value(summary[c][m]) if m in summary[c] else "–" for c in cases]
        for m in _metrics(summary)
    ]
    return ["metric", *cases], rows


def format_summary_table(summary: dict) -> str:
    """Plain-text table of `summary` (case -> metric -> value): metrics × cases, aligned."""
    header, rows = _rows(summary)
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]

    def line(cells):
        first = cells[0].ljust(widths[0])
        rest = [c.rjust(w) for c, w in zip(cells[1:], widths[1:], strict=True)]
        return "  ".join([first, *rest]).rstrip()

    rule = "  ".join("-" * w for w in widths)
    return "\n".join([line(header), rule, *(line(r) for r in rows)])


def markdown_table(header, rows) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def _finite(*values) -> bool:
    return all(isinstance(v, int | float) and math.isfinite(v) for v in values)


def _pct(ratio: float) -> str:
    return f"{100.0 * (ratio - 1.0):+.2f} %"


def overlap_measures(result) -> dict[str, tuple[float, float]]:
    """(RMS(loaded − unloaded) / range, range) for N [m], E [m] and ψ [rad].

    The range is max − min over both runs (ψ: of the wrapped heading); the ratio is NaN
    where the range is zero.
    """
    d = figures.case_differences(result)
    out = {}
    for key, diff, column in (("N", d["north"], 0), ("E", d["east"], 1), ("yaw", d["yaw"], 5)):
        both = np.concatenate([np.asarray(result.runs[c].state.q)[:, column] for c in result.runs])
        if key == "yaw":
            both = wrap(both)
        span = float(np.max(both) - np.min(both))
        out[key] = (float(rms(diff)) / span if span > 0 else float("nan"), span)
    return out


def paper_findings(result) -> list[dict[str, str]]:
    """The paper's qualitative findings (MODEL.md §13) against this run.

    One dict per finding: "finding", "paper" (what the paper reports), "measured" (this run's
    numbers), "verdict" ("agrees", "differs" or "not compared") and "why" (the criterion
    met, or the reason). Verdicts follow from the numbers and the stated criteria.
    """
    s = result.summary
    both = all(c in s and c in result.runs for c in ("loaded", "unloaded"))
    loaded, unloaded = s.get("loaded", {}), s.get("unloaded", {})
    need_both = f"the comparison needs both cases; this run has {', '.join(result.runs)}"
    findings = []

    def add(finding, paper, measured, verdict, why):
        findings.append(
            dict(finding=finding, paper=paper, measured=measured, verdict=verdict, why=why)
        )

    def skip(finding, paper, why=need_both):
        add(finding, paper, "–", "not compared", why)

    # (1) overlap of the two cases
    name = "Curves of the two cases overlap"
    paper = "both cases follow the references and their curves nearly overlap"
    if both:
        measures = overlap_measures(result)
        m = {k: ratio for k, (ratio, _) in measures.items()}
        spans = {
            "N": f"{measures['N'][1]:.3g} m",
            "E": f"{measures['E'][1]:.3g} m",
            "yaw": f"{np.rad2deg(measures['yaw'][1]):.3g}°",
        }
        measured = "RMS(loaded − unloaded) / range over both runs: " + ", ".join(
            f"{k} {100 * v:.2f} % of {spans[k]}" for k, v in m.items()
        )
        limit = f"{100 * OVERLAP_TOLERANCE:.0f} %"
        if not all(math.isfinite(v) for v in m.values()):
            add(name, paper, measured, "not compared", "a signal has zero range over this run")
        else:
            worst = max(m, key=m.get)
            if m[worst] <= OVERLAP_TOLERANCE:
                add(name, paper, measured, "agrees", f"every ratio ≤ {limit}")
            else:
                why = f"{worst} differs by {100 * m[worst]:.1f} % of its range, above {limit}"
                add(name, paper, measured, "differs", why)
    else:
        skip(name, paper)

    # (2) static roll offset
    name = "Static roll offset of the loaded case"
    paper = (
        f"loaded static roll offset ≈ {PAPER_ROLL_OFFSET_DEG}°, unloaded none "
        f"(MODEL.md §12's reconstructed 100 t payload gives ≈ {MODEL_ROLL_OFFSET_DEG}° by "
        "hydrostatics)"
    )
    rl, ru = loaded.get("roll_mean_deg"), unloaded.get("roll_mean_deg")
    if both and _finite(rl, ru):
        measured = f"roll mean loaded {rl:.2f}°, unloaded {ru:.2f}°"
        near_paper = abs(rl - PAPER_ROLL_OFFSET_DEG) <= ROLL_OFFSET_TOLERANCE_DEG
        level = abs(ru) <= UNLOADED_ROLL_TOLERANCE_DEG
        if near_paper and level:
            why = (
                f"loaded within {ROLL_OFFSET_TOLERANCE_DEG}° of {PAPER_ROLL_OFFSET_DEG}°, "
                f"unloaded within ±{UNLOADED_ROLL_TOLERANCE_DEG}°"
            )
            if abs(rl - MODEL_ROLL_OFFSET_DEG) < abs(rl - PAPER_ROLL_OFFSET_DEG):
                why += (
                    f"; nearer the {MODEL_ROLL_OFFSET_DEG}° of the reconstructed payload, "
                    "whose mass the paper does not state"
                )
            add(name, paper, measured, "agrees", why)
        else:
            reasons = []
            if not near_paper:
                reasons.append(
                    f"the loaded offset is more than {ROLL_OFFSET_TOLERANCE_DEG}° from "
                    f"{PAPER_ROLL_OFFSET_DEG}° (the payload is reconstructed, MODEL.md §12)"
                )
            if not level:
                reasons.append(
                    f"the unloaded mean is beyond ±{UNLOADED_ROLL_TOLERANCE_DEG}° of level"
                )
            add(name, paper, measured, "differs", "; ".join(reasons))
    else:
        skip(name, paper)

    # (3) yaw oscillation
    name = "Load increases yaw oscillation"
    paper = "the load increases yaw oscillation and yaw-rate noise (crane aft of the CG)"
    yl, yu = loaded.get("yaw_error_std_deg"), unloaded.get("yaw_error_std_deg")
    wl, wu = loaded.get("yaw_rate_std_deg_s"), unloaded.get("yaw_rate_std_deg_s")
    if both and _finite(yl, yu, wl, wu) and yu > 0 and wu > 0:
        measured = (
            f"yaw error std loaded {yl:.4g}°, unloaded {yu:.4g}° ({_pct(yl / yu)}); "
            f"yaw rate std loaded {wl:.4g}°/s, unloaded {wu:.4g}°/s ({_pct(wl / wu)})"
        )
        not_up = [n for n, up in (("yaw error", yl > yu), ("yaw rate", wl > wu)) if not up]
        if not not_up:
            add(name, paper, measured, "agrees", "both are larger with the load")
        else:
            why = f"the {' and '.join(not_up)} std is not larger with the load"
            add(name, paper, measured, "differs", why)
    else:
        skip(name, paper)

    # (4) energy
    name = "Loaded case uses about 1 % more energy"
    paper = "the loaded case uses slightly more energy, about 1 %"
    el, eu = loaded.get("energy_kwh"), unloaded.get("energy_kwh")
    if both and _finite(el, eu) and eu > 0:
        increase = el / eu - 1.0
        measured = f"energy loaded {el:.4g} kWh, unloaded {eu:.4g} kWh ({_pct(el / eu)})"
        limit = f"{100 * ENERGY_INCREASE_MAX:.0f} %"
        if 0.0 < increase <= ENERGY_INCREASE_MAX:
            add(name, paper, measured, "agrees", f"0 < increase ≤ {limit}")
        elif increase <= 0.0:
            why = "the loaded case uses no more energy than the unloaded"
            add(name, paper, measured, "differs", why)
        else:
            add(
                name,
                paper,
                measured,
                "differs",
                f"the increase exceeds {limit}; a likely cause, not isolated here: the "
                "reconstructed 100 t payload (MODEL.md §12; the paper's mass is not known) "
                "swings as a 12.7 s pendulum near the long-period end of the sea, and its "
                "horizontal pull on the crane tip is a slow load that DP answers with thrust",
            )
    else:
        skip(name, paper)

    # (5) roll damping in the band
    band = f"{ROLL_BAND[0]}–{ROLL_BAND[1]} Hz"
    name = f"Load damps roll in {band}"
    paper = f"the load damps roll in the {band} band"
    pl, pu = loaded.get("roll_band_power_0p1_0p5hz"), unloaded.get("roll_band_power_0p1_0p5hz")
    if both and _finite(pl, pu) and pu > 0:
        ratio = pl / pu
        measured = (
            f"roll power in {band}: loaded {pl:.3g} rad², unloaded {pu:.3g} rad² "
            f"(ratio {ratio:.3g})"
        )
        if ratio < 1.0:
            add(name, paper, measured, "agrees", "loaded / unloaded < 1")
        else:
            add(name, paper, measured, "differs", "the loaded band power is not lower")
    else:
        skip(name, paper)

    # (6) real time
    name = "Faster than real time"
    paper = "both cases ran faster than real time"
    rtf = result.info.get("real_time_factor")
    if _finite(rtf):
        measured = (
            f"real-time factor {rtf:.3g} (simulated seconds of all cases per wall-clock "
            "second, compilation excluded)"
        )
        if rtf > 1.0:
            add(name, paper, measured, "agrees", "factor > 1")
        else:
            add(name, paper, measured, "differs", "slower than real time on this machine")
    else:
        why = "no real-time factor (a single-chunk run has no compile-time estimate)"
        skip(name, paper, why)
    return findings


def _info_rows(info: dict) -> list[list[str]]:
    units = {
        "duration_s": "s",
        "hs_m": "m",
        "tp_s": "s",
        "waves_from_deg": "deg",
        "payload_mass_kg": "kg",
        "wire_length_m": "m",
        "save_interval_s": "s",
        "wall_time_s": "s",
        "compile_time_s": "s",
        "wind_speed_m_s": "m/s",
        "wind_from_deg": "deg",
    }
    return [[k, format_value(v), units.get(k, "")] for k, v in info.items()]


def is_paper(result) -> bool:
    """Whether `result` simulated the paper's configuration (a result without its scenario
    is taken to be the paper's, as every result was before scenarios)."""
    scenario = getattr(result, "scenario", None)
    return scenario is None or scenario.paper


def references(result) -> str:
    """What the run's configuration is: the paper's (`REFERENCES`) or the scenario's name."""
    if is_paper(result):
        return REFERENCES
    return f"{result.scenario.name} (not the paper's configuration)"


def write_report(result, figure_paths: dict, out_dir) -> Path:
    """Write `report.md` into `out_dir`: parameters and timings, the summary table, the
    figures of `figure_paths` (name -> path) with captions, and the paper comparison.

    Figure links are relative to `out_dir`. Returns the report's path.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    lines = [f"# {TITLE}", "", f"Scenario and configuration: {references(result)}.", ""]
    lines += ["## Parameters and timings", ""]
    lines += [markdown_table(["parameter", "value", "unit"], _info_rows(result.info)), ""]
    layout = figures.layout_of(result)
    lines += [
        f"Thrusters ({len(layout.thrusters)}): {', '.join(layout.thrusters)}; crane joints "
        f"({len(layout.joints)}): {', '.join(layout.joints)}, in the order of every "
        "per-thruster and per-joint value.",
        "",
    ]
    lines += ["## Summary", ""]
    lines += [
        "Window statistics over `window_s`; energy and peak power over the whole run; "
        "`_deg` values in degrees.",
        "",
    ]
    lines += [markdown_table(*_rows(result.summary)), ""]
    lines += ["## Range of validity", ""]
    lines += [
        f"- {case}, {e['check']}: {'ok' if e['ok'] else '**outside**'}: {e['message']}."
        for case, values in result.summary.items()
        for e in values.get("validity", [])
    ]
    lines += ["", "## Figures", ""]
    skipped = figures.skipped_figures(result)
    for name, (paper_fig, caption) in figures.FIGURES.items():
        # A figure not in the paper (the wind's) goes by its name.
        label, cf = (paper_fig, f" (cf. paper {paper_fig})") if paper_fig else (name, "")
        if name in figure_paths:
            rel = Path(os.path.relpath(Path(figure_paths[name]), out)).as_posix()
            lines += [f"![{label}]({rel})", "", f"*{caption}{cf}.*", ""]
        else:
            why = skipped.get(name, "not drawn")
            lines += [f"*{label} ({caption}): not drawn: {why}.*", ""]
    if is_paper(result):
        lines += ["## Against the paper", ""]
        for f in paper_findings(result):
            lines.append(
                f"- **{f['finding']}.** Paper: {f['paper']}. This run: {f['measured']}. "
                f"Verdict: **{f['verdict']}**" + (f" ({f['why']})." if f["why"] else ".")
            )
        lines.append("")
    return write_file_atomically(out / "report.md", "\n".join(lines))
