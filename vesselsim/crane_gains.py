"""Crane drive and reference-model gains as design numbers, and the crane gains file.

A `CraneDesign` holds, per joint (slew, luff, jib), the numbers a user tunes: the drive's
pole placement ω_n [rad/s], ζ [-] and integral ratio r [-] (`default_crane_gains`:
K_p = B_jj ω_n², K_d = 2ζω_n B_jj, K_I = K_p ω_n r, with B_jj the joint's own inertia at
the set-point), and the reference model's natural frequency ω_r [rad/s] (eq. 99; its
damping stays 1, critically damped, and its rate limits are the crane's operating
limits, not gains). `apply_crane_design` builds the `CraneController` (traceable);
`save_crane_gains` / `load_crane_gains` write and read the JSON file of
`vesselsim case-study --crane-gains FILE`. The allowed ranges are the stability limits of
each decoupled joint, B ẍ + K_d ẋ + K_p x + K_I ∫x = 0: all positive and r < 2ζ
(Routh–Hurwitz).
"""

from __future__ import annotations

import json
import pathlib

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .control.crane import DEFAULT_CRANE_INTEGRAL_RATIO, DEFAULT_CRANE_ZETA
from .control.reference_filter import CRANE_REFERENCE_OMEGA
from .crane_wire import IN_LOOP_CRANE_OMEGA_N, CraneController
from .multibody import Multibody, mass_matrix

CRANE_GAINS_FORMAT = "vesselsim-crane-gains/1"
CRANE_FIELDS = {
    "omega_n": "drive natural frequencies ω_n per joint [rad/s]",
    "zeta": "drive damping ratios ζ per joint [-]",
    "integral_ratio": "drive integral ratio r, K_I = K_p ω_n r [-]",
    "reference_omega": "reference-model natural frequencies ω_r per joint [rad/s]",
}


class CraneDesign(eqx.Module):
    """The tunable crane design numbers; each a (k,) array, one entry per joint."""

    omega_n: Float[Array, " k"]
    zeta: Float[Array, " k"]
    integral_ratio: Float[Array, " k"]
    reference_omega: Float[Array, " k"]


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


def check_crane_design(design: CraneDesign, k: int | None = None) -> None:
    """ValueError naming the field if a design number is outside its allowed range."""
    k = np.asarray(design.omega_n).shape[0] if k is None else k
    limits = {
        "omega_n": (0.0, np.inf),
        "zeta": (0.0, np.inf),
        "integral_ratio": (0.0, 2.0 * np.asarray(design.zeta, dtype=float)),
        "reference_omega": (0.0, np.inf),
    }
    for name, (low, high) in limits.items():
        value = np.asarray(getattr(design, name), dtype=float)
        if value.shape != (k,):
            raise ValueError(f"{name} must have shape ({k},), one per joint, got {value.shape}")
        high = np.broadcast_to(high, (k,))
        if not (np.all(np.isfinite(value)) and np.all(value > low) and np.all(value < high)):
            upper = np.array2string(high, precision=4)
            raise ValueError(
                f"{name} ({CRANE_FIELDS[name]}) must lie in ({low:g}, {upper}) per joint, "
                f"got {value.tolist()}"
            )


def joint_inertia(mb: Multibody, setpoint) -> Float[Array, " k"]:
    """B_jj [kg·m²]: the diagonal of the crane block of B at `setpoint` (k,) [rad], vessel
    at the origin, as `default_crane_gains` places its poles on."""
    q = jnp.concatenate([jnp.zeros(6), jnp.asarray(setpoint, dtype=float)])
    return jnp.diag(mass_matrix(mb, q)[6:, 6:])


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
    """Write `design` as JSON (units in the file), the format `load_crane_gains` reads."""
    check_crane_design(design)
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    doc = {
        "format": CRANE_GAINS_FORMAT,
        "units": CRANE_FIELDS,
        **{name: np.asarray(getattr(design, name)).tolist() for name in CRANE_FIELDS},
        "info": info or {},
    }
    path.write_text(json.dumps(doc, indent=2) + "\n")
    return path


def load_crane_gains(path, k: int = 3) -> CraneDesign:
    """Read a crane gains file; ValueError saying what is missing or out of range."""
    path = pathlib.Path(path)
    try:
        doc = json.loads(path.read_text())
    except FileNotFoundError:
        raise ValueError(f"crane gains file {path} does not exist") from None
    except json.JSONDecodeError as err:
        raise ValueError(f"crane gains file {path} is not JSON: {err}") from None
    if not isinstance(doc, dict) or doc.get("format") != CRANE_GAINS_FORMAT:
        raise ValueError(f'crane gains file {path} must have "format": "{CRANE_GAINS_FORMAT}"')
    missing = [name for name in CRANE_FIELDS if name not in doc]
    if missing:
        raise ValueError(
            f"crane gains file {path} lacks {missing}; expected every one of {list(CRANE_FIELDS)}"
        )
    design = CraneDesign(*(jnp.asarray(doc[name], dtype=float) for name in CRANE_FIELDS))
    check_crane_design(design, k)
    return design
