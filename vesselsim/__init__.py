"""vesselsim: a differentiable JAX simulator of an offshore vessel carrying a crane.

The vessel and its crane are one rigid multibody (`multibody`); every other subsystem
connects to it through a port. One evaluation of the model (`system.closed_loop_rhs`) is
a pipeline: `ports.kinematics` computes ω = B⁻¹p, the link frames, f_p and every port's
position, velocity and Jacobian once; each subsystem (`hydro`, `thrusters`, `wire`,
`control`) reads its port and returns its port force (`ports.Forces`); `ports.quasi_forces`
applies Jᵀ in one place and names each contribution (`Signals.quasi_forces`).

Layout: `kinematics`, `multibody`, `ports` (the port step), `hydro/`, `thrusters`, `wire`,
`control/` (reference models, DP, allocation, thrust control, observer, crane drives,
`design`: gains and their files), `system` (the model: plant, controllers, state, vector
fields), `simulate` (every solve and the chunked driver), `scenario` (what to simulate as
one value: model, environment, operation, controllers, solver settings), `reference`
(MODEL.md §12–13 and `reference_scenario`, imported by no core module), `studies/` (case
study, DP runs, lowering, their I/O and figures; each takes a `Scenario`),
`analysis` (metrics), `constants`, `cli`. Everything a user needs is exported here.

Importing vesselsim turns on JAX's float64 mode: the physics mixes 1e7 kg masses with
millimetre wire stretches, and implicit solves of the stiff wire fail in float32. It does
so without importing JAX (JAX_ENABLE_X64, read when JAX is first imported; JAX's config
where JAX came first), so that importing vesselsim is quick.

The public names below load their submodule on first use (PEP 562). That keeps
`vesselsim --help` quick, and lets the command line choose equinox's runtime-error mode
before equinox is imported (see `vesselsim.cli.console_main`).

Importing vesselsim also sets two XLA:CPU flags (`vesselsim.xla_flags`); they take effect
when vesselsim is imported before the first JAX computation. It leaves the process's CPU
affinity alone: jaxlib 0.10.2's batched LAPACK kernels, which could deadlock its CPU
runtime on two or more CPUs, are gone from the model (its small solves are closed forms and
unrolled factorisations, `vesselsim.linalg`), so nothing needs pinning to one CPU.
"""

import importlib as _importlib
import os as _os
import sys as _sys

from vesselsim.xla_flags import add_safe_cpu_flags as _add_safe_cpu_flags

_add_safe_cpu_flags()


def _enable_x64() -> None:
    """JAX's float64 mode, without importing JAX: JAX reads JAX_ENABLE_X64 when it is
    first imported, so `vesselsim --help` and the signal watcher start before JAX's
    seconds of import; where JAX is already imported, its config is set instead."""
    if "jax" in _sys.modules:
        _sys.modules["jax"].config.update("jax_enable_x64", True)
    else:
        _os.environ["JAX_ENABLE_X64"] = "True"


_enable_x64()

__version__ = "0.1.0"

_EXPORTS = {
    ".constants": ("GRAVITY", "RHO_WATER", "STEEL_DENSITY"),
    ".kinematics": (
        "alpha_transpose",
        "beta",
        "euler_rate_matrix",
        "euler_rate_matrix_inv",
        "rotation",
        "skew",
    ),
    ".multibody": (
        "JOINT_KINDS",
        "Link",
        "Multibody",
        "RigidBody",
        "gravity_quasi_force",
        "inertial_momentum",
        "inertial_to_body",
        "kinetic_energy",
        "mass_matrix",
        "momentum_rate",
        "point_jacobian",
        "point_position",
        "point_quasi_force",
        "point_velocity",
        "quasi_acceleration",
    ),
    ".ports": ("Forces", "Kinematics", "Port", "QuasiForces", "kinematics", "quasi_forces"),
    ".hydro": ("BoxHull", "Environment", "Hydrodynamics", "SeaState", "jonswap", "sea_state"),
    ".thrusters": ("ThrusterParams",),
    ".wire": (
        "PayloadParams",
        "WireParams",
        "WireState",
        "static_tip_load",
        "with_static_tip_load",
    ),
    ".winch": ("WinchParams", "WinchState", "paid_out", "payout_force"),
    ".wind": (
        "CraneWindage",
        "HullWindage",
        "Wind",
        "WindCoefficients",
        "Windage",
        "blendermann_coefficients",
        "npd_spectrum",
        "wind_field",
    ),
    ".control.wind_feedforward": ("WindFeedforward", "anemometer_noise"),
    ".control.winch": ("PayoutPlan", "WinchControlState", "WinchGains"),
    ".control": ("measurement_noise",),
    ".control.crane": ("CraneController", "default_crane_controller", "joint_inertia"),
    ".control.design": (
        "CRANE_DESIGN_FIELDS",
        "DESIGN_FIELDS",
        "CraneDesign",
        "Design",
        "apply_crane_design",
        "apply_design",
        "check_crane_design",
        "check_design",
        "default_crane_design",
        "default_design",
        "load_crane_gains",
        "load_gains",
        "save_crane_gains",
        "save_gains",
        "save_winch_gains",
        "load_winch_gains",
    ),
    ".system": (
        "ClosedLoop",
        "ClosedLoopRun",
        "ClosedLoopState",
        "DPController",
        "JointHold",
        "Signals",
        "VesselModel",
        "WinchLoop",
        "closed_loop_rhs",
        "free_floating_force",
        "default_joint_hold",
        "initial_closed_loop_state",
        "solve_static_equilibrium",
        "static_equilibrium",
        "with_winch_at_rest",
    ),
    ".simulate": (
        "SimulationError",
        "Trajectory",
        "canonical",
        "check_run",
        "default_solver",
        "run_in_chunks",
        "simulate_dp",
        "simulate_free_floating",
        "simulate_multibody",
        "solve_closed_loop",
        "solve_closed_loop_fixed",
        "solve_multibody",
        "solver_name",
    ),
    ".scenario": (
        "Layout",
        "Lowering",
        "Scenario",
        "Sea",
        "Solver",
        "WindSpec",
        "design_dp",
        "design_mass_damping3",
    ),
    ".reference": (
        "REFERENCE_LAYOUT",
        "PAYLOAD_MASS",
        "SEA_FROM_DEG",
        "SEA_HS",
        "SEA_TP",
        "WIRE_LENGTH",
        "case_study_initial",
        "case_study_schedule",
        "default_dp_controller",
        "reference_crane_angles",
        "reference_crane_controller",
        "reference_environment",
        "reference_model",
        "reference_multibody",
        "reference_payload",
        "reference_scenario",
        "reference_sea_state",
        "reference_thrusters",
        "reference_wire",
    ),
    ".studies.case_study": ("CaseStudyResult", "run_case_study"),
    ".studies.io": ("format_summary_table", "write_results"),
    ".studies.lowering": ("LoweringResult", "run_lowering", "write_lowering"),
    ".studies.rao": ("ResponseAmplitudes", "plot_response_amplitudes", "response_amplitudes"),
    ".cli": ("enable_compilation_cache",),
}
_MODULE_OF = {name: module for module, names in _EXPORTS.items() for name in names}

__all__ = sorted(_MODULE_OF)


def __getattr__(name: str):
    module = _MODULE_OF.get(name)
    if module is None:
        raise AttributeError(f"module 'vesselsim' has no attribute {name!r}")
    value = getattr(_importlib.import_module(module, __name__), name)
    globals()[name] = value  # later lookups skip __getattr__
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
