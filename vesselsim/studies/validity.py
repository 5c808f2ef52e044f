"""Where a run leaves the model's range of validity, stated in its summary (`validity`).

Each check is an entry {"check", "ok", "value", "limit", "unit", "message"}; `summary.json`
keeps every entry of a case, passed or not, and the command line prints the failed ones.

* `sea`: the sea state inside the range of linear, discretised waves
  (`vesselsim.hydro.sea.sea_validity`: Tp in the band, energy in the band, steepness).
* `roll`: |φ| below the angle at which the box hull's deck edge goes under or its bilge
  comes out, atan(min(T₀, H − T₀) / (B/2)): past it the waterplane is no longer the
  rectangle the hydrostatics (MODEL.md §5) integrate.
* `speed`: the horizontal speed through the water |(u, v)| below `SPEED_LIMIT`, the
  low-speed regime of the DP model (constant added mass and linear-plus-quadratic damping,
  no lift or speed-dependent hydrodynamics).
* `position_hold`: the DP's horizontal position error |η − η_d| below
  `POSITION_ERROR_LIMIT`; past it the DP could not hold the vessel on its reference.
* `thrust_saturation`: no thruster at its torque limit for more than `SATURATION_LIMIT`
  of the run (a DP that saturates has no margin left).
"""

from __future__ import annotations

import numpy as np

from ..hydro.hull import BoxHull
from ..hydro.sea import sea_validity, steepness, steepness_limit

#: Largest horizontal speed of the low-speed DP model [m/s] (about 4 knots).
SPEED_LIMIT = 2.0
#: Largest horizontal position error of a DP that holds [m].
POSITION_ERROR_LIMIT = 5.0
#: Largest share of the run a thruster may spend at its torque limit [-].
SATURATION_LIMIT = 0.2


def immersion_angle(hull: BoxHull) -> float:
    """The heel [rad] at which the deck edge immerses or the bilge emerges (calm water)."""
    draught, depth, beam = float(hull.draught), float(hull.depth), float(hull.beam)
    return float(np.arctan(min(draught, depth - draught) / (0.5 * beam)))


def _entry(check, ok, value, limit, unit, message) -> dict:
    return dict(
        check=check, ok=bool(ok), value=float(value), limit=float(limit), unit=unit, message=message
    )


def sea_entries(hs: float, tp: float, gamma: float) -> list[dict]:
    """One `sea` entry (value: the steepness S_p, limit: its breaking limit): ok, or every
    way the sea leaves the range, joined."""
    issues = sea_validity(hs, tp, gamma)
    steep = steepness(hs, tp)
    message = "; ".join(issues) if issues else "the sea state is inside the range of linear waves"
    return [_entry("sea", not issues, steep, steepness_limit(tp), "-", message)]


def run_entries(run, hull: BoxHull) -> list[dict]:
    """The run's own checks (roll, speed, position hold, thrust saturation), from a
    `ClosedLoopRun` (NumPy leaves, leading axis time)."""
    t = np.asarray(run.t)
    q = np.asarray(run.state.q)
    omega = np.asarray(run.signals.omega)
    eta_d = np.asarray(run.signals.eta_d)
    entries = []

    roll = float(np.max(np.abs(q[:, 3])))
    limit = immersion_angle(hull)
    entries.append(
        _entry(
            "roll",
            roll <= limit,
            np.rad2deg(roll),
            np.rad2deg(limit),
            "deg",
            f"roll reached {np.rad2deg(roll):.1f}°"
            + (
                f", past {np.rad2deg(limit):.1f}° where the box hull's deck edge or bilge "
                "leaves the waterplane: the hydrostatics no longer hold"
                if roll > limit
                else f", inside the box-hull range of ±{np.rad2deg(limit):.1f}°"
            ),
        )
    )

    speed = float(np.max(np.hypot(omega[:, 0], omega[:, 1])))
    entries.append(
        _entry(
            "speed",
            speed <= SPEED_LIMIT,
            speed,
            SPEED_LIMIT,
            "m/s",
            f"horizontal speed reached {speed:.2f} m/s"
            + (
                f", past the low-speed DP regime (<= {SPEED_LIMIT:g} m/s)"
                if speed > SPEED_LIMIT
                else f", inside the low-speed DP regime (<= {SPEED_LIMIT:g} m/s)"
            ),
        )
    )

    error = np.hypot(q[:, 0] - eta_d[:, 0], q[:, 1] - eta_d[:, 1])
    worst = float(np.max(error))
    at = float(t[int(np.argmax(error))])
    entries.append(
        _entry(
            "position_hold",
            worst <= POSITION_ERROR_LIMIT,
            worst,
            POSITION_ERROR_LIMIT,
            "m",
            f"the DP could not hold position: the error to the reference reached {worst:.1f} m "
            f"at t = {at:.0f} s (limit {POSITION_ERROR_LIMIT:g} m)"
            if worst > POSITION_ERROR_LIMIT
            else f"the DP held position: largest error to the reference {worst:.2f} m",
        )
    )

    span = max(float(t[-1] - t[0]), 1e-9)
    saturated = np.asarray(run.state.saturated_time)
    share = float(np.max(saturated[-1] - saturated[0]) / span)
    entries.append(
        _entry(
            "thrust_saturation",
            share <= SATURATION_LIMIT,
            share,
            SATURATION_LIMIT,
            "-",
            f"a thruster was at its torque limit {share:.0%} of the run"
            + (" (no margin left for the DP)" if share > SATURATION_LIMIT else ""),
        )
    )
    return entries


def failed(entries: list[dict]) -> list[str]:
    """The messages of the failed entries."""
    return [e["message"] for e in entries if not e["ok"]]
