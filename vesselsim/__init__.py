"""vesselsim: a differentiable JAX simulator of an offshore vessel carrying a crane.

Importing vesselsim turns on JAX's float64 mode: the physics mixes 1e7 kg masses with
millimetre wire stretches, and implicit solves of the stiff wire fail in float32.

The public names below load their submodule on first use (PEP 562). That keeps
`vesselsim --help` quick, and lets the command line choose equinox's runtime-error mode
before equinox is imported (see `vesselsim.cli.console_main`).

Importing vesselsim also restricts the process to one CPU and sets two XLA:CPU flags: with
more CPUs, jaxlib 0.10.2's batched LAPACK kernels can deadlock the CPU runtime (see
`vesselsim._xla_flags`; VESSELSIM_ALL_CPUS=1 opts out). Both take effect when vesselsim is
imported before the first JAX computation.
"""

import importlib as _importlib

from vesselsim._xla_flags import add_safe_cpu_flags as _add_safe_cpu_flags
from vesselsim._xla_flags import pin_to_one_cpu as _pin_to_one_cpu

_add_safe_cpu_flags()
_pin_to_one_cpu()

import jax as _jax  # noqa: E402

_jax.config.update("jax_enable_x64", True)

__version__ = "0.1.0"

_EXPORTS = {
    ".case_study": ("CaseStudyResult", "run_case_study"),
    ".crane_wire": ("CraneController", "default_crane_controller"),
    ".hydro": ("BoxHull", "Environment", "Hydrodynamics", "SeaState", "jonswap", "sea_state"),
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
    ".reference": ("reference_crane_angles", "reference_multibody"),
    ".simulate": ("SimulationError", "Trajectory", "simulate_multibody", "solve_multibody"),
    ".system": (
        "JointHold",
        "VesselModel",
        "reference_model",
        "simulate_free_floating",
        "static_equilibrium",
    ),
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
