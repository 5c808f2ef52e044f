"""Hydrodynamics of the hull: restoring, added mass, damping, current, waves and drift."""

from .drift import drift_force
from .hull import BoxHull
from .model import Environment, Hydrodynamics, hydro_quasi_force, vessel_hydro_force
from .sea import SeaState, calm_sea, sea_state, sea_state_from_components, wave_elevation
from .spectrum import jonswap
from .waves import (
    WALLS,
    BottomGrid,
    PanelMesh,
    WettedBox,
    box_bottom_grid,
    box_wall_loads,
    wave_excitation,
    wave_excitation_box,
    wave_excitation_grid,
    wave_excitation_mesh,
    wetted_box,
)

__all__ = [
    "BottomGrid",
    "BoxHull",
    "Environment",
    "Hydrodynamics",
    "PanelMesh",
    "SeaState",
    "WALLS",
    "WettedBox",
    "box_bottom_grid",
    "box_wall_loads",
    "calm_sea",
    "drift_force",
    "hydro_quasi_force",
    "jonswap",
    "sea_state",
    "sea_state_from_components",
    "vessel_hydro_force",
    "wave_elevation",
    "wave_excitation",
    "wave_excitation_box",
    "wave_excitation_grid",
    "wave_excitation_mesh",
    "wetted_box",
]
