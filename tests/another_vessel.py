"""A vessel that is not the reference: four thrusters and a two-joint crane.

Built from the library's generic pieces only (no `vesselsim.reference` builder), so the
tests that run it show that nothing in the core, the studies or the outputs assumes the
reference vessel's three thrusters and three joints. Every number is plausible, none is
anyone's vessel:

Hull: a box L × B × H = 90 m × 20 m × 9 m, 8 100 t (design draught T₀ = m / (ρ L B) =
4.3902 m), CG at KG 5.5 m above the keel (GM_T ≈ 4.29 m), radii of gyration 0.35 B,
0.25 L, 0.25 L about the CG. Added mass (0.05 m, 0.2 m, 1.0 m, 0.3 I_xx, 1.0 I_yy,
0.2 I_zz); linear damping in surge, sway, yaw (mass + added) / 80 s, heave, roll, pitch
25 %, 6 %, 25 % of critical; quadratic drag C_D 1.0; drift c_surge 0.3, c_sway 0.5;
waves on the bottom in 90 × 5 panels (1 m × 4 m).

Thrusters (body frame, origin midships at the design waterline; all 1 m above the keel,
z = T₀ − 1 = 3.3902 m; p_0.7 0.5 rad, C_L 1.0, C_D 0.8):
  0 main_stbd:    r = (−42, +6), u = +x, R 1.3 m, 2.5 MW, J_p 3500 kg·m², d_p 200 N·m·s/rad,
                  Kort nozzle 1.3 m long
  1 main_port:    r = (−42, −6), u = +x, as 0
  2 bow_tunnel:   r = (+38, 0), u = +y, R 0.9 m, 1.5 MW, J_p 800 kg·m², d_p 45 N·m·s/rad,
                  tunnel across the beam (20 m)
  3 stern_tunnel: r = (−32, 0), u = +y, as 2
The duct water masses are `duct_fluid_mass` (ρ π R² L_duct).

Crane on the after deck, base at (−25, 0, −(H − T₀)) m:
  joint 1 slew: revolute about body −z (q > 0 turns the boom to port); the pedestal,
      5 m high, 8 t, a solid cylinder of radius 0.6 m;
  joint 2 luff: revolute about the pedestal's y axis at its top (q > 0 raises the
      boom); the boom, 20 m, 7 t, a solid cylinder of radius 0.5 m along it.
  Tip at the boom's end, (20, 0, 0) m in the boom's frame. Start pose = set-point:
  slew 90° (boom to port), luff 40°.

Wire and payload: steel wire D_w 0.04 m, 30 m, 4 elements, E 1e11 Pa, ζ 2, C_dn 1.2,
C_dt 0.05, C_a 1.0; a 50 t steel payload (6.37 m³), drag area 4 m², C_D 1.0, C_a 0.7.

Windage: the freeboard (L × (H − T₀)) and a 25 m × 10 m deckhouse 30 m forward of
midships, Blendermann's offshore supply vessel coefficients; pedestal and boom as
cylinders of their diameters (C_D 1.2).

The scenario: a JONSWAP sea Hs 1.0 m, Tp 7 s, γ 3.3, 30 components from 20° (NNE),
a 0.15 m/s current flowing west, station keeping at N 0, E 0, ψ 10° (or, with
`manoeuvre=True`, a 5 m step north at 10 s).
"""

from __future__ import annotations

import numpy as np

from vesselsim.constants import GRAVITY, RHO_WATER, STEEL_DENSITY
from vesselsim.control.reference_filter import StepSchedule
from vesselsim.hydro.hull import BoxHull
from vesselsim.hydro.model import Hydrodynamics
from vesselsim.hydro.waves import box_bottom_grid
from vesselsim.multibody import Link, Multibody, RigidBody, cylinder_inertia
from vesselsim.scenario import Layout, Scenario, Sea
from vesselsim.system import VesselModel
from vesselsim.thrusters import ThrusterParams, duct_fluid_mass
from vesselsim.wind.loads import (
    OFFSHORE_SUPPLY_VESSEL,
    CraneWindage,
    HullWindage,
    Windage,
    blendermann_coefficients,
)
from vesselsim.wire import PayloadParams, WireParams

LENGTH, BEAM, DEPTH = 90.0, 20.0, 9.0  # m
MASS = 8_100e3  # kg
KG = 5.5  # m above the keel
DRAUGHT = MASS / (RHO_WATER * LENGTH * BEAM)  # m, T₀ ≈ 4.3902
PANELS = (90, 5)

CRANE_BASE = (-25.0, 0.0, -(DEPTH - DRAUGHT))  # body frame, on deck [m]
PEDESTAL_HEIGHT, PEDESTAL_MASS, PEDESTAL_RADIUS = 5.0, 8e3, 0.6  # m, kg, m
BOOM_LENGTH, BOOM_MASS, BOOM_RADIUS = 20.0, 7e3, 0.5
CRANE_POSE_DEG = (90.0, 40.0)  # slew, luff
TIP = (BOOM_LENGTH, 0.0, 0.0)  # in the boom's frame [m]

PAYLOAD_MASS = 50e3  # kg
WIRE_LENGTH = 30.0  # m

#: The names the outputs give the thrusters and joints.
LAYOUT = Layout(("main_stbd", "main_port", "bow_tunnel", "stern_tunnel"), ("slew", "luff"))
#: Station-keeping set-point: N [m], E [m], ψ [rad].
START = (0.0, 0.0, float(np.deg2rad(10.0)))
SEA = Sea(hs=1.0, tp=7.0, waves_from_deg=20.0, seed=1, gamma=3.3, components=30)
CURRENT = (0.0, -0.15, 0.0)  # m/s NED: flowing west


def vessel_body() -> RigidBody:
    """The hull as a rigid body: 8 100 t, CG at KG 5.5 m, radii 0.35 B, 0.25 L, 0.25 L."""
    radii = np.array([0.35 * BEAM, 0.25 * LENGTH, 0.25 * LENGTH])
    return RigidBody(MASS, [0.0, 0.0, DRAUGHT - KG], np.diag(MASS * radii**2), name="hull")


def crane_links() -> tuple[Link, Link]:
    """Slew (about body −z, the pedestal) and luff (about y at its top, the boom)."""
    pedestal = Link(
        "revolute",
        axis=[0.0, 0.0, -1.0],
        offset=CRANE_BASE,
        mass=PEDESTAL_MASS,
        cg=[0.0, 0.0, -PEDESTAL_HEIGHT / 2],
        inertia=cylinder_inertia(PEDESTAL_MASS, PEDESTAL_HEIGHT, PEDESTAL_RADIUS, axis=2),
        name="pedestal",
    )
    boom = Link(
        "revolute",
        axis=[0.0, 1.0, 0.0],
        offset=[0.0, 0.0, -PEDESTAL_HEIGHT],
        mass=BOOM_MASS,
        cg=[BOOM_LENGTH / 2, 0.0, 0.0],
        inertia=cylinder_inertia(BOOM_MASS, BOOM_LENGTH, BOOM_RADIUS, axis=0),
        name="boom",
    )
    return pedestal, boom


def hydrodynamics() -> Hydrodynamics:
    """Added mass, damping, drag, drift and the bottom panels of the module docstring."""
    hull = BoxHull(LENGTH, BEAM, DEPTH, DRAUGHT)
    inertia = np.diag(np.asarray(vessel_body().inertia))
    rigid = np.array([MASS, MASS, MASS, *inertia])
    added = rigid * np.array([0.05, 0.2, 1.0, 0.3, 1.0, 0.2])
    volume = float(hull.displacement())
    gm_t, gm_l = (float(x) for x in hull.metacentric_heights(KG))
    stiffness = RHO_WATER * GRAVITY * np.array([LENGTH * BEAM, volume * gm_t, volume * gm_l])
    linear = (rigid + added) / 80.0
    linear[2:5] = np.array([0.25, 0.06, 0.25]) * 2.0 * np.sqrt(stiffness * (rigid + added)[2:5])
    panels = box_bottom_grid(LENGTH, BEAM, DRAUGHT, *PANELS)
    return Hydrodynamics(hull, panels, added, linear, 1.0, (0.3, 0.5), RHO_WATER, GRAVITY)


def thrusters() -> ThrusterParams:
    """The four thrusters of the module docstring, in `LAYOUT`'s order."""
    z = DRAUGHT - 1.0
    radius = np.array([1.3, 1.3, 0.9, 0.9])
    return ThrusterParams(
        position=[[-42.0, 6.0, z], [-42.0, -6.0, z], [38.0, 0.0, z], [-32.0, 0.0, z]],
        direction=[[1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 1.0, 0.0]],
        radius=radius,
        pitch=0.5,
        lift_coefficient=1.0,
        drag_coefficient=0.8,
        shaft_inertia=[3500.0, 3500.0, 800.0, 800.0],
        shaft_friction=[200.0, 200.0, 45.0, 45.0],
        duct_mass=duct_fluid_mass(radius, np.array([1.3, 1.3, BEAM, BEAM]), RHO_WATER),
        p_max=[2.5e6, 2.5e6, 1.5e6, 1.5e6],
    )


def wire(
    attached: float = 1.0,
    payload_mass: float = PAYLOAD_MASS,
    length: float = WIRE_LENGTH,
    wave_kinematics: bool = False,
) -> WireParams:
    """The wire and steel payload of the module docstring (payload_mass [kg], length [m])."""
    payload = PayloadParams(
        mass=payload_mass,
        volume=payload_mass / STEEL_DENSITY,
        drag_area=4.0,
        drag_coefficient=1.0,
        added_mass_coefficient=0.7,
    )
    return WireParams(
        length=length,
        diameter=0.04,
        density=STEEL_DENSITY,
        youngs_modulus=1e11,
        damping_ratio=2.0,
        drag_normal=1.2,
        drag_tangential=0.05,
        added_mass_coefficient=1.0,
        payload=payload,
        attached=attached,
        n_elements=4,
        wave_kinematics=wave_kinematics,
    )


def windage() -> Windage:
    """The hull's (freeboard and deckhouse) and the two crane members' windage."""
    freeboard = DEPTH - DRAUGHT
    house_length, house_height, house_forward = 25.0, 10.0, 30.0
    frontal = BEAM * (freeboard + house_height)
    hull_side, house_side = LENGTH * freeboard, house_length * house_height
    lateral = hull_side + house_side
    forward = house_side * house_forward / lateral
    above = (hull_side * freeboard / 2 + house_side * (freeboard + house_height / 2)) / lateral
    table = blendermann_coefficients(
        OFFSHORE_SUPPLY_VESSEL, frontal, lateral, LENGTH, forward, above
    )
    hull = HullWindage(frontal, lateral, LENGTH, lateral / LENGTH, table)
    crane = CraneWindage(
        area=np.array([PEDESTAL_HEIGHT * 2 * PEDESTAL_RADIUS, BOOM_LENGTH * 2 * BOOM_RADIUS]),
        drag_coefficient=np.full(2, 1.2),
        center=[[0.0, 0.0, -PEDESTAL_HEIGHT / 2], [BOOM_LENGTH / 2, 0.0, 0.0]],
        axis=[[0.0, 0.0, -1.0], [1.0, 0.0, 0.0]],
    )
    return Windage(hull, crane)


def model(wire_params: WireParams | None = None) -> VesselModel:
    """The vessel, its crane at `CRANE_POSE_DEG`, the hydrodynamics, the wire (default
    `wire()`, loaded) and the windage."""
    mb = Multibody(vessel_body(), crane_links())
    return VesselModel(
        mb,
        hydrodynamics(),
        wire() if wire_params is None else wire_params,
        TIP,
        np.deg2rad(CRANE_POSE_DEG),
        windage(),
    )


def another_scenario(
    *,
    manoeuvre: bool = False,
    payload_mass: float = PAYLOAD_MASS,
    wire_length: float = WIRE_LENGTH,
    wave_kinematics: bool = False,
    **fields,
) -> Scenario:
    """The vessel of the module docstring as a `Scenario` (loaded wire), in `SEA` with
    `CURRENT`, station keeping at `START` (manoeuvre: a 5 m step north at 10 s).

    payload_mass [kg], wire_length [m], wave_kinematics: the wire's. `fields` are any
    other `Scenario` fields (sea=, wind=, solver=, lowering=, dp=, …) and override these.
    """
    schedule = None
    if manoeuvre:
        schedule = StepSchedule([10.0], [[5.0, START[1], START[2]]])
    options = dict(
        model=model(wire(1.0, payload_mass, wire_length, wave_kinematics)),
        thrusters=thrusters(),
        layout=LAYOUT,
        sea=SEA,
        current=CURRENT,
        start=START,
        schedule=schedule,
        name="another vessel (90 m box, 4 thrusters, 2-joint crane)",
    )
    options.update(fields)
    return Scenario(**options)
