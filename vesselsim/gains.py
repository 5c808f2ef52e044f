"""DP and observer gains as design numbers (MODEL.md §10), and the gains file.

A `Design` holds the numbers a user tunes: per axis (N, E, ψ) the DP natural frequency,
damping ratio and integral ratio of the pole placement (`default_dp_gains`), and the
observer's cut-off ratio, K₄ rate and K₃/K₄ ratio (`default_observer_gains`).
`apply_design` builds the controller from them (traceable, so jax.grad reaches them);
`save_gains` / `load_gains` write and read the JSON file of `vesselsim case-study
--gains FILE`. The allowed ranges (`check_design`) are the stability limits: r < 2ζ
(Routh–Hurwitz on each decoupled axis), ω_c > ω₀ (the notch) and 0 < K₃/K₄ < ω_c
(Fossen & Strand's passivity ordering).
"""

from __future__ import annotations

import json
import pathlib

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .closed_loop import DPController, default_dp_controller
from .control.dp import (
    DEFAULT_INTEGRAL_RATIO,
    DEFAULT_OMEGA_N,
    DEFAULT_ZETA,
    default_dp_gains,
)
from .control.observer import (
    DEFAULT_CUTOFF_RATIO,
    DEFAULT_K3_RATIO,
    DEFAULT_K4_RATE,
    default_observer_gains,
)

GAINS_FORMAT = "vesselsim-dp-gains/1"
FIELDS = {
    "omega_n": "DP natural frequencies ω_n (N, E, ψ) [rad/s]",
    "zeta": "DP damping ratios ζ [-]",
    "integral_ratio": "DP integral ratio r, K_I = K_p ω_n r [-]",
    "cutoff_ratio": "observer cut-off over wave peak frequency ω_c/ω₀ [-]",
    "k4_rate": "observer κ₄, K₄ = κ₄ M [1/s²]",
    "k3_ratio": "observer K₃/K₄ [1/s]",
}


class Design(eqx.Module):
    """The tunable DP and observer design numbers; each a (3,) array (N, E, ψ)."""

    omega_n: Float[Array, "3"]
    zeta: Float[Array, "3"]
    integral_ratio: Float[Array, "3"]
    cutoff_ratio: Float[Array, "3"]
    k4_rate: Float[Array, "3"]
    k3_ratio: Float[Array, "3"]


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


def check_design(design: Design, tp: float) -> None:
    """ValueError naming the field if a design number is outside its allowed range."""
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
    for name, (low, high) in limits.items():
        value = np.asarray(getattr(design, name), dtype=float)
        if value.shape != (3,):
            raise ValueError(f"{name} must have shape (3,) (N, E, ψ), got {value.shape}")
        high = np.broadcast_to(high, (3,))
        if not (np.all(np.isfinite(value)) and np.all(value > low) and np.all(value < high)):
            upper = np.array2string(high, precision=4)
            raise ValueError(
                f"{name} ({FIELDS[name]}) must lie in ({low:g}, {upper}) per axis, "
                f"got {value.tolist()}"
            )


def apply_design(design: Design, base: DPController | None = None, tp: float = 8.0) -> DPController:
    """`base` (default: `default_dp_controller(tp)`) with the DP and observer gains of
    `design`; traceable, so jax.grad reaches the design numbers."""
    base = default_dp_controller(tp=tp) if base is None else base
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
    """Write `design` as JSON (units in the file), the format `load_gains` reads."""
    check_design(design, tp)
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    doc = {
        "format": GAINS_FORMAT,
        "tp_s": float(tp),
        "units": FIELDS,
        **{name: np.asarray(getattr(design, name)).tolist() for name in FIELDS},
        "info": info or {},
    }
    path.write_text(json.dumps(doc, indent=2) + "\n")
    return path


def load_gains(path, tp: float) -> Design:
    """Read a gains file; ValueError saying what is missing or out of range."""
    path = pathlib.Path(path)
    try:
        doc = json.loads(path.read_text())
    except FileNotFoundError:
        raise ValueError(f"gains file {path} does not exist") from None
    except json.JSONDecodeError as err:
        raise ValueError(f"gains file {path} is not JSON: {err}") from None
    if not isinstance(doc, dict) or doc.get("format") != GAINS_FORMAT:
        raise ValueError(f'gains file {path} must have "format": "{GAINS_FORMAT}"')
    missing = [name for name in FIELDS if name not in doc]
    if missing:
        raise ValueError(f"gains file {path} lacks {missing}; expected every one of {list(FIELDS)}")
    design = Design(*(jnp.asarray(doc[name], dtype=float) for name in FIELDS))
    check_design(design, tp)
    return design
