"""Station keeping in a beam wind with and without the DP's wind feed-forward.

The reference vessel (crane, no load) holds N = 0, E = 0, ψ = −25° in the reference sea
(JONSWAP Hs 1.5 m, Tp 8 s from the north) and current, with an NPD wind from 65° (the
starboard beam) of `--speed` m/s at 10 m, steady or with gusts. Prints, for each of
feed-forward on and off, the horizontal position error's RMS [m] after `--after` s, the
RMS errors in N, E and yaw, the peak thrust of any thruster [kN] and each thruster's
time at its torque limit [s].

Run: python benchmarks/wind_feedforward.py --speed 15 [--no-gusts] [--duration 1800]
"""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp

from vesselsim.analysis import station_keeping_summary
from vesselsim.cli import enable_compilation_cache
from vesselsim.reference import default_dp_controller, reference_environment, reference_model
from vesselsim.simulate import simulate_dp
from vesselsim.studies.dp_runs import position_error_rms, wind_summary


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--speed", type=float, default=15.0, help="mean wind at 10 m [m/s]")
    parser.add_argument("--gusts", action=argparse.BooleanOptionalAction, default=True)
    parser.add_argument("--duration", type=float, default=1800.0, help="simulated time [s]")
    parser.add_argument("--after", type=float, default=600.0, help="statistics after [s]")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    enable_compilation_cache()
    model = reference_model()
    env = reference_environment(args.seed, 1.5, 8.0, 0.0, args.speed, 65.0, args.gusts)
    ts = jnp.arange(0.0, args.duration + 0.125, 0.25)
    print(
        f"wind {args.speed:g} m/s from 65° (starboard beam at ψ = −25°), "
        f"{'NPD gusts' if args.gusts else 'steady'}, {args.duration:g} s, statistics after "
        f"{args.after:g} s; jax {jax.__version__} on {jax.default_backend()}"
    )
    for feedforward in (True, False):
        ctrl = default_dp_controller(wind_feedforward=feedforward)
        tick = time.perf_counter()
        run = simulate_dp(model, env, ctrl, ts)
        wall = time.perf_counter() - tick
        s = station_keeping_summary(run, ctrl.start, args.after)
        w = wind_summary(run, args.after)
        rms = position_error_rms(run, ctrl.start, args.after)
        print(
            f"  feed-forward {'on ' if feedforward else 'off'}: position RMS "
            f"{rms:.3f} m (N {s['north_error_rms_m']:.3f}, "
            f"E {s['east_error_rms_m']:.3f} m, yaw {s['yaw_error_rms_deg']:.3f}°), peak thrust "
            f"{w['peak_thrust_kn']:.1f} kN, at the torque limit "
            f"{', '.join(f'{x:.0f}' for x in s['saturated_time_s'])} s, mean wind force "
            f"{', '.join(f'{x:.1f}' for x in w['wind_force_mean_kn'])} kN (X, Y, N kN·m); "
            f"wall {wall:.0f} s"
        )


if __name__ == "__main__":
    main()
