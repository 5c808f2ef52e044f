"""The rigid multibody IC-field: vessel plus an open chain of k joints (MODEL.md §3–4).

Generalised coordinates q = [N, E, D, φ, θ, ψ, q1..qk] and quasi-velocities
ω = [u, v, w, p, q, r, q̇1..q̇k] (n = 6 + k). Body 0 is the vessel; body i ≥ 1 is link i.
Every velocity and force here is expressed in the vessel's body axes unless a name says
`_n` (inertial, NED).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from . import _validation as check
from .constants import GRAVITY
from .kinematics import alpha_transpose, axis_angle, beta, rotation, skew

JOINT_KINDS = ("revolute", "prismatic")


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
    """Return `q` as a float array of shape (n,), or raise ValueError."""
    q = jnp.asarray(q, dtype=float)
    check.check_shape(name, q, (mb.n,))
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
    out = []
    for i in range(mb.n_joints + 1):
        rot, origin = _body_pose(frames, i)
        out.append(point_jacobian_in_frames(mb, frames, i, origin + rot @ mb.body(i).cg))
    return out


def mass_matrix(mb: Multibody, q, frames=None, jacobians=None) -> Float[Array, "n n"]:
    """B(q) = Σ_i J_iᵀ blockdiag(m_i I₃, R_i I_i R_iᵀ) J_i, full and SPD (MODEL.md §3).

    `frames` and `jacobians` (from `link_frames` and `cg_jacobians` at q) are reused when
    given, so the port step computes the link frames once.
    """
    q = check_coordinates(mb, q)
    frames = link_frames(mb, q) if frames is None else frames
    jacobians = cg_jacobians(mb, q, frames) if jacobians is None else jacobians
    out = jnp.zeros((mb.n, mb.n))
    for i, jac in enumerate(jacobians):
        body = mb.body(i)
        rot = jnp.eye(3) if i == 0 else frames[i - 1].rotation
        jv, jw = jac[0:3], jac[3:6]
        out = out + body.mass * (jv.T @ jv) + jw.T @ (rot @ body.inertia @ rot.T) @ jw
    return out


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
    """ω̇ from ṗ = d(Bω)/dt: solves B ω̇ = ṗ − Ḃ ω, Ḃ taken along q̇ = βω."""
    qdot = beta(q) @ omega
    b_q, b_dot = jax.jvp(inertia, (q,), (qdot,))
    return jnp.linalg.solve(b_q, p_dot - b_dot @ omega)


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
