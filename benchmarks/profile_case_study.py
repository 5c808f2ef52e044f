"""Where the time of the case study goes: the cost of each piece of one IMEX step.

One KenCarp4 step evaluates the explicit part (waves, drift, hydrodynamics, thrusters,
every controller, the wire's drag and buoyancy) at its 7 stages, the stiff part (wire
elements and the tip force) in every Newton/chord iteration of 6 implicit stages, and its
Jacobian (94 × 94, forward mode) once per step. This script times each, jitted, on the
loaded model at the case study's initial state, and the same explicit part in calm water
(no wave panels) to isolate the wave excitation.

Run: python benchmarks/profile_case_study.py
"""

from __future__ import annotations

import platform
import time

import jax
import jax.flatten_util
import numpy as np

import vesselsim  # noqa: F401  (float64)
from vesselsim.control.crane import default_crane_controller
from vesselsim.hydro.model import Environment
from vesselsim.reference import (
    case_study_initial,
    case_study_schedule,
    default_dp_controller,
    reference_environment,
    reference_model,
)
from vesselsim.simulate import canonical
from vesselsim.system import (
    ClosedLoop,
    closed_loop_explicit_field,
    closed_loop_stiff_field,
    initial_closed_loop_state,
)


def per_call(fn, x, repeats=200) -> float:
    """Median wall time of one call [µs] (after compiling)."""
    fn = jax.jit(fn)
    jax.block_until_ready(fn(x))
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        jax.block_until_ready(fn(x))
        times.append(time.perf_counter() - start)
    return float(np.median(times)) * 1e6


def main():
    model = reference_model(wire=True)
    ctrl = default_dp_controller(schedule=case_study_schedule(), start=case_study_initial())
    q0 = initial_closed_loop_state(reference_model(wire=0.0), ctrl).q
    crane = default_crane_controller(model.multibody, q0[6:])
    state = initial_closed_loop_state(model, ctrl, None, crane)
    env = reference_environment(0)
    (model, env, ctrl, crane, state) = canonical((model, env, ctrl, crane, state))
    flat, unravel = jax.flatten_util.ravel_pytree(state)

    def explicit(environment):
        args = ClosedLoop(model, environment, ctrl, crane)
        return lambda y: jax.flatten_util.ravel_pytree(
            closed_loop_explicit_field(10.0, unravel(y), args)
        )[0]

    def stiff(y):
        args = ClosedLoop(model, env, ctrl, crane)
        return jax.flatten_util.ravel_pytree(closed_loop_stiff_field(10.0, unravel(y), args))[0]

    print(
        f"JAX {jax.__version__}, {platform.processor() or platform.machine()}, "
        f"{jax.default_backend()}, float64; state size {flat.shape[0]}"
    )
    rows = {
        "explicit part, reference sea": per_call(explicit(env), flat),
        "explicit part, calm water": per_call(explicit(Environment(current=env.current)), flat),
        "stiff part (wire + tip force)": per_call(stiff, flat),
        "stiff Jacobian (jacfwd)": per_call(jax.jacfwd(stiff), flat),
    }
    for name, us in rows.items():
        print(f"  {name:34s} {us:9.1f} µs")
    waves = rows["explicit part, reference sea"] - rows["explicit part, calm water"]
    print(f"  wave excitation + drift share of the explicit part: {waves:.1f} µs")
    step = 7 * rows["explicit part, reference sea"] + rows["stiff Jacobian (jacfwd)"]
    iteration = rows["stiff part (wire + tip force)"]
    print(
        f"  per step, without the iterations: 7 explicit + 1 Jacobian ≈ {step / 1e3:.2f} ms; "
        f"each chord iteration adds one stiff evaluation ({iteration:.0f} µs)"
    )


if __name__ == "__main__":
    main()
