"""The box hull and its hydrostatics (MODEL.md §5, §12)."""

from __future__ import annotations

import equinox as eqx
from jaxtyping import Array, Float

from .. import validation as check


def _floats_with_freeboard(name, draught, hull) -> None:
    if check.is_concrete((draught, hull.depth)) and not 0.0 < float(draught) < float(hull.depth):
        raise ValueError(
            f"{name} must lie in (0, depth = {float(hull.depth)}) m so the hull "
            f"floats with freeboard, got {float(draught)}"
        )


_CHECKS = {
    "length": ("positive",),
    "beam": ("positive",),
    "depth": ("positive",),
    "draught": (_floats_with_freeboard,),
}


class BoxHull(eqx.Module):
    """A rectangular box hull L × B × H floating at design draught T₀ [m].

    The body origin is midships on the centre line at the design waterline, so the keel
    is at body z = T₀ and the deck at z = −(H − T₀).
    """

    length: Float[Array, ""] = eqx.field(converter=check.as_float)
    beam: Float[Array, ""] = eqx.field(converter=check.as_float)
    depth: Float[Array, ""] = eqx.field(converter=check.as_float)
    draught: Float[Array, ""] = eqx.field(converter=check.as_float)

    def __check_init__(self):
        check.check_fields(self, _CHECKS, prefix="hull.")

    @property
    def waterplane_area(self) -> Float[Array, ""]:
        """A_w = L·B [m²]."""
        return self.length * self.beam

    def draught_at(self, heave) -> Float[Array, ""]:
        """z_d = T₀ + z_n: draught at the body origin for heave z_n [m] (positive down)."""
        return self.draught + heave

    def displacement(self, heave=0.0) -> Float[Array, ""]:
        """Displaced volume ∇ = A_w z_d [m³]."""
        return self.waterplane_area * self.draught_at(heave)

    def metacentre_heights(self, heave=0.0) -> tuple[Array, Array]:
        """(KM_T, KM_L) above the keel [m]: KB + BM, KB = z_d/2, BM = (B² or L²)/(12 z_d)."""
        z_d = self.draught_at(heave)
        kb = 0.5 * z_d
        return kb + self.beam**2 / (12.0 * z_d), kb + self.length**2 / (12.0 * z_d)

    def metacentric_heights(self, kg) -> tuple[Array, Array]:
        """(GM_T, GM_L) [m] at the design draught for a CG at `kg` above the keel."""
        km_t, km_l = self.metacentre_heights()
        return km_t - kg, km_l - kg
