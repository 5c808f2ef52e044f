"""Thrust allocation: body-frame commands (surge, sway, yaw) to thruster thrusts (MODEL.md §10).

Eq. 81: τ_c = H T_c with H (3, m) built from the layout (§9): for thruster i at r_i with unit
direction u_i, column i of H is [u_x,i, u_y,i, (r_i × u_i)_z] = [u_x, u_y, x u_y − y u_x].
Units: τ_c = [X (N), Y (N), N (N·m)] in body axes about the body origin; T_c (m,) [N].

- three thrusters: T_c = H⁻¹ τ_c;
- more thrusters: T_c = W⁻¹ Hᵀ (H W⁻¹ Hᵀ)⁻¹ τ_c, the minimiser of Σ w_i T_i² with H T = τ_c;
- with thrust limits |T_i| <= T_max,i: `allocate_saturated`, which clips the thrusters that
  exceed their limit and re-allocates the remainder among the others (exact), or reweights
  thrusters near their limits and soft-clips (smooth, for gradients).
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .. import _validation as check
from ..constants import RHO_WATER
from ..thrusters import ThrusterParams, bollard_point
from .saturation import saturate_rational

REWEIGHT_ORDER = 8  # smooth variant: w grows like (T/T_max)⁸
CLIP_ORDER = 16  # smooth variant: soft clip within 0.2 % of the identity below 0.8 T_max


def allocation_matrix(thrusters: ThrusterParams) -> Float[Array, "3 m"]:
    """H (3, m): rows surge Σ u_x T, sway Σ u_y T, yaw Σ (r × u)_z T (eq. 81)."""
    u, r = thrusters.direction, thrusters.position
    yaw = r[:, 0] * u[:, 1] - r[:, 1] * u[:, 0]
    return jnp.stack([u[:, 0], u[:, 1], yaw])


def _rank(a: np.ndarray) -> int:
    scale = np.abs(a).max(initial=0.0)
    return 0 if scale == 0 else int(np.linalg.matrix_rank(a, tol=1e-10 * scale * a.shape[1]))


def _rank_problem(matrix: np.ndarray) -> str | None:
    """Why H (3, m) cannot reach every (surge, sway, yaw), or None when it can."""
    m = matrix.shape[1]
    if m < 3:
        return f"there are only {m} thruster(s) for 3 degrees of freedom (surge, sway, yaw)"
    if _rank(matrix) == 3:
        return None
    forces = _rank(matrix[0:2])
    if forces == 0:
        return "no thruster has a horizontal thrust component"
    if forces == 1:
        return (
            "all thrust directions are parallel in the horizontal plane, so surge and sway "
            "cannot be set independently"
        )
    return (
        "the yaw moment is a fixed combination of the surge and sway forces: every line of "
        "action passes through one point (zero or common moment arm)"
    )


def _full_rank(name, matrix, alloc) -> None:
    if check.is_concrete(matrix):
        problem = _rank_problem(np.asarray(matrix))
        if problem is not None:
            raise ValueError(
                f"thrust allocation is impossible: H has rank "
                f"{_rank(np.asarray(matrix))} < 3 because {problem}"
            )


_CHECKS = {
    "matrix": (check.shape(3, "m"), "finite", _full_rank),
    "weights": (check.shape("m"), "positive"),
    "t_max": (check.shape("m"), "positive"),
}


class ThrustAllocation(eqx.Module):
    """H (3, m), weights w (m,) > 0 [1/N² up to scale] and thrust limits T_max (m,) > 0 [N].

    Checked at construction (concrete numbers): rank(H) = 3, else allocation is impossible
    and a ValueError says why.
    """

    matrix: Float[Array, "3 m"] = eqx.field(converter=check.as_float)
    weights: Float[Array, " m"] = eqx.field(converter=check.as_float, default=None)
    t_max: Float[Array, " m"] = eqx.field(converter=check.as_float, default=None)

    def __post_init__(self):
        m = np.shape(self.matrix)[1:2]  # (m,) for a well-formed matrix
        if self.weights is None:
            self.weights = jnp.ones(m)
        # No limit by default; a scalar limit applies to every thruster.
        if self.t_max is None or np.ndim(self.t_max) == 0:
            self.t_max = jnp.full(m, jnp.inf if self.t_max is None else self.t_max)

    def __check_init__(self):
        check.check_fields(self, _CHECKS)

    @classmethod
    def from_thrusters(
        cls, thrusters: ThrusterParams, weights=None, t_max=None, rho=RHO_WATER
    ) -> ThrustAllocation:
        """Allocation for a layout; T_max defaults to each thruster's rated bollard thrust."""
        if t_max is None:
            t_max = bollard_point(thrusters, rho).thrust
        return cls(allocation_matrix(thrusters), weights, t_max)


def _weighted_solve(matrix, w_inv, tau):
    """W⁻¹ Hᵀ (H W⁻¹ Hᵀ)⁺ τ; w_inv = 0 removes a thruster (then a least-squares best effort)."""
    gram = (matrix * w_inv[None, :]) @ matrix.T
    y = jnp.linalg.pinv(gram, rtol=1e-10, hermitian=True) @ tau
    return w_inv * (matrix.T @ y)


def allocate(alloc: ThrustAllocation, tau_c: Float[Array, "3"]) -> Float[Array, " m"]:
    """T_c (m,) [N] with H T_c = τ_c, ignoring thrust limits (eq. 81).

    m = 3: T_c = H⁻¹ τ_c. m > 3: the weighted pseudo-inverse W⁻¹Hᵀ(HW⁻¹Hᵀ)⁻¹ τ_c.
    """
    matrix = alloc.matrix
    if matrix.shape[1] == 3:
        return jnp.linalg.solve(matrix, tau_c)
    w_inv = 1.0 / alloc.weights
    gram = (matrix * w_inv[None, :]) @ matrix.T
    return w_inv * (matrix.T @ jnp.linalg.solve(gram, tau_c))


def allocate_saturated(
    alloc: ThrustAllocation,
    tau_c: Float[Array, "3"],
    *,
    smooth: bool = False,
    iterations: int | None = None,
) -> Float[Array, " m"]:
    """T_c (m,) [N] with |T_c,i| <= T_max,i, meeting H T_c = τ_c when the limits allow.

    Exact (smooth=False): start from the weighted pseudo-inverse; each iteration fixes
    every thruster above its limit at ±T_max and re-allocates τ_c − H T_fixed among the
    free ones. A thruster once fixed stays fixed, so `iterations` (static, default m)
    bounds the work; when the free thrusters cannot meet the remainder, they give its
    least-squares best effort, and a final clip guarantees the limits.

    Smooth (smooth=True): `iterations` (default 5) rounds of cumulative reweighting,
    w_i ← w_i (1 + (T_i/T_max,i)⁸), which moves load off the thrusters near or above their
    limits (a weight never decreases, so the rounds do not oscillate), then a smooth
    saturation of order 16 (|T_i| < T_max,i strictly). H T_c = τ_c holds approximately,
    to within the soft clip (≈ 0.2 % for thrusters below 0.8 T_max).
    """
    matrix, weights, t_max = alloc.matrix, alloc.weights, alloc.t_max
    if smooth:
        thrust = allocate(alloc, tau_c)
        for _ in range(5 if iterations is None else iterations):
            weights = weights * (1.0 + (thrust / t_max) ** REWEIGHT_ORDER)
            weights = weights / jnp.sum(weights)  # T depends on ratios only: no overflow
            thrust = _weighted_solve(matrix, 1.0 / weights, tau_c)
        return saturate_rational(thrust, t_max, smooth=True, order=CLIP_ORDER)

    m = matrix.shape[1]
    free = jnp.ones(m, dtype=bool)
    fixed = jnp.zeros(m)
    thrust = allocate(alloc, tau_c)
    for _ in range(m if iterations is None else iterations):
        over = free & (jnp.abs(thrust) > t_max)
        fixed = jnp.where(over, jnp.sign(thrust) * t_max, fixed)
        free = free & ~over
        w_inv = jnp.where(free, 1.0 / weights, 0.0)
        rest = _weighted_solve(matrix, w_inv, tau_c - matrix @ fixed)
        thrust = jnp.where(free, rest, fixed)
    return jnp.clip(thrust, -t_max, t_max)
