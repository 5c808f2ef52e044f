"""Control (MODEL.md §10): reference models, DP PID, allocation, thrust control, observer,
crane drives (`crane`) and the gains as design numbers with their file (`design`).

Each controller is a pure function of its gains (an `eqx.Module` of array leaves), its own
explicit state and its inputs, returning its output and the state derivative.
"""

from .allocation import ThrustAllocation, allocate, allocate_saturated, allocation_matrix
from .dp import DPParams, default_dp_gains, dp_derivative, dp_errors
from .observer import (
    ObserverOutput,
    ObserverParams,
    ObserverState,
    default_observer_gains,
    measurement_noise,
    observer_derivative,
    observer_initial_state,
)
from .reference_filter import (
    ReferenceFilterParams,
    ReferenceOutput,
    ReferenceState,
    StepSchedule,
    crane_reference_filter,
    reference_filter_derivative,
    reference_initial_state,
    schedule_value,
    vessel_reference_filter,
    wrap_angle,
)
from .saturation import saturate
from .thrust_control import (
    ThrustControlGains,
    default_thrust_gains,
    thrust_controller_derivative,
    torque_limit,
)

__all__ = [
    # reference_filter, dp, observer
    "DPParams",
    "ObserverOutput",
    "ObserverParams",
    "ObserverState",
    "ReferenceFilterParams",
    "ReferenceOutput",
    "ReferenceState",
    "StepSchedule",
    "crane_reference_filter",
    "default_dp_gains",
    "default_observer_gains",
    "dp_derivative",
    "dp_errors",
    "measurement_noise",
    "observer_derivative",
    "observer_initial_state",
    "reference_filter_derivative",
    "reference_initial_state",
    "saturate",
    "schedule_value",
    "vessel_reference_filter",
    "wrap_angle",
    # allocation, thrust_control
    "ThrustAllocation",
    "ThrustControlGains",
    "allocate",
    "allocate_saturated",
    "allocation_matrix",
    "default_thrust_gains",
    "thrust_controller_derivative",
    "torque_limit",
]
