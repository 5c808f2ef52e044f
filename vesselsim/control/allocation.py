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

from .. import validation as check
from ..constants import RHO_WATER
from ..linalg import solve3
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


# Damping of the Gram solve, relative to its trace, and the refinement steps after it.
GRAM_DAMPING = 1e-9
GRAM_REFINEMENTS = 3


# Scalar 3×3 Cholesky and substitution. `linalg.cholesky` would do, but its row-by-row
# scatters give about three times the HLO, and the solve runs four times in each round
# of an allocation, inside every closed-loop program: it shows in compile times.
def _cholesky3(a):
    """(l00, l10, l20, l11, l21, l22) of the lower factor L, A = L Lᵀ, for an SPD 3×3 A."""
    l00 = jnp.sqrt(a[0, 0])
    l10, l20 = a[1, 0] / l00, a[2, 0] / l00
    l11 = jnp.sqrt(a[1, 1] - l10 * l10)
    l21 = (a[2, 1] - l20 * l10) / l11
    l22 = jnp.sqrt(a[2, 2] - l20 * l20 - l21 * l21)
    return l00, l10, l20, l11, l21, l22


def _cholesky3_solve(factor, b):
    """x with L Lᵀ x = b, L from `_cholesky3`."""
    l00, l10, l20, l11, l21, l22 = factor
    z0 = b[0] / l00
    z1 = (b[1] - l10 * z0) / l11
    z2 = (b[2] - l20 * z0 - l21 * z1) / l22
    x2 = z2 / l22
    x1 = (z1 - l21 * x2) / l11
    x0 = (z0 - l10 * x1 - l20 * x2) / l00
    return jnp.stack([x0, x1, x2])


def _weighted_solve(matrix, w_inv, tau):
    """W⁻¹ Hᵀ (H W⁻¹ Hᵀ)⁺ τ; w_inv = 0 removes a thruster (then a least-squares best effort).

    The Gram matrix G = H W⁻¹ Hᵀ is symmetric PSD, singular when fewer than three
    independent thrusters stay free. Every least-squares solution y of G y ≈ τ gives the
    same T = W⁻¹ Hᵀ y (G and W⁻¹ Hᵀ share their null space), so no pseudo-inverse is
    needed, only a solve that keeps null directions finite: iterated Tikhonov,
    y₀ = (G + εI)⁻¹ τ, then GRAM_REFINEMENTS times y ← y + (G + εI)⁻¹ (τ − G y), with
    ε = δ tr G, δ = GRAM_DAMPING.
    An eigenvalue λ of G passes with the factor 1 − (ε/(λ + ε))⁴: within 1e-17 of 1 for
    the reference layout (λ_min ≈ 2e-5 tr G), i.e. the exact weighted pseudo-inverse, and
    a smooth cut-off below ε, where pinv (rtol 1e-10) cut hard. Smooth in G, so gradients of
    the smooth variant stay finite when reweighting starves a thruster.

    Why not a closed-form pseudo-inverse of the PSD 3×3: it needs the eigenvectors and a
    rank decision, discontinuous, and ill-defined (NaN derivatives) at repeated
    eigenvalues. Why not `inv3` of G + εI: adjugate over determinant loses about 1/δ² in
    relative accuracy when G is nearly rank one (errors of 1e-3 to 1e2 of max |T| with one
    free thruster at δ = 1e-9), and an explicit inverse from the Cholesky factor still
    loses the rank-two cases (errors ≈ 1e-2). Cholesky and substitution are backward stable, leak
    ≈ 1e-16/δ into T, and call no LAPACK (batched LAPACK can deadlock jaxlib 0.10.x's CPU
    runtime, see `linalg`). Against numpy's least squares, δ = 1e-9 with three
    refinements stays within ≈ 1e-6 of max |T| with one or two independent free thrusters
    and ≈ 1e-11 with three, for G conditioned up to 1e6 (tests/control/test_allocation.py).
    """
    gram = (matrix * w_inv[None, :]) @ matrix.T
    trace = jnp.trace(gram)
    # No free thruster: any finite y gives T = 0, so avoid dividing by a zero damping.
    damping = jnp.where(trace > 0, GRAM_DAMPING * trace, 1.0)
    factor = _cholesky3(gram + damping * jnp.eye(3, dtype=gram.dtype))
    y = _cholesky3_solve(factor, tau)
    for _ in range(GRAM_REFINEMENTS):
        y = y + _cholesky3_solve(factor, tau - gram @ y)
    return w_inv * (matrix.T @ y)


def allocate(alloc: ThrustAllocation, tau_c: Float[Array, "3"]) -> Float[Array, " m"]:
    """T_c (m,) [N] with H T_c = τ_c, ignoring thrust limits (eq. 81).

    m = 3: T_c = H⁻¹ τ_c. m > 3: the weighted pseudo-inverse W⁻¹Hᵀ(HW⁻¹Hᵀ)⁻¹ τ_c. Both
    are closed-form 3×3 solves (rank H = 3 and w > 0 are checked at construction).
    """
    matrix = alloc.matrix
    if matrix.shape[1] == 3:
        return solve3(matrix, tau_c)
    w_inv = 1.0 / alloc.weights
    gram = (matrix * w_inv[None, :]) @ matrix.T
    return w_inv * (matrix.T @ solve3(gram, tau_c))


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
    to within the soft clip (≈ 0.2 % for thrusters below 0.8 T_max). With m = 3 there is
    nothing to reweight (H⁻¹ τ_c is the only solution): it is the soft clip of H⁻¹ τ_c.
    """
    matrix, weights, t_max = alloc.matrix, alloc.weights, alloc.t_max
    if smooth:
        thrust = allocate(alloc, tau_c)
        # With three thrusters H is square, so H T = τ_c fixes T whatever the weights:
        # the rounds would return H⁻¹ τ_c again (to round-off). Skipping them takes five
        # Gram factorisations out of every evaluation, and the most costly part of its
        # reverse-mode derivative.
        rounds = 0 if matrix.shape[1] == 3 else (5 if iterations is None else iterations)
        for _ in range(rounds):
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
