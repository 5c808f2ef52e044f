"""Lumped-mass crane wire with a payload on its end (MODEL.md §11, eq. 88–98).

The wire of length L_w is cut into N_e elements of rest length L_e = L_w / N_e. Node 0 is
the crane tip: its position and velocity are inputs (inertial NED axes, from the crane-tip
port). Nodes 1..N_e carry 3-D positions and velocities in inertial NED axes (z down, the
calm free surface at z = 0, water at z > 0); node N_e also carries the payload.

Per element i (from node i−1 to node i), with d_i = x_i − x_(i−1), l_i = |d_i|, u_i = d_i/l_i:

    A = π D_w² / 4,  m_e = ρ_wire A L_e,  k_w = E A / L_e,  c_w = 2 ζ sqrt(k_w m_e)
    δ_i = l_i − L_e,  δ̇_i = u_iᵀ (ẋ_i − ẋ_(i−1))
    T_i = (k_w δ_i + c_w δ̇_i) · H(δ_i)                       (exact: tension only)
    T_i = k_w w softplus(δ_i / w) + c_w δ̇_i σ(δ_i / w)       (smooth, w = 1 mm)

The element pulls node i−1 with +T_i u_i and node i with −T_i u_i. The exact law does not
clamp T_i ≥ 0 while taut: a fast-shortening taut element may push by its damping term, which
keeps the damping strictly dissipative (power c_w δ̇² H(δ) ≥ 0). The smooth law equals the
exact one to < 1e-15 relative for δ > 0.04 m (the static stretch of the reference wire), and
has continuous derivatives of every order for gradients through a slack wire.

Mass lumping: node i < N_e holds half of each adjacent element (m_e, lumped length L_e);
node N_e holds half an element (L_e / 2) plus the payload. The other half of element 1 sits
on the crane tip and belongs to the crane model (here it is neither integrated nor in
`top_force`: 0.06 % of the reference top tension).

Hydrodynamics on each node, scaled by a smooth wet fraction s(z) = ½ (1 + tanh(2 z / 0.5 m))
(s ≈ 0.12 at z = −0.25 m, 0.88 at z = +0.25 m):
- Morison drag relative to the uniform current V_c, split along the local wire tangent t
  (central difference x_(i+1) − x_(i−1), or the last element at the end node):
  ½ ρ D_w ℓ_i (C_dn |v_n| v_n + C_dt |v_t| v_t), v = V_c − ẋ_i, ℓ_i the lumped length;
  the payload adds ½ ρ C_D A_p |v| v.
- Added mass ρ A ℓ_i C_a (+ ρ V_p C_a,p on the payload node), isotropic on the node
  (the paper's per-axis factors, eq. 96–97, are an approximation of the same thing).
- Buoyancy −ρ g (A ℓ_i + V_p) along z; weight m g along z in air and water.
- With `wave_kinematics` (off in the paper's model): the waves' water motion
  (`hydro.kinematics`) in the drag's relative velocity, the Froude–Krylov and added-mass
  force ρ V (1 + C_a) a_w, and the wet fraction about the local surface z + ζ.

`attached` ∈ [0, 1] scales every force on the wire nodes and the top force: 0 is "no load"
(the nodes then coast and the crane feels nothing), so loaded and unloaded cases share one
vmap batch.

Ports and power: `top_force` is the force of element 1 on node 0 (the crane tip), inertial
axes [N]. With the drag off and in air, d/dt (kinetic + elastic + gravitational energy of
nodes 1..N_e) = −top_forceᵀ ẋ_0 − Σ c_w δ̇² H(δ): the crane does work −Fᵀ ẋ_0 on the wire.

Stiffness: the axial modes are at sqrt(k_w / m_e) ≈ 450 rad/s and, over-damped (ζ = 2),
give real eigenvalues of −10³ to −10⁴ s⁻¹. Integrate with an implicit or IMEX solver
(`wire_derivative(..., part="stiff")` is the implicit part: elastic + damping forces, and
ẋ = v; `part="nonstiff"` the rest: gravity, buoyancy, drag).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from . import validation as check
from .constants import GRAVITY, RHO_WATER
from .kinematics import safe_norm

# Width of the smooth air–water transition of a node [m] (10 % to 90 % wet over ±0.27 m).
SURFACE_WIDTH = 0.5
# Smoothing length of the smooth slack law [m]: 40× below the reference static stretch per
# element (0.04 m), so the taut wire is unchanged, yet slack is C^∞.
SLACK_WIDTH = 1e-3
# Two nodes closer than this [m] have no defined direction; the unit vector is set to 0.
_L_MIN = 1e-12


_SCALAR = check.shape()


def _as_count(n):
    # Only a whole number >= 1 becomes an int; anything else stays as given for the check
    # to report (int() alone would turn 2.5 into 2 and 0.0 into 0).
    try:
        whole = not isinstance(n, bool) and int(n) == n and n >= 1
    except (TypeError, ValueError):
        return n
    return int(n) if whole else n


def _count(name, n, wire) -> None:
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"{name} must be an integer >= 1, got {n!r}")


def _payload(name, payload, wire) -> None:
    if not isinstance(payload, PayloadParams):
        raise ValueError(f"{name} must be a PayloadParams, got {type(payload).__name__}")


def _payload_scalar(*rules):
    # Shape and finiteness name the argument; the range names it as the payload's.
    return (_SCALAR, "finite", check.sub("payload {}", *rules))


_PAYLOAD_CHECKS = {
    "mass": _payload_scalar("nonnegative"),
    "volume": _payload_scalar("nonnegative"),
    "drag_area": _payload_scalar("nonnegative"),
    "drag_coefficient": _payload_scalar("nonnegative"),
    "added_mass_coefficient": _payload_scalar("nonnegative"),
}
_WIRE_CHECKS = {
    "n_elements": (_count,),
    "payload": (_payload,),
    "length": (_SCALAR, "finite", "positive"),
    "diameter": (_SCALAR, "finite", "positive"),
    "density": (_SCALAR, "finite", "positive"),
    "youngs_modulus": (_SCALAR, "finite", "positive"),
    "damping_ratio": (_SCALAR, "finite", "nonnegative"),
    "drag_normal": (_SCALAR, "finite", "nonnegative"),
    "drag_tangential": (_SCALAR, "finite", "nonnegative"),
    "added_mass_coefficient": (_SCALAR, "finite", "nonnegative"),
    "attached": (_SCALAR, "finite", (0.0, 1.0)),
}


class PayloadParams(eqx.Module):
    """Payload lumped on the last wire node; every number is a scalar array leaf.

    mass: dry mass [kg] (>= 0). volume: displaced volume [m³] (buoyancy, added mass).
    drag_area: projected area A_p [m²]. drag_coefficient: C_D [-].
    added_mass_coefficient: C_a,p [-], added mass ρ V_p C_a,p when submerged.
    """

    mass: Float[Array, ""] = eqx.field(converter=check.as_float)
    volume: Float[Array, ""] = eqx.field(converter=check.as_float)
    drag_area: Float[Array, ""] = eqx.field(converter=check.as_float)
    drag_coefficient: Float[Array, ""] = eqx.field(converter=check.as_float)
    added_mass_coefficient: Float[Array, ""] = eqx.field(converter=check.as_float)

    def __check_init__(self):
        check.check_fields(self, _PAYLOAD_CHECKS)


class WireParams(eqx.Module):
    """Wire, payload and attachment; every number is a scalar array leaf (vmap-able).

    length: unstretched wire length L_w [m] (> 0). diameter: D_w [m] (> 0).
    density: ρ_wire [kg/m³] (> 0). youngs_modulus: E [Pa] (> 0).
    damping_ratio: ζ [-] (>= 0), c_w = 2 ζ sqrt(k_w m_e).
    drag_normal, drag_tangential: Morison C_dn, C_dt [-]. added_mass_coefficient: C_a [-].
    payload: `PayloadParams`. attached: in [0, 1], 1 = wire and payload loaded, 0 = no load.
    n_elements: N_e >= 1 (static: it fixes the state shape (N_e, 3)).
    smooth: the slack law (static): False the exact tension-only law, True its smooth
        variant (for gradients through a slack wire). Every function of this module uses
        it unless its own `smooth` argument says otherwise.
    """

    length: Float[Array, ""] = eqx.field(converter=check.as_float)
    diameter: Float[Array, ""] = eqx.field(converter=check.as_float)
    density: Float[Array, ""] = eqx.field(converter=check.as_float)
    youngs_modulus: Float[Array, ""] = eqx.field(converter=check.as_float)
    damping_ratio: Float[Array, ""] = eqx.field(converter=check.as_float)
    drag_normal: Float[Array, ""] = eqx.field(converter=check.as_float)
    drag_tangential: Float[Array, ""] = eqx.field(converter=check.as_float)
    added_mass_coefficient: Float[Array, ""] = eqx.field(converter=check.as_float)
    payload: PayloadParams
    attached: Float[Array, ""] = eqx.field(converter=check.as_float, default=1.0)
    n_elements: int = eqx.field(static=True, converter=_as_count, default=5)
    smooth: bool = eqx.field(static=True, converter=bool, default=False)
    # l̇ [m/s] of a wire a winch pays out (`vesselsim.winch.paid_out`), None for a fixed
    # length: each element's rest length then moves at l̇ / N_e, and each node's inertia
    # gains mass at its share of μ l̇ (see `wire_derivative`).
    length_rate: Float[Array, ""] | None = None
    # The waves' water motion on the nodes (static; `wire_derivative`'s `flow`): off in
    # the paper's model (MODEL.md §11: the current alone), on for a lift through the
    # splash zone (`vesselsim.studies.lowering`).
    wave_kinematics: bool = eqx.field(static=True, converter=bool, default=False)

    def __check_init__(self):
        check.check_fields(self, _WIRE_CHECKS)

    @property
    def area(self) -> Float[Array, ""]:
        """Steel cross-section A_w = π D_w² / 4 [m²]."""
        return jnp.pi * self.diameter**2 / 4.0

    @property
    def element_length(self) -> Float[Array, ""]:
        """Rest length of one element L_e = L_w / N_e [m]."""
        return self.length / self.n_elements

    @property
    def element_mass(self) -> Float[Array, ""]:
        """m_e = ρ_wire A_w L_e [kg]."""
        return self.density * self.area * self.element_length

    @property
    def element_stiffness(self) -> Float[Array, ""]:
        """k_w = E A_w / L_e [N/m]."""
        return self.youngs_modulus * self.area / self.element_length

    @property
    def element_damping(self) -> Float[Array, ""]:
        """c_w = 2 ζ sqrt(k_w m_e) [N·s/m]."""
        return 2.0 * self.damping_ratio * jnp.sqrt(self.element_stiffness * self.element_mass)


def wet_fraction(z) -> Float[Array, "..."]:
    """Smooth submerged fraction of a node at depth z [m] (NED, z > 0 in water): 0 → 1."""
    return 0.5 * (1.0 + jnp.tanh(2.0 * z / SURFACE_WIDTH))


def _unit(d: Float[Array, "n 3"]) -> tuple[Float[Array, " n"], Float[Array, "n 3"]]:
    """Lengths and unit vectors of the rows of d; the unit vector is 0 for a zero row."""
    length = safe_norm(d)
    safe = jnp.where(length > _L_MIN, length, 1.0)
    return length, jnp.where((length > _L_MIN)[:, None], d / safe[:, None], 0.0)


def _tension(params: WireParams, delta, delta_dot, smooth: bool):
    """T [N] of elements with elongation δ [m] and rate δ̇ [m/s] (any shape), unscaled."""
    k, c = params.element_stiffness, params.element_damping
    if smooth:
        x = delta / SLACK_WIDTH
        return k * SLACK_WIDTH * jax.nn.softplus(x) + c * delta_dot * jax.nn.sigmoid(x)
    return jnp.where(delta > 0.0, k * delta + c * delta_dot, 0.0)


def element_states(params: WireParams, pos, vel, top_pos, top_vel, smooth: bool | None):
    """Element unit vectors (N_e, 3), elongations [m], elongation rates [m/s] and tensions
    (N_e,) [N] of the wire with nodes `pos`, `vel` (N_e, 3) below the top `top_pos`,
    `top_vel` (3,), NED; smooth: the slack law's smooth variant (None: the wire's own)."""
    smooth = params.smooth if smooth is None else smooth
    nodes = jnp.concatenate([top_pos[None, :], pos], axis=0)
    nvel = jnp.concatenate([top_vel[None, :], vel], axis=0)
    length, u = _unit(nodes[1:] - nodes[:-1])
    delta = length - params.element_length
    delta_dot = _less_rest_rate(params, jnp.sum(u * (nvel[1:] - nvel[:-1]), axis=-1))
    return u, delta, delta_dot, _tension(params, delta, delta_dot, smooth)


def _less_rest_rate(params: WireParams, stretch_rate):
    """δ̇ from d|d|/dt: less d L_e/dt = l̇ / N_e for a wire a winch pays out (a fixed
    wire's program is left as it was)."""
    if params.length_rate is None:
        return stretch_rate
    return stretch_rate - params.length_rate / params.n_elements


def element_pull(
    params: WireParams, d: Float[Array, "3"], dv: Float[Array, "3"], *, smooth: bool | None = None
) -> Float[Array, "3"]:
    """T u [N] of one element with end-to-end vector d = x_i − x_(i−1) [m] and relative
    velocity dv = ẋ_i − ẋ_(i−1) [m/s], NED: the pull on node i−1 (−T u on node i), not
    scaled by `attached`. The per-element law of `element_states`, for structured Jacobians:
    the element forces of the chain depend on (d, dv) of their element alone."""
    smooth = params.smooth if smooth is None else smooth
    length, u = _unit(d[None, :])
    delta = length[0] - params.element_length
    delta_dot = _less_rest_rate(params, u[0] @ dv)
    return _tension(params, delta, delta_dot, smooth) * u[0]


def elastic_loads(
    params: WireParams, pos, vel, top_pos, top_vel, rho=RHO_WATER
) -> tuple[Float[Array, "n 3"], Float[Array, "3"], Float[Array, " n"]]:
    """(a, F, m): the elastic and damping accelerations of nodes 1..N_e (N_e, 3) [m/s²], the
    force of element 1 on the tip F (3,) [N] and the node inertias m (N_e,) [kg] (dry and
    wet added mass), from one pass over the elements; NED; scaled by `attached`. The stiff
    part of the wire on the tip port (`wire_derivative(part="stiff")` and `top_force`)."""
    u, _, _, tension = element_states(params, pos, vel, top_pos, top_vel, None)
    pull = tension[:, None] * u
    force = -pull + jnp.concatenate([pull[1:], jnp.zeros((1, 3))], axis=0)
    mass = node_properties(params, pos, rho)[4]
    return params.attached * force / mass[:, None], params.attached * pull[0], mass


def element_tensions(
    params: WireParams,
    pos: Float[Array, "n 3"],
    vel: Float[Array, "n 3"],
    top_pos: Float[Array, "3"],
    top_vel: Float[Array, "3"],
    *,
    smooth: bool | None = None,
) -> Float[Array, " n"]:
    """Tension T_i [N] of elements 1..N_e (element 1 at the crane tip), scaled by `attached`."""
    _, _, _, tension = element_states(params, pos, vel, top_pos, top_vel, smooth)
    return params.attached * tension


def top_force(
    params: WireParams,
    pos: Float[Array, "n 3"],
    vel: Float[Array, "n 3"],
    top_pos: Float[Array, "3"],
    top_vel: Float[Array, "3"],
    *,
    smooth: bool | None = None,
) -> Float[Array, "3"]:
    """Force [N] of element 1 ON node 0 (the crane tip), inertial NED axes: +T_1 u_1.

    For a hanging load this points down (+z). It is what the tip port applies to the crane.
    """
    u, _, _, tension = element_states(params, pos, vel, top_pos, top_vel, smooth)
    return params.attached * tension[0] * u[0]


def node_properties(params: WireParams, pos, rho):
    """Lumped length ℓ (n,), dry mass (n,), displaced volume (n,), wet fraction (n,)."""
    n = params.n_elements
    half_end = jnp.ones(n).at[-1].set(0.5)
    ell = params.element_length * half_end
    is_end = jnp.zeros(n).at[-1].set(1.0)
    p = params.payload
    dry_mass = params.element_mass * half_end + p.mass * is_end
    volume = params.area * ell + p.volume * is_end
    wet = wet_fraction(pos[:, 2])
    added = wet * rho * (params.area * ell * params.added_mass_coefficient)
    added = added + wet * rho * p.volume * p.added_mass_coefficient * is_end
    return ell, dry_mass, volume, wet, dry_mass + added


def node_mass_rates(params: WireParams, pos: Float[Array, "n 3"], rho=RHO_WATER):
    """∂M_i/∂l [kg/m] (N_e,): how each node's inertia (dry and added mass) grows with the
    wire's length l at fixed positions: its share c_i of the length (1/N_e, 1/(2 N_e) at
    the end node) times μ + s_i ρ A C_a. The payload's part does not depend on l."""
    n = params.n_elements
    share = jnp.ones(n).at[-1].set(0.5) / n
    wet = wet_fraction(pos[:, 2])
    per_length = params.density * params.area + wet * rho * params.area * (
        params.added_mass_coefficient
    )
    return share * per_length


def wire_derivative(
    params: WireParams,
    pos: Float[Array, "n 3"],
    vel: Float[Array, "n 3"],
    top_pos: Float[Array, "3"],
    top_vel: Float[Array, "3"],
    current: Float[Array, "3"],
    rho=RHO_WATER,
    g=GRAVITY,
    *,
    smooth: bool | None = None,
    part: str = "all",
    flow=None,
) -> tuple[Float[Array, "n 3"], Float[Array, "n 3"]]:
    """(ẋ, ẍ) of nodes 1..N_e, each (N_e, 3), inertial NED [m/s, m/s²] (§11, eq. 88–98).

    pos, vel: node positions [m] and velocities [m/s]; top_pos, top_vel: the crane tip
    (node 0). current: uniform current velocity [m/s], NED. rho: water density [kg/m³];
    g: gravity [m/s²]. smooth (static): the slack law (default: `params.smooth`).
    part (static): "all"; "stiff" = (v, elastic and damping forces / mass), the implicit
    part of an IMEX split; "nonstiff" = (0, gravity, buoyancy and drag / mass). The two
    parts sum to "all". The node inertia includes added mass when submerged.

    A wire paid out at l̇ = `params.length_rate` gains inertia at Ṁ_i = (∂M_i/∂l) l̇ on
    every node (`node_mass_rates`), and d(M_i v_i)/dt = F_i: the nonstiff part then adds
    −Ṁ_i v_i, the force of bringing the new mass to the node's velocity (see
    `vesselsim.winch` for the energy this keeps).

    flow: the waves' `hydro.kinematics.WaterMotion` at the nodes, or None (still water
    but for the current). With it the drag is on the velocity relative to current and
    waves, the accelerating water adds ρ V (1 + C_a) a_w (Froude–Krylov and added mass),
    and the buoyancy, drag and that force take their wet fraction about the local
    surface, z + ζ; the node's added mass keeps the calm surface's (its inertia is the
    implicit solve's, which the waves do not enter).
    """
    if part not in ("all", "stiff", "nonstiff"):
        raise ValueError(f"part must be 'all', 'stiff' or 'nonstiff', got {part!r}")
    _, _, _, _, mass = node_properties(params, pos, rho)
    force = jnp.zeros_like(pos)
    if part in ("all", "stiff"):
        force = force + _elastic_forces(params, pos, vel, top_pos, top_vel, smooth)
    if part in ("all", "nonstiff"):
        force = force + external_node_forces(params, pos, vel, top_pos, current, rho, g, flow)
        if params.length_rate is not None:
            rate = node_mass_rates(params, pos, rho) * params.length_rate
            force = force - rate[:, None] * vel
    acc = params.attached * force / mass[:, None]
    d_pos = vel if part in ("all", "stiff") else jnp.zeros_like(vel)
    return d_pos, acc


def _elastic_forces(params, pos, vel, top_pos, top_vel, smooth):
    u, _, _, tension = element_states(params, pos, vel, top_pos, top_vel, smooth)
    pull = tension[:, None] * u  # element i on node i−1; −pull on node i
    return -pull + jnp.concatenate([pull[1:], jnp.zeros((1, 3))], axis=0)


def external_node_forces(params, pos, vel, top_pos, current, rho, g, flow=None):
    """The forces on the nodes (N_e, 3) [N], NED, other than the elements' tensions:
    weight, buoyancy and the Morison drag of the node's wire and payload in the
    `current` (3,) [m/s] (and the waves' `flow`, a function of position, if given)."""
    ell, dry_mass, volume, wet, _ = node_properties(params, pos, rho)
    nodes = jnp.concatenate([top_pos[None, :], pos], axis=0)
    # Local wire direction: central difference inside, the last element at the end node.
    tangent = jnp.concatenate([nodes[2:] - nodes[:-2], nodes[-1:] - nodes[-2:-1]], axis=0)
    _, t = _unit(tangent)
    v_rel = current[None, :] - vel
    if flow is not None:
        v_rel = v_rel + flow.velocity
        wet = wet_fraction(pos[:, 2] + flow.elevation)
    v_t = jnp.sum(v_rel * t, axis=-1, keepdims=True) * t
    v_n = v_rel - v_t
    q = 0.5 * rho * params.diameter * ell
    drag = q[:, None] * (
        params.drag_normal * safe_norm(v_n)[:, None] * v_n
        + params.drag_tangential * safe_norm(v_t)[:, None] * v_t
    )
    p = params.payload
    payload_drag = 0.5 * rho * p.drag_coefficient * p.drag_area * safe_norm(v_rel[-1]) * v_rel[-1]
    drag = drag.at[-1].add(payload_drag)
    down = jnp.array([0.0, 0.0, 1.0])
    gravity = (g * (dry_mass - wet * rho * volume))[:, None] * down[None, :]
    if flow is None:
        return wet[:, None] * drag + gravity
    n = params.n_elements
    is_end = jnp.zeros(n).at[-1].set(1.0)
    # ρ (V + C_a V) per node: the wire's own, and the payload's on the end node.
    hydro_mass = rho * (
        params.area * ell * (1.0 + params.added_mass_coefficient)
        + p.volume * (1.0 + p.added_mass_coefficient) * is_end
    )
    inertia = hydro_mass[:, None] * flow.acceleration
    return wet[:, None] * (drag + inertia) + gravity


def wire_energy(
    params: WireParams,
    pos: Float[Array, "n 3"],
    vel: Float[Array, "n 3"],
    top_pos: Float[Array, "3"],
    g=GRAVITY,
) -> Float[Array, ""]:
    """Kinetic + elastic + gravitational energy [J] of nodes 1..N_e, valid in air.

    Gravitational energy −m g z (NED z down) about z = 0; elastic ½ k_w max(δ, 0)² (exact
    law). Scaled by `attached` like the forces. Buoyancy and added mass are left out, so this
    is the conserved quantity of `wire_derivative` only while every node is in air.
    """
    _, dry_mass, _, _, _ = node_properties(params, pos, 0.0)
    _, delta, _, _ = element_states(params, pos, vel, top_pos, jnp.zeros(3), False)
    kinetic = 0.5 * jnp.sum(dry_mass * jnp.sum(vel * vel, axis=-1))
    elastic = 0.5 * params.element_stiffness * jnp.sum(jnp.maximum(delta, 0.0) ** 2)
    potential = -g * jnp.sum(dry_mass * pos[:, 2])
    return params.attached * (kinetic + elastic + potential)


def dissipation_rate(
    params: WireParams,
    pos: Float[Array, "n 3"],
    vel: Float[Array, "n 3"],
    top_pos: Float[Array, "3"],
    top_vel: Float[Array, "3"],
) -> Float[Array, ""]:
    """Power [W] dissipated by the element damping, Σ c_w δ̇² H(δ) >= 0 (exact law)."""
    _, delta, delta_dot, _ = element_states(params, pos, vel, top_pos, top_vel, False)
    power = jnp.where(delta > 0.0, params.element_damping * delta_dot**2, 0.0)
    return params.attached * jnp.sum(power)


def hanging_initial_state(
    params: WireParams,
    top_pos: Float[Array, "3"],
    rho=RHO_WATER,
    g=GRAVITY,
    *,
    iterations: int = 4,
) -> tuple[Float[Array, "n 3"], Float[Array, "n 3"]]:
    """Static straight vertical wire below `top_pos`, at rest: (pos, vel), each (N_e, 3).

    Element i carries the net weight of nodes i..N_e (weight minus buoyancy at each node's
    depth), T_i = Σ_(j>=i) (m_j − s_j ρ V_j) g, and is stretched by δ_i = T_i / k_w (exact
    law, no slack: a net-buoyant load would float up and this state is not static). The
    wet fractions depend on the stretched positions, so the positions are iterated
    (`iterations` fixed-point passes; the stretch is centimetres, so the wet fractions barely
    move: the default 4 passes match a Newton solve of the statics of the reference wire to
    < 1e-8 m, tests/test_wire.py). With `attached` = 0 the wire hangs unstretched.
    """
    top_pos = jnp.asarray(top_pos, dtype=float)
    check.check_shape("top_pos", top_pos, (3,))
    n = params.n_elements
    down = jnp.array([0.0, 0.0, 1.0])
    steps = jnp.arange(1, n + 1, dtype=float) * params.element_length
    pos = top_pos[None, :] + steps[:, None] * down[None, :]
    for _ in range(iterations):
        _, dry_mass, volume, wet, _ = node_properties(params, pos, rho)
        net = g * (dry_mass - wet * rho * volume)
        tension = params.attached * jnp.cumsum(net[::-1])[::-1]
        lengths = params.element_length + tension / params.element_stiffness
        pos = top_pos[None, :] + jnp.cumsum(lengths)[:, None] * down[None, :]
    return pos, jnp.zeros_like(pos)


def check_wire_state(
    params: WireParams,
    pos: Float[Array, "n 3"],
    vel: Float[Array, "n 3"],
    top_pos: Float[Array, "3"],
    *,
    max_stretch: float = 2.0,
) -> None:
    """Raise ValueError if an initial wire state does not fit the crane tip or the wire.

    Checks shapes (N_e, 3), finiteness, and that the first node lies within
    `max_stretch` × L_e of the crane tip and each element is shorter than that (a wire
    state from another configuration would start with a huge tension). Skips tracers.
    """
    n = params.n_elements
    check.check_shape("pos", pos, (n, 3))
    check.check_shape("vel", vel, (n, 3))
    check.check_shape("top_pos", top_pos, (3,))
    for name, value in (("pos", pos), ("vel", vel), ("top_pos", top_pos)):
        check.check_finite(name, value)
    if not check.is_concrete((params, pos, top_pos)):
        return
    nodes = np.concatenate([np.asarray(top_pos, float)[None, :], np.asarray(pos, float)])
    lengths = np.linalg.norm(np.diff(nodes, axis=0), axis=1)
    limit = max_stretch * float(params.element_length)
    if lengths[0] > limit:
        raise ValueError(
            f"pos[0] is {lengths[0]:.4g} m from the crane tip top_pos={nodes[0].tolist()}, "
            f"more than {max_stretch} × element length = {limit:.4g} m: the wire state does "
            "not belong to this crane tip"
        )
    bad = np.flatnonzero(lengths > limit)
    if bad.size:
        raise ValueError(
            f"wire elements {(bad + 1).tolist()} are longer than {max_stretch} × element "
            f"length = {limit:.4g} m: lengths {lengths.tolist()}"
        )


# --- The wire on the crane-tip port ---------------------------------------------------


class WireState(eqx.Module):
    """Wire nodes 1..N_e: positions `pos` [m] and velocities `vel` [m/s], (N_e, 3), NED."""

    pos: Float[Array, "e 3"]
    vel: Float[Array, "e 3"]


def tip_wire_derivative(
    params: WireParams,
    state: WireState,
    tip_pos: Float[Array, "3"],
    tip_vel: Float[Array, "3"],
    current: Float[Array, "3"],
    rho,
    g,
    *,
    part: str = "all",
) -> tuple[WireState, Float[Array, "3"]]:
    """The wire hanging from the crane-tip port: (d(state)/dt, F).

    tip_pos, tip_vel: the tip port's NED position [m] and velocity [m/s] (node 0).
    F (3,) is the force of element 1 on the tip [N], NED: the wire's port force (zero for
    part "nonstiff", whose forces act on the nodes alone). part as in `wire_derivative`.
    """
    d_pos, d_vel = wire_derivative(
        params, state.pos, state.vel, tip_pos, tip_vel, current, rho, g, part=part
    )
    if part == "nonstiff":
        return WireState(d_pos, d_vel), jnp.zeros(3)
    return WireState(d_pos, d_vel), top_force(params, state.pos, state.vel, tip_pos, tip_vel)


def tip_loads(
    params: WireParams, state: WireState, tip_pos: Float[Array, "3"], tip_vel: Float[Array, "3"]
) -> tuple[Float[Array, "3"], Float[Array, " e"]]:
    """(F, T): the force of element 1 on the tip [N] (3,), NED, and every element's tension
    T_1..T_N_e [N] (N_e,), from one pass over the elements (`top_force`,
    `element_tensions`). tip_pos, tip_vel: the tip port (node 0), NED [m, m/s]."""
    u, _, _, tension = element_states(params, state.pos, state.vel, tip_pos, tip_vel, None)
    tension = params.attached * tension
    return tension[0] * u[0], tension


def wire_initial_state(
    params: WireParams, tip_pos: Float[Array, "3"], rho, g, state: WireState | None = None
) -> WireState:
    """Hanging at rest below the tip at NED `tip_pos` [m], or the given `state` after
    checking that it belongs to this tip (ValueError otherwise)."""
    if state is None:
        return WireState(*hanging_initial_state(params, tip_pos, rho, g))
    check_wire_state(params, state.pos, state.vel, tip_pos)
    return WireState(jnp.asarray(state.pos, dtype=float), jnp.asarray(state.vel, dtype=float))


def static_tip_force(params: WireParams, tip_pos: Float[Array, "3"], rho, g) -> Array:
    """Force [N] (NED, (3,)) of the wire hanging at rest from a tip at `tip_pos` [m]."""
    pos, vel = hanging_initial_state(params, tip_pos, rho, g)
    return top_force(params, pos, vel, tip_pos, jnp.zeros(3))


def is_loaded(params: WireParams | None) -> bool:
    """True for a concrete wire with `attached` > 0 (used for reporting only)."""
    return params is not None and check.is_concrete(params.attached) and float(params.attached) > 0


def static_tip_load(params: WireParams, tip_pos: Float[Array, "3"], rho, g) -> Array:
    """The quasi-static load [kg] of the wire and payload on a tip at `tip_pos`: the
    vertical static tip force over g (payload and wire weight minus buoyancy)."""
    return static_tip_force(params, tip_pos, rho, g)[2] / g


def with_static_tip_load(
    params: WireParams, tip_pos: Float[Array, "3"], load, rho, g, iterations: int = 2
) -> WireParams:
    """`params` with the payload's dry mass set so that `static_tip_load` equals `load` [kg]
    at the payload's volume: the map from a quasi-static load (identification's point
    mass at the tip) back to `PayloadParams`. The load grows one-for-one with the payload
    mass (the end node is fully submerged; only the stretch moves the wet fractions, by
    millimetres), so `iterations` corrections converge to rounding. Traceable in `load`."""
    load = jnp.asarray(load, dtype=float)
    for _ in range(iterations):
        error = load - static_tip_load(params, tip_pos, rho, g)
        params = eqx.tree_at(lambda w: w.payload.mass, params, params.payload.mass + error)
    return params
