"""vesselsim: a differentiable JAX simulator of an offshore vessel carrying a crane.

Importing vesselsim turns on JAX's float64 mode: the physics mixes 1e7 kg masses with
millimetre wire stretches, and implicit solves of the stiff wire fail in float32.
"""

import jax as _jax

_jax.config.update("jax_enable_x64", True)

from .case_study import CaseStudyResult, run_case_study  # noqa: E402
from .crane_wire import CraneController, default_crane_controller  # noqa: E402
from .hydro import (  # noqa: E402
    BoxHull,
    Environment,
    Hydrodynamics,
    SeaState,
    jonswap,
    sea_state,
)
from .kinematics import (  # noqa: E402
    alpha_transpose,
    beta,
    euler_rate_matrix,
    euler_rate_matrix_inv,
    rotation,
    skew,
)
from .multibody import (  # noqa: E402
    JOINT_KINDS,
    Link,
    Multibody,
    RigidBody,
    gravity_quasi_force,
    inertial_momentum,
    inertial_to_body,
    kinetic_energy,
    mass_matrix,
    momentum_rate,
    point_jacobian,
    point_position,
    point_quasi_force,
    point_velocity,
    quasi_acceleration,
)
from .reference import reference_crane_angles, reference_multibody  # noqa: E402
from .simulate import (  # noqa: E402
    SimulationError,
    Trajectory,
    simulate_multibody,
    solve_multibody,
)
from .system import (  # noqa: E402
    JointHold,
    VesselModel,
    reference_model,
    simulate_free_floating,
    static_equilibrium,
)

__version__ = "0.1.0"

__all__ = [
    "CaseStudyResult",
    "CraneController",
    "default_crane_controller",
    "run_case_study",
    "BoxHull",
    "Environment",
    "Hydrodynamics",
    "JointHold",
    "SeaState",
    "VesselModel",
    "jonswap",
    "reference_model",
    "sea_state",
    "simulate_free_floating",
    "static_equilibrium",
    "JOINT_KINDS",
    "Link",
    "Multibody",
    "RigidBody",
    "SimulationError",
    "Trajectory",
    "alpha_transpose",
    "beta",
    "euler_rate_matrix",
    "euler_rate_matrix_inv",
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
    "reference_crane_angles",
    "reference_multibody",
    "rotation",
    "simulate_multibody",
    "solve_multibody",
    "skew",
]
