"""Gains as design numbers (MODEL.md §10), and the one gains-file format.

Two designs, one file format (`save_design` / `load_design`):

- `Design`: DP and observer, per axis (N, E, ψ): the DP natural frequency, damping ratio
  and integral ratio of the pole placement (`default_dp_gains`), and the observer's
  cut-off ratio, K₄ rate and K₃/K₄ ratio (`default_observer_gains`). `apply_design`
  builds the controller from them (traceable, so jax.grad reaches them); the file is
  `vesselsim case-study --gains FILE`. The allowed ranges (`design_limits`) are the
  stability limits: r < 2ζ (Routh–Hurwitz on each decoupled axis), ω_c > ω₀ (the notch)
  and 0 < K₃/K₄ < ω_c (Fossen & Strand's passivity ordering).
- `CraneDesign`: per joint (slew, luff, jib), the drive's pole placement ω_n [rad/s], ζ [-]
  and integral ratio r [-] (`default_crane_gains`: K_p = B_jj ω_n², K_d = 2ζω_n B_jj,
  K_I = K_p ω_n r, with B_jj the joint's own inertia at the set-point), and the reference
  model's natural frequency ω_r [rad/s] (eq. 99; its damping stays 1 and its rate limits
  are the crane's operating limits, not gains). `apply_crane_design` builds the
  `CraneController` (traceable); the file is `vesselsim case-study --crane-gains FILE`.
  The allowed ranges are the stability limits of each decoupled joint,
  B ẍ + K_d ẋ + K_p x + K_I ∫x = 0: all positive and r < 2ζ (Routh–Hurwitz).

The winch controller's `WinchGains` (`vesselsim.control.winch`) are already physical
numbers, one scalar each: `save_winch_gains` / `load_winch_gains` write and read them in
the same kind of file (from `vesselsim tune-ahc`), in SI units, their ranges those
of `WinchGains` and `WINCH_GAINS_MAX`.
"""

from __future__ import annotations

import json
import pathlib

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ..json_files import dumps, read_json
from ..system import DPController
from .crane import (
    DEFAULT_CRANE_INTEGRAL_RATIO,
    DEFAULT_CRANE_ZETA,
    IN_LOOP_CRANE_OMEGA_N,
    CraneController,
)
from .dp import DEFAULT_INTEGRAL_RATIO, DEFAULT_OMEGA_N, DEFAULT_ZETA, default_dp_gains
from .observer import (
    DEFAULT_CUTOFF_RATIO,
    DEFAULT_K3_RATIO,
    DEFAULT_K4_RATE,
    default_observer_gains,
)
from .reference_filter import CRANE_REFERENCE_OMEGA
from .winch import WinchGains

GAINS_FORMAT = "vesselsim-dp-gains/1"
DESIGN_FIELDS = {
    "omega_n": "DP natural frequencies ω_n (N, E, ψ) [rad/s]",
    "zeta": "DP damping ratios ζ [-]",
    "integral_ratio": "DP integral ratio r, K_I = K_p ω_n r [-]",
    "cutoff_ratio": "observer cut-off over wave peak frequency ω_c/ω₀ [-]",
    "k4_rate": "observer κ₄, K₄ = κ₄ M [1/s²]",
    "k3_ratio": "observer K₃/K₄ [1/s]",
}
"""The fields of a DP `Design` (DP and observer gains as design numbers), each with what it
means and its unit; the keys of a DP gains file."""
CRANE_GAINS_FORMAT = "vesselsim-crane-gains/1"
CRANE_DESIGN_FIELDS = {
    "omega_n": "drive natural frequencies ω_n per joint [rad/s]",
    "zeta": "drive damping ratios ζ per joint [-]",
    "integral_ratio": "drive integral ratio r, K_I = K_p ω_n r [-]",
    "reference_omega": "reference-model natural frequencies ω_r per joint [rad/s]",
}
"""The fields of a `CraneDesign` (crane drive and reference-model gains per joint), each
with what it means and its unit; the keys of a crane gains file."""


class Design(eqx.Module):
    """The tunable DP and observer design numbers; each a (3,) array (N, E, ψ)."""

    omega_n: Float[Array, "3"]
    zeta: Float[Array, "3"]
    integral_ratio: Float[Array, "3"]
    cutoff_ratio: Float[Array, "3"]
    k4_rate: Float[Array, "3"]
    k3_ratio: Float[Array, "3"]


class CraneDesign(eqx.Module):
    """The tunable crane design numbers; each a (k,) array, one entry per joint."""

    omega_n: Float[Array, " k"]
    zeta: Float[Array, " k"]
    integral_ratio: Float[Array, " k"]
    reference_omega: Float[Array, " k"]


#: The largest design numbers a gains file may hold: far beyond any sensible design (the
#: defaults are DP ω_n 0.06–0.08 rad/s, crane ω_n 3 rad/s), they refuse a number that is
#: finite but absurd (ω_n = 1e300) before it reaches a solve. The stability limits of
#: `check_design` have no upper bound; `save_*` and `load_*` apply both.
DESIGN_MAX = {"omega_n": 2.0, "zeta": 20.0, "cutoff_ratio": 20.0, "k4_rate": 1e3}
CRANE_DESIGN_MAX = {"omega_n": 50.0, "zeta": 20.0, "reference_omega": 50.0}
#: Keys a gains file may hold besides its design fields.
_HEADER_KEYS = ("format", "units", "info")


def _check_limits(
    design, fields: dict, limits: dict, size: int, per: str, caps: dict | None = None
) -> None:
    """ValueError naming the field, its meaning and its range if a number is outside.

    limits: name -> (low, high), the open stability range (high may be an array, or inf);
    caps: name -> the largest allowed value (closed), for the fields whose high is inf."""
    caps = caps or {}
    for name, (low, high) in limits.items():
        value = np.asarray(getattr(design, name), dtype=float)
        if value.shape != (size,):
            raise ValueError(f"{name} must have shape ({size},), one per {per}, got {value.shape}")
        high = np.broadcast_to(np.asarray(high, dtype=float), (size,))
        cap = caps.get(name, np.inf)
        inside = np.all(np.isfinite(value)) and np.all(value > low) and np.all(value < high)
        if not (inside and np.all(value <= cap)):
            if np.isfinite(cap) and np.all(np.isinf(high)):
                span = f"({low:g}, {cap:g}]"
            else:
                span = f"({low:g}, {np.array2string(high, precision=4)})"
                if np.isfinite(cap):
                    span += f" and <= {cap:g}"
            raise ValueError(
                f"{name} ({fields[name]}) must lie in {span} per {per}, got {value.tolist()}"
            )


def _write(path, fmt: str, fields: dict, design, header: dict, info) -> pathlib.Path:
    """The gains file at `path`, written through a temporary file and one rename: a failed
    or interrupted write leaves no partial file. Strict JSON (`json_files.dumps`): a NaN
    in `info`, such as a rejected tuning step's cost, is written as null."""
    from ..user_input import write_file_atomically

    doc = {
        "format": fmt,
        **header,
        "units": fields,
        **{name: np.asarray(getattr(design, name)).tolist() for name in fields},
        "info": info or {},
    }
    return write_file_atomically(pathlib.Path(path), dumps(doc))


def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _field_values(doc: dict, name: str, meaning: str, size: int, what: str, path) -> np.ndarray:
    """The numbers of field `name`: a JSON list of `size` numbers, or one number for all."""
    value = doc[name]
    items = [value] if _is_number(value) else value
    if not (isinstance(items, list) and all(_is_number(x) for x in items)):
        raise ValueError(
            f"{what} {str(path)!r}: {name} ({meaning}) must be a list of {size} numbers "
            f"(or one number), got {json.dumps(value)[:80]}"
        )
    # An integer beyond a float's range (1e400 written out) stands for inf: out of range.
    numbers = [(np.inf if x > 0 else -np.inf) if abs(x) > 1e308 else float(x) for x in items]
    if _is_number(value):
        return np.full((size,), numbers[0])
    return np.asarray(numbers, dtype=float)


def _read(path, what: str, fmt: str, fields: dict, header: tuple = ()) -> dict:
    """The JSON document of a gains file, its format, keys and field types checked; each
    field as a float array. header: the keys of this format beyond `_HEADER_KEYS`."""
    # Bounded in size and depth: a deeply nested file would end in a RecursionError.
    doc = read_json(what, path)
    if not isinstance(doc, dict) or doc.get("format") != fmt:
        raise ValueError(f'{what} {str(path)!r} must have "format": "{fmt}"')
    known = [*_HEADER_KEYS[:1], *header, *_HEADER_KEYS[1:], *fields]
    unknown = [key for key in doc if key not in known]
    if unknown:
        raise ValueError(
            f"{what} {str(path)!r} has unknown key {unknown[0]!r}; the known keys are {known}"
        )
    missing = [name for name in fields if name not in doc]
    if missing:
        raise ValueError(
            f"{what} {str(path)!r} lacks {missing}; expected every one of {list(fields)}"
        )
    return doc


# --- DP and observer ------------------------------------------------------------------


def default_design() -> Design:
    """The pole-placement and Fossen-recipe defaults of `default_dp_controller`."""

    def vec(x):
        return jnp.broadcast_to(jnp.asarray(x, dtype=float), (3,))

    return Design(
        vec(DEFAULT_OMEGA_N),
        vec(DEFAULT_ZETA),
        vec(DEFAULT_INTEGRAL_RATIO),
        vec(DEFAULT_CUTOFF_RATIO),
        vec(DEFAULT_K4_RATE),
        vec(DEFAULT_K3_RATIO),
    )


def check_design(design: Design, tp: float, bounded: bool = False) -> None:
    """ValueError naming the field if a design number is outside its allowed range: the
    stability limits, and with `bounded` (a gains file's numbers) the `DESIGN_MAX` too."""
    if not tp > 0:
        raise ValueError(f"tp must be > 0 s, got {tp}")
    omega_c = np.asarray(design.cutoff_ratio) * 2.0 * np.pi / tp
    limits = {
        "omega_n": (0.0, np.inf),
        "zeta": (0.0, np.inf),
        "integral_ratio": (0.0, 2.0 * np.asarray(design.zeta)),
        "cutoff_ratio": (1.0, np.inf),
        "k4_rate": (0.0, np.inf),
        "k3_ratio": (0.0, omega_c),
    }
    caps = DESIGN_MAX if bounded else None
    _check_limits(design, DESIGN_FIELDS, limits, 3, "axis (N, E, ψ)", caps)


def apply_design(design: Design, base: DPController) -> DPController:
    """`base` (e.g. `vesselsim.default_dp_controller(tp)`) with the DP and observer gains
    of `design`; traceable, so jax.grad reaches the design numbers."""
    # The 3-DOF model the defaults were designed on; the base observer carries it.
    mass3, damping3 = base.observer.mass, base.observer.damping
    dp = default_dp_gains(
        mass3,
        damping3,
        design.omega_n,
        design.zeta,
        design.integral_ratio,
        tau_max=base.dp.tau_max,
        smooth=base.dp.smooth,
        anti_windup=base.dp.anti_windup,
        sharpness=base.dp.sharpness,
    )
    observer = default_observer_gains(
        mass3,
        damping3,
        omega0=base.observer.omega0,
        lam=base.observer.lam,
        omega_c=design.cutoff_ratio * base.observer.omega0,
        k4_rate=design.k4_rate,
        k3_ratio=design.k3_ratio,
        t_b=base.observer.t_b,
    )
    return eqx.tree_at(lambda c: (c.dp, c.observer), base, (dp, observer))


def save_gains(design: Design, path, tp: float, info: dict | None = None) -> pathlib.Path:
    """Write `design` as JSON (units in the file), the format `load_gains` reads; the
    numbers must be inside `load_gains`'s ranges (ValueError otherwise)."""
    check_design(design, tp, bounded=True)
    return _write(path, GAINS_FORMAT, DESIGN_FIELDS, design, {"tp_s": float(tp)}, info)


def load_gains(path, tp: float) -> Design:
    """Read a gains file; ValueError saying what is missing, of the wrong type, unknown or
    out of range (the stability limits and `DESIGN_MAX`)."""
    what = "gains file"
    doc = _read(path, what, GAINS_FORMAT, DESIGN_FIELDS, header=("tp_s",))
    if "tp_s" in doc and not (_is_number(doc["tp_s"]) and 0 < doc["tp_s"] < np.inf):
        raise ValueError(
            f"{what} {str(path)!r}: tp_s (the design peak period [s]) must be a number > 0, "
            f"got {json.dumps(doc['tp_s'])[:80]}"
        )
    values = [_field_values(doc, n, m, 3, what, path) for n, m in DESIGN_FIELDS.items()]
    design = Design(*(jnp.asarray(v) for v in values))
    check_design(design, tp, bounded=True)
    return design


# --- Crane drives and reference model -------------------------------------------------


def default_crane_design(k: int = 3) -> CraneDesign:
    """The defaults of `default_crane_controller` for k joints."""

    def vec(x):
        return jnp.full((k,), float(x))

    return CraneDesign(
        vec(IN_LOOP_CRANE_OMEGA_N),
        vec(DEFAULT_CRANE_ZETA),
        vec(DEFAULT_CRANE_INTEGRAL_RATIO),
        vec(CRANE_REFERENCE_OMEGA),
    )


def check_crane_design(design: CraneDesign, k: int | None = None, bounded: bool = False) -> None:
    """ValueError naming the field if a design number is outside its allowed range: the
    stability limits, and with `bounded` (a gains file's numbers) `CRANE_DESIGN_MAX` too."""
    k = np.asarray(design.omega_n).shape[0] if k is None else k
    limits = {
        "omega_n": (0.0, np.inf),
        "zeta": (0.0, np.inf),
        "integral_ratio": (0.0, 2.0 * np.asarray(design.zeta, dtype=float)),
        "reference_omega": (0.0, np.inf),
    }
    caps = CRANE_DESIGN_MAX if bounded else None
    _check_limits(design, CRANE_DESIGN_FIELDS, limits, k, "joint", caps)


def apply_crane_design(
    design: CraneDesign, base: CraneController, inertia: Float[Array, " k"]
) -> CraneController:
    """`base` with the drive gains and reference frequencies of `design`; `inertia` (k,)
    [kg·m²] is `joint_inertia(mb, base.setpoint)`. Traceable in `design`."""
    b_jj = jnp.asarray(inertia, dtype=float)
    kp = b_jj * design.omega_n**2
    kd = 2.0 * design.zeta * design.omega_n * b_jj
    ki = kp * design.omega_n * design.integral_ratio
    return eqx.tree_at(
        lambda c: (c.gains.kp, c.gains.kd, c.gains.ki, c.reference.omega),
        base,
        (kp, kd, ki, design.reference_omega),
    )


def save_crane_gains(design: CraneDesign, path, info: dict | None = None) -> pathlib.Path:
    """Write `design` as JSON (units in the file), the format `load_crane_gains` reads; the
    numbers must be inside `load_crane_gains`'s ranges (ValueError otherwise)."""
    check_crane_design(design, bounded=True)
    return _write(path, CRANE_GAINS_FORMAT, CRANE_DESIGN_FIELDS, design, {}, info)


def _joint_count(doc: dict, what: str, path) -> int:
    """The joints a crane gains file is for: the length of its lists (all alike)."""
    sizes = {len(v) for n in CRANE_DESIGN_FIELDS if isinstance(v := doc[n], list)}
    if len(sizes) != 1:
        got = "one number per field" if not sizes else f"lists of lengths {sorted(sizes)}"
        raise ValueError(
            f"{what} {str(path)!r}: the joint count comes from its lists (one number per "
            f"joint), which must all have one length, got {got}; or pass k, the joints"
        )
    return sizes.pop()


def load_crane_gains(path, k: int | None = None) -> CraneDesign:
    """Read a crane gains file for a crane of `k` joints (None: as many as the file's
    lists have); ValueError saying what is missing, of the wrong type, unknown or out of
    range (the stability limits and `CRANE_DESIGN_MAX`)."""
    what = "crane gains file"
    doc = _read(path, what, CRANE_GAINS_FORMAT, CRANE_DESIGN_FIELDS)
    k = _joint_count(doc, what, path) if k is None else k
    values = [_field_values(doc, n, m, k, what, path) for n, m in CRANE_DESIGN_FIELDS.items()]
    design = CraneDesign(*(jnp.asarray(v) for v in values))
    check_crane_design(design, k, bounded=True)
    return design


# --- Winch controller -------------------------------------------------------------------

WINCH_GAINS_FORMAT = "vesselsim-winch-gains/1"
WINCH_GAINS_FIELDS = {
    "speed_time_constant": "payout reference speed lag T_v [s]",
    "approach_time": "payout reference approach time T_a [s]",
    "kp": "drum-speed PI proportional gain k_p [N·m·s/rad]",
    "ki": "drum-speed PI integral gain k_i [N·m/rad]",
    "anti_windup": "back-calculation anti-windup gain k_aw [1/s]",
    "compensation": "heave compensation a (0: off, 1: on) [-]",
    "payout_feedback": "payout error feedback k_l [1/s]",
    "washout_time": "tip heave washout time T_h [s]",
    "load_feedforward": "top tension feed-forward share f [-]",
}
#: The largest winch gains a file may hold (the defaults: k_p 5e5, k_i 2e6, k_l 1 /s, T_h
#: 60 s): far beyond any sensible design, they refuse a finite but absurd number before it
#: reaches a solve. `WinchGains` checks the lower limits (and a, f <= 1).
WINCH_GAINS_MAX = {
    "speed_time_constant": 1e4,
    "approach_time": 1e4,
    "kp": 1e10,
    "ki": 1e12,
    "anti_windup": 1e4,
    "payout_feedback": 1e3,
    "washout_time": 1e5,
}


def _check_winch_caps(gains: WinchGains, what: str) -> None:
    for name, cap in WINCH_GAINS_MAX.items():
        value = float(np.asarray(getattr(gains, name)))
        if not value <= cap:
            raise ValueError(
                f"{what}{name} ({WINCH_GAINS_FIELDS[name]}) must be <= {cap:g}, got {value!r}"
            )


def save_winch_gains(gains: WinchGains, path, info: dict | None = None) -> pathlib.Path:
    """Write `gains` as JSON (one number per field, SI units, the units in the file), the
    format `load_winch_gains` reads; ValueError if a gain is above `WINCH_GAINS_MAX`."""
    _check_winch_caps(gains, "")
    return _write(path, WINCH_GAINS_FORMAT, WINCH_GAINS_FIELDS, gains, {}, info)


def load_winch_gains(path) -> WinchGains:
    """Read a winch gains file; ValueError saying what is missing, of the wrong type,
    unknown or out of range (`WinchGains`' limits and `WINCH_GAINS_MAX`)."""
    what = "winch gains file"
    doc = _read(path, what, WINCH_GAINS_FORMAT, WINCH_GAINS_FIELDS)
    values = {
        name: float(_field_values(doc, name, meaning, 1, what, path)[0])
        for name, meaning in WINCH_GAINS_FIELDS.items()
    }
    prefix = f"{what} {str(path)!r}: "
    try:
        gains = WinchGains(**values)
    except ValueError as err:
        raise ValueError(f"{prefix}{err}") from None
    _check_winch_caps(gains, prefix)
    return gains
