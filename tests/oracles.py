"""Independent rigid-body computations for the tests: Pinocchio's CRBA and ABA.

The vessel is Pinocchio's free-flyer root (its velocity is the body-frame spatial velocity
[v_b, ω_b], exactly vesselsim's first six quasi-velocities), each link a revolute or
prismatic joint placed at its offset in the parent joint frame.
"""

import numpy as np
import pinocchio as pin

from vesselsim.kinematics import rotation


def pinocchio_model(mb):
    """A Pinocchio model of `mb` with no gravity (external forces come through tau)."""
    model = pin.Model()
    model.gravity = pin.Motion.Zero()

    def inertia(body):
        return pin.Inertia(float(body.mass), np.asarray(body.cg), np.asarray(body.inertia))

    parent = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "vessel")
    model.appendBodyToJoint(parent, inertia(mb.vessel), pin.SE3.Identity())
    for i, link in enumerate(mb.links):
        axis = np.asarray(link.axis)
        joint = (
            pin.JointModelRevoluteUnaligned(axis)
            if link.kind == "revolute"
            else pin.JointModelPrismaticUnaligned(axis)
        )
        placement = pin.SE3(np.eye(3), np.asarray(link.offset))
        parent = model.addJoint(parent, joint, placement, f"joint{i + 1}")
        model.appendBodyToJoint(parent, inertia(link.body), pin.SE3.Identity())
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
