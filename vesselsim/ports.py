"""The port step of the right-hand side: every port's kinematics once, every Jᵀ F in one place.

In the bond-graph picture of MODEL.md §2–4 the rigid multibody IC-field (vessel + crane,
state q and p) is the one element every subsystem connects to. A subsystem sees a port
velocity ν_P = J_P(q) ω and returns a port force F_P, which enters ṗ as J_Pᵀ F_P. After
MuJoCo MJX's `forward.py`, one evaluation of the model is a pipeline:

1. `kinematics` — the link frames, B(q) (composite-rigid-body algorithm), ω = B(q)⁻¹ p,
   f_p(q, ω) (one Newton–Euler pass) and every port's position, velocity and Jacobian,
   computed **once** into a `Kinematics` pytree;
2. each subsystem reads its port of that pytree and returns its port force (`Forces`);
3. `quasi_forces` maps every port force to its quasi-force J_Pᵀ F_P (named, so a user can
   ask what each subsystem did), and `total` sums them.

Ports of the reference model: the vessel origin (hydrostatics, hydrodynamics, waves and
drift: J = [I₆ 0]), every body's CG (gravity), each thruster's point on the hull, the
crane tip on the last link (the wire), a point on each crane link (the wind on the crane),
and the crane joints (drive torques: J = [0 I_k]).

Frames: positions of ports in NED [m]; body-axes velocities and forces in the vessel's
body axes; the tip's velocity also in NED (the wire works in NED). Shapes: n = 6 + k.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from .kinematics import rotation
from .linalg import cholesky, factored_spd_solve
from .multibody import (
    Chain,
    Multibody,
    chain_in_frames,
    chain_point_jacobians,
    composite_inertia,
    link_frames,
    newton_euler_momentum_rate,
    point_in_frames,
)


class Port(eqx.Module):
    """A point fixed on a body, or a batch of them (leading axis m).

    position: (…, 3) inertial position, NED [m].
    velocity: (…, 3) inertial velocity of the point in vessel body axes [m/s].
    jacobian: (…, 6, n) J_P: `jacobian @ ω` = [velocity; angular velocity of the body],
        body axes.
    """

    position: Float[Array, "... 3"]
    velocity: Float[Array, "... 3"]
    jacobian: Float[Array, "... 6 n"]


class Kinematics(eqx.Module):
    """Everything the subsystems read, computed once per evaluation (`kinematics`).

    q, omega: (n,) coordinates [m, rad] and quasi-velocities [m/s, rad/s] (ω = B⁻¹ p).
    rotation: (3, 3) R(Θ), vessel body axes → NED.
    inertia: (n, n) B(q) + B_A, the IC-field inertia [kg, kg·m²].
    momentum_rate: (n,) f_p(q, ω) of that inertia (MODEL.md §4), or None where not asked.
    cg: (k + 1, 6, n) CG port Jacobians, vessel first (gravity).
    tip: the crane-tip `Port` (None without a crane), with `tip_velocity_ned` (3,) [m/s].
    thrusters: a `Port` batch (m, …) at the thruster points on the hull, or None.
    links: a `Port` batch (k, …), one point on each crane link (the wind's), or None.
    link_axes: (k, 3) a unit direction fixed on each link, vessel body axes, or None.
    chain: the `multibody.Chain` at q (joint motion subspaces (k, 6), body spatial inertias
        and CGs, vessel body axes about the vessel origin) that B, f_p and the CG ports
        came from; the crane drives' model reuses it, with no second walk of the links.
    """

    q: Float[Array, " n"]
    omega: Float[Array, " n"]
    rotation: Float[Array, "3 3"]
    inertia: Float[Array, "n n"]
    momentum_rate: Float[Array, " n"] | None
    cg: Float[Array, "b 6 n"]
    tip: Port | None
    tip_velocity_ned: Float[Array, "3"] | None
    thrusters: Port | None
    chain: Chain
    links: Port | None = None
    link_axes: Float[Array, "k 3"] | None = None

    @property
    def n(self) -> int:
        return self.q.shape[0]


class Pose(eqx.Module):
    """What the port step computes from q alone (`pose`): shared by every evaluation at
    one pose (an IMEX stage's implicit solve and its explicit part see the same q).

    frames: the link frames of `multibody.link_frames`; chain: the `multibody.Chain`.
    inertia: (n, n) B(q) + B_A [kg, kg·m²]; factor: (n, n) its lower Cholesky factor.
    rotation: (3, 3) R(Θ), vessel body axes → NED.
    cg: (k + 1, 6, n) CG port Jacobians, vessel first.
    tip_point: (3,) the crane tip in the vessel body frame [m], tip_jacobian: (6, n) its
        port Jacobian; both None without a tip port.
    """

    frames: list
    chain: Chain
    inertia: Float[Array, "n n"]
    factor: Float[Array, "n n"]
    rotation: Float[Array, "3 3"]
    cg: Float[Array, "b 6 n"]
    tip_point: Float[Array, "3"] | None
    tip_jacobian: Float[Array, "6 n"] | None


def pose(
    mb: Multibody,
    added_mass: Float[Array, "n n"],
    q: Float[Array, " n"],
    tip: Float[Array, "3"] | None = None,
) -> Pose:
    """The `Pose` at q (n,): one walk of the link frames, B(q) by the composite-rigid-body
    algorithm plus B_A (n, n), its unrolled Cholesky factor (no LAPACK), the CG ports and
    the tip port (tip: (3,) in the last link's frame [m], or None)."""
    frames = link_frames(mb, q)
    chain = chain_in_frames(mb, frames)
    inertia = composite_inertia(chain) + added_mass
    jac_cg = chain_point_jacobians(chain, range(mb.n_joints + 1), chain.cg)
    tip_point, tip_jac = None, None
    if tip is not None:
        body = mb.n_joints
        tip_point = point_in_frames(mb, frames, body, tip)
        tip_jac = chain_point_jacobians(chain, (body,), tip_point[None])[0]
    rot = rotation(q[3:6])
    return Pose(frames, chain, inertia, cholesky(inertia), rot, jac_cg, tip_point, tip_jac)


def kinematics(
    mb: Multibody,
    added_mass: Float[Array, "n n"],
    q: Float[Array, " n"],
    p: Float[Array, " n"],
    *,
    tip: Float[Array, "3"] | None = None,
    thruster_points: Float[Array, "m 3"] | None = None,
    momentum_rate: bool = True,
    at_pose: Pose | None = None,
    link_points: Float[Array, "k 3"] | None = None,
    link_axes: Float[Array, "k 3"] | None = None,
) -> Kinematics:
    """The port step at (q, p): ω, frames, B, f_p and every port, once.

    added_mass: (n, n) B_A, constant in body axes [kg, kg·m²].
    q, p: (n,) coordinates [m, rad] and quasi-momentum [kg·m/s, kg·m²/s].
    tip: (3,) the crane tip in the last link's frame [m] (None: no tip port).
    thruster_points: (m, 3) thruster positions on the hull, vessel body frame [m].
    momentum_rate (static): also f_p (the explicit right-hand side needs it; the stiff
        wire part of an IMEX split needs only ω and the tip).
    at_pose: the `pose` at this q (with the same tip) where the caller already has it.
    link_points, link_axes: (k, 3) a point and a unit direction on each crane link, in
        that link's frame (the wind's ports), or None.

    One walk of the link frames gives the `multibody.Chain`; B(q) is its composite-rigid-
    body inertia, ω = (B + B_A)⁻¹ p an unrolled Cholesky solve (no LAPACK, safe under
    vmap; differentiated as (B + B_A)⁻¹, `linalg.factored_spd_solve`), and f_p one
    Newton–Euler pass over the chain (`multibody.newton_euler_momentum_rate`: Kirchhoff's
    form on the vessel rows, ½ ωᵀ ∂B/∂q_j ω on the joint rows).
    """
    at = pose(mb, added_mass, q, tip) if at_pose is None else at_pose
    chain, rot = at.chain, at.rotation
    omega = factored_spd_solve(at.inertia, at.factor, p)
    f_p = newton_euler_momentum_rate(chain, omega, added_mass) if momentum_rate else None

    tip_port, tip_vel_n = None, None
    if tip is not None:
        vel = at.tip_jacobian[0:3] @ omega
        tip_port = Port(q[0:3] + rot @ at.tip_point, vel, at.tip_jacobian)
        tip_vel_n = rot @ vel

    thrusters = None
    if thruster_points is not None:
        thrusters = vessel_points(q, omega, rot, thruster_points)

    links, axes = None, None
    if link_points is not None:
        links, axes = link_ports(mb, at, q, omega, link_points, link_axes)

    return Kinematics(
        q=q,
        omega=omega,
        rotation=rot,
        inertia=at.inertia,
        momentum_rate=f_p,
        cg=at.cg,
        tip=tip_port,
        tip_velocity_ned=tip_vel_n,
        thrusters=thrusters,
        chain=chain,
        links=links,
        link_axes=axes,
    )


def link_ports(
    mb: Multibody,
    at: Pose,
    q: Float[Array, " n"],
    omega: Float[Array, " n"],
    points: Float[Array, "k 3"],
    axes: Float[Array, "k 3"],
) -> tuple[Port, Float[Array, "k 3"]]:
    """The `Port` batch (k, …) of one point on each crane link (points (k, 3), link i's in
    link i's frame [m]) and each link's direction `axes` (k, 3) in vessel body axes."""
    k = mb.n_joints
    frames = at.frames
    body_points = jnp.stack([frames[i].origin + frames[i].rotation @ points[i] for i in range(k)])
    body_axes = jnp.stack([frames[i].rotation @ axes[i] for i in range(k)])
    jac = chain_point_jacobians(at.chain, range(1, k + 1), body_points)
    vel = jnp.einsum("kij,j->ki", jac[:, 0:3], omega)
    return Port(q[None, 0:3] + body_points @ at.rotation.T, vel, jac), body_axes


def vessel_points(q, omega, rot, points: Float[Array, "m 3"]) -> Port:
    """Ports at `points` (m, 3) fixed on the hull (vessel body frame [m]): J = [I −[r]× 0]."""
    n = q.shape[0]
    points = jnp.asarray(points, dtype=float)
    m = points.shape[0]
    unit = jnp.broadcast_to(jnp.eye(6, n)[None], (m, 6, n))
    lin = unit[:, 0:3] + jnp.cross(unit[:, 3:6], points[:, :, None], axis=1)
    jac = jnp.concatenate([lin, unit[:, 3:6]], axis=1)
    vel = jnp.einsum("mij,j->mi", jac[:, 0:3], omega)
    return Port(q[None, 0:3] + points @ rot.T, vel, jac)


class Forces(eqx.Module):
    """Every subsystem's port force of one evaluation (before Jᵀ), named.

    gravity: (k + 1, 3) weight of each body at its CG, body axes [N].
    restoring: (6,) buoyancy at the vessel origin port, body axes [N, N·m].
    hydrodynamics: (6,) damping with current and the added-mass current correction.
    waves: (6,) first-order wave excitation.
    drift: (6,) second-order wave drift.
    thrusters: (m, 3) thrust at each thruster port, body axes [N].
    wire: (3,) the wire's force on the crane tip, NED [N] (zero without a wire).
    wire_feedforward: () share of the tip load's joint rows cancelled by the drives'
        load feed-forward (MODEL.md §10 note; 0 without a crane controller).
    drives: (k,) crane drive torques on the joint port [N·m or N].
    wind: (6,) the wind on the hull and superstructure at the vessel origin port, body axes.
    crane_wind: (k, 3) the wind on each crane link at its link port, body axes [N].
    """

    gravity: Float[Array, "b 3"]
    restoring: Float[Array, "6"]
    hydrodynamics: Float[Array, "6"]
    waves: Float[Array, "6"]
    drift: Float[Array, "6"]
    thrusters: Float[Array, "m 3"]
    wire: Float[Array, "3"]
    wire_feedforward: Float[Array, ""]
    drives: Float[Array, " k"]
    wind: Float[Array, "6"] | None = None
    crane_wind: Float[Array, "k 3"] | None = None


class QuasiForces(eqx.Module):
    """J_Pᵀ F_P of each subsystem (n,) each: what every subsystem did to ṗ (same names
    as `Forces`; `wire` already net of the drives' load feed-forward)."""

    gravity: Float[Array, " n"]
    restoring: Float[Array, " n"]
    hydrodynamics: Float[Array, " n"]
    waves: Float[Array, " n"]
    drift: Float[Array, " n"]
    thrusters: Float[Array, " n"]
    wire: Float[Array, " n"]
    drives: Float[Array, " n"]
    wind: Float[Array, " n"]
    crane_wind: Float[Array, " n"]

    def total(self) -> Float[Array, " n"]:
        """Σ of every contribution (n,), in a fixed order."""
        return (
            self.gravity
            + self.restoring
            + self.hydrodynamics
            + self.waves
            + self.drift
            + self.thrusters
            + self.wire
            + self.drives
            + self.wind
            + self.crane_wind
        )


def vessel_wrench(n: int, wrench: Float[Array, "6"]) -> Float[Array, " n"]:
    """J_Pᵀ of the vessel-origin port (J = [I₆ 0]): the wrench padded with zero joint rows."""
    return jnp.concatenate([wrench, jnp.zeros(n - 6)])


def point_forces(port: Port, force: Float[Array, "... 3"]) -> Float[Array, " n"]:
    """Σ J_Pᵀ [F; 0] over a `Port` (batch) for body-axes forces F (…, 3) [N]."""
    jac = port.jacobian[..., 0:3, :]
    return jnp.einsum("...in,...i->n", jac, force)


def tip_quasi_force(kin: Kinematics, force_ned: Float[Array, "3"], feedforward=0.0):
    """J_tipᵀ [Rᵀ F; 0] (n,) of an inertial force F [N] on the crane tip, with the share
    `feedforward` of its joint rows cancelled by the drives' load feed-forward."""
    tau = kin.tip.jacobian[0:3].T @ (kin.rotation.T @ force_ned)
    return tau.at[6:].multiply(1.0 - feedforward)


def quasi_forces(kin: Kinematics, forces: Forces) -> QuasiForces:
    """Every port force to its quasi-force J_Pᵀ F_P: the one place Jᵀ is applied."""
    n = kin.n
    wire = jnp.zeros(n)
    if kin.tip is not None:
        wire = tip_quasi_force(kin, forces.wire, forces.wire_feedforward)
    thrusters = jnp.zeros(n)
    if kin.thrusters is not None:
        thrusters = point_forces(kin.thrusters, forces.thrusters)
    return QuasiForces(
        gravity=jnp.einsum("bin,bi->n", kin.cg[:, 0:3, :], forces.gravity),
        restoring=vessel_wrench(n, forces.restoring),
        hydrodynamics=vessel_wrench(n, forces.hydrodynamics),
        waves=vessel_wrench(n, forces.waves),
        drift=vessel_wrench(n, forces.drift),
        thrusters=thrusters,
        wire=wire,
        drives=jnp.concatenate([jnp.zeros(6), forces.drives]),
        wind=jnp.zeros(n) if forces.wind is None else vessel_wrench(n, forces.wind),
        crane_wind=(
            jnp.zeros(n)
            if forces.crane_wind is None or kin.links is None
            else point_forces(kin.links, forces.crane_wind)
        ),
    )


def weights(mb: Multibody, kin: Kinematics, g) -> Float[Array, "b 3"]:
    """The weight m_i g of every body (k + 1, 3) at its CG, in vessel body axes [N]."""
    down_b = kin.rotation.T @ jnp.array([0.0, 0.0, 1.0])
    masses = jnp.stack([mb.body(i).mass for i in range(mb.n_joints + 1)])
    return masses[:, None] * g * down_b[None, :]
