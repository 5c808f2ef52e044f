"""Second-order reference models with rate limits, and set-point schedules (MODEL.md §10, §13).

Per degree of freedom the reference model is (MODEL.md §10, vessel; eq. 99, crane joints)

    ẍ_d = ω_r² (x_r − x_d) − 2 ζ_r ω_r ẋ_d,    with ẋ_d held inside [−v_max, v_max].

It is written here in the equivalent "velocity command" form

    ẍ_d = 2 ζ_r ω_r (sat(v_c) − ẋ_d),    v_c = ω_r (x_r − x_d) / (2 ζ_r),

which is the same linear filter while |v_c| <= v_max. Saturating the commanded velocity
(instead of clipping the state afterwards) makes the limit invariant: at ẋ_d = v_max the
acceleration is 2 ζ_r ω_r (sat(v_c) − v_max) <= 0, so a state that starts inside the limit
never leaves it, and the filter stays an ordinary ODE that diffrax can integrate.

The same module serves the vessel (N [m], E [m], ψ [rad]; MODEL.md §12 defaults) and the
crane joints (per-joint rate limits [rad/s]). Angle errors are wrapped to (−π, π] where
they are formed, so a heading reference of +179° seen from −179° turns 2°, not 358°.

Two variants of every saturation exist, chosen by a static flag: the exact clip for
simulation and a smooth, tanh-based one for gradient-based tuning (`saturate`).
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .. import validation as check
from .saturation import DEFAULT_SHARPNESS, saturate

#: Vessel reference model of MODEL.md §12 (default): ω_r [rad/s], ζ_r [-], and the rate
#: limits (N [m/s], E [m/s], ψ [rad/s]).
VESSEL_REFERENCE_OMEGA = 0.05
VESSEL_REFERENCE_ZETA = 1.0
VESSEL_RATE_LIMITS = (0.1, 0.1, 0.003)
#: The heading (third DOF) is an angle; N and E are not.
VESSEL_ANGULAR = (False, False, True)

#: Crane joints (MODEL.md §10 eq. 99 gives no numbers: these are defaults). A slow,
#: critically damped filter with a ≈ 3°/s rate limit on every joint [rad/s].
CRANE_REFERENCE_OMEGA = 0.5
CRANE_REFERENCE_ZETA = 1.0
CRANE_RATE_LIMIT = 0.05


# --- Shared helpers ---------------------------------------------------------------------


def wrap_angle(angle: ArrayLike) -> Array:
    """Wrap `angle` [rad] to (−π, π]; elementwise, any shape, derivative 1 almost everywhere."""
    return jnp.pi - jnp.mod(jnp.pi - jnp.asarray(angle), 2.0 * jnp.pi)


def wrap_where(error: Float[Array, " d"], angular: tuple[bool, ...]) -> Float[Array, " d"]:
    """Wrap the entries of `error` flagged in the static mask `angular` to (−π, π]."""
    if not any(angular):
        return error
    mask = np.asarray(angular, dtype=bool)
    return jnp.where(mask, wrap_angle(error), error)


# --- Reference model --------------------------------------------------------------------


def _flags(angular) -> tuple[bool, ...] | None:
    return None if angular is None else tuple(bool(a) for a in angular)


def _one_per_dof(name, angular, params) -> None:
    if len(angular) != params.v_max.shape[0]:
        raise ValueError(f"{name} must have {params.v_max.shape[0]} entries, got {len(angular)}")


_FILTER_CHECKS = {
    "angular": (_one_per_dof,),
    "omega": ("positive", "finite"),
    "zeta": ("positive", "finite"),
    "v_max": (check.shape("d"), "positive"),
    "sharpness": (check.shape(), "positive"),
}


class ReferenceFilterParams(eqx.Module):
    """Parameters of the rate-limited second-order reference model (MODEL.md §10, eq. 99).

    Attributes:
        omega: (d,) natural frequencies ω_r > 0 [rad/s].
        zeta: (d,) relative damping ζ_r > 0 [-] (1: critically damped, no overshoot).
        v_max: (d,) rate limits > 0 on ẋ_d, in the DOF's unit per second (m/s, rad/s);
            +inf means no limit.
        sharpness: () dimensionless sharpness k > 0 of the smooth saturation.
        smooth: static; False for the exact clip (simulation), True for the smooth variant
            (gradients).
        angular: static (d,) mask of DOFs that are angles: their error x_r − x_d is wrapped
            to (−π, π].
    """

    omega: Float[Array, " d"] = eqx.field(converter=check.as_float)
    zeta: Float[Array, " d"] = eqx.field(converter=check.as_float)
    v_max: Float[Array, " d"] = eqx.field(converter=check.as_float)
    sharpness: Float[Array, ""] = eqx.field(converter=check.as_float, default=DEFAULT_SHARPNESS)
    smooth: bool = eqx.field(static=True, converter=bool, default=False)
    angular: tuple[bool, ...] = eqx.field(static=True, converter=_flags, default=None)

    def __post_init__(self):
        d = np.shape(self.v_max)
        if len(d) == 1:  # any other v_max is reported by __check_init__
            # Scalars are a convenience: one ω_r or ζ_r for every DOF.
            self.omega = jnp.broadcast_to(check.as_float(self.omega), d)
            self.zeta = jnp.broadcast_to(check.as_float(self.zeta), d)
            if self.angular is None:
                self.angular = (False,) * d[0]

    def __check_init__(self):
        check.check_fields(self, _FILTER_CHECKS)


class ReferenceState(eqx.Module):
    """State of the reference model: x (d,) desired position x_d and dx (d,) its rate ẋ_d.

    Units per DOF (vessel: N, E [m], ψ [rad]; crane: joint angles [rad]) and per second.
    """

    x: Float[Array, " d"]
    dx: Float[Array, " d"]


class ReferenceOutput(eqx.Module):
    """Reference signals handed to the controllers: x_d, ẋ_d, ẍ_d, each (d,)."""

    x: Float[Array, " d"]
    dx: Float[Array, " d"]
    ddx: Float[Array, " d"]


def reference_initial_state(x0: ArrayLike, dx0: ArrayLike | None = None) -> ReferenceState:
    """Reference state at rest (or with rate `dx0`) at the position `x0` (d,)."""
    x0 = jnp.asarray(x0, dtype=float)
    dx0 = jnp.zeros_like(x0) if dx0 is None else jnp.asarray(dx0, dtype=float)
    check.check_shape("dx0", dx0, x0.shape)
    return ReferenceState(x0, dx0)


def reference_filter_derivative(
    params: ReferenceFilterParams, state: ReferenceState, x_r: Float[Array, " d"]
) -> tuple[ReferenceOutput, ReferenceState]:
    """Rate-limited reference model, MODEL.md §10 (vessel) and eq. 99 (crane joints).

    Args:
        params: the filter.
        state: (x_d, ẋ_d), each (d,).
        x_r: (d,) the set-point (e.g. from `schedule_value`), same units as x_d.

    Returns:
        (output, d_state): the reference signals (x_d, ẋ_d, ẍ_d) and the state
        derivative (ẋ_d, ẍ_d), with ẍ_d = 2 ζ_r ω_r (sat(v_c) − ẋ_d),
        v_c = ω_r wrap(x_r − x_d) / (2 ζ_r); the linear filter of MODEL.md §10 while
        |v_c| <= v_max, and ẋ_d cannot leave [−v_max, v_max].
    """
    error = wrap_where(x_r - state.x, params.angular)
    gain = 2.0 * params.zeta * params.omega
    v_cmd = params.omega * error / (2.0 * params.zeta)
    v_target = saturate(v_cmd, params.v_max, params.sharpness, params.smooth)
    ddx = gain * (v_target - state.dx)
    return ReferenceOutput(state.x, state.dx, ddx), ReferenceState(state.dx, ddx)


def vessel_reference_filter(
    omega=VESSEL_REFERENCE_OMEGA,
    zeta=VESSEL_REFERENCE_ZETA,
    v_max=VESSEL_RATE_LIMITS,
    sharpness=DEFAULT_SHARPNESS,
    smooth: bool = False,
) -> ReferenceFilterParams:
    """The vessel (N, E, ψ) reference model of MODEL.md §12: ω_r 0.05 rad/s, ζ_r 1,
    |ẋ_d| <= (0.1 m/s, 0.1 m/s, 0.003 rad/s); the heading error is wrapped."""
    return ReferenceFilterParams(omega, zeta, v_max, sharpness, smooth, VESSEL_ANGULAR)


def crane_reference_filter(
    rate_limits=CRANE_RATE_LIMIT,
    omega=CRANE_REFERENCE_OMEGA,
    zeta=CRANE_REFERENCE_ZETA,
    sharpness=DEFAULT_SHARPNESS,
    smooth: bool = False,
    *,
    joints: int | None = None,
) -> ReferenceFilterParams:
    """Crane joint reference model (MODEL.md eq. 99): one filter per joint, `rate_limits`
    (k,) [rad/s], or one rate limit for each of `joints` joints. Joint errors are not
    wrapped (a slew joint may wind past ±π on purpose). The numbers are defaults: MODEL.md
    gives none."""
    rate_limits = jnp.asarray(rate_limits, dtype=float)
    if rate_limits.ndim == 0:
        if joints is None:
            raise ValueError("crane_reference_filter: one rate limit needs `joints`, the count")
        if not isinstance(joints, int) or joints < 1:
            raise ValueError(f"joints must be an int >= 1, got {joints!r}")
        rate_limits = jnp.full(joints, rate_limits)
    elif joints is not None and rate_limits.shape != (joints,):
        raise ValueError(
            f"rate_limits must have {joints} entries (one per joint), got shape {rate_limits.shape}"
        )
    return ReferenceFilterParams(omega, zeta, rate_limits, sharpness, smooth)


# --- Set-point schedules ----------------------------------------------------------------


def _increasing(name, times, schedule) -> None:
    if check.is_concrete(times) and not np.all(np.diff(np.asarray(times)) > 0):
        raise ValueError(f"{name} must be strictly increasing, got {np.asarray(times).tolist()}")


_SCHEDULE_CHECKS = {
    "times": (check.shape("s", nonempty=True), "finite", _increasing),
    "targets": (check.shape("s", "d"), "finite"),
}


class StepSchedule(eqx.Module):
    """Piecewise-constant set-points: from `times[i]` on, the reference is `targets[i]`.

    Attributes:
        times: (s,) strictly increasing switching times [s].
        targets: (s, d) absolute set-points after each switch (units of the DOFs; angles in
            radians). Before `times[0]` the reference is the `initial` value handed to
            `schedule_value`.
    """

    times: Float[Array, " s"] = eqx.field(converter=check.as_float)
    targets: Float[Array, "s d"] = eqx.field(converter=check.as_float)

    def __check_init__(self):
        check.check_fields(self, _SCHEDULE_CHECKS)


def schedule_value(
    schedule: StepSchedule,
    t,
    initial: Float[Array, " d"],
    smooth: bool = False,
    width=1.0,
) -> Float[Array, " d"]:
    """The set-point x_r(t) (d,) of a `StepSchedule`, starting from `initial` (d,).

    Exact (`smooth=False`): piecewise constant, right-continuous (at `times[i]` the new
    target holds). Smooth (`smooth=True`): each step becomes ½(1 + tanh((t − tᵢ)/width)),
    `width` [s] > 0, so x_r is differentiable in t and in the switching times.
    """
    initial = jnp.asarray(initial, dtype=float)
    check.check_shape("initial", initial, schedule.targets.shape[1:])
    previous = jnp.concatenate([initial[None, :], schedule.targets[:-1]], axis=0)
    jumps = schedule.targets - previous  # (s, d)
    if smooth:
        check.check_positive("width", width)
        weights = 0.5 * (1.0 + jnp.tanh((t - schedule.times) / width))
    else:
        weights = jnp.where(t >= schedule.times, 1.0, 0.0)
    return initial + weights @ jumps
