"""The `vesselsim` command.

`vesselsim demo` integrates the reference vessel + crane with no external forces (no
hydrodynamics yet) and prints how well energy and momentum are kept.
"""

from __future__ import annotations

import argparse
import sys
import time


class UserError(Exception):
    """Bad input from the command line: printed as one line, exit code 2."""


def _positive(name: str, value: float) -> float:
    if not value > 0:
        raise UserError(f"{name} must be > 0 s, got {value}")
    return value


def run_demo(duration: float, out=sys.stdout) -> dict:
    """Free motion of the reference vessel + crane; returns the drift figures."""
    import diffrax
    import jax
    import jax.numpy as jnp
    import numpy as np

    import vesselsim as vs

    mb = vs.reference_multibody()
    q0 = jnp.zeros(mb.n).at[6:].set(vs.reference_crane_angles())
    omega0 = jnp.array([0.5, -0.2, 0.1, 0.02, -0.01, 0.03, 0.3, -0.2, 0.4])
    ts = jnp.linspace(0.0, duration, 61)
    options = dict(solver=diffrax.Dopri8(), rtol=1e-12, atol=1e-12)

    print(f"vesselsim {vs.__version__} demo: free vessel + 3-joint crane, {duration:g} s", file=out)
    # Same shapes, other numbers: compiles once, so the timed run below is pure run time.
    start = time.perf_counter()
    vs.simulate_multibody(mb, q0, omega0, ts * 1e-3, **options)
    compile_s = time.perf_counter() - start
    start = time.perf_counter()
    traj = vs.simulate_multibody(mb, q0, omega0, ts, **options)
    wall_s = time.perf_counter() - start

    energy = np.asarray(traj.kinetic_energy)
    lin, ang = jax.vmap(lambda q, w: vs.inertial_momentum(mb, q, w))(traj.q, traj.omega)
    lin, ang = np.asarray(lin), np.asarray(ang)
    figures = {
        "energy_drift": float(np.max(np.abs(energy / energy[0] - 1.0))),
        "linear_momentum_drift": float(
            np.max(np.linalg.norm(lin - lin[0], axis=1)) / np.linalg.norm(lin[0])
        ),
        "angular_momentum_drift": float(
            np.max(np.linalg.norm(ang - ang[0], axis=1)) / np.linalg.norm(ang[0])
        ),
        "steps": int(traj.num_steps),
        "compile_and_first_run_s": compile_s,
        "wall_time_s": wall_s,
        "real_time_factor": duration / wall_s,
    }
    print(f"  kinetic energy          {energy[0]:.6e} J", file=out)
    for key, value in figures.items():
        print(
            f"  {key:<24}{value:.3e}" if isinstance(value, float) else f"  {key:<24}{value}",
            file=out,
        )
    print(f"  (jax {jax.__version__}, {jax.devices()[0].platform})", file=out)
    return figures


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="vesselsim", description="Differentiable simulator of an offshore crane vessel."
    )
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="free-floating vessel + crane; prints energy drift")
    demo.add_argument("--duration", type=float, default=60.0, help="simulated time [s]")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if args.command == "demo":
            run_demo(_positive("--duration", args.duration))
    except UserError as err:
        print(f"vesselsim: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("vesselsim: interrupted", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
