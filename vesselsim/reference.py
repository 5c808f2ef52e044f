"""The reference configuration of MODEL.md §12: the case-study vessel and its crane.

Every number here is the spec's (read, reconstructed or default, as MODEL.md marks them).
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from .multibody import Link, Multibody, RigidBody

RHO_WATER = 1025.0  # kg/m³
GRAVITY = 9.81  # m/s²

HULL_LENGTH = 107.0  # m
HULL_BEAM = 22.0  # m
HULL_DEPTH = 10.0  # m
VESSEL_MASS = 12_350e3  # kg
VESSEL_KG = 6.0  # m above keel, vessel alone
DESIGN_DRAUGHT = VESSEL_MASS / (RHO_WATER * HULL_LENGTH * HULL_BEAM)  # m, T₀ ≈ 5.1184

CRANE_BASE = (-35.0, 0.0, -(HULL_DEPTH - DESIGN_DRAUGHT))  # body frame, on deck [m]
KING_HEIGHT, KING_MASS = 7.0, 10e3  # m, kg
BOOM_LENGTH, BOOM_MASS = 15.0, 6e3
JIB_LENGTH, JIB_MASS = 10.0, 3e3
LINK_RADIUS = 0.5  # m, solid-cylinder inertia
CRANE_ANGLES_DEG = (90.0, 30.0, 30.0)  # slew, luff, jib: initial = reference


def cylinder_inertia(mass: float, length: float, radius: float, axis: int) -> np.ndarray:
    """Inertia [kg·m²] about the CG of a solid cylinder whose long axis is `axis` (0, 1, 2)."""
    transverse = mass * (3.0 * radius**2 + length**2) / 12.0
    inertia = np.full(3, transverse)
    inertia[axis] = 0.5 * mass * radius**2
    return np.diag(inertia)


def reference_vessel() -> RigidBody:
    """The hull as a rigid body: 12 350 t, CG at KG 6 m, radii 0.35 B, 0.25 L, 0.25 L."""
    radii = np.array([0.35 * HULL_BEAM, 0.25 * HULL_LENGTH, 0.25 * HULL_LENGTH])
    cg = [0.0, 0.0, DESIGN_DRAUGHT - VESSEL_KG]  # body z is down from the waterline
    return RigidBody(VESSEL_MASS, cg, np.diag(VESSEL_MASS * radii**2), name="vessel")


def reference_crane_links() -> tuple[Link, Link, Link]:
    """Slew (about body −z), luff (about y, q2 > 0 raises) and jib (about −y) links."""
    king = Link(
        "revolute",
        axis=[0.0, 0.0, -1.0],
        offset=CRANE_BASE,
        mass=KING_MASS,
        cg=[0.0, 0.0, -KING_HEIGHT / 2],
        inertia=cylinder_inertia(KING_MASS, KING_HEIGHT, LINK_RADIUS, axis=2),
        name="king",
    )
    boom = Link(
        "revolute",
        axis=[0.0, 1.0, 0.0],
        offset=[0.0, 0.0, -KING_HEIGHT],
        mass=BOOM_MASS,
        cg=[BOOM_LENGTH / 2, 0.0, 0.0],
        inertia=cylinder_inertia(BOOM_MASS, BOOM_LENGTH, LINK_RADIUS, axis=0),
        name="boom",
    )
    jib = Link(
        "revolute",
        axis=[0.0, -1.0, 0.0],
        offset=[BOOM_LENGTH, 0.0, 0.0],
        mass=JIB_MASS,
        cg=[JIB_LENGTH / 2, 0.0, 0.0],
        inertia=cylinder_inertia(JIB_MASS, JIB_LENGTH, LINK_RADIUS, axis=0),
        name="jib",
    )
    return king, boom, jib


def reference_multibody() -> Multibody:
    """Vessel plus the 3-joint crane of MODEL.md §12, with no hydrodynamics."""
    return Multibody(reference_vessel(), reference_crane_links())


def reference_crane_angles() -> jnp.ndarray:
    """Initial (= reference) crane joint angles [rad]: 90°, 30°, 30°."""
    return jnp.deg2rad(jnp.array(CRANE_ANGLES_DEG))


CRANE_TIP = (JIB_LENGTH, 0.0, 0.0)  # in the jib frame [m]
CRANE_TIP_BODY = 3


# --- Hydrodynamics (MODEL.md §5–8, §12) ------------------------------------------------

ADDED_MASS_FACTORS = (0.05, 0.2, 1.0, 0.3, 1.0, 0.2)  # of m, m, m, I_xx, I_yy, I_zz
DAMPING_TIME_CONSTANT = 100.0  # s: surge, sway, yaw damping = (mass + added) / 100 s
DAMPING_RATIOS = (0.20, 0.05, 0.20)  # heave, roll, pitch, of critical
DRAG_COEFFICIENT = 1.0
DRIFT_COEFFICIENTS = (0.3, 0.5)  # c_surge, c_sway
PANELS = (100, 5)  # along x, along y: 1.07 m × 4.4 m
SEA_HS, SEA_TP, SEA_GAMMA, SEA_COMPONENTS = 1.5, 8.0, 3.0, 50
SEA_FROM_DEG = 0.0  # waves from the north: they travel towards 180°
CURRENT = (-0.2, 0.0, 0.0)  # m/s NED: 0.2 m/s flowing south


def reference_hull():
    """The 107 m × 22 m × 10 m box at its design draught T₀ = m / (ρ L B)."""
    from .hydro.hull import BoxHull

    return BoxHull(HULL_LENGTH, HULL_BEAM, HULL_DEPTH, DESIGN_DRAUGHT)


def reference_hydrodynamics():
    """Added mass, damping, drag, drift and the 100 × 5 bottom panels of MODEL.md §12.

    Heave, roll and pitch damping are fractions of critical, 2ζ sqrt(K (M + A)), with the
    vessel-alone stiffnesses ρ g A_w, ρ g ∇ GM_T and ρ g ∇ GM_L.
    """
    from .hydro.model import Hydrodynamics
    from .hydro.waves import box_bottom_grid

    hull = reference_hull()
    vessel = reference_vessel()
    m = VESSEL_MASS
    inertia = np.diag(np.asarray(vessel.inertia))
    rigid = np.array([m, m, m, *inertia])
    added = rigid * np.array(ADDED_MASS_FACTORS)
    volume = float(hull.displacement())
    gm_t, gm_l = (float(x) for x in hull.metacentric_heights(VESSEL_KG))
    stiffness = (
        RHO_WATER * GRAVITY * np.array([HULL_LENGTH * HULL_BEAM, volume * gm_t, volume * gm_l])
    )
    critical = 2.0 * np.sqrt(stiffness * (rigid + added)[2:5])
    linear = (rigid + added) / DAMPING_TIME_CONSTANT
    linear[2:5] = np.array(DAMPING_RATIOS) * critical
    panels = box_bottom_grid(HULL_LENGTH, HULL_BEAM, DESIGN_DRAUGHT, *PANELS)
    return Hydrodynamics(
        hull, panels, added, linear, DRAG_COEFFICIENT, DRIFT_COEFFICIENTS, RHO_WATER, GRAVITY
    )


def reference_sea_state(key, hs=SEA_HS, tp=SEA_TP, from_deg=SEA_FROM_DEG):
    """JONSWAP Hs 1.5 m, Tp 8 s, γ 3, 50 components, from the north (from_deg 0)."""
    from .hydro.sea import sea_state

    towards = np.deg2rad((from_deg + 180.0) % 360.0)
    return sea_state(hs, tp, SEA_GAMMA, SEA_COMPONENTS, towards, key)
