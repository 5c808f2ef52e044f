"""Lumped wire and payload (vesselsim.wire, MODEL.md §11): statics, pendulum, energy, ports."""

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
import pytest

from vesselsim import wire
from vesselsim.reference import reference_wire
from vesselsim.wire import (
    PayloadParams,
    WireParams,
    check_wire_state,
    dissipation_rate,
    element_tensions,
    hanging_initial_state,
    top_force,
    wire_derivative,
    wire_energy,
)

G, RHO = 9.81, 1025.0
ZERO = jnp.zeros(3)


def _dry(params: WireParams) -> WireParams:
    """The same wire and payload with every drag coefficient set to 0."""
    params = eqx.tree_at(
        lambda p: (p.drag_normal, p.drag_tangential, p.payload.drag_coefficient),
        params,
        (jnp.zeros(()), jnp.zeros(()), jnp.zeros(())),
    )
    return params


N_SAVE = 401  # one save-grid length for every test, so the solve compiles once


def _simulate(params, pos0, vel0, top_pos, ts, rtol, atol, smooth=False, fixed_dt=None):
    """Fixed crane tip; state (pos, vel, dissipated energy). Kvaerno5 + Newton.

    Adaptive steps (PID, rtol/atol) unless `fixed_dt` is given.
    """
    return _solve(
        params, pos0, vel0, top_pos, ts, jnp.asarray(rtol), jnp.asarray(atol), smooth, fixed_dt
    )


@eqx.filter_jit
def _solve(params, pos0, vel0, top_pos, ts, rtol, atol, smooth, fixed_dt):

    def field(t, y, args):
        pos, vel, _ = y
        d_pos, d_vel = wire_derivative(params, pos, vel, top_pos, ZERO, ZERO, RHO, G, smooth=smooth)
        return d_pos, d_vel, dissipation_rate(params, pos, vel, top_pos, ZERO)

    if fixed_dt is None:
        root = diffrax.with_stepsize_controller_tols(optx.Newton)()
        controller = diffrax.PIDController(rtol=rtol, atol=atol)
    else:
        root = optx.Newton(rtol=1e-8, atol=1e-8)
        controller = diffrax.ConstantStepSize()
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(field),
        diffrax.Kvaerno5(root_finder=root),
        t0=ts[0],
        t1=ts[-1],
        dt0=1e-3 if fixed_dt is None else fixed_dt,
        y0=(pos0, vel0, jnp.array(0.0)),
        saveat=diffrax.SaveAt(ts=ts),
        stepsize_controller=controller,
        max_steps=100_000 if fixed_dt is None else 4096,
    )
    return sol.ys, sol.stats["num_steps"]


def test_reference_values():
    p = reference_wire()
    assert p.n_elements == 5
    np.testing.assert_allclose(p.element_mass * 5, 616.5, rtol=1e-3)  # MODEL.md §12: 616 kg
    np.testing.assert_allclose(p.element_stiffness, 2.454e7, rtol=1e-3)
    np.testing.assert_allclose(p.payload.volume, 12.74, rtol=1e-3)


def test_statics_submerged_payload():
    """(a) Top in air at z = −20 m, payload 40 m below in water: solve statics directly."""
    p = reference_wire()
    top = jnp.array([0.0, 0.0, -20.0])
    n = p.n_elements
    # Start from the unstretched vertical line, slightly off-vertical, and solve ẍ = 0 at rest.
    # (1 % over-length: the exact law has no stiffness at δ = 0, where Newton cannot start.)
    start = top[None] + jnp.arange(1, n + 1)[:, None] * 1.01 * p.element_length * jnp.array(
        [[0.01, 0.0, 1.0]]
    )

    def residual(pos, _):
        return wire_derivative(p, pos, jnp.zeros_like(pos), top, ZERO, ZERO, RHO, G)[1]

    @jax.jit
    def newton(pos):  # 15 unknowns: plain Newton iterations, converged to round-off
        def step(_, pos):
            jac = jax.jacfwd(residual)(pos, None).reshape(3 * n, 3 * n)
            return pos - jnp.linalg.solve(jac, residual(pos, None).ravel()).reshape(n, 3)

        return jax.lax.fori_loop(0, 12, step, pos)

    pos = newton(start)
    np.testing.assert_allclose(residual(pos, None), 0.0, atol=1e-8)
    tensions = element_tensions(p, pos, jnp.zeros_like(pos), top, ZERO)
    f_top = top_force(p, pos, jnp.zeros_like(pos), top, ZERO)

    wire_mass = p.element_mass * n
    submerged_wire = p.area * jnp.maximum(pos[-1, 2], 0.0)  # wire length below z = 0
    expected = (p.payload.mass + wire_mass) * G - RHO * G * (p.payload.volume + submerged_wire)
    np.testing.assert_allclose(f_top[:2], 0.0, atol=1e-6 * expected)
    np.testing.assert_allclose(f_top[2], expected, rtol=5e-3)
    np.testing.assert_allclose(tensions[0], f_top[2], rtol=1e-12)
    # Total stretch vs elastic prediction Σ T_i L_e / (E A).
    stretch = (pos[-1, 2] - top[2]) - p.length
    elastic = jnp.sum(tensions) * p.element_length / (p.youngs_modulus * p.area)
    np.testing.assert_allclose(stretch, elastic, rtol=1e-2)
    # The closed-form hanging state is the same equilibrium.
    hang, _ = hanging_initial_state(p, top)
    np.testing.assert_allclose(hang, pos, atol=1e-8)
    print(
        f"top tension {float(f_top[2]):.1f} N (expected {float(expected):.1f}), "
        f"stretch {float(stretch):.5f} m (elastic {float(elastic):.5f})"
    )


def _swung_state(p, top, angle):
    """Hanging state rotated rigidly by `angle` about the north axis through the tip."""
    pos, vel = hanging_initial_state(p, top)
    c, s = jnp.cos(angle), jnp.sin(angle)
    rot = jnp.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
    return top[None] + (pos - top[None]) @ rot.T, vel


def test_pendulum_period():
    """(b) In air, drag off: small swing with the period 2π sqrt(L/g), L tip to payload."""
    p = _dry(reference_wire())
    top = jnp.array([0.0, 0.0, -60.0])
    pos0, vel0 = _swung_state(p, top, 0.02)
    ts = jnp.linspace(0.0, 30.0, N_SAVE)
    ys, steps = _simulate(p, pos0, vel0, top, ts, 1e-7, 1e-8)
    y = np.asarray(ys[0][:, -1, 1])  # payload east offset
    assert np.all(ys[0][:, :, 2] < -1.0)  # everything stays in air
    i = np.flatnonzero((y[:-1] > 0) & (y[1:] <= 0) | (y[:-1] < 0) & (y[1:] >= 0))
    tc = np.asarray(ts)[i] - y[i] * (np.asarray(ts)[i + 1] - np.asarray(ts)[i]) / (y[i + 1] - y[i])
    period = 2.0 * np.mean(np.diff(tc))
    length = float(jnp.linalg.norm(pos0[-1] - top))
    expected = 2 * np.pi * np.sqrt(length / G)
    print(f"pendulum period {period:.4f} s, 2π sqrt(L/g) = {expected:.4f} s, {int(steps)} steps")
    np.testing.assert_allclose(period, expected, rtol=1e-2)


def test_energy_balance_with_damping():
    """(c) In air, drag off, ζ = 2: energy decreases monotonically by the damping work."""
    p = _dry(reference_wire())
    top = jnp.array([0.0, 0.0, -60.0])
    pos0, vel0 = _swung_state(p, top, 0.02)
    pos0 = pos0.at[-1, 2].add(0.1)  # bounce: payload 10 cm below its static point
    ts = jnp.linspace(0.0, 3.0, N_SAVE)
    (pos, vel, diss), _ = _simulate(p, pos0, vel0, top, ts, 1e-8, 1e-9)
    energy = jax.jit(jax.vmap(lambda x, v: wire_energy(p, x, v, top, G)))(pos, vel)
    drop = np.asarray(energy[0] - energy)
    assert np.all(np.diff(np.asarray(energy)) <= 1e-6 * abs(float(drop[-1])))
    assert drop[-1] > 1e3  # a real check: kJ dissipated
    np.testing.assert_allclose(drop[1:], np.asarray(diss[1:]), rtol=1e-2, atol=1e-2 * drop[-1])
    np.testing.assert_allclose(drop[-1], diss[-1], rtol=1e-3)


def test_power_balance_moving_tip():
    """d/dt E = −F_topᵀ ẋ_0 − dissipation, pointwise with a moving tip (drag off, in air)."""
    p = _dry(reference_wire())
    top = jnp.array([0.0, 0.0, -60.0])
    pos, vel = _swung_state(p, top, 0.05)
    key = jax.random.PRNGKey(0)
    vel = 0.3 * jax.random.normal(key, vel.shape)
    pos = pos + 0.01 * jax.random.normal(jax.random.PRNGKey(1), pos.shape)
    top_vel = jnp.array([0.4, -0.2, 0.7])

    @jax.jit
    def balance(pos, vel):
        d_pos, d_vel = wire_derivative(p, pos, vel, top, top_vel, ZERO, RHO, G)
        _, e_dot = jax.jvp(
            lambda x, v, t: wire_energy(p, x, v, t, G), (pos, vel, top), (d_pos, d_vel, top_vel)
        )
        f = top_force(p, pos, vel, top, top_vel)
        return e_dot, f, dissipation_rate(p, pos, vel, top, top_vel)

    e_dot, f, diss = balance(pos, vel)
    assert diss > 0
    np.testing.assert_allclose(e_dot, -f @ top_vel - diss, rtol=1e-9, atol=1e-6)


def test_detached_gives_zero_forces_and_batches():
    """(d) attached = 0: no top force, no node forces; mixes with loaded cases in vmap."""
    top = jnp.array([0.0, 0.0, -20.0])
    loaded = reference_wire()
    pos, vel = hanging_initial_state(loaded, top)
    vel = vel + 0.5
    batch = jax.tree.map(
        lambda a, b: jnp.stack([a, b]), reference_wire(attached=1.0), reference_wire(attached=0.0)
    )
    cur = jnp.array([-0.2, 0.0, 0.0])
    f = jax.jit(jax.vmap(lambda q: top_force(q, pos, vel, top, ZERO)))(batch)
    _, acc = jax.jit(jax.vmap(lambda q: wire_derivative(q, pos, vel, top, ZERO, cur)))(batch)
    assert f[0, 2] > 8e5
    np.testing.assert_array_equal(f[1], 0.0)
    np.testing.assert_array_equal(acc[1], 0.0)
    np.testing.assert_array_equal(
        element_tensions(reference_wire(attached=0.0), pos, vel, top, ZERO), 0.0
    )


def test_smooth_matches_exact_when_taut_and_slack_is_tension_free():
    p = reference_wire()
    top = jnp.array([0.0, 0.0, -20.0])
    pos, vel = hanging_initial_state(p, top)
    vel = vel.at[2, 2].set(0.1)

    def acc(x, smooth):
        return wire_derivative(p, x, vel, top, ZERO, ZERO, smooth=smooth)[1]

    np.testing.assert_allclose(acc(pos, True), acc(pos, False), rtol=1e-10, atol=1e-8)
    # Slack wire (nodes bunched near the tip): no tension, finite gradients, even at l = 0.
    slack = top[None] + jnp.zeros_like(pos).at[:, 2].set(jnp.array([0.0, 1.0, 1.0, 2.0, 3.0]))
    for smooth in (False, True):
        t = element_tensions(p, slack, vel, top, ZERO, smooth=smooth)
        assert np.all(np.abs(np.asarray(t)) < 1e-6)
        grad = jax.jit(jax.grad(lambda x, s=smooth: jnp.sum(acc(x, s) ** 2)))(slack)
        assert np.all(np.isfinite(np.asarray(grad)))


def test_drag_opposes_relative_motion_and_splits_by_direction():
    """Morison drag: normal flow loads a vertical wire with C_dn, axial flow with C_dt."""
    p = reference_wire()
    top = jnp.array([0.0, 0.0, 10.0])  # whole wire deep in water
    pos, vel = hanging_initial_state(p, top)
    still = wire_derivative(p, pos, vel, top, ZERO, ZERO)[1]
    cur = jnp.array([0.5, 0.0, 0.0])
    acc = wire_derivative(p, pos, vel, top, ZERO, cur)[1] - still
    _, _, _, _, mass = wire.node_properties(p, pos, RHO)
    force = acc * mass[:, None]
    q = 0.5 * RHO * p.diameter * p.element_length * 0.25
    np.testing.assert_allclose(force[0, 0], q * p.drag_normal, rtol=1e-6)  # interior node
    payload = 0.5 * RHO * p.payload.drag_coefficient * p.payload.drag_area * 0.25
    np.testing.assert_allclose(force[-1, 0], q * p.drag_normal / 2 + payload, rtol=1e-6)
    axial = jnp.array([0.0, 0.0, 0.5])  # along the vertical wire: tangential coefficient
    acc = wire_derivative(p, pos, vel, top, ZERO, axial)[1] - still
    np.testing.assert_allclose(acc[1, 2] * mass[1], q * p.drag_tangential, rtol=1e-6)
    np.testing.assert_allclose(acc[1, :2], 0.0, atol=1e-12)


def _backward_euler(params, pos0, vel0, top, dt, steps, smooth):
    """Linearly implicit (Rosenbrock) Euler in a lax.scan: one Newton step of implicit Euler,
    (I − dt J) Δy = dt f(y). L-stable, and quick to compile under reverse mode."""
    n = params.n_elements

    def f(y):
        d_pos, d_vel = wire_derivative(
            params,
            y[: 3 * n].reshape(n, 3),
            y[3 * n :].reshape(n, 3),
            top,
            ZERO,
            ZERO,
            RHO,
            G,
            smooth=smooth,
        )
        return jnp.concatenate([d_pos.ravel(), d_vel.ravel()])

    def step(y, _):
        jac = jnp.eye(6 * n) - dt * jax.jacfwd(f)(y)
        return y + jnp.linalg.solve(jac, dt * f(y)), None

    y, _ = jax.lax.scan(step, jnp.concatenate([pos0.ravel(), vel0.ravel()]), None, length=steps)
    return y[: 3 * n].reshape(n, 3)


@pytest.mark.parametrize(
    "integrator", ["rosenbrock_euler", pytest.param("kvaerno5", marks=pytest.mark.slow)]
)
def test_gradients_match_finite_differences(integrator):
    """(e) d(final payload depth)/d(payload mass, ζ), smooth law, vs central differences.

    Fixed implicit steps over 0.3 s of a bouncing payload: AD and the differences then see
    the same discrete map, without step-size-selection noise. The default run uses a scan
    of linearly implicit Euler steps (seconds to compile); the slow run goes through diffrax Kvaerno5.
    """
    top = jnp.array([0.0, 0.0, -45.0])
    base = _dry(reference_wire())
    pos0, vel0 = hanging_initial_state(base, top)
    pos0 = pos0.at[-1, 2].add(0.05)
    ts = jnp.array([0.0, 0.3])

    @jax.jit
    @jax.value_and_grad
    def final(x):
        mass, zeta = x
        q = eqx.tree_at(lambda p: (p.payload.mass, p.damping_ratio), base, (mass, zeta))
        if integrator == "kvaerno5":
            ys, _ = _simulate(q, pos0, vel0, top, ts, 0.0, 0.0, smooth=True, fixed_dt=5e-3)
            pos = ys[0][-1]
        else:
            pos = _backward_euler(q, pos0, vel0, top, 2e-3, 150, smooth=True)
        return pos[-1, 2] - top[2]

    x0 = jnp.array([100e3, 2.0])
    _, grad = final(x0)
    for i, h in enumerate((100.0, 1e-2)):
        e = jnp.zeros(2).at[i].set(h)
        fd = (final(x0 + e)[0] - final(x0 - e)[0]) / (2 * h)
        print(f"grad[{i}] = {float(grad[i]):.8e}, central difference {float(fd):.8e}")
        np.testing.assert_allclose(grad[i], fd, rtol=1e-4)


@pytest.mark.parametrize(
    "field, value, match",
    [
        ("length", 0.0, "length"),
        ("length", -5.0, "length"),
        ("diameter", 0.0, "diameter"),
        ("damping_ratio", -0.1, "damping_ratio"),
        ("attached", 1.5, "attached"),
        ("n_elements", 0, "n_elements"),
        ("n_elements", 2.5, "n_elements"),
    ],
)
def test_bad_wire_inputs(field, value, match):
    """(f) Bad parameters: ValueError naming the field and value."""
    p = reference_wire()
    kwargs = dict(
        length=40.0,
        diameter=0.05,
        density=7850.0,
        youngs_modulus=1e11,
        damping_ratio=2.0,
        drag_normal=1.2,
        drag_tangential=0.05,
        added_mass_coefficient=1.0,
        payload=p.payload,
        attached=1.0,
        n_elements=5,
    )
    kwargs[field] = value
    with pytest.raises(ValueError, match=match) as err:
        WireParams(**kwargs)
    assert str(value) in str(err.value)


def test_bad_payload_and_state():
    with pytest.raises(ValueError, match="payload mass.*-1"):
        PayloadParams(
            mass=-1.0, volume=1.0, drag_area=1.0, drag_coefficient=1.0, added_mass_coefficient=0.7
        )
    p = reference_wire()
    top = jnp.array([0.0, 0.0, -20.0])
    pos, vel = hanging_initial_state(p, top)
    check_wire_state(p, pos, vel, top)  # consistent: passes
    with pytest.raises(ValueError, match="pos\\[0\\].*crane tip"):
        check_wire_state(p, pos, vel, top + jnp.array([30.0, 0.0, 0.0]))
    with pytest.raises(ValueError, match="shape"):
        check_wire_state(p, pos[:3], vel, top)
    with pytest.raises(ValueError, match="part"):
        wire_derivative(p, pos, vel, top, ZERO, ZERO, part="everything")


def test_imex_parts_sum_to_total():
    p = reference_wire()
    top = jnp.array([0.0, 0.0, -20.0])
    pos, vel = hanging_initial_state(p, top)
    vel = vel + jnp.array([[0.3, -0.1, 0.2]])
    cur = jnp.array([-0.2, 0.0, 0.0])
    full = wire_derivative(p, pos, vel, top, ZERO, cur)
    stiff = wire_derivative(p, pos, vel, top, ZERO, cur, part="stiff")
    soft = wire_derivative(p, pos, vel, top, ZERO, cur, part="nonstiff")
    for a, b, c in zip(full, stiff, soft, strict=True):
        np.testing.assert_allclose(a, b + c, rtol=1e-12, atol=1e-9)
