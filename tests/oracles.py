"""Independent rigid-body computations for the tests.

Pinocchio's CRBA, ABA and RNEA: the vessel is Pinocchio's free-flyer root (its velocity is
the body-frame spatial velocity [v_b, ω_b], exactly vesselsim's first six
quasi-velocities), each link a revolute or prismatic joint placed at its offset in the
parent joint frame; for the vessel-fixed crane the vessel is Pinocchio's fixed world,
with gravity along its z (body z is down on the upright vessel).

And the previous, Jacobian-and-autodiff implementation of vesselsim's B(q), f_p and crane
model (B = Σ J_iᵀ M_i J_i from the loop-built point Jacobians, f_p and C_c ω_c by
differentiating that B), as a second reference for the recursive algorithms.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pinocchio as pin

import vesselsim as vs
from vesselsim.kinematics import rotation


def _inertia(body):
    return pin.Inertia(float(body.mass), np.asarray(body.cg), np.asarray(body.inertia))


def _add_chain(model, mb, parent):
    for i, link in enumerate(mb.links):
        axis = np.asarray(link.axis)
        joint = (
            pin.JointModelRevoluteUnaligned(axis)
            if link.kind == "revolute"
            else pin.JointModelPrismaticUnaligned(axis)
        )
        placement = pin.SE3(np.eye(3), np.asarray(link.offset))
        parent = model.addJoint(parent, joint, placement, f"joint{i + 1}")
        model.appendBodyToJoint(parent, _inertia(link.body), pin.SE3.Identity())


def pinocchio_model(mb):
    """A Pinocchio model of `mb` with no gravity (external forces come through tau)."""
    model = pin.Model()
    model.gravity = pin.Motion.Zero()
    parent = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "vessel")
    model.appendBodyToJoint(parent, _inertia(mb.vessel), pin.SE3.Identity())
    _add_chain(model, mb, parent)
    return model


def pinocchio_crane_model(mb, g):
    """The chain of `mb` on the vessel held fixed and upright: gravity g [m/s²] along +z."""
    model = pin.Model()
    model.gravity = pin.Motion(np.array([0.0, 0.0, g]), np.zeros(3))
    _add_chain(model, mb, 0)
    return model


def pinocchio_configuration(q):
    """vesselsim q = [r_n, Θ, q_e] → Pinocchio q = [r_n, quaternion (x, y, z, w), q_e]."""
    q = np.asarray(q)
    quat = pin.Quaternion(np.asarray(rotation(q[3:6])))
    return np.concatenate([q[0:3], quat.coeffs(), q[6:]])


def crba(model, q):
    """Joint-space inertia matrix, symmetrised (CRBA fills the upper triangle)."""
    data = model.createData()
    m = pin.crba(model, data, pinocchio_configuration(q))
    return np.triu(m) + np.triu(m, 1).T


def aba(model, q, omega, tau):
    """Forward dynamics: the time derivative of the quasi-velocities."""
    data = model.createData()
    return pin.aba(model, data, pinocchio_configuration(q), np.asarray(omega), np.asarray(tau))


def momentum_rate(model, q, omega):
    """f_p(q, ω) = Ḃ ω − nle(q, ω) (n,), no gravity.

    From ṗ = d(B ω)/dt = B ω̇ + Ḃ ω and Pinocchio's B ω̇ + nle = τ. In body axes B depends
    on the joints alone, so Ḃ ω = ∂(B(q) a)/∂q_joints q̇_joints at a = ω: the analytic
    derivative of the RNEA at zero velocity and acceleration a (q̇_joints = ω_joints).
    """
    data = model.createData()
    qp, omega = pinocchio_configuration(q), np.asarray(omega)
    nle = pin.nonLinearEffects(model, data, qp, omega).copy()
    dtau_dq, _, _ = pin.computeRNEADerivatives(model, data, qp, np.zeros_like(omega), omega)
    return np.asarray(dtau_dq)[:, 6:] @ omega[6:] - nle


def crane_rnea(model, q_c, omega_c):
    """τ (k,) of the fixed-base chain at rates ω_c, zero accelerations, with gravity."""
    data = model.createData()
    return pin.rnea(model, data, np.asarray(q_c), np.asarray(omega_c), np.zeros(len(q_c)))


def crane_gravity(model, q_c):
    """g_c (k,) of the fixed-base chain."""
    return pin.computeGeneralizedGravity(model, model.createData(), np.asarray(q_c)).copy()


def crane_crba(model, q_c):
    """B_c (k, k) of the fixed-base chain, symmetrised."""
    m = pin.crba(model, model.createData(), np.asarray(q_c))
    return np.triu(m) + np.triu(m, 1).T


# --- the previous implementation: Jacobian-built B and autodiff --------------------------


def _cg_jacobians(mb, q):
    """CG port Jacobians (6, n) from `point_jacobian` (the per-link loop, not the chain)."""
    return [vs.point_jacobian(mb, q, i, mb.body(i).cg) for i in range(mb.n_joints + 1)]


def jacobian_mass_matrix(mb, q):
    """B(q) = Σ_i J_iᵀ blockdiag(m_i I₃, R_i I_i R_iᵀ) J_i (MODEL.md §3 as written)."""
    q = jnp.asarray(q, dtype=float)
    frames = vs.multibody.link_frames(mb, q)
    out = jnp.zeros((mb.n, mb.n))
    for i, jac in enumerate(_cg_jacobians(mb, q)):
        body = mb.body(i)
        rot = jnp.eye(3) if i == 0 else frames[i - 1].rotation
        jv, jw = jac[0:3], jac[3:6]
        out = out + body.mass * (jv.T @ jv) + jw.T @ (rot @ body.inertia @ rot.T) @ jw
    return out


def autodiff_momentum_rate(mb, q, omega, added_mass=None):
    """f_p of B(q) + B_A by `vesselsim.multibody.momentum_rate` on `jacobian_mass_matrix`."""
    added = jnp.zeros((mb.n, mb.n)) if added_mass is None else jnp.asarray(added_mass)
    return vs.momentum_rate(
        lambda qq: jacobian_mass_matrix(mb, qq) + added,
        jnp.asarray(q, dtype=float),
        jnp.asarray(omega, dtype=float),
    )


def autodiff_crane_model(mb, q_c, omega_c, g):
    """(C_c ω_c, g_c) of the vessel-fixed crane: C_c ω_c = Ḃ_c ω_c − ∂T/∂q_c with B_c the
    joint block of `jacobian_mass_matrix`, g_c minus the joint rows of the weights'
    quasi-force on the loop-built CG Jacobians."""
    q_c, omega_c = jnp.asarray(q_c, dtype=float), jnp.asarray(omega_c, dtype=float)

    def block(x):
        return jacobian_mass_matrix(mb, jnp.concatenate([jnp.zeros(6), x]))[6:, 6:]

    _, b_dot = jax.jvp(block, (q_c,), (omega_c,))
    grad_t = jax.grad(lambda x: 0.5 * omega_c @ block(x) @ omega_c)(q_c)
    q = jnp.concatenate([jnp.zeros(6), q_c])
    down = jnp.array([0.0, 0.0, 1.0])
    weight = sum(
        jac[0:3].T @ (mb.body(i).mass * g * down) for i, jac in enumerate(_cg_jacobians(mb, q))
    )
    return b_dot @ omega_c - grad_t, -weight[6:]
