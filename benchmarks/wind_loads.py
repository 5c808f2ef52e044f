"""The steady wind loads through the model's ports against the coefficient table.

The reference vessel without its crane, at rest, in a steady 15 m/s wind from the north,
turned to 8 headings: the surge, sway and yaw rows of the wind's quasi-force against
½ ρ_a V² A C(γ) read from the table row of the relative angle γ. Then the crane alone,
slewed horizontal to port and to starboard, in a head wind: its wind yaw moment.

Run: python benchmarks/wind_loads.py
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from vesselsim.hydro.model import Environment
from vesselsim.reference import default_dp_controller, reference_model, reference_wind
from vesselsim.system import ClosedLoop, closed_loop_rhs, initial_closed_loop_state
from vesselsim.wind import RHO_AIR

SPEED = 15.0
rhs = eqx.filter_jit(closed_loop_rhs)


def held(model, psi_deg, joints=None):
    ctrl = default_dp_controller()
    state = initial_closed_loop_state(model, ctrl)
    q = state.q.at[2:6].set(0.0).at[5].set(np.deg2rad(psi_deg))
    if joints is not None:
        q = q.at[6:].set(jnp.asarray(joints))
    state = eqx.tree_at(lambda s: s.q, state, q)
    wind = reference_wind(SPEED, 0.0, gusts=False)
    return rhs(0.0, state, ClosedLoop(model, Environment(None, (0.0, 0.0, 0.0), wind), ctrl))[1]


def main() -> None:
    model = reference_model(crane=False)
    w = model.windage.hull
    table = np.asarray(w.coefficients.table)
    q = 0.5 * RHO_AIR * SPEED**2
    areas = np.array(
        [float(w.frontal_area), float(w.lateral_area), float(w.lateral_area * w.length)]
    )
    worst = 0.0
    for psi in (0, 40, 90, 130, 180, 220, 270, 320):
        gamma = (0.0 - psi) % 360.0
        expected = q * areas * table[int(round(gamma / 10.0)) % 36][[0, 1, 3]]
        got = np.asarray(held(model, psi).quasi_forces.wind)[[0, 1, 5]]
        rel = np.max(np.abs(got - expected)) / np.max(np.abs(expected))
        worst = max(worst, rel)
        print(
            f"  γ {gamma:5.0f}°: X {got[0] / 1e3:9.3f} kN, Y {got[1] / 1e3:9.3f} kN, "
            f"N {got[2] / 1e3:10.2f} kN·m; largest deviation from the table {rel:.1e}"
        )
    print(f"hull: largest relative deviation over the 8 angles {worst:.1e}")
    crane = reference_model()
    for slew in (90.0, -90.0):
        signals = held(crane, 0.0, [np.deg2rad(slew), 0.0, 0.0])
        n = float(np.asarray(signals.quasi_forces.crane_wind)[5])
        side = "port" if slew > 0 else "starboard"
        print(f"crane slewed to {side} ({slew:+g}°), head wind: yaw moment {n / 1e3:+.3f} kN·m")


if __name__ == "__main__":
    main()
