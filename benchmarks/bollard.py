"""Bollard test of the reference thrusters (MODEL.md §9, §10, §12).

Each thruster of `reference_thrusters()` (2 main, 1 bow tunnel; 3.5 MW each) starts from
rest with the vessel held still (u_T = 0) and is driven by the local thrust PI
(`default_thrust_gains`, exact power limit) with a thrust command far above capacity,
forward and reverse, for 60 s (diffrax Tsit5, rtol 1e-9). Printed: the settled thrust,
shaft speed, duct flow, shaft power Q_m ω_p, motor and hydrodynamic torque, the time to
reach 95 % of the final thrust, and the closed-form bollard point (`bollard_point`) for
comparison. Also compile and run time, with the machine and JAX version.

Run: python benchmarks/bollard.py
"""

from __future__ import annotations

import os
import platform
import time

import jax

jax.config.update("jax_enable_x64", True)

import diffrax as dfx  # noqa: E402
import equinox as eqx  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from vesselsim.control.thrust_control import (  # noqa: E402
    default_thrust_gains,
    thrust_controller_derivative,
)
from vesselsim.reference import reference_thrusters  # noqa: E402
from vesselsim.thrusters import bollard_point, thruster_forces, thruster_state_derivative  # noqa: E402

RHO = 1025.0
T_END = 60.0
TS = jnp.linspace(0.0, T_END, 1201)
NAMES = ("main stbd", "main port", "bow tunnel")


def vector_field(t, y, args):
    thrusters, gains, t_c = args
    omega, u_a, z = y
    thrust, _ = thruster_forces(thrusters, omega, u_a, RHO)
    q_m, dz = thrust_controller_derivative(gains, z, t_c, thrust, omega, thrusters.p_max)
    d_omega, d_u = thruster_state_derivative(thrusters, omega, u_a, q_m, jnp.zeros_like(omega), RHO)
    return d_omega, d_u, dz


@eqx.filter_jit
def bollard_run(thrusters, gains, t_c):
    y0 = (jnp.zeros_like(t_c),) * 3
    sol = dfx.diffeqsolve(
        dfx.ODETerm(vector_field),
        dfx.Tsit5(),
        0.0,
        T_END,
        0.01,
        y0,
        args=(thrusters, gains, t_c),
        saveat=dfx.SaveAt(ts=TS),
        stepsize_controller=dfx.PIDController(rtol=1e-9, atol=1e-7),
        max_steps=20_000,
    )
    omega, u_a, z = sol.ys
    thrust, torque = jax.vmap(lambda w, u: thruster_forces(thrusters, w, u, RHO))(omega, u_a)
    q_m = jax.vmap(
        lambda z_, T, w: thrust_controller_derivative(gains, z_, t_c, T, w, thrusters.p_max)[0]
    )(z, thrust, omega)
    return omega, u_a, thrust, torque, q_m, sol.stats["num_steps"]


def main() -> None:
    thrusters = reference_thrusters()
    gains = default_thrust_gains(thrusters, RHO)
    command = jnp.full(3, 1e6, dtype=float)

    start = time.perf_counter()
    jax.block_until_ready(bollard_run(thrusters, gains, command))
    compile_s = time.perf_counter() - start

    print(f"JAX {jax.__version__}, {platform.processor() or platform.machine()}, "
          f"{os.cpu_count()} CPUs, float64")  # fmt: skip
    print(f"thrust command ±{float(command[0]) / 1e3:.0f} kN (above capacity), {T_END:.0f} s\n")
    point = bollard_point(thrusters, RHO)
    for sign, label in ((1.0, "forward"), (-1.0, "reverse")):
        start = time.perf_counter()
        out = jax.block_until_ready(bollard_run(thrusters, gains, sign * command))
        run_s = time.perf_counter() - start
        omega, u_a, thrust, torque, q_m, steps = (np.asarray(x) for x in out)
        print(f"{label}: {int(steps)} steps, {run_s * 1e3:.1f} ms ({T_END / run_s:.0f}× real time)")
        header = (
            f"{'thruster':<11}{'T [kN]':>9}{'ω_p [rad/s]':>13}{'[rpm]':>8}{'u_a [m/s]':>11}"
            f"{'P [MW]':>8}{'Q_m [kN·m]':>12}{'Q_h [kN·m]':>12}{'t95 [s]':>9}"
        )
        print(header)
        for i, name in enumerate(NAMES):
            final = thrust[-1, i]
            t95 = float(TS[np.argmax(np.abs(thrust[:, i]) >= 0.95 * abs(final))])
            print(
                f"{name:<11}{final / 1e3:9.1f}{omega[-1, i]:13.3f}"
                f"{omega[-1, i] * 30 / np.pi:8.1f}{u_a[-1, i]:11.3f}"
                f"{q_m[-1, i] * omega[-1, i] / 1e6:8.3f}{q_m[-1, i] / 1e3:12.1f}"
                f"{torque[-1, i] / 1e3:12.1f}{t95:9.2f}"
            )
        print()
    print("closed-form bollard point at P_max (bollard_point):")
    for i, name in enumerate(NAMES):
        print(
            f"{name:<11}{float(point.thrust[i]) / 1e3:9.1f}{float(point.omega_p[i]):13.3f}"
            f"{float(point.omega_p[i]) * 30 / np.pi:8.1f}{float(point.u_a[i]):11.3f}"
            f"{float(point.power[i]) / 1e6:8.3f}{float(point.q_motor[i]) / 1e3:12.1f}"
            f"{float(point.torque[i]) / 1e3:12.1f}"
        )
    print(f"\ncompile + first run: {compile_s:.2f} s")


if __name__ == "__main__":
    main()
