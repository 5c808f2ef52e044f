"""The assembled physical model: the multibody IC-field with every subsystem on its port.

Vessel + crane (gravity on every body), the hydrodynamics of MODEL.md §5–8 and, optionally,
the lumped wire and payload hanging from the crane tip (§11). The controllers live in
`closed_loop.py`.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from . import _validation as check
from .crane_wire import static_tip_force, tip_quasi_force
from .hydro.model import Environment, Hydrodynamics, hydro_quasi_force
from .multibody import Multibody, check_coordinates, gravity_quasi_force, mass_matrix
from .reference import (
    CRANE_TIP,
    reference_crane_angles,
    reference_hydrodynamics,
    reference_multibody,
    reference_vessel,
)
from .simulate import Trajectory, simulate_multibody
from .wire import WireParams, reference_wire


class VesselModel(eqx.Module):
    """The vessel + crane multibody, the hydrodynamics of its hull and the crane wire.

    wire: the wire and payload on the crane tip (`WireParams`), or None (no wire at all).
        Its `attached` leaf switches the load on (1) and off (0) inside one vmap batch.
    tip: (3,) the crane tip [m] in the frame of the last link (the wire's port).
    """

    multibody: Multibody
    hydro: Hydrodynamics
    wire: WireParams | None
    tip: Float[Array, "3"]

    def __init__(self, multibody, hydro, wire=None, tip=CRANE_TIP):
        self.multibody = multibody
        self.hydro = hydro
        if wire is not None:
            if not isinstance(wire, WireParams):
                raise ValueError(f"wire must be a WireParams or None, got {type(wire).__name__}")
            if multibody.n_joints == 0:
                raise ValueError("a wire needs a crane: the multibody has no joints")
        self.wire = wire
        self.tip = jnp.asarray(tip, dtype=float)
        check.check_shape("tip", self.tip, (3,))
        check.check_finite("tip", self.tip)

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


def reference_model(crane: bool = True, wire: bool | float = False) -> VesselModel:
    """MODEL.md §12: the reference vessel, with its crane unless `crane=False` (k = 0).

    wire: False for no wire; True (or an `attached` value in [0, 1]) adds the reference
    wire and 100 t payload (`reference_wire`). `wire=0.0` keeps the wire in the state but
    unloaded, so it batches with the loaded model.
    """
    mb = reference_multibody() if crane else Multibody(reference_vessel())
    wire_params = None
    if wire is not False:
        wire_params = reference_wire(attached=1.0 if wire is True else wire)
    return VesselModel(mb, reference_hydrodynamics(), wire_params)


def free_floating_force(t, q, omega, args) -> Float[Array, " n"]:
    """`QuasiForce` of the free-floating vessel: args = (model, env, hold or None)."""
    model, env, hold = args
    tau = hydro_quasi_force(t, q, omega, (model.hydro, env))
    if hold is not None:
        tau = tau + joint_hold_force(model.multibody, hold, q, omega, model.hydro.g)
    return tau


def _hydrostatic_residual(model: VesselModel, q: Array) -> Array:
    """Net heave force and roll, pitch moments of weights, buoyancy and the hanging wire (3,)."""
    mb, hydro = model.multibody, model.hydro
    tau = gravity_quasi_force(mb, q, hydro.g)
    zero = jnp.zeros(model.n)
    tau = tau + hydro_quasi_force(0.0, q, zero, (hydro, Environment()))
    if model.wire is not None:
        force = static_tip_force(model.wire, mb, model.tip, q, hydro.rho, hydro.g)
        tau = tau + tip_quasi_force(mb, model.tip, q, force)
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

    A wire hangs at rest from the tip and loads it with its net weight. The other
    coordinates (position, heading, crane joints) are kept from `q_guess` (default: at the
    origin, heading 0, crane at its reference angles).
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
