"""IMEX stepping of the closed loop with a small, structured implicit block (`WireIMEX`).

What is stiff in the closed loop, and nothing else, is implicit (the split is defined
once, in `vesselsim.system`: `system.stiff_terms`, `system.STIFF_BLOCKS`; this module
evaluates those terms at its stages' port velocities and solves for them):

- the wire: its element forces (k_w ≈ 2.5e7 N/m on nodes of ≈ 10² kg, over-damped) give
  real eigenvalues down to −10⁴ s⁻¹, and they act on the crane tip, whose effective mass
  along the wire is ≈ 10³ kg;
- the crane drives' rate feedback −K_d q̇_c (`system.joint_damping`), a real eigenvalue
  near −21 s⁻¹ on the floating vessel;
- each thruster's local loop (ω_p, u_a, z): −25 s⁻¹ from the duct flow of a working
  thruster (`system.thruster_local_derivative`).

The rest of the model (hull, waves, drift, DP, observer, gravity, f_p) is below ≈ 6 s⁻¹
and explicit. An additive Runge–Kutta scheme (Kennedy & Carpenter's ARK, the tableaus of
`diffrax.KenCarp3/4/5`) evaluates the explicit part at every stage and solves, at each
implicit stage, only for:

- the block's port velocities u = Γ p (`PortCoupling`): the crane tip's NED velocity and
  the joint rates. Their forces φ (the wire's pull on the tip, −K_d u_j) enter ṗ as Σ φ,
  so u = Γ z_p + hγ W φ with the port mobility W = Γ Σ. No implicit term moves q, so the
  tip's position and Γ, Σ are known at each stage;
- the wire node velocities V_1..V_N (positions X = z_X + hγ V);
- each thruster's (ω_p, u_a, z), whose inflow follows the vessel velocity Γ_T p.

Each element force depends on its own end-to-end vector and relative velocity, so the
Jacobian over (u, V) is block-tridiagonal: a port block, then 3 × 3 node blocks, from one
`jax.jacfwd` of the per-element law (`wire.element_pull`, vmapped over elements), factored
by block Thomas with closed-form inverses (no LAPACK) and inverted by one block-Thomas
sweep over the identity's columns, so that each chord iteration is one matrix–vector
product (a sweep per iteration is a chain of 4N dependent 3 × 3 products; the inverse
made the step 6–8 % faster, timed against the sweeps in one process). The thrusters'
blocks are their own 3 × 3. The wire's is built at each stage's guess and used in a fixed
number of chord iterations; the thrusters' is rebuilt at each iteration (Newton: nine
JVPs of a small function). A matrix kept from the guess contracted by only ~0.1 an
iteration where a thruster works near its torque limit, and those stages failed to
converge in the unloaded case's crane moves: 6608 steps for the unloaded case study
where Newton on the thrusters takes 6197, and 12 144 → 11 972 loaded, at no measurable
cost per step. A stage whose estimated remaining error (from the observed contraction)
is not small rejects the step, as diffrax's implicit solvers do.

Each stage's first guess is the previous stage's solution: the wire sits on its slow
manifold, so its node velocities move little from stage to stage, where the previous
stage's implicit rate (huge for a stiff node) extrapolated over hγ was off by metres per
second and held the chord iterations to steps below 0.25 s.

The error norm weighs each quantity on its own scale (`ErrorScale`): metres, radians,
velocities, N·s of thrust integral are not one scale; the momentum is judged by the
velocity error it makes; positions and angles get no relative part (their size is where
the frame's origin is); the run's accumulated outputs (energy, saturated time) do not
steer the step.

The tableau is KenCarp5's by default. On 600 s of the loaded case study against this
solver at rtol = atol = 1e-7, at rtol = atol = 1e-4: KenCarp4 took 2648 steps with a
roll error of 1.0e-4° and a heading error of 4.0e-5°; KenCarp5 3140 steps with 9.8e-6°
and 2.3e-6°, in less wall time than KenCarp4 needs (4191 steps at 3e-5) for the same roll
error.
"""

from __future__ import annotations

import dataclasses
from typing import ClassVar

import diffrax
import equinox as eqx
import jax
import jax.flatten_util
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .linalg import cholesky_solve, inv3, inv_small
from .step_control import SaveTimeSteps
from .system import (
    ClosedLoop,
    ClosedLoopState,
    StiffPorts,
    StiffTerms,
    closed_loop_explicit_field,
    closed_loop_pose,
    dp_command,
    joint_damping,
    load_feedforward,
    stage_loop,
    stiff_port_terms,
    stiff_state_rates,
    stiff_terms,
    thruster_rates,
    thruster_states,
)
from .wire import WireState, elastic_loads, element_pull

_ARK = {
    "KenCarp3": (diffrax.KenCarp3, 3),
    "KenCarp4": (diffrax.KenCarp4, 4),
    "KenCarp5": (diffrax.KenCarp5, 5),
}


class PortCoupling(eqx.Module):
    """The ports the implicit block acts through, at one pose q.

    The block's port velocities u = Γ p are the crane tip's NED velocity (3, with a wire)
    followed by the joint rates (k); its port forces φ = [F, τ_d] (the wire's force on the
    tip, NED [N], and the drives' rate feedback τ_d = −K_d u_j [N·m]) enter ṗ as Σ φ.

    tip_position: (3,) NED [m], or None without a wire.
    to_velocity: Γ (m0, n), m0 = 3 + k with a wire, k without.
    to_quasi: Σ (n, m0); the tip columns carry the drives' load feed-forward (their joint
        rows are scaled by 1 − feed-forward).
    """

    tip_position: Float[Array, "3"] | None
    to_velocity: Float[Array, "m n"]
    to_quasi: Float[Array, "n m"]
    inflow: Float[Array, "t n"]  # Γ_T: each thruster's axial speed is Γ_T p + inflow_offset
    inflow_offset: Float[Array, " t"]  # −d_iᵀ Rᵀ V_c [m/s]
    inertia_factor: Float[Array, "n n"]  # Cholesky factor L of B(q) + B_A

    @property
    def mobility(self) -> Float[Array, "m m"]:
        """W = Γ Σ: port velocity change per unit port impulse [1/kg, 1/(kg·m²)]."""
        return self.to_velocity @ self.to_quasi

    def thruster_inflow(self, p: Float[Array, " n"]) -> Float[Array, " t"]:
        """u_T = Γ_T p + offset (t,) [m/s]: each thruster's axial speed at momentum p."""
        return self.inflow @ p + self.inflow_offset

    def stiff_ports(self, u: Float[Array, " m"], inflow=None) -> StiffPorts:
        """The `system.StiffPorts` of port velocities u (m0,) (tip, then joints) and the
        thrusters' inflows (t,) (None where not yet known)."""
        if self.tip_position is None:
            return StiffPorts(None, None, u, inflow)
        return StiffPorts(self.tip_position, u[0:3], u[3:], inflow)


def port_coupling(loop: ClosedLoop, q: Float[Array, " n"], at_pose=None) -> PortCoupling:
    """`PortCoupling` of the plant at pose q (n,) (at_pose: its `closed_loop_pose`, where
    the caller already has it)."""
    plant = loop.plant
    k = plant.multibody.n_joints
    n = q.shape[0]
    at = closed_loop_pose(loop, q) if at_pose is None else at_pose
    joints = jnp.zeros((n, k)).at[6:].set(jnp.eye(k))
    force_map, tip = joints, None
    if plant.wire is not None:
        rot = at.rotation
        tip = q[0:3] + rot @ at.tip_point
        force_map = jnp.concatenate([at.tip_jacobian[0:3].T @ rot.T, joints], axis=1)
    # Thruster i's axial speed: d_iᵀ (v + w × r_i) = [d_i, r_i × d_i, 0] ω.
    tp = loop.dp.thrusters
    axial = jnp.concatenate(
        [tp.direction, jnp.cross(tp.position, tp.direction), jnp.zeros((tp.direction.shape[0], k))],
        axis=1,
    )
    lower = at.factor
    # B is symmetric, so Γ = (B⁻¹ Σ₀)ᵀ with Σ₀ the force map before the feed-forward.
    columns = jnp.concatenate([force_map, axial.T], axis=1)
    velocity_map = jax.vmap(lambda col: cholesky_solve(lower, col), in_axes=1)(columns)
    m0 = force_map.shape[1]
    to_quasi = force_map
    if plant.wire is not None:
        to_quasi = to_quasi.at[6:, 0:3].multiply(1.0 - load_feedforward(loop.crane))
    current_b = at.rotation.T @ loop.env.current
    offset = -tp.direction @ current_b
    return PortCoupling(tip, velocity_map[:m0], to_quasi, velocity_map[m0:], offset, lower)


class ErrorScale(eqx.Module):
    """Per-quantity absolute tolerances of the error norm (rtol is the solver's).

    Each field is the absolute tolerance of that block of `ClosedLoopState` in its own
    unit; None leaves the block out of the norm (it does not steer the step). The
    momentum's error is measured as the velocity error it makes, B⁻¹ δp: a momentum
    tolerance in kg·m/s would be 10⁻¹⁰ rad/s on a crane joint of 10⁶ kg·m² and 10⁻¹¹ m/s
    on the vessel.
    """

    position: float = 1e-4  # q[0:3] [m]
    angle: float = 1e-4  # q[3:6] and crane joints [rad]
    wire_position: float = 1e-4  # wire node positions [m]
    velocity: float = 1e-4  # the quasi-velocities ω = B⁻¹ p [m/s, rad/s] (see below)
    wire_velocity: float = 1e-2  # [m/s]: 2 kN of element damping on 850 kN of tension
    thrust_integral: float = 10.0  # ∫ e_T dt [N·s]: 0.01 % of a rated thrust for 1 s
    bias: float = 10.0  # the observer's bias estimate [N, N, N·m]
    controller: float = 1e-4  # every other controller, thruster and observer state
    wind_filter: float = 1e-2  # the DP's filtered wind [m/s], 0.1 % of a 10 m/s wind
    outputs: float | None = None  # energy, saturated time: accumulated outputs only

    def tree(self, state: ClosedLoopState):
        """A pytree like `state` of absolute tolerances (inf where left out)."""
        out = self.outputs if self.outputs is not None else jnp.inf

        def full(x, value):
            return jnp.full(jnp.shape(x), value, dtype=float)

        tol = jax.tree_util.tree_map(lambda x: full(x, self.controller), state)
        q_tol = jnp.concatenate(
            [
                jnp.full(3, self.position),
                jnp.full(3, self.angle),
                jnp.full(state.q.shape[0] - 6, self.angle),
            ]
        )
        tol = eqx.tree_at(lambda s: s.q, tol, q_tol)
        tol = eqx.tree_at(lambda s: s.p, tol, full(state.p, self.velocity))
        tol = eqx.tree_at(
            lambda s: (s.thrust_integral, s.observer.bias),
            tol,
            (
                full(state.thrust_integral, self.thrust_integral),
                full(state.observer.bias, self.bias),
            ),
        )
        tol = eqx.tree_at(
            lambda s: (s.energy, s.saturated_time),
            tol,
            (
                full(state.energy, out),
                full(state.saturated_time, out),
            ),
        )
        if state.wire is not None:
            tol = eqx.tree_at(
                lambda s: s.wire,
                tol,
                WireState(
                    full(state.wire.pos, self.wire_position),
                    full(state.wire.vel, self.wire_velocity),
                ),
            )
        if state.winch is not None:
            w = state.winch
            tol = eqx.tree_at(
                lambda s: (
                    s.winch.length,
                    s.winch.drum_speed,
                    s.winch.torque,
                    s.winch.motor_energy,
                    s.winch.regenerated_energy,
                ),
                tol,
                (
                    full(w.length, self.wire_position),
                    full(w.drum_speed, self.angle),
                    full(w.torque, self.thrust_integral),
                    full(w.motor_energy, out),
                    full(w.regenerated_energy, out),
                ),
            )
        if state.wind_filter is not None:
            tol = eqx.tree_at(
                lambda s: s.wind_filter, tol, full(state.wind_filter, self.wind_filter)
            )
        return tol

    def relative(self, state: ClosedLoopState):
        """A pytree like `state`: 1 where rtol applies, 0 for positions and angles (the
        vessel's NED position and heading, the crane joints and the wire nodes), whose
        size is where the frame's origin happens to be: rtol · |N| would allow 8 mm of
        position error 80 m north of the origin and none at it."""
        ones = jax.tree_util.tree_map(lambda x: jnp.ones(jnp.shape(x)), state)
        out = eqx.tree_at(lambda s: s.q, ones, jnp.zeros(state.q.shape))
        if state.wire is not None:
            out = eqx.tree_at(lambda s: s.wire.pos, out, jnp.zeros(state.wire.pos.shape))
        if state.winch is not None:
            # The payout is a position too (the wire's length).
            out = eqx.tree_at(lambda s: (s.winch.length, s.winch_control.length), out, (0.0, 0.0))
        return out


class StageBlocks(eqx.Module):
    """Block-tridiagonal factorisation over (u, V_1..V_N): a port block of size m0, then
    3 × 3 node blocks (none without a wire)."""

    port_inv: Float[Array, "m m"]  # (A_0)⁻¹
    port_upper: Float[Array, "m 3"] | None  # U_0 = ∂r_u/∂V_1
    first_lower: Float[Array, "3 m"] | None  # Λ_1 = L_1 (A_0)⁻¹
    diag_inv: Float[Array, "e 3 3"] | None  # (A'_i)⁻¹, nodes 1..N
    lower: Float[Array, "e 3 3"] | None  # Λ_i, nodes 2..N (row 0 unused)
    upper: Float[Array, "e 3 3"] | None  # U_i, nodes 1..N−1 (last row unused)

    def solve(self, r_port, r_nodes=None):
        """x with A x = r: (x_port (m0,), x_nodes (N, 3) or None)."""
        if r_nodes is None:
            return self.port_inv @ r_port, None
        b = r_nodes.shape[0]
        fwd = [r_nodes[0] - self.first_lower @ r_port]
        for i in range(1, b):
            fwd.append(r_nodes[i] - self.lower[i] @ fwd[i - 1])
        x = [None] * b
        x[b - 1] = self.diag_inv[b - 1] @ fwd[b - 1]
        for i in reversed(range(b - 1)):
            x[i] = self.diag_inv[i] @ (fwd[i] - self.upper[i] @ x[i + 1])
        x_port = self.port_inv @ (r_port - self.port_upper @ x[0])
        return x_port, jnp.stack(x)

    def inverse(self) -> Float[Array, "M M"]:
        """A⁻¹ over (u, V_1..V_N flattened), M = m0 + 3N: one sweep of `solve` over the
        identity's columns. A chord iteration is then one matrix–vector product, where a
        sweep is a chain of 4N dependent 3 × 3 products (each its own kernel)."""
        m0 = self.port_inv.shape[0]
        if self.diag_inv is None:
            return self.port_inv
        n = m0 + 3 * self.diag_inv.shape[0]
        eye = jnp.eye(n)
        x_port, x_nodes = self.solve(eye[:m0], eye[m0:].reshape(-1, 3, n))
        return jnp.concatenate([x_port, x_nodes.reshape(-1, n)])


def stage_matrix(loop, coupling: PortCoupling, pos, vel, u, damping, hg) -> StageBlocks:
    """Factor of ∂r/∂(u, V) of the stage residual at wire nodes (pos, vel) (N, 3) and port
    velocities u (m0,), step factor hγ.

    Why at the stage's own guess and not once per step: the wire's transverse stiffness
    T/l (I − u uᵀ) moves with its tension, and a centimetre of stretch changes the tension
    by a third; a matrix from the step's start slowed the iterations to a rate of 0.3.
    """
    mobility = coupling.mobility
    m0 = mobility.shape[0]
    eye = jnp.eye(m0)
    params = loop.plant.wire
    if params is None:
        return StageBlocks(
            inv_small(eye + hg * mobility * damping[None, :]), None, None, None, None, None
        )
    tip = coupling.tip_position
    mass = elastic_loads(params, pos, vel, tip, u[0:3], loop.plant.hydro.rho)[2]
    nodes = jnp.concatenate([tip[None], pos])
    nvel = jnp.concatenate([u[None, 0:3], vel])
    d, dv = nodes[1:] - nodes[:-1], nvel[1:] - nvel[:-1]
    pull = jax.vmap(jax.jacfwd(lambda a, b: element_pull(params, a, b), argnums=(0, 1)))
    g_blk, d_blk = pull(d, dv)
    att = params.attached
    e_blk = hg * g_blk + d_blk  # ∂P_e/∂V_e
    e_next = jnp.concatenate([e_blk[1:], jnp.zeros((1, 3, 3))])
    scale = (hg * att / mass)[:, None, None]
    # ∂φ/∂u: the tip force's damping against the tip velocity, and −K_d on the joints.
    dphi = jnp.zeros((m0, m0)).at[0:3, 0:3].set(-att * d_blk[0]).at[3:, 3:].set(-jnp.diag(damping))
    port = eye - hg * mobility @ dphi
    port_upper = -hg * att * mobility[:, 0:3] @ e_blk[0]
    first_block = jnp.zeros((3, m0)).at[:, 0:3].set(-scale[0] * d_blk[0])
    diag = jnp.eye(3)[None] + scale * (e_blk + e_next)
    lower = -scale * e_blk  # ∂r_i/∂V_(i−1), i ≥ 2
    upper = -scale * e_next
    port_inv = inv_small(port)
    lam1 = first_block @ port_inv
    inv = [inv3(diag[0] - lam1 @ port_upper)]
    lam = [jnp.zeros((3, 3))]
    for i in range(1, diag.shape[0]):
        lam_i = lower[i] @ inv[i - 1]
        inv.append(inv3(diag[i] - lam_i @ upper[i - 1]))
        lam.append(lam_i)
    return StageBlocks(port_inv, port_upper, lam1, jnp.stack(inv), jnp.stack(lam), upper)


class WireIMEX(diffrax.AbstractAdaptiveSolver):
    """ARK IMEX for the closed loop: the explicit model, the implicit blocks of the module
    docstring (with or without a wire). `args` must be the solve's `ClosedLoop` and y a
    `ClosedLoopState`; the diffrax term passed alongside is not read.

    method: "KenCarp3", "KenCarp4" or "KenCarp5" (the additive tableau).
    iterations: chord iterations per implicit stage (fixed, so the step is
        reverse-differentiable and its cost does not vary). 3 by default: on the loaded
        case study 3 and 4 take the same steps, and each iteration is ~8 % of a step.
    rtol: relative tolerance of the error norm; scale: the per-quantity absolute
        tolerances (`ErrorScale`). Use with `diffrax.PIDController(rtol=0, atol=1)`:
        the error this solver returns is already scaled.
    saves_on_steps: every save time is a step end (`SaveTimeSteps`), so the solution is
        never read between step ends and the stages' dense output is not kept (a linear
        interpolant, exact at the ends, instead of the tableau's polynomial).
    """

    method: str = eqx.field(static=True, default="KenCarp5")
    iterations: int = eqx.field(static=True, default=3)
    rtol: float = 1e-4
    scale: ErrorScale = ErrorScale()
    convergence: float = eqx.field(static=True, default=1e-2)
    saves_on_steps: bool = eqx.field(static=True, default=False)

    term_structure: ClassVar = diffrax.AbstractTerm

    def with_tolerances(self, rtol, atol) -> WireIMEX:
        """This solver with relative tolerance `rtol` and every absolute tolerance of its
        `ErrorScale` scaled by atol / 1e-4 (the defaults are those of atol = 1e-4)."""
        factor = atol / 1e-4
        old = self.scale
        names = (
            "position",
            "angle",
            "wire_position",
            "velocity",
            "wire_velocity",
            "thrust_integral",
            "bias",
        )
        scale = ErrorScale(
            **{name: getattr(old, name) * factor for name in names},
            controller=old.controller * factor,
            outputs=None if old.outputs is None else old.outputs * factor,
        )
        return dataclasses.replace(self, rtol=rtol, scale=scale)

    @staticmethod
    def step_size_controller(step_ts=None, jump_ts=None):
        """The controller to use with it: the error it returns is already scaled, so rtol 0
        and atol 1; a PI controller (p = i = 0.3), which on the loaded case study rejected
        a tenth of its steps where the default I controller rejected a third. `step_ts`:
        times every step must land on (the save times: a stiff wire's tension, k_w times
        millimetres, is not to be read from an interpolant), by `SaveTimeSteps`; `jump_ts`:
        times where the vector field jumps (set-point steps), never stepped across."""
        if step_ts is None:
            return diffrax.PIDController(
                rtol=0.0, atol=1.0, pcoeff=0.3, icoeff=0.3, jump_ts=jump_ts
            )
        return SaveTimeSteps(step_ts, jump_ts, pcoeff=0.3, icoeff=0.3)

    @property
    def interpolation_cls(self):
        if self.saves_on_steps:
            return diffrax.LocalLinearInterpolation
        return _ARK[self.method][0].interpolation_cls

    def order(self, terms):
        return _ARK[self.method][1]

    def error_order(self, terms):
        return _ARK[self.method][1]

    def init(self, terms, t0, t1, y0, args):
        return None

    def func(self, terms, t0, y0, args):
        explicit = closed_loop_explicit_field(t0, y0, args)
        thrust = dp_command(args, t0, y0).thrust
        stiff = stiff_field(stage_loop(args, y0), y0, port_coupling(args, y0.q), thrust)
        return jax.tree_util.tree_map(jnp.add, explicit, stiff)

    def step(self, terms, t0, t1, y0: ClosedLoopState, args: ClosedLoop, solver_state, made_jump):
        ex, im = _ARK[self.method][0].tableau.tableaus
        s = len(ex.c) + 1
        a_ex, a_im = jnp.asarray(_full(ex.a_lower, s)), jnp.asarray(_full(im.a_lower, s))
        c = jnp.asarray(np.concatenate([[0.0], ex.c]))
        h = t1 - t0
        hg = h * float(im.a_diagonal[1])
        flat0, unravel = jax.flatten_util.ravel_pytree(y0)

        def ravel(tree):
            return jax.flatten_util.ravel_pytree(tree)[0]

        damping = joint_damping(args.crane, args.plant.multibody.n_joints)

        # One stage per iteration, so the explicit model is traced once (as diffrax's own
        # Runge–Kutta solvers scan over their stages). Stage 0 is explicit (a_00 = 0).
        def stage(carry, i):
            k_ex, k_im, worst, previous, factor0 = carry
            z = flat0 + h * (a_ex[i] @ k_ex + a_im[i] @ k_im)
            zs = unravel(z)
            # The DP chain and the ports read only what the implicit solve leaves alone
            # (q and the controllers' states), so one evaluation at z serves the stage's
            # solve and its explicit part.
            command = dp_command(args, t0 + c[i] * h, zs)
            at_pose = closed_loop_pose(args, zs.q)
            coupling = port_coupling(args, zs.q, at_pose)
            # A winch's states are explicit: the stage's wire has z's payout.
            loop = stage_loop(args, zs)

            def explicit_stage():
                # Stage 0 is explicit (a_00 = 0): Y_0 = y0.
                stiff = stiff_field(loop, y0, coupling, command.thrust)
                return flat0, ravel(stiff), jnp.zeros(())

            def implicit_stage():
                # The previous stage's solution is the guess: the stiff wire sits on its
                # slow manifold, so its velocities move little from stage to stage, where
                # z + hγ k of the previous stage's huge stiff rates can be off by metres
                # per second.
                y_solved, f_solved, size = _stage_solve(
                    loop,
                    zs,
                    coupling,
                    damping,
                    command.thrust,
                    unravel(previous),
                    hg,
                    self.iterations,
                    self.scale,
                )
                return ravel(y_solved), ravel(f_solved), size

            # The cond skips stage 0's solve while one traced stage body keeps the program
            # small.
            y_stage, f_im, size = jax.lax.cond(i == 0, explicit_stage, implicit_stage)
            f_ex = closed_loop_explicit_field(
                t0 + c[i] * h, unravel(y_stage), args, command, at_pose
            )
            worst = jnp.maximum(worst, size)
            factor0 = jnp.where(i == 0, coupling.inertia_factor, factor0)
            carry = (k_ex.at[i].set(ravel(f_ex)), k_im.at[i].set(f_im), worst, y_stage, factor0)
            return carry, None

        n = y0.p.shape[0]
        blank = jnp.zeros((s, flat0.size))
        init = (blank, blank, jnp.zeros(()), flat0, jnp.zeros((n, n)))
        (k_ex, k_im, worst, _, factor0), _ = jax.lax.scan(stage, init, jnp.arange(s))
        total = k_ex + k_im
        flat1 = flat0 + h * (jnp.asarray(ex.b_sol) @ total)
        error = h * (jnp.asarray(ex.b_error) @ total)

        # The momentum block is judged by the velocity it makes (`ErrorScale`).
        def velocities(flat):
            tree = unravel(flat)
            omega = cholesky_solve(factor0, tree.p)
            return ravel(eqx.tree_at(lambda st: st.p, tree, omega))

        tol = ravel(self.scale.tree(y0))
        size = jnp.maximum(jnp.abs(velocities(flat0)), jnp.abs(velocities(flat1)))
        size = ravel(self.scale.relative(y0)) * size
        scaled = velocities(error) / (tol + self.rtol * size)
        scaled = jnp.where(worst < self.convergence, scaled, jnp.inf)
        y1 = unravel(flat1)
        if self.saves_on_steps:
            dense_info = dict(y0=y0, y1=y1)
        else:
            stages = jax.vmap(unravel)
            dense_info = dict(y0=y0, y1=y1, k=(stages(h * k_ex), stages(h * k_im)))
        return y1, unravel(scaled), dense_info, None, diffrax.RESULTS.successful


def _full(a_lower, s) -> np.ndarray:
    """The strictly lower stage matrix (s, s) of a diffrax tableau's `a_lower` rows."""
    out = np.zeros((s, s))
    for i, row in enumerate(a_lower):
        out[i + 1, : i + 1] = row
    return out


def _with_thruster_states(y, x):
    return eqx.tree_at(
        lambda s: (s.shaft_speed, s.duct_speed, s.thrust_integral), y, (x[0], x[1], x[2])
    )


def _thruster_matrix(loop, x, inflow, thrust_cmd, hg):
    """(I − hγ ∂f_T/∂x)⁻¹ per thruster (m, 3, 3) at thruster states x (3, m): each
    thruster's own (ω_p, u_a, z) block (the torque limit switches with ω_p, so the matrix
    is taken at each iteration's own x: Newton)."""
    jac = jax.jacfwd(lambda xx: thruster_rates(loop, xx, thrust_cmd, inflow))(x)  # (3,m,3,m)
    blocks = jnp.einsum("aibi->iab", jac)  # thruster i's own block; others are exactly zero
    return inv3(jnp.eye(3)[None] - hg * blocks)


def stiff_field(loop: ClosedLoop, y: ClosedLoopState, coupling: PortCoupling, thrust_cmd):
    """The implicit part at y (`system.stiff_terms` at the port velocities Γ p): Σ φ on
    p; ẋ = v and the element accelerations on the wire; the thrusters' local loops.
    loop: as `system.stage_loop` gives it; thrust_cmd: T_c (m,) [N]."""
    at = coupling.stiff_ports(coupling.to_velocity @ y.p, coupling.thruster_inflow(y.p))
    terms = stiff_terms(loop, y, at, thrust_cmd)
    return stiff_state_rates(y, terms, coupling.to_quasi @ terms.port_forces())


def _stage_solve(
    loop,
    z: ClosedLoopState,
    coupling: PortCoupling,
    damping,
    thrust_cmd,
    guess,
    hg,
    iterations,
    scale: ErrorScale,
):
    """Solve Y = z + hγ f_I(Y) for one stage: chord iterations on (u, V) and on each
    thruster's (ω_p, u_a) (their coupling through the vessel's velocity is weak and is
    left to the iterations). `guess`: a state whose p, wire velocities and thruster
    states are the first guess of Y's (the previous stage's solution).

    Returns (Y, f_I(Y), the last correction's size relative to its tolerance).

    The stiff terms are `system.stiff_port_terms` and `system.thruster_rates` (the split's
    one definition) at the iterates' port velocities, nodes and thruster states."""
    has_wire = loop.plant.wire is not None
    u_z = coupling.to_velocity @ z.p
    mobility = coupling.mobility
    x_z = thruster_states(z)

    def loads(u, vel, x) -> tuple[StiffTerms, Array | None, Array]:
        """The stiff terms at port velocities u, node velocities vel and thruster states
        x, with the node positions and momentum they put the stage at."""
        pos = z.wire.pos + hg * vel if has_wire else None
        wire = WireState(pos, vel) if has_wire else None
        terms = stiff_port_terms(loop, wire, coupling.stiff_ports(u))
        p = z.p + hg * (coupling.to_quasi @ terms.port_forces())
        rates = thruster_rates(loop, x, thrust_cmd, coupling.thruster_inflow(p))
        return dataclasses.replace(terms, thrusters=rates), pos, p

    u = coupling.to_velocity @ guess.p
    vel = guess.wire.vel if has_wire else None
    x = thruster_states(guess)
    pos = z.wire.pos + hg * vel if has_wire else None
    blocks = stage_matrix(loop, coupling, pos, vel, u, damping, hg)
    inflow_z = coupling.thruster_inflow(z.p)
    inverse = blocks.inverse()
    m0 = u.shape[0]
    sizes = []
    for _ in range(iterations):
        terms, _, _ = loads(u, vel, x)
        # Newton on the thrusters (see the module docstring).
        thruster_inv = _thruster_matrix(loop, x, inflow_z, thrust_cmd, hg)
        r_port = u - u_z - hg * (mobility @ terms.port_forces())
        if has_wire:
            r_nodes = vel - z.wire.vel - hg * terms.wire.vel  # the rate of vel: the nodes' ẍ
            d = inverse @ jnp.concatenate([r_port, r_nodes.reshape(-1)])
            du, dvel = d[:m0], d[m0:].reshape(-1, 3)
        else:
            du, dvel = inverse @ r_port, None
        dx = jnp.einsum("iab,bi->ai", thruster_inv, x - x_z - hg * terms.thrusters)
        u, x = u - du, x - dx
        size = jnp.maximum(
            jnp.max(jnp.abs(du) / (scale.angle + 1e-3 * jnp.abs(u))),
            jnp.max(jnp.abs(dx) / (scale.controller + 1e-3 * jnp.abs(x))),
        )
        if has_wire:
            vel = vel - dvel
            size = jnp.maximum(
                size, jnp.max(jnp.abs(dvel) / (scale.wire_velocity + 1e-3 * jnp.abs(vel)))
            )
        sizes.append(size)
    # The error left after the last correction, from the observed contraction rate
    # (as diffrax's chord iterations judge convergence): rate / (1 − rate) · |Δ_last|.
    # A correction already at rounding level needs no rate (and 0 / 0 has none).
    rate = sizes[-1] / jnp.maximum(sizes[-2], 1e-300) if iterations > 1 else jnp.zeros(())
    estimate = jnp.where(rate < 1.0, rate / (1.0 - rate) * sizes[-1], jnp.inf)
    size = jnp.where(sizes[-1] < 1e-6, sizes[-1], estimate)
    terms, pos, p = loads(u, vel, x)
    f_im = stiff_state_rates(z, terms, coupling.to_quasi @ terms.port_forces())
    y = eqx.tree_at(lambda s: s.p, _with_thruster_states(z, x), p)
    if has_wire:
        y = eqx.tree_at(lambda s: s.wire, y, WireState(pos, vel))
    return y, f_im, size
