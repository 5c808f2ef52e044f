"""The structured IMEX solver (`vesselsim.solver.WireIMEX`) against independent references.

- The split: its implicit part plus the model's explicit part is the whole right-hand side
  (`closed_loop_vector_field`), with and without a wire and with a winch; the model's
  stiff field and the solver's are one definition (`system.stiff_terms`).
- The stage Jacobian: the block-tridiagonal factor inverts the dense Jacobian of the stage
  residual that `jax.jacfwd` computes from the residual itself.
- The solve: the case study's default tolerances agree with the same solve at tight ones,
  and (slow) with diffrax's own KenCarp4 on the dense split.
"""

import dataclasses

import diffrax
import equinox as eqx
import jax
import jax.flatten_util
import jax.numpy as jnp
import numpy as np
import pytest

from vesselsim import solver as imex
from vesselsim.control.winch import PayoutPlan, WinchGains
from vesselsim.reference import case_study_loop
from vesselsim.simulate import solve_closed_loop
from vesselsim.system import (
    STIFF_BLOCKS,
    ClosedLoop,
    ClosedLoopState,
    WinchLoop,
    closed_loop_explicit_field,
    closed_loop_stiff_field,
    closed_loop_vector_field,
    dp_command,
    joint_damping,
    stage_loop,
    with_winch_at_rest,
)
from vesselsim.winch import WinchParams
from vesselsim.wire import elastic_loads


def _setup(wire):
    loop, state = case_study_loop(wire=wire)
    model, env, ctrl, crane = loop.plant, loop.env, loop.dp, loop.crane
    # Away from rest, so every term (thrusters, drives, wire damping) is working.
    rng = np.random.default_rng(3)
    flat, unravel = jax.flatten_util.ravel_pytree(state)
    state = unravel(flat * (1.0 + 1e-3 * rng.standard_normal(flat.shape)))
    state = eqx.tree_at(
        lambda s: (s.shaft_speed, s.duct_speed, s.p),
        state,
        (jnp.array([12.0, -9.0, 14.0]), jnp.array([3.0, -2.5, 3.5]), state.p.at[6:].add(2e4)),
    )
    return model, env, ctrl, crane, state, loop


def _winch_setup():
    """The loaded loop with a winch paying out, at a random state (as `_setup`)."""
    model, env, ctrl, crane, state, loop = _setup(True)
    winch = WinchLoop(WinchParams(), WinchGains(), PayoutPlan(60.0, 0.5))
    state = with_winch_at_rest(model, state, winch)
    rng = np.random.default_rng(5)
    state = eqx.tree_at(
        lambda s: (s.winch.drum_speed, s.winch.torque),
        state,
        (jnp.asarray(0.3 + 0.1 * rng.standard_normal()), state.winch.torque * 1.05),
    )
    return state, ClosedLoop(model, env, ctrl, crane, None, winch)


@pytest.mark.parametrize("case", ["loaded", "no wire", "winch"])
def test_the_split_is_one_definition_of_the_stiff_terms(case):
    """On a random state: the explicit field plus the model's stiff field (the stiff terms
    through the port step's Jᵀ) is the whole field, and so is the explicit field plus the
    solver's stiff field (the same terms through its port maps Γ, Σ); the stiff rates sit
    in the stiff blocks alone, the implicit part is not empty (the drives' damping and the
    thrusters are in it); and the explicit field has no stiff rates left."""
    if case == "winch":
        state, loop = _winch_setup()
    else:
        *_, state, loop = _setup(case == "loaded")
    ravel = lambda tree: jax.flatten_util.ravel_pytree(tree)[0]  # noqa: E731

    @jax.jit
    def fields(s):
        coupling = imex.port_coupling(loop, s.q)
        thrust = dp_command(loop, 7.0, s).thrust
        return (
            closed_loop_explicit_field(7.0, s, loop),
            closed_loop_stiff_field(7.0, s, loop),
            imex.stiff_field(stage_loop(loop, s), s, coupling, thrust),
            closed_loop_vector_field(7.0, s, loop),
        )

    explicit, stiff, solver_stiff, whole = fields(state)
    a, b = ravel(jax.tree_util.tree_map(jnp.add, explicit, stiff)), ravel(whole)
    # Rounding of the largest rates (the wire's accelerations, 10⁴ m/s² and more, cancel).
    np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-9 * float(jnp.max(jnp.abs(b))))
    c = ravel(solver_stiff)
    np.testing.assert_allclose(c, ravel(stiff), rtol=1e-10, atol=1e-9 * float(jnp.max(jnp.abs(c))))
    parts = ravel(jax.tree_util.tree_map(jnp.add, explicit, solver_stiff))
    np.testing.assert_allclose(parts, b, rtol=1e-10, atol=1e-9 * float(jnp.max(jnp.abs(b))))
    assert float(jnp.max(jnp.abs(solver_stiff.p[6:]))) > 0.0
    assert float(jnp.max(jnp.abs(solver_stiff.duct_speed))) > 0.0
    for name in ClosedLoopState.__dataclass_fields__:
        block = getattr(stiff, name)
        if name not in STIFF_BLOCKS and block is not None:
            assert float(jnp.max(jnp.abs(ravel(block)))) == 0.0, name
    for name in ("shaft_speed", "duct_speed", "thrust_integral"):
        assert float(jnp.max(jnp.abs(getattr(explicit, name)))) == 0.0
        assert float(jnp.max(jnp.abs(getattr(stiff, name)))) > 0.0
    if case != "no wire":
        # The explicit wire moves no node position (ẋ = v is the stiff part's).
        assert float(jnp.max(jnp.abs(explicit.wire.pos))) == 0.0


def test_stage_matrix_inverts_the_dense_jacobian():
    *_, state, loop = _setup(True)
    damping = joint_damping(loop.crane, 3)
    hg = 0.25 * 0.3
    c = imex.port_coupling(loop, state.q)
    params, rho = loop.plant.wire, loop.plant.hydro.rho
    u_z = c.to_velocity @ state.p
    pos_z, vel_z = state.wire.pos, state.wire.vel

    def residual(w):
        u, vel = w[:6], w[6:].reshape(-1, 3)
        pos = pos_z + hg * vel
        acc, force, _ = elastic_loads(params, pos, vel, c.tip_position, u[0:3], rho)
        phi = jnp.concatenate([force, -damping * u[3:]])  # the port forces [F, τ_d]
        return jnp.concatenate(
            [u - u_z - hg * (c.mobility @ phi), (vel - vel_z - hg * acc).ravel()]
        )

    w = jnp.concatenate([u_z, vel_z.ravel()])
    dense = np.asarray(jax.jacfwd(residual)(w))
    blocks = imex.stage_matrix(loop, c, pos_z + hg * vel_z, vel_z, u_z, damping, hg)
    n = dense.shape[0]

    @jax.jit
    @jax.vmap
    def solve(e):  # the block solve of one unit vector
        x_port, x_nodes = blocks.solve(e[:6], e[6:].reshape(-1, 3))
        return jnp.concatenate([x_port, x_nodes.ravel()])

    inverse = np.asarray(solve(jnp.eye(n))).T
    # The diagonal blocks reach 10⁴ (k_w (hγ)² / m): agreement to rounding of those.
    np.testing.assert_allclose(dense @ inverse, np.eye(n), atol=1e-7)
    # The dense inverse the chord iterations use, from one sweep over all columns.
    np.testing.assert_allclose(
        dense @ np.asarray(jax.jit(lambda b: b.inverse())(blocks)), np.eye(n), atol=1e-7
    )


def _solve(loop_parts, duration, **options):
    model, env, ctrl, crane, state, _ = loop_parts
    ts = jnp.linspace(0.0, duration, 21)
    run = jax.jit(
        lambda s: solve_closed_loop(model, env, ctrl, s, ts, crane, max_steps=200_000, **options)
    )(state)
    assert bool(run.result == diffrax.RESULTS.successful)
    return run


def test_default_tolerance_agrees_with_a_tight_solve():
    """The case study's loaded case over its first 20 s at its default tolerance (3e-4)
    against the same at 1e-8. The tolerances are array arguments of one compiled solve,
    which tests/test_case_study.py and the notebooks run too (the persistent cache)."""
    from vesselsim.reference import reference_scenario
    from vesselsim.scenario import Solver
    from vesselsim.studies.case_study import run_case_study

    def scenario(tol):
        return dataclasses.replace(reference_scenario(), solver=Solver(rtol=tol, atol=tol))

    runs = {
        tol: run_case_study(scenario(tol), cases=("loaded",), duration=20.0, progress=False)
        for tol in (3e-4, 1e-8)
    }
    assert runs[3e-4].info["solver"].startswith("KenCarp5 IMEX")  # the default, WireIMEX
    rough, tight = (runs[tol].runs["loaded"] for tol in (3e-4, 1e-8))
    q_err = np.abs(np.asarray(rough.state.q - tight.state.q)).max(axis=0)
    assert q_err[:3].max() < 2e-3  # position [m]
    assert q_err[3:6].max() < 2e-4  # attitude [rad]
    tension = [np.linalg.norm(np.asarray(r.signals.tip_force), axis=1) for r in (rough, tight)]
    assert np.abs(tension[0] - tension[1]).max() < 5e-3 * tension[1].mean()
    steps = [runs[tol].info["steps"]["loaded"] for tol in (3e-4, 1e-8)]
    assert steps[1] > 2 * steps[0]  # the tolerance is in force


@pytest.mark.slow
def test_agrees_with_diffrax_kencarp4_on_the_dense_split():
    parts = _setup(True)
    ours = _solve(parts, 10.0, rtol=1e-7, atol=1e-7)
    theirs = _solve(parts, 10.0, rtol=1e-7, atol=1e-7, solver=diffrax.KenCarp4())
    np.testing.assert_allclose(ours.state.q, theirs.state.q, atol=1e-5)
