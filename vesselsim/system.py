"""The assembled model: the multibody IC-field with every subsystem attached by ports.

For now: vessel + crane, gravity on every body, and the hydrodynamics of MODEL.md §5–8.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .hydro.model import Environment, Hydrodynamics, hydro_quasi_force
from .multibody import Multibody, check_coordinates, gravity_quasi_force, mass_matrix
from .reference import (
    reference_crane_angles,
    reference_hydrodynamics,
    reference_multibody,
    reference_vessel,
)
from .simulate import Trajectory, simulate_multibody


class VesselModel(eqx.Module):
    """The vessel + crane multibody and the hydrodynamics of its hull."""

    multibody: Multibody
    hydro: Hydrodynamics

    @property
    def n(self) -> int:
        return self.multibody.n


class JointHold(eqx.Module):
    """Crane joints held by their drives: gravity compensation plus a PD spring to `reference`.

    τ_j = −g_j(q) − K (q_j − q_ref) − D q̇_j, with g_j the joint part of the weights'
    quasi-force, so the crane stands still on a vessel at rest. stiffness [N·m/rad],
    damping [N·m·s/rad], reference [rad]; each shape (k,).
    """

    stiffness: Float[Array, " k"]
    damping: Float[Array, " k"]
    reference: Float[Array, " k"]


def default_joint_hold(model: VesselModel, reference, natural_frequency=3.0) -> JointHold:
    """A critically damped hold at `natural_frequency` [rad/s] on each joint's own inertia."""
    mb = model.multibody
    reference = jnp.asarray(reference, dtype=float)
    q = jnp.zeros(mb.n).at[6:].set(reference)
    inertia = jnp.diag(mass_matrix(mb, q))[6:]
    return JointHold(natural_frequency**2 * inertia, 2.0 * natural_frequency * inertia, reference)


def joint_hold_force(mb: Multibody, hold: JointHold, q, omega, g) -> Float[Array, " n"]:
    """Quasi-force of the `JointHold` drives (zero on the vessel DOFs), shape (n,)."""
    weight = gravity_quasi_force(mb, q, g)[6:]
    tau = -weight - hold.stiffness * (q[6:] - hold.reference) - hold.damping * omega[6:]
    return jnp.zeros(mb.n).at[6:].set(tau)


def reference_model(crane: bool = True) -> VesselModel:
    """MODEL.md §12: the reference vessel, with its crane unless `crane=False` (k = 0)."""
    mb = reference_multibody() if crane else Multibody(reference_vessel())
    return VesselModel(mb, reference_hydrodynamics())


def free_floating_force(t, q, omega, args) -> Float[Array, " n"]:
    """`QuasiForce` of the free-floating vessel: args = (model, env, hold or None)."""
    model, env, hold = args
    tau = hydro_quasi_force(t, q, omega, (model.hydro, env))
    if hold is not None:
        tau = tau + joint_hold_force(model.multibody, hold, q, omega, model.hydro.g)
    return tau


def _hydrostatic_residual(model: VesselModel, q: Array) -> Array:
    """Net heave force and roll, pitch moments of weights and buoyancy at rest (3,)."""
    tau = gravity_quasi_force(model.multibody, q, model.hydro.g)
    zero = jnp.zeros(model.n)
    tau = tau + hydro_quasi_force(0.0, q, zero, (model.hydro, Environment()))
    return tau[2:5]


@eqx.filter_jit
def _equilibrium_newton(model: VesselModel, q_guess: Array) -> Array:
    def residual(x):
        return _hydrostatic_residual(model, q_guess.at[2:5].set(x))

    def step(x, _):
        return x - jnp.linalg.solve(jax.jacfwd(residual)(x), residual(x)), None

    x, _ = jax.lax.scan(step, q_guess[2:5], None, length=12)
    return q_guess.at[2:5].set(x)


def static_equilibrium(model: VesselModel, q_guess=None) -> Float[Array, " n"]:
    """Heave, roll and pitch at which weights and buoyancy balance in calm water.

    The other coordinates (position, heading, crane joints) are kept from `q_guess`
    (default: at the origin, heading 0, crane at its reference angles).
    """
    if q_guess is None:
        q_guess = jnp.zeros(model.n)
        if model.multibody.n_joints == 3:
            q_guess = q_guess.at[6:].set(reference_crane_angles())
    q_guess = check_coordinates(model.multibody, q_guess, "q_guess")
    q = _equilibrium_newton(model, q_guess)
    resid = np.asarray(_hydrostatic_residual(model, q))
    weight = float(model.hydro.rho * model.hydro.g * model.hydro.hull.displacement())
    if not np.all(np.isfinite(resid)) or np.max(np.abs(resid[0])) > 1e-6 * weight:
        raise RuntimeError(f"no hydrostatic equilibrium found: residual {resid.tolist()}")
    return q


def simulate_free_floating(
    model: VesselModel,
    env: Environment,
    ts,
    q0=None,
    omega0=None,
    hold: JointHold | None = None,
    **solver_options,
) -> Trajectory:
    """The vessel and crane in a sea state and current, with no thrusters.

    Starts by default at static equilibrium and at rest. `ts` [s] are the save times.
    Gravity acts on every body; buoyancy, damping, current, waves and drift on the hull;
    the added mass joins the inertia. The crane joints are held at their initial angles
    by `default_joint_hold` unless another `hold` is given. Returns a `Trajectory` (its
    kinetic energy includes the added mass).
    """
    q0 = static_equilibrium(model) if q0 is None else jnp.asarray(q0, dtype=float)
    omega0 = jnp.zeros(model.n) if omega0 is None else omega0
    if hold is None and model.multibody.n_joints > 0:
        hold = default_joint_hold(model, q0[6:])
    return simulate_multibody(
        model.multibody,
        q0,
        omega0,
        ts,
        free_floating_force,
        (model, env, hold),
        gravity=model.hydro.g,
        added_mass=model.hydro.added_mass_matrix(model.n),
        **solver_options,
    )
