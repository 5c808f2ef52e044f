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

A lowering adds the winch's checks (`lowering_entries`):

* `drum`: the most wire paid out within the drum's capacity. The model's drum has no
  end: past its capacity the run pays out wire that is not there.
* `line_speed`: the largest line speed |r ω| within the drive's rated `max_line_speed`.
  The controller asks for no more, but the drum can run past it under a load the drive
  cannot hold.
* `drive_power`: the largest drive power |τ ω| within `max_power`. The model limits the
  torque command to min(τ_max, P_max / |ω|) (`vesselsim.winch.drive_torque_limit`), so
  the torque itself never passes τ_max (a first-order lag of a bounded command), but the
  power can: the torque lags its command by T_m while the drum speeds up and the limit
  falls. The message gives the share of the run the drive spent at its limit.
* `payload_path`: the payload never deeper than the asked depth by more than
  `depth_tolerance`.
* `depth_reached`: the payload's mean depth over the end of the hold within
  `depth_tolerance` of the asked depth.

A failed `OPERATION_CHECKS` entry means the lowering did not happen as asked (`vesselsim
lowering` exits 3); the others are warnings.
"""

from __future__ import annotations

import numpy as np

from ..hydro.hull import BoxHull
from ..hydro.sea import sea_validity, steepness, steepness_limit
from ..winch import drive_torque_limit

#: Largest horizontal speed of the low-speed DP model [m/s] (about 4 knots).
SPEED_LIMIT = 2.0
#: Largest horizontal position error of a DP that holds [m].
POSITION_ERROR_LIMIT = 5.0
#: Largest share of the run a thruster may spend at its torque limit [-].
SATURATION_LIMIT = 0.2
#: The lowering's checks whose failure means the operation did not happen as asked.
OPERATION_CHECKS = ("drum", "payload_path", "depth_reached")
#: The payload's depth tolerance [m] and its share of the depth [-], to which the crane
#: tip's heave adds (`depth_tolerance`).
DEPTH_TOLERANCE_M = 0.5
DEPTH_TOLERANCE_SHARE = 0.02
#: The drive counts as at its limit where |τ| is within this share of it [-].
AT_LIMIT = 0.99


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


def operation_failed(entries: list[dict]) -> list[dict]:
    """The failed entries of `OPERATION_CHECKS`: the lowering did not happen as asked."""
    return [e for e in entries if e["check"] in OPERATION_CHECKS and not e["ok"]]


# --- The lowering's winch -------------------------------------------------------------------


def lowering_entries(run, winch, depth: float, window_start: float) -> list[dict]:
    """The winch's checks of a lowering to `depth` [m] (drum, line speed, drive power, the
    payload's path and the depth reached, over the samples from `window_start` [s]), from
    a `ClosedLoopRun` with the winch (NumPy leaves, leading axis time) and its
    `WinchParams`."""
    t = np.asarray(run.t)
    w = run.state.winch
    radius = float(winch.drum_radius)
    payload_z = np.asarray(run.state.wire.pos)[:, -1, 2]
    tip_z = np.asarray(run.signals.tip_position)[:, 2]
    tolerance = depth_tolerance(depth, tip_z)
    return [
        drum_entry(np.asarray(w.length), float(winch.capacity)),
        line_speed_entry(radius * np.asarray(w.drum_speed), float(winch.max_line_speed)),
        drive_power_entry(np.asarray(w.torque), np.asarray(w.drum_speed), winch),
        payload_path_entry(payload_z, depth, tolerance),
        depth_reached_entry(payload_z[t >= window_start - 1e-9], depth, tolerance),
    ]


def depth_tolerance(depth: float, tip_z) -> float:
    """How far [m] the payload may stray from the asked `depth` [m] and still follow the
    plan: `DEPTH_TOLERANCE_M` or `DEPTH_TOLERANCE_SHARE` of the depth, whichever is more,
    and the crane tip's largest excursion about its mean (`tip_z` (T,), NED [m]), which an
    uncompensated payload follows."""
    tip_z = np.asarray(tip_z, dtype=float)
    heave = float(np.max(np.abs(tip_z - np.mean(tip_z))))
    return max(DEPTH_TOLERANCE_M, DEPTH_TOLERANCE_SHARE * float(depth)) + heave


def drum_entry(payout, capacity: float) -> dict:
    """`drum`: the most wire paid out, `payout` (T,) [m], within the drum's `capacity` [m]."""
    most = float(np.max(payout))
    ok = most <= capacity
    message = (
        f"the winch paid out at most {most:.1f} m of the drum's {capacity:g} m of wire"
        if ok
        else f"the winch paid out {most:.1f} m of wire, more than the {capacity:g} m the drum "
        "holds: the run past its end is not physical"
    )
    return _entry("drum", ok, most, capacity, "m", message)


def line_speed_entry(line_speed, rated: float) -> dict:
    """`line_speed`: the largest |r ω|, `line_speed` (T,) [m/s], within the drive's `rated`
    line speed [m/s]."""
    fastest = float(np.max(np.abs(line_speed)))
    ok = fastest <= rated
    message = f"the line speed reached {fastest:.2f} m/s" + (
        f", within the drive's rated {rated:g} m/s"
        if ok
        else f", past the drive's rated {rated:g} m/s: the drum ran away under a load its "
        "drive could not hold"
    )
    return _entry("line_speed", ok, fastest, rated, "m/s", message)


def drive_power_entry(torque, drum_speed, winch) -> dict:
    """`drive_power`: the largest |τ ω| [W] of the drive's torque `torque` (T,) [N·m] at
    drum speed `drum_speed` (T,) [rad/s] within the winch's `max_power` [W]; the message
    gives the share of samples at the drive's limit (`AT_LIMIT` of min(τ_max, P_max /
    |ω|))."""
    torque, drum_speed = np.asarray(torque), np.asarray(drum_speed)
    limit = float(winch.max_power)
    peak = float(np.max(np.abs(torque * drum_speed)))
    at_limit = np.abs(torque) >= AT_LIMIT * np.asarray(drive_torque_limit(winch, drum_speed))
    share = float(np.mean(at_limit))
    ok = peak <= limit
    message = (
        f"the drive's power |τ ω| reached {peak / 1e3:.0f} kW"
        + (
            f" of its {limit / 1e3:.0f} kW"
            if ok
            else f", past its {limit / 1e3:.0f} kW: the torque lagged its limit, which falls "
            "as P_max / |ω| while the drum speeds up"
        )
        + f"; the drive was at its torque or power limit {share:.0%} of the run"
    )
    return _entry("drive_power", ok, peak / 1e3, limit / 1e3, "kW", message)


def payload_path_entry(payload_z, depth: float, tolerance: float) -> dict:
    """`payload_path`: the payload, `payload_z` (T,) NED [m], never deeper than `depth` [m]
    by more than `tolerance` [m]."""
    deepest = float(np.max(payload_z))
    limit = depth + tolerance
    ok = deepest <= limit
    message = (
        f"the payload went at most {deepest:.2f} m deep, within {tolerance:.2f} m of the "
        f"asked {depth:g} m"
        if ok
        else f"the payload went {deepest:.1f} m deep, {deepest - depth:.1f} m past the asked "
        f"{depth:g} m (tolerance {tolerance:.2f} m): it left the plan's path"
    )
    return _entry("payload_path", ok, deepest, limit, "m", message)


def depth_reached_entry(payload_z, depth: float, tolerance: float) -> dict:
    """`depth_reached`: the payload's mean depth over `payload_z` (the samples at the end
    of the hold, NED [m]) within `tolerance` [m] of `depth` [m]."""
    reached = float(np.mean(payload_z))
    error = reached - depth
    ok = abs(error) <= tolerance
    message = (
        f"the payload ended at {reached:.2f} m, {error:+.2f} m from the asked {depth:g} m "
        f"(tolerance {tolerance:.2f} m)"
        if ok
        else f"the payload ended at {reached:.1f} m, not at the asked {depth:g} m (off by "
        f"{error:+.1f} m, tolerance {tolerance:.2f} m)"
    )
    return _entry("depth_reached", ok, abs(error), tolerance, "m", message)
