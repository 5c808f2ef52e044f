"""Wind: the NPD mean wind and gusts (`field`, `spectrum`) and the loads they put on the
hull and the crane (`loads`)."""

from .field import (
    GUST_COMPONENTS,
    GUST_FREQUENCY_MAX,
    GUST_FREQUENCY_MIN,
    Wind,
    gust,
    gust_variance,
    wind_field,
    wind_speed,
    wind_velocity,
    wrap_direction,
)
from .loads import (
    OFFSHORE_SUPPLY_VESSEL,
    RHO_AIR,
    BlendermannType,
    CraneWindage,
    HullWindage,
    Windage,
    WindCoefficients,
    blendermann_coefficients,
    crane_wind_forces,
    hull_wind_load,
    relative_wind,
)
from .spectrum import npd_profile, npd_spectrum, npd_variance

__all__ = [
    "GUST_COMPONENTS",
    "GUST_FREQUENCY_MAX",
    "GUST_FREQUENCY_MIN",
    "OFFSHORE_SUPPLY_VESSEL",
    "RHO_AIR",
    "BlendermannType",
    "CraneWindage",
    "HullWindage",
    "Wind",
    "WindCoefficients",
    "Windage",
    "blendermann_coefficients",
    "crane_wind_forces",
    "gust",
    "gust_variance",
    "hull_wind_load",
    "npd_profile",
    "npd_spectrum",
    "npd_variance",
    "relative_wind",
    "wind_field",
    "wind_speed",
    "wind_velocity",
    "wrap_direction",
]
