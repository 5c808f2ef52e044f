"""The rigid multibody IC-field: vessel plus an open chain of k joints (MODEL.md §3–4).

Generalised coordinates q = [N, E, D, φ, θ, ψ, q1..qk] and quasi-velocities
ω = [u, v, w, p, q, r, q̇1..q̇k] (n = 6 + k). Body 0 is the vessel; body i ≥ 1 is link i.
Every velocity and force here is expressed in the vessel's body axes unless a name says
`_n` (inertial, NED).

The recursive algorithms (`composite_inertia`, `newton_euler_momentum_rate`,
`fixed_base_bias`) use spatial vectors in vessel body axes about the vessel origin O:
a motion [v_O; ω] (v_O the velocity of the body point at O, [m/s, rad/s]) and a force or
momentum [f; n_O] (n_O about O), in that order, so a power is their dot product and the
vessel's spatial velocity is ω[0:6]. In these common axes no spatial transform is needed
between bodies, and on the serial chain the recursions are prefix sums (velocities, the
outward pass from the vessel to the tip) and suffix sums (composite inertias, momenta and
forces, the inward pass).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from . import validation as check
from .constants import GRAVITY
from .kinematics import alpha_transpose, axis_angle, beta, rotation, skew
from .linalg import spd_solve

JOINT_KINDS = ("revolute", "prismatic")
"""The joint kinds a `Link` may have: a rotation about, or a slide along, its joint axis."""


def _one_of_joint_kinds(name, kind, link) -> None:
    if kind not in JOINT_KINDS:
        raise ValueError(f"{name} must be one of {JOINT_KINDS}, got {kind!r}")


def _all_links(name, links, mb) -> None:
    for i, link in enumerate(links):
        if not isinstance(link, Link):
            raise ValueError(f"{name}[{i}] must be a Link, got {type(link).__name__}")


_BODY_CHECKS = {
    "mass": (check.shape(), "positive"),
    "cg": (check.shape(3), "finite"),
    "inertia": ("spd",),
}
_LINK_CHECKS = {
    "kind": (_one_of_joint_kinds,),
    "axis": ("nonzero_vector",),
    "offset": (check.shape(3), "finite"),
}
_MULTIBODY_CHECKS = {"links": (_all_links,)}


class RigidBody(eqx.Module):
    """A rigid body: mass [kg], CG [m] and inertia about the CG [kg·m²], in its own frame.

    `name` only labels error messages.
    """

    mass: Float[Array, ""] = eqx.field(converter=check.as_float)
    cg: Float[Array, "3"] = eqx.field(converter=check.as_float)
    inertia: Float[Array, "3 3"] = eqx.field(converter=check.as_float)
    name: str = eqx.field(static=True, default="body", kw_only=True)

    def __check_init__(self):
        check.check_fields(self, _BODY_CHECKS, prefix=f"{self.name}.")


class Link(eqx.Module):
    """One link of the open chain and the joint that carries it.

    The joint sits at `offset` [m] in the parent frame (the vessel body frame for link 1)
    and turns about (revolute) or slides along (prismatic) the unit `axis`, given in the
    parent frame. At q_i = 0 the link frame is the parent frame translated to the joint.
    `body` holds the link's mass, its CG in the link frame and its inertia about the CG in
    link axes; its name labels the link's error messages.
    """

    kind: str = eqx.field(static=True)
    axis: Float[Array, "3"]
    offset: Float[Array, "3"] = eqx.field(converter=check.as_float)
    body: RigidBody

    def __init__(self, kind: str, axis, offset, mass, cg, inertia, *, name: str = "link"):
        self.kind = kind
        # A zero axis would be NaN once normalised: it is checked before.
        axis = check.as_float(axis)
        check.check_value(f"{name}.axis", axis, _LINK_CHECKS["axis"])
        self.axis = axis / jnp.linalg.norm(axis)
        self.offset = offset
        self.body = RigidBody(mass, cg, inertia, name=name)

    def __check_init__(self):
        check.check_fields(self, _LINK_CHECKS, prefix=f"{self.body.name}.")


class Multibody(eqx.Module):
    """The vessel and its chain of links, as one rigid multibody system (MODEL.md §3)."""

    vessel: RigidBody
    links: tuple[Link, ...] = eqx.field(converter=tuple, default=())

    def __check_init__(self):
        check.check_fields(self, _MULTIBODY_CHECKS)

    @property
    def n_joints(self) -> int:
        """k, the number of joints."""
        return len(self.links)

    @property
    def n(self) -> int:
        """n = 6 + k, the number of generalised coordinates."""
        return 6 + len(self.links)

    def body(self, index: int) -> RigidBody:
        """Body `index`: 0 is the vessel, i ≥ 1 is link i."""
        return self.vessel if index == 0 else self.links[index - 1].body


class Frame(NamedTuple):
    """Pose of link i in vessel body axes, with its joint axis and joint point."""

    rotation: Float[Array, "3 3"]  # link axes → vessel body axes
    origin: Float[Array, "3"]  # link-frame origin, vessel body frame [m]
    axis: Float[Array, "3"]  # joint axis e_i, vessel body axes (unit)
    joint_point: Float[Array, "3"]  # a point on the joint axis, vessel body frame [m]


def check_coordinates(mb: Multibody, q, name: str = "q") -> Array:
    """Return `q` as a float array of shape (n,) with finite entries, or raise ValueError
    (the finiteness check only on concrete values, not on tracers)."""
    q = jnp.asarray(q, dtype=float)
    check.check_shape(name, q, (mb.n,))
    check.check_finite(name, q)
    return q


def link_frames(mb: Multibody, q: Float[Array, " n"]) -> list[Frame]:
    """Frames of links 1..k in vessel body axes at joint coordinates q[6:]."""
    rot = jnp.eye(3)
    origin = jnp.zeros(3)
    frames = []
    for i, link in enumerate(mb.links):
        joint_point = origin + rot @ link.offset
        axis = rot @ link.axis
        if link.kind == "revolute":
            rot = rot @ axis_angle(link.axis, q[6 + i])
            origin = joint_point
        else:
            origin = joint_point + axis * q[6 + i]
        frames.append(Frame(rot, origin, axis, joint_point))
    return frames


def _body_pose(frames, body: int):
    if body == 0:
        return jnp.eye(3), jnp.zeros(3)
    return frames[body - 1].rotation, frames[body - 1].origin


def point_jacobian_in_frames(mb: Multibody, frames, body: int, r: Float[Array, "3"]) -> Array:
    """J_P (6, n) for the point at r (vessel body frame [m]) fixed on `body`, from the
    link `frames` of `link_frames` (the port step computes them once)."""
    lin = [jnp.eye(3), -skew(r)]
    ang = [jnp.zeros((3, 3)), jnp.eye(3)]
    for p, link in enumerate(mb.links):
        f = frames[p]
        if p < body and link.kind == "revolute":
            lin.append(jnp.cross(f.axis, r - f.joint_point)[:, None])
            ang.append(f.axis[:, None])
        elif p < body:
            lin.append(f.axis[:, None])
            ang.append(jnp.zeros((3, 1)))
        else:
            lin.append(jnp.zeros((3, 1)))
            ang.append(jnp.zeros((3, 1)))
    return jnp.concatenate([jnp.concatenate(lin, axis=1), jnp.concatenate(ang, axis=1)], axis=0)


def _check_body(mb: Multibody, body: int) -> None:
    if not isinstance(body, int) or not 0 <= body <= mb.n_joints:
        raise ValueError(f"body must be an int in [0, {mb.n_joints}], got {body!r}")


def point_in_frames(mb: Multibody, frames, body: int, point) -> Float[Array, "3"]:
    """Position [m] in the vessel body frame of `point` (given in `body`'s frame), from
    the link `frames` of `link_frames`."""
    _check_body(mb, body)
    rot, origin = _body_pose(frames, body)
    return origin + rot @ jnp.asarray(point, dtype=float)


def point_in_vessel_frame(mb: Multibody, q, body: int, point) -> Float[Array, "3"]:
    """Position [m] in the vessel body frame of `point` (given in `body`'s frame)."""
    return point_in_frames(mb, link_frames(mb, q), body, point)


def point_position(mb: Multibody, q, body: int, point) -> Float[Array, "3"]:
    """Inertial (NED) position [m] of `point`, given in the frame of `body`."""
    q = check_coordinates(mb, q)
    r_b = point_in_vessel_frame(mb, q, body, point)
    return q[0:3] + rotation(q[3:6]) @ r_b


def point_jacobian(mb: Multibody, q, body: int, point) -> Float[Array, "6 n"]:
    """Port Jacobian J_P(q) of a point on `body` (MODEL.md §4).

    `J_P ω` is [linear velocity of the point; angular velocity of the body], both
    inertial velocities expressed in vessel body axes [m/s, rad/s].
    """
    q = check_coordinates(mb, q)
    _check_body(mb, body)
    frames = link_frames(mb, q)
    rot, origin = _body_pose(frames, body)
    return point_jacobian_in_frames(
        mb, frames, body, origin + rot @ jnp.asarray(point, dtype=float)
    )


def point_velocity(mb: Multibody, q, omega, body: int, point) -> Float[Array, "6"]:
    """Port velocity ν_P = J_P(q) ω of a point on `body`, in vessel body axes."""
    omega = check_coordinates(mb, omega, "omega")
    return point_jacobian(mb, q, body, point) @ omega


def point_quasi_force(mb: Multibody, q, body: int, point, force=None, torque=None) -> Array:
    """Quasi-force J_Pᵀ [F; M] of a force F [N] at `point` and a torque M [N·m] on `body`.

    F and M are in vessel body axes; rotate inertial forces first with
    `inertial_to_body`. Returns shape (n,).
    """
    wrench = jnp.concatenate(
        [
            jnp.zeros(3) if force is None else jnp.asarray(force, dtype=float),
            jnp.zeros(3) if torque is None else jnp.asarray(torque, dtype=float),
        ]
    )
    return point_jacobian(mb, q, body, point).T @ wrench


def inertial_to_body(q, vector_n: Float[Array, "3"]) -> Float[Array, "3"]:
    """Rotate an inertial (NED) vector into vessel body axes: Rᵀ(Θ) v_n."""
    return rotation(jnp.asarray(q)[3:6]).T @ vector_n


def cg_jacobians(mb: Multibody, q: Float[Array, " n"], frames=None) -> list[Array]:
    """Port Jacobians (6, n) of every body's CG, vessel first (`frames`: from `link_frames`
    at q, to reuse them)."""
    frames = link_frames(mb, q) if frames is None else frames
    chain = chain_in_frames(mb, frames)
    return list(chain_point_jacobians(chain, range(mb.n_joints + 1), chain.cg))


class SpatialInertia(NamedTuple):
    """Rigid-body inertias in vessel body axes about the vessel origin O (leading axes batch).

    As the 6×6 map from a motion [v_O; ω] to a momentum [f; n_O] it is
    [[m I₃, −[m c]×], [[m c]×, I_O]].
    """

    mass: Float[Array, "..."]  # m [kg]
    moment: Float[Array, "... 3"]  # first moment m c [kg·m], c the CG in the vessel frame
    rotational: Float[Array, "... 3 3"]  # I_O = I_c + m([c]×)ᵀ[c]× about O [kg·m²]


class Chain(NamedTuple):
    """The multibody at joint coordinates q[6:], in vessel body axes about the vessel origin.

    subspace: (k, 6) joint motion subspaces S_j, the spatial motion of link j per unit
        joint rate: [a_j × e_j; e_j] (revolute about e_j through a_j) or [e_j; 0]
        (prismatic), [m/s, rad/s per rad/s or m/s]. S_j is fixed in link j − 1.
    bodies: the `SpatialInertia` of every body, leading axis k + 1, vessel first.
    cg: (k + 1, 3) every body's CG in the vessel frame [m], vessel first.
    """

    subspace: Float[Array, "k 6"]
    bodies: SpatialInertia
    cg: Float[Array, "b 3"]


def chain_in_frames(mb: Multibody, frames) -> Chain:
    """The `Chain` of `mb` from the link `frames` of `link_frames` (no other walk of q)."""
    k = mb.n_joints
    bodies = [mb.body(i) for i in range(k + 1)]
    rot = jnp.stack([jnp.eye(3)] + [f.rotation for f in frames])
    origin = jnp.stack([jnp.zeros(3)] + [f.origin for f in frames])
    mass = jnp.stack([b.mass for b in bodies])
    cg = origin + jnp.einsum("bij,bj->bi", rot, jnp.stack([b.cg for b in bodies]))
    inertia_cg = jnp.einsum("bij,bjk,blk->bil", rot, jnp.stack([b.inertia for b in bodies]), rot)
    # Parallel axes: I_O = I_c + m(|c|² I₃ − c cᵀ).
    square = jnp.sum(cg * cg, axis=1)[:, None, None]
    shift = square * jnp.eye(3)[None] - cg[:, :, None] * cg[:, None, :]
    inertia = SpatialInertia(mass, mass[:, None] * cg, inertia_cg + mass[:, None, None] * shift)
    if k == 0:
        return Chain(jnp.zeros((0, 6)), inertia, cg)
    axis = jnp.stack([f.axis for f in frames])
    point = jnp.stack([f.joint_point for f in frames])
    revolute = np.array([link.kind == "revolute" for link in mb.links])[:, None]
    lin = jnp.where(revolute, jnp.cross(point, axis), axis)
    ang = jnp.where(revolute, axis, 0.0)
    return Chain(jnp.concatenate([lin, ang], axis=1), inertia, cg)


def _point_velocity_maps(motion: Float[Array, "m 6 n"], r: Float[Array, "m 3"]) -> Array:
    """[v_P; ω] (m, 6, n) of points r (m, 3) from spatial motions [v_O; ω] (m, 6, n)."""
    lin = motion[:, 0:3] + jnp.cross(motion[:, 3:6], r[:, :, None], axis=1)
    return jnp.concatenate([lin, motion[:, 3:6]], axis=1)


def chain_point_jacobians(chain: Chain, bodies, points: Float[Array, "m 3"]) -> Array:
    """Port Jacobians J_P (m, 6, n) of points (m, 3) in the vessel frame [m], point i fixed
    on body `bodies[i]` (static ints, 0 the vessel): as `point_jacobian`, from the chain.

    Column j of the vessel's six is the unit motion e_j, of joint j the motion subspace
    S_j where the joint moves the body (j ≤ body), zero elsewhere; each is then seen at
    the point (v_P = v_O + ω × r).
    """
    k = chain.subspace.shape[0]
    bodies = np.asarray(list(bodies), dtype=int)
    moves = np.arange(k)[None, :] < bodies[:, None]  # (m, k)
    joints = jnp.where(moves[:, None, :], chain.subspace.T[None], 0.0)
    vessel = jnp.broadcast_to(jnp.eye(6)[None], (len(bodies), 6, 6))
    return _point_velocity_maps(jnp.concatenate([vessel, joints], axis=2), points)


def _inertia_times(inertia: SpatialInertia, motion: Float[Array, "... 6"]) -> Array:
    """The momentum I V (…, 6) of spatial inertias (…) moving with V (…, 6)."""
    v, w = motion[..., 0:3], motion[..., 3:6]
    lin = inertia.mass[..., None] * v - jnp.cross(inertia.moment, w)
    ang = jnp.cross(inertia.moment, v) + jnp.einsum("...ij,...j->...i", inertia.rotational, w)
    return jnp.concatenate([lin, ang], axis=-1)


def _inertia_matrix(inertia: SpatialInertia) -> Float[Array, "6 6"]:
    """One `SpatialInertia` as its 6×6 matrix on [v_O; ω]."""
    h = skew(inertia.moment)
    top = jnp.concatenate([inertia.mass * jnp.eye(3), -h], axis=1)
    return jnp.concatenate([top, jnp.concatenate([h, inertia.rotational], axis=1)], axis=0)


def _cross_motion(a: Float[Array, "... 6"], b: Float[Array, "... 6"]) -> Array:
    """a ×̂ b of spatial motions: the rate of a motion b fixed in a body moving with a."""
    v, w = a[..., 0:3], a[..., 3:6]
    bv, bw = b[..., 0:3], b[..., 3:6]
    return jnp.concatenate([jnp.cross(w, bv) + jnp.cross(v, bw), jnp.cross(w, bw)], axis=-1)


def _cross_force(a: Float[Array, "... 6"], f: Float[Array, "... 6"]) -> Array:
    """a ×* f = −(a ×̂)ᵀ f: the rate of a force or momentum f carried by the motion a."""
    v, w = a[..., 0:3], a[..., 3:6]
    fl, fa = f[..., 0:3], f[..., 3:6]
    return jnp.concatenate([jnp.cross(w, fl), jnp.cross(w, fa) + jnp.cross(v, fl)], axis=-1)


def _subtree_sums(x: Array) -> Array:
    """Σ_{l ≥ i} x_l for every i along the leading (body) axis: a subtree's total."""
    return jax.lax.cumsum(x, axis=0, reverse=True)


def composite_inertia(chain: Chain) -> Float[Array, "n n"]:
    """B(q) (n, n) by the composite-rigid-body algorithm, in vessel body axes [kg, kg·m²].

    With the subtree inertias I^c_i = Σ_{l ≥ i} I_l and F_j = I^c_j S_j: the vessel block
    is I^c_0, the vessel–joint columns F_j, and B_ij = S_iᵀ F_max(i,j) between joints.
    Equal to Σ_i J_iᵀ blockdiag(m_i I₃, R_i I_i R_iᵀ) J_i (MODEL.md §3).
    """
    subtree = SpatialInertia(*(_subtree_sums(x) for x in chain.bodies))
    s = chain.subspace
    force = _inertia_times(SpatialInertia(*(x[1:] for x in subtree)), s)  # F_j (k, 6)
    vessel = _inertia_matrix(SpatialInertia(*(x[0] for x in subtree)))
    gram = s @ force.T  # S_iᵀ F_j: the joint block's upper triangle (i ≤ j)
    joints = jnp.triu(gram) + jnp.triu(gram, 1).T
    return jnp.concatenate(
        [jnp.concatenate([vessel, force.T], axis=1), jnp.concatenate([force, joints], axis=1)],
        axis=0,
    )


def newton_euler_momentum_rate(
    chain: Chain, omega: Float[Array, " n"], added_mass: Float[Array, "n n"] | None = None
) -> Float[Array, " n"]:
    """f_p(q, ω) (n,) of the inertia B(q) + B_A from one Newton–Euler pass (MODEL.md §4).

    Outward, the spatial velocities V_0 = ω[0:6] and V_j = V_{j−1} + S_j q̇_j; inward, the
    subtree momenta H_j = Σ_{l ≥ j} I_l V_l. In quasi-coordinates with a body-axes
    base (B depends on the joints alone):

        vessel rows  −V_0 ×* p_v:  ṗ_lin = p_lin × ω_b,  ṗ_ang = p_ang × ω_b + p_lin × v_b,
        joint rows   ∂T/∂q_j = ½ ωᵀ (∂B/∂q_j) ω = H_jᵀ (V_{j−1} ×̂ S_j),

    p_v = H_0 + (B_A ω)[0:6] the vessel rows of p = (B + B_A) ω [kg·m/s, kg·m²/s]. The
    joint row is the power of Ṡ_j = V_{j−1} ×̂ S_j (S_j is carried by link j − 1) against
    the momentum of everything the joint moves. B_A (n, n) is constant in body axes (None:
    none), so it adds to p_v and to nothing else. Units: N, N·m (joint rows N·m or N).
    """
    s = chain.subspace
    motion = s * omega[6:, None]
    velocity = omega[None, 0:6] + jnp.concatenate([jnp.zeros((1, 6)), jnp.cumsum(motion, axis=0)])
    momentum = _subtree_sums(_inertia_times(chain.bodies, velocity))
    p_v = momentum[0] if added_mass is None else momentum[0] + added_mass[0:6] @ omega
    joints = jnp.sum(momentum[1:] * _cross_motion(velocity[:-1], s), axis=1)
    return jnp.concatenate([-_cross_force(omega[0:6], p_v), joints])


def fixed_base_bias(
    chain: Chain, omega_c: Float[Array, " k"], g=GRAVITY
) -> tuple[Float[Array, " k"], Float[Array, " k"]]:
    """(C_c ω_c, g_c), each (k,): the joint torques [N·m or N] of the crane on a vessel held
    fixed and upright, at joint rates `omega_c` (k,) and zero joint accelerations.

    The Newton–Euler pass of the fixed-base chain: V_j = Σ_{m ≤ j} S_m q̇_m and
    A_j = Σ_{m ≤ j} V_m ×̂ S_m q̇_m outward, f_l = I_l A_l + V_l ×* I_l V_l and
    C_c ω_c = S_jᵀ Σ_{l ≥ j} f_l inward. Gravity is a base accelerating up at g
    [m/s²] (body z is down on the upright vessel): g_c = S_jᵀ I^c_j [0, 0, −g, 0, 0, 0],
    which needs only the subtree masses and first moments. C_c ω_c + g_c is the whole
    Newton–Euler pass with gravity, and g_c = ∂V/∂q_c.
    """
    s = chain.subspace
    links = SpatialInertia(*(x[1:] for x in chain.bodies))
    motion = s * omega_c[:, None]
    velocity = jnp.cumsum(motion, axis=0)
    acceleration = jnp.cumsum(_cross_motion(velocity, motion), axis=0)
    force = _inertia_times(links, acceleration) + _cross_force(
        velocity, _inertia_times(links, velocity)
    )
    coriolis = jnp.sum(s * _subtree_sums(force), axis=1)
    up = (g * jnp.array([0.0, 0.0, -1.0]))[None, :]
    mass, moment = _subtree_sums(links.mass), _subtree_sums(links.moment)
    weight = jnp.concatenate([mass[:, None] * up, jnp.cross(moment, up)], axis=1)
    return coriolis, jnp.sum(s * weight, axis=1)


def mass_matrix(mb: Multibody, q, frames=None, jacobians=None) -> Float[Array, "n n"]:
    """B(q) = Σ_i J_iᵀ blockdiag(m_i I₃, R_i I_i R_iᵀ) J_i (n, n), full and SPD (MODEL.md §3),
    by the composite-rigid-body algorithm (`composite_inertia`).

    `frames` (from `link_frames` at q) is reused when given, so the port step computes the
    link frames once. `jacobians` (the CG Jacobians of `cg_jacobians`) is accepted for
    callers that pass it; the recursion does not need it.
    """
    q = check_coordinates(mb, q)
    frames = link_frames(mb, q) if frames is None else frames
    return composite_inertia(chain_in_frames(mb, frames))


def kinetic_energy(mb: Multibody, q, omega) -> Float[Array, ""]:
    """T = ½ ωᵀ B(q) ω [J]."""
    omega = check_coordinates(mb, omega, "omega")
    return 0.5 * omega @ mass_matrix(mb, q) @ omega


def momentum_rate(
    inertia: Callable[[Array], Array], q: Float[Array, " n"], omega: Float[Array, " n"]
) -> Float[Array, " n"]:
    """f_p(q, ω), the free rate of quasi-momentum for the IC-field `inertia(q)` (MODEL.md §4).

    f_p = (d/dt βᵀ)|_(q̇=βω) α p + βᵀ ∂/∂q[½ q̇ᵀ α B αᵀ q̇]|_(q̇=βω fixed), with p = B ω.
    `inertia` maps q to the (n, n) inertia matrix, e.g. B(q) or B(q) + B_A, so the
    Coriolis terms of whatever inertia it holds (rigid and added mass) appear.
    """
    p = inertia(q) @ omega
    beta_q = beta(q)
    qdot = beta_q @ omega
    p_conj = alpha_transpose(q).T @ p  # momentum conjugate to q

    _, dbeta_t = jax.jvp(lambda qq: beta(qq).T @ p_conj, (q,), (qdot,))

    def lagrangian(qq):
        w = alpha_transpose(qq) @ qdot
        return 0.5 * w @ inertia(qq) @ w

    return dbeta_t + beta_q.T @ jax.grad(lagrangian)(q)


def acceleration_from_momentum_rate(
    inertia: Callable[[Array], Array], q, omega, p_dot
) -> Float[Array, " n"]:
    """ω̇ from ṗ = d(Bω)/dt: solves B ω̇ = ṗ − Ḃ ω, Ḃ taken along q̇ = βω.

    The solve is an unrolled Cholesky (`linalg.spd_solve`): B is SPD, and batched LAPACK
    under vmap can deadlock the CPU runtime.
    """
    qdot = beta(q) @ omega
    b_q, b_dot = jax.jvp(inertia, (q,), (qdot,))
    return spd_solve(b_q, p_dot - b_dot @ omega)


def quasi_acceleration(mb: Multibody, q, omega, tau) -> Float[Array, " n"]:
    """ω̇ of the multibody under quasi-forces `tau` (n,), no gravity unless tau holds it.

    tau is [body-frame force on the vessel (3) N, body-frame torque about the vessel
    origin (3) N·m, joint torques or forces (k)] (MODEL.md §2, the βᵀτ term).
    """
    q = check_coordinates(mb, q)
    omega = check_coordinates(mb, omega, "omega")
    tau = check_coordinates(mb, tau, "tau")

    def inertia(qq):
        return mass_matrix(mb, qq)

    p_dot = momentum_rate(inertia, q, omega) + tau
    return acceleration_from_momentum_rate(inertia, q, omega, p_dot)


def gravity_quasi_force(mb: Multibody, q, g=GRAVITY, jacobians=None) -> Float[Array, " n"]:
    """Quasi-force of the weights [0, 0, m_i g] (NED) at every CG, through the ports (§5).

    `jacobians`: the CG port Jacobians at q (`cg_jacobians`), reused when given.
    """
    q = check_coordinates(mb, q)
    down_b = inertial_to_body(q, jnp.array([0.0, 0.0, 1.0]))
    jacobians = cg_jacobians(mb, q) if jacobians is None else jacobians
    total = jnp.zeros(mb.n)
    for i, jac in enumerate(jacobians):
        total = total + jac[0:3].T @ (mb.body(i).mass * g * down_b)
    return total


def inertial_momentum(mb: Multibody, q, omega) -> tuple[Array, Array]:
    """Inertial linear momentum [kg·m/s] and angular momentum about the NED origin [kg·m²/s].

    p = B ω holds the body-axes linear momentum (first 3) and angular momentum about the
    vessel origin (next 3) of the whole system.
    """
    p = mass_matrix(mb, q) @ omega
    rot = rotation(q[3:6])
    lin_n = rot @ p[0:3]
    return lin_n, rot @ p[3:6] + jnp.cross(q[0:3], lin_n)


def cylinder_inertia(mass: float, length: float, radius: float, axis: int) -> np.ndarray:
    """Inertia [kg·m²] about the CG of a solid cylinder whose long axis is `axis` (0, 1, 2)."""
    transverse = mass * (3.0 * radius**2 + length**2) / 12.0
    inertia = np.full(3, transverse)
    inertia[axis] = 0.5 * mass * radius**2
    return np.diag(inertia)
