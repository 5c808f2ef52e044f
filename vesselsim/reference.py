"""The reference configuration of MODEL.md §12 and the scenario of §13.

The case-study vessel, crane, thrusters, wire and payload, the reference sea and current,
the §13 manoeuvre, and the default controllers tuned for them. Every number here is the
spec's (read, reconstructed or default, as MODEL.md marks them). This module sits on top
of the library: it imports the core modules, and no core module imports it.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .constants import GRAVITY, RHO_WATER, STEEL_DENSITY
from .control.crane import CraneController, default_crane_controller
from .control.reference_filter import StepSchedule
from .hydro.hull import BoxHull
from .hydro.model import Environment, Hydrodynamics
from .hydro.sea import sea_state
from .hydro.waves import box_bottom_grid, wetted_box
from .multibody import Link, Multibody, RigidBody, cylinder_inertia
from .scenario import (
    WIND_KEY_SALT,
    Layout,
    Lowering,
    Scenario,
    Sea,
    Solver,
    WindSpec,
    design_dp,
    design_mass_damping3,
)
from .system import DPController, VesselModel
from .thrusters import ThrusterParams, duct_fluid_mass
from .wind.field import wind_field
from .wind.loads import (
    OFFSHORE_SUPPLY_VESSEL,
    CraneWindage,
    HullWindage,
    Windage,
    blendermann_coefficients,
)
from .wire import PayloadParams, WireParams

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
DRAG_COEFFICIENT = 1.0  # hull, quadratic drag
DRIFT_COEFFICIENTS = (0.3, 0.5)  # c_surge, c_sway
PANELS = (100, 5)  # along x, along y: 1.07 m × 4.4 m
# The whole wetted box: along x, along y, over the draught: 1.07 m × 1 m × 0.64 m. The
# closed form costs the same for any counts; a panel's pressure acts at its centre, so
# its own first moment is lost, and across the beam 5 panels lose 4 % of the bottom's
# roll moment (Σ y² against ∫ y² dy). In 25 s beam waves the free vessel's roll RAO was
# 0.90 with 100 × 5 × 4 panels and is 0.97 with these (`response_amplitudes`).
HULL_PANELS = (100, 22, 8)
#: The wetted surfaces of `reference_hydrodynamics`: MODEL.md §8's bottom, or the box's
#: bottom, sides and ends (`vesselsim.hydro.waves.WettedBox`).
WETTED = ("bottom", "hull")
SEA_HS = 1.5
"""The reference sea's significant wave height [m] (MODEL.md §12)."""
SEA_TP = 8.0
"""The reference sea's peak period [s]."""
SEA_GAMMA = 3.0
"""The reference sea's JONSWAP peak enhancement γ [-]."""
SEA_COMPONENTS = 50
"""The reference sea's number of regular components."""
SEA_FROM_DEG = 0.0
"""Where the reference sea comes from [deg, compass]: the north, so it travels towards 180°."""
CURRENT = (-0.2, 0.0, 0.0)
"""The reference current [m/s], NED: 0.2 m/s flowing south."""


# --- Wind (not in MODEL.md: the wind subsystem's own reference) ---------------------------

#: The accommodation block forward: length, height above deck [m]; it spans the beam, its
#: centre 38.5 m forward of midships (its front 15 m short of the bow).
SUPERSTRUCTURE = (30.0, 12.0)
SUPERSTRUCTURE_FORWARD = 38.5
#: The crane links in the wind: 1 m cylinders (the links' mass model), drag coefficient.
LINK_DRAG_COEFFICIENT = 1.2


def reference_hull_windage() -> HullWindage:
    """The hull's freeboard (L × (D − T₀)) and the accommodation block (`SUPERSTRUCTURE`)
    as projected areas, with Blendermann's offshore supply vessel coefficients every 10°.

    A_F = B (D − T₀) + B h_s ≈ 371 m², A_L = L (D − T₀) + l_s h_s ≈ 882 m², the lateral
    area's centroid s_L ≈ 15.7 m forward of midships and s_H ≈ 5.9 m above the waterline.
    """
    freeboard = HULL_DEPTH - DESIGN_DRAUGHT
    length, height = SUPERSTRUCTURE
    frontal = HULL_BEAM * (freeboard + height)
    hull_side, block_side = HULL_LENGTH * freeboard, length * height
    lateral = hull_side + block_side
    forward = block_side * SUPERSTRUCTURE_FORWARD / lateral
    above = (hull_side * freeboard / 2 + block_side * (freeboard + height / 2)) / lateral
    table = blendermann_coefficients(
        OFFSHORE_SUPPLY_VESSEL, frontal, lateral, HULL_LENGTH, forward, above
    )
    return HullWindage(frontal, lateral, HULL_LENGTH, lateral / HULL_LENGTH, table)


def reference_crane_windage() -> CraneWindage:
    """King, boom and jib as 1 m cylinders along their lengths, centred on their CGs."""
    lengths = np.array([KING_HEIGHT, BOOM_LENGTH, JIB_LENGTH])
    return CraneWindage(
        area=lengths * 2.0 * LINK_RADIUS,
        drag_coefficient=np.full(3, LINK_DRAG_COEFFICIENT),
        center=[
            [0.0, 0.0, -KING_HEIGHT / 2],
            [BOOM_LENGTH / 2, 0.0, 0.0],
            [JIB_LENGTH / 2, 0.0, 0.0],
        ],
        axis=[[0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [1.0, 0.0, 0.0]],
    )


def reference_windage(crane: bool = True) -> Windage:
    """The hull's and (with `crane`) the crane's windage."""
    return Windage(reference_hull_windage(), reference_crane_windage() if crane else None)


def reference_wind(speed: float, wind_from_deg: float = SEA_FROM_DEG, seed: int = 0, gusts=True):
    """The NPD wind of mean speed `speed` [m/s] at 10 m from `wind_from_deg` (compass
    degrees, wrapped into [0, 360)), gusts from `seed` (independent of the sea's)."""
    key = jax.random.fold_in(jax.random.key(seed), WIND_KEY_SALT)
    return wind_field(speed, np.deg2rad(wind_from_deg), key, gusts=gusts)


def reference_hull():
    """The 107 m × 22 m × 10 m box at its design draught T₀ = m / (ρ L B)."""
    return BoxHull(HULL_LENGTH, HULL_BEAM, HULL_DEPTH, DESIGN_DRAUGHT)


def reference_hydrodynamics(wetted: str = "bottom"):
    """Added mass, damping, drag, drift and the wave panels of MODEL.md §12.

    wetted: "bottom", the 100 × 5 bottom panels of MODEL.md §8 (the paper's model), or
    "hull", the whole wetted box to the design waterline (`HULL_PANELS`: 100 × 22 on the
    bottom, 100 × 8 on each side, 22 × 8 on each end), its diffraction forces acting on
    the waterplane (`vesselsim.hydro.waves.DIFFRACTION_LEVERS`).

    Heave, roll and pitch damping are fractions of critical, 2ζ sqrt(K (M + A)), with the
    vessel-alone stiffnesses ρ g A_w, ρ g ∇ GM_T and ρ g ∇ GM_L.
    """
    if wetted not in WETTED:
        raise ValueError(f"wetted must be one of {list(WETTED)}, got {wetted!r}")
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
    if wetted == "bottom":
        panels = box_bottom_grid(HULL_LENGTH, HULL_BEAM, DESIGN_DRAUGHT, *PANELS)
    else:
        panels = wetted_box(HULL_LENGTH, HULL_BEAM, DESIGN_DRAUGHT, *HULL_PANELS)
    return Hydrodynamics(
        hull, panels, added, linear, DRAG_COEFFICIENT, DRIFT_COEFFICIENTS, RHO_WATER, GRAVITY
    )


# --- Reference thrusters (MODEL.md §12) -----------------------------------------------

MAIN_RADIUS, TUNNEL_RADIUS = 1.5, 1.0  # m
THRUSTER_POWER = 3.5e6  # W, each
PITCH = 0.5  # rad (28.6°), pitch ratio P/D = 0.7 π tan p ≈ 1.20
THRUSTER_LIFT_COEFFICIENT, THRUSTER_DRAG_COEFFICIENT = 1.0, 0.8  # blade section
MAIN_SHAFT_INERTIA, TUNNEL_SHAFT_INERTIA = 5000.0, 1000.0  # kg·m²
MAIN_SHAFT_FRICTION, TUNNEL_SHAFT_FRICTION = 300.0, 70.0  # N·m·s/rad, ≈ 2 % of P at rating
MAIN_DUCT_LENGTH = 1.5  # m: Kort nozzle (19A type) with L/D = 0.5


def reference_thrusters(rho: float | None = None) -> ThrusterParams:
    """The three thrusters of MODEL.md §12, in the order [main stbd, main port, bow tunnel].

    Layout (body frame; origin midships at the design waterline, keel at z = T₀ = 5.1184 m,
    all thrusters 1 m above the keel, z = 4.1184 m):
      0: main, r = (−50, +7, 4.1184) m, u = +x, R = 1.5 m
      1: main, r = (−50, −7, 4.1184) m, u = +x, R = 1.5 m
      2: bow tunnel, r = (+45, 0, 4.1184) m, u = +y (to starboard), R = 1.0 m
    All: P_max = 3.5 MW, p_0.7 = 0.5 rad, C_L = 1.0, C_D = 0.8 (default; chosen so that a
    main thruster gives about 400 kN of bollard thrust at rated power, §12: 350–450 kN).
    J_p = 5000 / 1000 kg·m², d_p = 300 / 70 N·m·s/rad (main / tunnel). Duct water mass
    m_w = ρ A L_duct with L_duct = 1.5 m for the main nozzles (L/D = 0.5) and L_duct = B =
    22 m for the tunnel, which runs across the box hull.

    Bollard point at rated power (`bollard_point`, ρ = 1025 kg/m³):
      main:   T ≈ 405 kN, ω_p ≈ 16.2 rad/s (155 rpm), u_a ≈ 5.3 m/s, Q_m ≈ 216 kN·m
      tunnel: T ≈ 309 kN, ω_p ≈ 31.9 rad/s (305 rpm), u_a ≈ 6.9 m/s, Q_m ≈ 110 kN·m
    The model is odd-symmetric in (ω_p, u_a), so reverse bollard thrust is the same in size
    (symmetric tunnel blades; a simplification for the main propellers).
    """
    rho = RHO_WATER if rho is None else rho
    z = DESIGN_DRAUGHT - 1.0
    radius = np.array([MAIN_RADIUS, MAIN_RADIUS, TUNNEL_RADIUS])
    duct_length = np.array([MAIN_DUCT_LENGTH, MAIN_DUCT_LENGTH, HULL_BEAM])
    return ThrusterParams(
        position=[[-50.0, 7.0, z], [-50.0, -7.0, z], [45.0, 0.0, z]],
        direction=[[1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
        radius=radius,
        pitch=PITCH,
        lift_coefficient=THRUSTER_LIFT_COEFFICIENT,
        drag_coefficient=THRUSTER_DRAG_COEFFICIENT,
        shaft_inertia=[MAIN_SHAFT_INERTIA, MAIN_SHAFT_INERTIA, TUNNEL_SHAFT_INERTIA],
        shaft_friction=[MAIN_SHAFT_FRICTION, MAIN_SHAFT_FRICTION, TUNNEL_SHAFT_FRICTION],
        duct_mass=duct_fluid_mass(radius, duct_length, rho),
        p_max=THRUSTER_POWER,
    )


def reference_mass_damping3() -> tuple[Float[Array, "3"], Float[Array, "3"]]:
    """3-DOF (surge, sway, yaw) mass and linear damping of the reference vessel (§12).

    M = rigid + added mass: (m + A11, m + A22, I_zz + A66) [kg, kg, kg·m²];
    D = the linear damping of those DOFs [kg/s, kg/s, kg·m²/s]. Crane and payload are
    left out (19 t + 100 t, under 1 % of the vessel's mass): a design model, not the plant.
    """
    return design_mass_damping3(reference_model(crane=False))


def case_study_initial() -> Float[Array, "3"]:
    """Start of the case study (MODEL.md §13): N = 0 m, E = 0 m, ψ = −25° (in rad)."""
    return jnp.array([0.0, 0.0, np.deg2rad(-25.0)])


def case_study_schedule() -> StepSchedule:
    """The DP manoeuvre of MODEL.md §13, from `case_study_initial()`:

    +80 m north at 100 s, +20 m east at 1100 s, heading to +25° at 1600 s (stop at 3000 s).
    Targets are absolute (N [m], E [m], ψ [rad]).
    """
    psi0, psi1 = np.deg2rad(-25.0), np.deg2rad(25.0)
    return StepSchedule(
        times=[100.0, 1100.0, 1600.0],
        targets=[[80.0, 0.0, psi0], [80.0, 20.0, psi0], [80.0, 20.0, psi1]],
    )


# --- Wire and payload (MODEL.md §11–12) ----------------------------------------------

PAYLOAD_MASS = 100e3
"""The reference payload's dry mass [kg], a steel block (MODEL.md §12)."""
WIRE_LENGTH = 40.0
"""The reference wire's unstretched length [m]."""


def reference_payload(mass=PAYLOAD_MASS, volume=None) -> PayloadParams:
    """The reference payload of MODEL.md §12: a steel block of `mass` [kg] (100 t),
    volume `mass` / 7850 kg/m³ unless given [m³], A_p 5.5 m², C_D 1.0, C_a 0.7."""
    mass = jnp.asarray(mass, dtype=float)
    volume = mass / STEEL_DENSITY if volume is None else volume
    return PayloadParams(
        mass=mass,
        volume=volume,
        drag_area=5.5,
        drag_coefficient=1.0,
        added_mass_coefficient=0.7,
    )


def reference_wire(
    n_elements: int = 5,
    attached=1.0,
    *,
    payload: PayloadParams | None = None,
    length=WIRE_LENGTH,
    smooth: bool = False,
    wave_kinematics: bool = False,
) -> WireParams:
    """The reference wire of MODEL.md §12 carrying `payload` (default `reference_payload()`).

    D_w 0.05 m, L_w `length` (40 m), steel 7850 kg/m³, E 1e11 Pa, ζ 2; C_dn 1.2, C_dt
    0.05, C_a 1.0. smooth: the wire's slack law (`WireParams.smooth`). wave_kinematics:
    the waves' water motion on the wire and payload (`WireParams.wave_kinematics`; off in
    the paper's model).
    """
    return WireParams(
        length=length,
        diameter=0.05,
        density=STEEL_DENSITY,
        youngs_modulus=1e11,
        damping_ratio=2.0,
        drag_normal=1.2,
        drag_tangential=0.05,
        added_mass_coefficient=1.0,
        payload=reference_payload() if payload is None else payload,
        attached=attached,
        n_elements=n_elements,
        smooth=smooth,
        wave_kinematics=wave_kinematics,
    )


# --- The assembled reference model, environment and controllers ------------------------


def reference_model(
    crane: bool = True, wire: bool | float | WireParams = False, wetted: str = "bottom"
) -> VesselModel:
    """MODEL.md §12: the reference vessel, with its crane unless `crane=False` (k = 0),
    the crane at its reference angles; wave loads on the `wetted` surface ("bottom" or
    "hull", see `reference_hydrodynamics`).

    wire: False for no wire; True (or an `attached` value in [0, 1]) adds the reference
    wire and 100 t payload (`reference_wire`); or a `WireParams` (another payload or
    wire). `wire=0.0` keeps the wire in the state but unloaded, so it batches with the
    loaded model.
    """
    mb = reference_multibody() if crane else Multibody(reference_vessel())
    if isinstance(wire, WireParams):
        wire_params = wire
    elif wire is False:
        wire_params = None
    else:
        wire_params = reference_wire(attached=1.0 if wire is True else wire)
    pose = reference_crane_angles() if crane else None
    return VesselModel(
        mb, reference_hydrodynamics(wetted), wire_params, CRANE_TIP, pose, reference_windage(crane)
    )


def reference_sea_state(key, hs=SEA_HS, tp=SEA_TP, waves_from_deg=SEA_FROM_DEG):
    """JONSWAP Hs [m] (1.5), Tp [s] (8), γ 3, 50 components, waves from `waves_from_deg`
    (compass degrees, 0 = from the north)."""
    towards = np.deg2rad((waves_from_deg + 180.0) % 360.0)
    return sea_state(hs, tp, SEA_GAMMA, SEA_COMPONENTS, towards, key)


def reference_environment(
    seed=0,
    hs=SEA_HS,
    tp=SEA_TP,
    waves_from_deg=SEA_FROM_DEG,
    wind_speed=None,
    wind_from_deg=None,
    gusts=True,
):
    """The reference sea (JONSWAP, phases from `seed`, waves from `waves_from_deg`,
    compass degrees) and the 0.2 m/s southward current; with `wind_speed` [m/s] (None:
    no wind) the NPD wind from `wind_from_deg` (default: where the waves come from)."""
    wind = None
    if wind_speed is not None:
        towards = waves_from_deg if wind_from_deg is None else wind_from_deg
        wind = reference_wind(wind_speed, towards, seed, gusts)
    sea = reference_sea_state(jax.random.key(seed), hs, tp, waves_from_deg)
    return Environment(sea, CURRENT, wind)


def default_dp_controller(
    tp: float = SEA_TP,
    schedule: StepSchedule | None = None,
    start=None,
    smooth: bool = False,
    anti_windup: bool = True,
    wind_feedforward: bool = False,
) -> DPController:
    """The reference thrusters with the default gain recipes of every controller
    (`vesselsim.scenario.design_dp` on the reference model and thrusters).

    DP gains by pole placement on the 3-DOF mass and damping, the observer by Fossen's
    recipe for peak period `tp` [s], thrust PI from the bollard point. start (3,): [N m,
    E m, ψ rad] (default `case_study_initial()`). The default schedule holds `start`
    (station keeping). wind_feedforward: feed the anemometer's wind forward through the
    reference hull's windage (`WindFeedforward`).
    """
    start = case_study_initial() if start is None else start
    return design_dp(
        reference_model(),
        reference_thrusters(),
        tp=tp,
        schedule=schedule,
        start=start,
        smooth=smooth,
        anti_windup=anti_windup,
        wind_feedforward=wind_feedforward,
    )


REFERENCE_LAYOUT = Layout(("main_stbd", "main_port", "tunnel"), ("slew", "luff", "jib"))
"""The reference vessel's names of its thrusters and crane joints in the outputs."""


def reference_scenario(
    *,
    sea: Sea | None = None,
    wind: WindSpec | None = None,
    manoeuvre: bool = True,
    payload_mass=PAYLOAD_MASS,
    wire_length=WIRE_LENGTH,
    wetted: str = "bottom",
    wave_kinematics: bool = False,
    solver: Solver | None = None,
    lowering: Lowering | None = None,
    crane_design=None,
    dp: DPController | None = None,
    smooth: bool = False,
) -> Scenario:
    """The paper's scenario (MODEL.md §12–13) as a `Scenario`.

    sea: the JONSWAP sea (default `Sea()`: Hs 1.5 m, Tp 8 s, γ 3, 50 components, from the
    north, seed 0); wind: None (no wind) or a `WindSpec`; the 0.2 m/s southward current.
    manoeuvre: the §13 DP manoeuvre from `case_study_initial()` (else station keeping
    there). payload_mass [kg] on `wire_length` [m] of the reference wire (loaded);
    wave_kinematics: the waves' water motion on the wire and payload. wetted: where the
    wave pressure acts ("bottom" or "hull", `reference_hydrodynamics`). solver, lowering,
    crane_design, dp, smooth: as `Scenario`'s.
    """
    wire = reference_wire(
        payload=reference_payload(payload_mass),
        length=wire_length,
        wave_kinematics=wave_kinematics,
    )
    return Scenario(
        model=reference_model(wire=wire, wetted=wetted),
        thrusters=reference_thrusters(),
        layout=REFERENCE_LAYOUT,
        sea=Sea(SEA_HS, SEA_TP, SEA_FROM_DEG, 0, SEA_GAMMA, SEA_COMPONENTS) if sea is None else sea,
        current=CURRENT,
        wind=wind,
        start=tuple(float(x) for x in np.asarray(case_study_initial())),
        schedule=case_study_schedule() if manoeuvre else None,
        dp=dp,
        crane_design=crane_design,
        solver=Solver() if solver is None else solver,
        lowering=lowering,
        smooth=smooth,
        name="reference (MODEL.md §12-13)",
        paper=True,
    )


def reference_crane_controller(model: VesselModel | None = None, **options) -> CraneController:
    """`default_crane_controller` of the reference crane at its reference angles
    (`options` as there)."""
    model = reference_model() if model is None else model
    return default_crane_controller(model.multibody, model.crane_pose, **options)


def case_study_loop(wire: bool | float = True, seed: int = 0, wetted: str = "bottom"):
    """(ClosedLoop, initial state) of the §13 case study in the reference sea `seed`: the
    loaded (wire=True), unloaded (0.0) or wire-less (False) model with waves on the
    `wetted` surface, the manoeuvre's DP controller and the crane drives tuned at the
    unloaded pose, as `run_case_study` builds them; leaves canonical (float64 arrays),
    ready for jit."""
    from .simulate import canonical
    from .system import ClosedLoop, initial_closed_loop_state

    model = reference_model(wire=wire, wetted=wetted)
    ctrl = default_dp_controller(schedule=case_study_schedule(), start=case_study_initial())
    q_unloaded = initial_closed_loop_state(reference_model(wire=0.0, wetted=wetted), ctrl).q
    crane = default_crane_controller(model.multibody, q_unloaded[6:])
    state = initial_closed_loop_state(model, ctrl, None, crane)
    loop, state = canonical((ClosedLoop(model, reference_environment(seed), ctrl, crane), state))
    return loop, state
