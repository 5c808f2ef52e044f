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
