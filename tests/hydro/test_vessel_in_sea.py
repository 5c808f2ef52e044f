"""The assembled vessel in calm water, in current and in waves (MODEL.md §5–8, §12)."""

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import vesselsim as vs
import vesselsim.system
from vesselsim.hydro.model import Environment
from vesselsim.reference import reference_model, reference_sea_state
from vesselsim.simulate import simulate_free_floating
from vesselsim.system import static_equilibrium

from ..finite_differences import (
    assert_grad_matches_central_differences,
    assert_jvp_matches_central_differences,
)

RHO, G = 1025.0, 9.81
L, B, H = 107.0, 22.0, 10.0


def undamped(model):
    """The model with all damping and drag switched off."""
    return eqx.tree_at(
        lambda m: (m.hydro.linear_damping, m.hydro.drag_coefficient),
        model,
        (jnp.zeros(6), jnp.asarray(0.0)),
    )


def zero_crossing_period(t, x):
    """Mean period from upward zero crossings of x − mean, linearly interpolated."""
    x = x - np.mean(x)
    idx = np.nonzero((x[:-1] < 0) & (x[1:] >= 0))[0]
    crossings = t[idx] - x[idx] * (t[idx + 1] - t[idx]) / (x[idx + 1] - x[idx])
    return np.mean(np.diff(crossings))


@pytest.fixture(scope="module")
def calm_free_decay():
    """k = 0, no damping: heave and roll decays from small offsets (one shared solve)."""
    model = undamped(reference_model(crane=False))
    q0 = jnp.zeros(6).at[2].set(0.02).at[3].set(0.01)
    ts = jnp.linspace(0.0, 60.0, 2401)
    return model, simulate_free_floating(model, Environment(), ts, q0=q0, rtol=1e-10, atol=1e-10)


def test_free_heave_period(calm_free_decay):
    model, traj = calm_free_decay
    m = 12_350e3
    a33 = float(model.hydro.added_mass[2])
    expected = 2 * np.pi * np.sqrt((m + a33) / (RHO * G * L * B))
    period = zero_crossing_period(np.asarray(traj.t), np.asarray(traj.q[:, 2]))
    assert abs(period / expected - 1) < 0.01, (period, expected)


def test_free_roll_period(calm_free_decay):
    model, traj = calm_free_decay
    m = 12_350e3
    i_xx = m * (0.35 * B) ** 2
    a44 = float(model.hydro.added_mass[3])
    t0 = m / (RHO * L * B)  # design draught
    gm_t = t0 / 2 + B**2 / (12 * t0) - 6.0  # KB + BM − KG of the box
    expected = 2 * np.pi * np.sqrt((i_xx + a44) / (RHO * G * L * B * t0 * gm_t))
    period = zero_crossing_period(np.asarray(traj.t), np.asarray(traj.q[:, 3]))
    assert abs(period / expected - 1) < 0.01, (period, expected)
    assert abs(gm_t - 4.4392) < 1e-3  # MODEL.md §12's derived GM_T


@pytest.mark.parametrize("crane", [False, True])
def test_static_draught_is_mass_over_waterplane(crane):
    """Released from the design waterline, the vessel settles at z_d = m_total / (ρ A_w)."""
    model = reference_model(crane=crane)
    mb = model.multibody
    total = float(mb.vessel.mass) + sum(float(link.body.mass) for link in mb.links)
    expected = total / (RHO * L * B)
    q0 = jnp.zeros(mb.n)
    if crane:
        q0 = q0.at[6:].set(vs.reference_crane_angles())
    traj = simulate_free_floating(model, Environment(), jnp.array([0.0, 150.0, 200.0]), q0=q0)
    draught = float(model.hydro.hull.draught) + np.asarray(traj.q[1:, 2])
    assert np.all(np.abs(draught - expected) < 1e-3), (draught, expected)
    # The Newton solve of the same balance agrees.
    q_eq = static_equilibrium(model)
    assert abs(float(model.hydro.hull.draught + q_eq[2]) - expected) < 1e-3


def test_current_drag_on_a_vessel_held_still():
    """At rest in a current V_c: the damping force is D_L V_c + ½ ρ C_D A_p |V_c| V_c."""
    from vesselsim.hydro.model import vessel_hydro_force

    model = reference_model(crane=False)
    t0 = float(model.hydro.hull.draught)
    rng = np.random.default_rng(0)
    for _ in range(5):
        current = np.array([*rng.uniform(-1.0, 1.0, 2), 0.0])
        psi = rng.uniform(-np.pi, np.pi)
        q = jnp.zeros(6).at[5].set(psi)
        still = Environment(current=current)
        force = vessel_hydro_force(model.hydro, still, 0.0, q, jnp.zeros(6))
        baseline = vessel_hydro_force(model.hydro, Environment(), 0.0, q, jnp.zeros(6))
        c, s = np.cos(psi), np.sin(psi)
        v_b = np.array([c * current[0] + s * current[1], -s * current[0] + c * current[1]])
        area = np.array([B * t0, L * t0])
        d_lin = np.asarray(model.hydro.linear_damping[0:2])
        expected = d_lin * v_b + 0.5 * RHO * 1.0 * area * np.abs(v_b) * v_b
        np.testing.assert_allclose(np.asarray(force - baseline)[0:2], expected, rtol=1e-10)


@pytest.fixture(scope="module")
def reference_sea_run():
    """The reference vessel + crane free in the reference sea and current, 600 s.

    Heading west, so the waves from the north come in on the beam and excite roll.
    """
    model = reference_model()
    env = Environment(reference_sea_state(jax.random.key(7)), [-0.2, 0.0, 0.0])
    q0 = static_equilibrium(model).at[5].set(np.deg2rad(-90.0))
    ts = jnp.arange(0.0, 600.0, 0.25)
    return simulate_free_floating(model, env, ts, q0=q0, rtol=1e-6, atol=1e-6)


def spectral_peak_period(t, x, after=100.0, segments=4):
    """Period of the peak of a Welch-averaged (Hann) FFT power spectrum, after `after` s."""
    x = x[t >= after]
    n = x.size // segments
    parts = x[: n * segments].reshape(segments, n)
    parts = (parts - parts.mean(axis=1, keepdims=True)) * np.hanning(n)
    spec = np.sum(np.abs(np.fft.rfft(parts, axis=1)) ** 2, axis=0)
    freq = np.fft.rfftfreq(n, t[1] - t[0])
    return 1.0 / freq[1 + np.argmax(spec[1:])]


def test_response_in_the_reference_sea(reference_sea_run):
    traj = reference_sea_run
    t = np.asarray(traj.t)
    assert np.all(np.isfinite(np.asarray(traj.q))) and np.all(np.isfinite(np.asarray(traj.p)))
    # Lightly damped roll (5 %) rings at its natural period, 2π sqrt((I + A44)/(ρ g ∇ GM_T))
    # ≈ 8.4 s with the crane aboard; the spectrum's bins here are 125 s / j.
    roll_period = spectral_peak_period(t, np.asarray(traj.q[:, 3]))
    assert 7.6 < roll_period < 9.2, roll_period
    # Heave (20 % damped, natural 6.4 s) follows the sea, which peaks at Tp = 8 s.
    heave_period = spectral_peak_period(t, np.asarray(traj.q[:, 2]))
    assert 6.0 < heave_period < 9.0, heave_period
    # The crane is held and the vessel drifts south with the current.
    assert np.max(np.abs(np.asarray(traj.q)[:, 6:] - np.asarray(traj.q)[0, 6:])) < 0.05
    assert float(traj.q[-1, 0]) < -20.0


def _wave_response_cost(adjoint):
    """The mean square roll and heave of a 60 s response as a function of θ = (Hs, roll
    damping, heave added mass), fixed step; `adjoint` for diffrax."""
    from vesselsim.hydro.sea import sea_state

    base = reference_model(crane=False)
    key = jax.random.key(3)
    q0 = jnp.zeros(6).at[5].set(np.deg2rad(-60.0))
    ts = jnp.linspace(0.0, 60.0, 121)

    def cost(theta):
        hs, d44, a33 = theta
        model = eqx.tree_at(
            lambda m: (m.hydro.linear_damping, m.hydro.added_mass),
            base,
            (base.hydro.linear_damping.at[3].set(d44), base.hydro.added_mass.at[2].set(a33)),
        )
        env = Environment(sea_state(hs, 8.0, 3.0, 50, np.pi, key), [-0.2, 0.0, 0.0])
        traj = vs.solve_multibody(
            model.multibody,
            q0,
            jnp.zeros(6),
            ts,
            vs.system.free_floating_force,
            (model, env, None),
            model.hydro.g,
            model.hydro.added_mass_matrix(6),
            dt=0.05,
            adjoint=adjoint,
        )
        return jnp.mean(traj.q[:, 3] ** 2) + jnp.mean(traj.q[:, 2] ** 2)

    theta = jnp.array([1.5, float(base.hydro.linear_damping[3]), float(base.hydro.added_mass[2])])
    return cost, theta


def test_gradients_through_a_wave_simulation_match_finite_differences():
    """Forward mode: d/dθ of a 60 s response cost, θ = (Hs, roll damping, heave added
    mass), against central differences (steps 1e-4 of each component)."""
    cost, theta = _wave_response_cost(diffrax.ForwardMode())
    steps = [1e-4 * float(x) for x in theta]
    assert_jvp_matches_central_differences(cost, theta, steps, rtol=1e-4)


@pytest.mark.slow  # ~1.5 min on one core: compiling reverse mode through the solve
def test_reverse_mode_gradients_through_a_wave_simulation_match_finite_differences():
    """The same with jax.grad (diffrax's checkpointed adjoint)."""
    cost, theta = _wave_response_cost(None)
    steps = [1e-4 * float(x) for x in theta]
    assert_grad_matches_central_differences(cost, theta, steps, rtol=1e-4)
