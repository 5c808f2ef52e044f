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

from .. import _validation as check

#: Vessel reference model of MODEL.md §12 (default): ω_r [rad/s], ζ_r [-], and the rate
#: limits (N [m/s], E [m/s], ψ [rad/s]).
VESSEL_REFERENCE_OMEGA = 0.05
VESSEL_REFERENCE_ZETA = 1.0
VESSEL_RATE_LIMITS = (0.1, 0.1, 0.003)
#: The heading (third DOF) is an angle; N and E are not.
VESSEL_ANGULAR = (False, False, True)

#: Crane joints (MODEL.md §10 eq. 99 gives no numbers: these are defaults). A slow,
#: critically damped filter with ≈ 3°/s joint rate limits.
CRANE_REFERENCE_OMEGA = 0.5
CRANE_REFERENCE_ZETA = 1.0
CRANE_RATE_LIMITS = (0.05, 0.05, 0.05)

#: Default dimensionless sharpness of the smooth saturation (see `saturate`).
DEFAULT_SHARPNESS = 20.0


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


def _logcosh(x: Array) -> Array:
    # log cosh x + log 2, overflow-free for large |x|; the constant cancels where used.
    return jnp.logaddexp(x, -x)


def saturate(
    x: Float[Array, " d"],
    limit: Float[Array, " d"],
    sharpness: Float[Array, ""] | float = DEFAULT_SHARPNESS,
    smooth: bool = False,
) -> Float[Array, " d"]:
    """Clip `x` to [−limit, limit] elementwise; `limit` may be +inf (no limit).

    Exact (`smooth=False`): `clip(x, −limit, limit)`.

    Smooth (`smooth=True`): the integral of a tanh-smoothed unit box,

        sat_k(x) = [log cosh(s (x + a)) − log cosh(s (x − a))] / (2 s),   s = k / a,

    whose slope is (tanh(s(x + a)) − tanh(s(x − a))) / 2. It is odd, increasing and
    strictly inside (−a, a), so it keeps every invariance the clip has; it differs from
    the clip by at most a·ln2/(2k) (at |x| = a) and converges to it as the dimensionless
    sharpness k grows. `smooth` is static (Python bool); `sharpness` is an array leaf.
    """
    x = jnp.asarray(x)
    limit = jnp.asarray(limit)
    if not smooth:
        return jnp.clip(x, -limit, limit)
    finite = jnp.isfinite(limit)
    # Double `where` keeps the gradient finite on the unlimited entries.
    a = jnp.where(finite, limit, 1.0)
    s = sharpness / a
    soft = (_logcosh(s * (x + a)) - _logcosh(s * (x - a))) / (2.0 * s)
    # The difference of two large log-cosh values can round an ulp past ±a far outside
    # the limit, where the slope is 0 anyway; the clip keeps the bound exact.
    soft = jnp.clip(soft, -a, a)
    return jnp.where(finite, soft, x)


# --- Reference model --------------------------------------------------------------------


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

    omega: Float[Array, " d"]
    zeta: Float[Array, " d"]
    v_max: Float[Array, " d"]
    sharpness: Float[Array, ""]
    smooth: bool = eqx.field(static=True)
    angular: tuple[bool, ...] = eqx.field(static=True)

    def __init__(
        self,
        omega,
        zeta,
        v_max,
        sharpness=DEFAULT_SHARPNESS,
        smooth: bool = False,
        angular: tuple[bool, ...] | None = None,
    ):
        v_max = jnp.asarray(v_max, dtype=float)
        if v_max.ndim != 1:
            raise ValueError(f"v_max must have shape (d,), got {v_max.shape}")
        shape = v_max.shape
        self.v_max = v_max
        # Scalars are a convenience: one ω_r or ζ_r for every DOF.
        self.omega = jnp.broadcast_to(jnp.asarray(omega, dtype=float), shape)
        self.zeta = jnp.broadcast_to(jnp.asarray(zeta, dtype=float), shape)
        self.sharpness = jnp.asarray(sharpness, dtype=float)
        self.smooth = bool(smooth)
        self.angular = (
            tuple(bool(a) for a in angular) if angular is not None else (False,) * shape[0]
        )
        if len(self.angular) != shape[0]:
            raise ValueError(f"angular must have {shape[0]} entries, got {len(self.angular)}")
        check.check_positive("omega", self.omega)
        check.check_finite("omega", self.omega)
        check.check_positive("zeta", self.zeta)
        check.check_finite("zeta", self.zeta)
        check.check_positive("v_max", self.v_max)
        check.check_shape("sharpness", self.sharpness, ())
        check.check_positive("sharpness", self.sharpness)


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
    rate_limits=CRANE_RATE_LIMITS,
    omega=CRANE_REFERENCE_OMEGA,
    zeta=CRANE_REFERENCE_ZETA,
    sharpness=DEFAULT_SHARPNESS,
    smooth: bool = False,
) -> ReferenceFilterParams:
    """Crane joint reference model (MODEL.md eq. 99): one filter per joint, `rate_limits`
    (k,) [rad/s]. Joint errors are not wrapped (a slew joint may wind past ±π on purpose).
    The numbers are defaults: MODEL.md gives none."""
    rate_limits = jnp.asarray(rate_limits, dtype=float)
    return ReferenceFilterParams(omega, zeta, rate_limits, sharpness, smooth)


# --- Set-point schedules ----------------------------------------------------------------


class StepSchedule(eqx.Module):
    """Piecewise-constant set-points: from `times[i]` on, the reference is `targets[i]`.

    Attributes:
        times: (s,) strictly increasing switching times [s].
        targets: (s, d) absolute set-points after each switch (units of the DOFs; angles in
            radians). Before `times[0]` the reference is the `initial` value handed to
            `schedule_value`.
    """

    times: Float[Array, " s"]
    targets: Float[Array, "s d"]

    def __init__(self, times, targets):
        self.times = jnp.asarray(times, dtype=float)
        self.targets = jnp.asarray(targets, dtype=float)
        if self.times.ndim != 1 or self.times.shape[0] < 1:
            raise ValueError(f"times must have shape (s,) with s >= 1, got {self.times.shape}")
        if self.targets.ndim != 2 or self.targets.shape[0] != self.times.shape[0]:
            raise ValueError(
                f"targets must have shape ({self.times.shape[0]}, d), got {self.targets.shape}"
            )
        check.check_finite("times", self.times)
        check.check_finite("targets", self.targets)
        if check.is_concrete(self.times):
            t = np.asarray(self.times)
            if not np.all(np.diff(t) > 0):
                raise ValueError(f"times must be strictly increasing, got {t.tolist()}")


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


def case_study_initial() -> Float[Array, "3"]:
    """Start of the case study (MODEL.md §13): N = 0 m, E = 0 m, ψ = −25° (in rad)."""
    return jnp.array([0.0, 0.0, np.deg2rad(-25.0)])


def case_study_schedule() -> StepSchedule:
    """The DP manoeuvre of MODEL.md §13, from `case_study_initial()`:

    +80 m north at 100 s, +20 m east at 1100 s, heading to +25° at 1600 s (stop at 3000 s).
    Targets are absolute (N [m], E [m], ψ [rad]).
    """
    psi0, psi1 = np.deg2rad(-25.0), np.deg2rad(25.0)
    return StepSchedule(
        times=[100.0, 1100.0, 1600.0],
        targets=[[80.0, 0.0, psi0], [80.0, 20.0, psi0], [80.0, 20.0, psi1]],
    )
