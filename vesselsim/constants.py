"""Physical constants: the one place they are defined (SI units).

Every default density and gravitational acceleration in vesselsim refers to these; a model
that needs other values carries them as array leaves (`Hydrodynamics.rho`, `.g`).
"""

RHO_WATER = 1025.0
"""Density of sea water [kg/m³]."""
GRAVITY = 9.81
"""Gravitational acceleration g [m/s²]."""
STEEL_DENSITY = 7850.0
"""Density of steel [kg/m³]: the wire and the reference payload."""
