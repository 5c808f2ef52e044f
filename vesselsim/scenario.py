"""What to simulate, as one value: the model, the environment, the operation, the
controllers and the solver settings.

A study (`vesselsim.studies`), a tuner or the Monte Carlo (`tuning`) is a function of a
`Scenario`, never a place that decides what is simulated: `vesselsim.reference
.reference_scenario()` builds the paper's (MODEL.md §12–13), and any other vessel is another
`Scenario` with its own `VesselModel`, thrusters and names.

The scenario holds the user's description of the sea (`Sea`: Hs, Tp, direction, seed) and
of the wind (`WindSpec`) rather than their wave components, because the controllers are
designed for the sea (the observer's wave filter for Tp) and the Monte Carlo varies it;
`Scenario.environment()` builds the `Environment` that the solve reads.

Units are SI; angles are in degrees only where a field's name says `_deg` (the user surface).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .control.allocation import ThrustAllocation
from .control.dp import default_dp_gains
from .control.observer import default_observer_gains
from .control.reference_filter import StepSchedule, vessel_reference_filter
from .control.thrust_control import default_thrust_gains
from .control.wind_feedforward import WindFeedforward
from .hydro.model import Environment
from .hydro.sea import sea_state
from .system import DPController, VesselModel
from .thrusters import ThrusterParams
from .wind.field import wind_field

#: Wind-field seeds are the sea's, folded with this, so wind and waves are independent.
WIND_KEY_SALT = 0x57494E44


@dataclass(frozen=True)
class Sea:
    """A long-crested JONSWAP sea as a user states it (MODEL.md §8).

    hs: significant wave height [m]. tp: peak period [s]. waves_from_deg: where the waves
    come from [deg, compass: 0 from the north, 90 from the east]. seed: the phases' seed.
    gamma: the JONSWAP peak enhancement [-]. components: the number of regular components.
    """

    hs: float = 1.5
    tp: float = 8.0
    waves_from_deg: float = 0.0
    seed: int = 0
    gamma: float = 3.0
    components: int = 50

    def state(self):
        """The `SeaState` (N = `components`) of this sea, phases from `seed`."""
        towards = np.deg2rad((self.waves_from_deg + 180.0) % 360.0)
        key = jax.random.key(self.seed)
        return sea_state(self.hs, self.tp, self.gamma, self.components, towards, key)


@dataclass(frozen=True)
class WindSpec:
    """The NPD mean wind and its gusts (`vesselsim.wind`).

    speed: 1-hour mean speed at 10 m [m/s]. from_deg: where it comes from [deg, compass]
    (None: where the waves come from). gusts: the NPD gusts about the mean (else steady).
    feedforward: the designed DP feeds the anemometer's wind forward.
    """

    speed: float
    from_deg: float | None = None
    gusts: bool = True
    feedforward: bool = True


@dataclass(frozen=True)
class Solver:
    """The solve's settings: rtol, atol (the adaptive IMEX solver's tolerances) and dt,
    the save interval [s]."""

    rtol: float = 3e-4
    atol: float = 3e-4
    dt: float = 0.5


@dataclass(frozen=True)
class Lowering:
    """The lowering operation (`vesselsim.studies.lowering`): the winch lowers the payload
    from `start_height` above the calm surface [m] to `depth` below it [m] at `speed`
    [m/s], with heave compensation if `ahc`, and holds it there for `hold` [s].

    winch: the drum and drive (`WinchParams`; None: the default winch). gains: the winch
    controller (`WinchGains`; None: the defaults).
    """

    depth: float = 50.0
    speed: float = 0.5
    hold: float = 120.0
    start_height: float = 5.0
    ahc: bool = True
    winch: object | None = None
    gains: object | None = None


@dataclass(frozen=True)
class Layout:
    """The names the outputs give the model's parts: one per thruster (in the order of
    `ThrusterParams`) and one per crane joint (in the chain's order)."""

    thrusters: tuple[str, ...]
    joints: tuple[str, ...]

    @classmethod
    def numbered(cls, n_thrusters: int, n_joints: int) -> Layout:
        """thruster_1 … and joint_1 … for a model that names none."""
        return cls(
            tuple(f"thruster_{i + 1}" for i in range(n_thrusters)),
            tuple(f"joint_{i + 1}" for i in range(n_joints)),
        )


@dataclass(frozen=True)
class Scenario:
    """Everything a study simulates.

    model: the plant (`VesselModel`: vessel + crane multibody, hydrodynamics, the wire and
    payload with `attached` = 1, the crane's start pose, windage). thrusters: the units
    (`ThrusterParams`, m of them). layout: their and the joints' names. sea, current
    ((3,) NED [m/s]) and wind (None: no wind): the environment. start: the DP's start and
    set-point [N m, E m, ψ rad]; schedule: the DP's set-point steps (None: hold `start`).
    dp: a DP controller to use as it is (None: designed for the sea, `design_dp`).
    crane_design: crane drive gains (`vesselsim.CraneDesign`; None: pole placement at the
    unloaded pose). solver: the solve's settings. lowering: the winch's operation (None:
    a fixed wire length). smooth: the smooth variants of saturations (for gradients).
    name: what the outputs call the scenario. paper: whether it is the paper's configuration
    (MODEL.md §12), so that the reports compare it with the paper's findings.
    """

    model: VesselModel
    thrusters: ThrusterParams
    layout: Layout
    sea: Sea = field(default_factory=Sea)
    current: tuple[float, float, float] = (0.0, 0.0, 0.0)
    wind: WindSpec | None = None
    start: tuple[float, float, float] = (0.0, 0.0, 0.0)
    schedule: StepSchedule | None = None
    dp: DPController | None = None
    crane_design: object | None = None
    solver: Solver = field(default_factory=Solver)
    lowering: Lowering | None = None
    smooth: bool = False
    name: str = "custom"
    paper: bool = False

    def __post_init__(self):
        m = int(np.shape(self.thrusters.radius)[0])
        k = self.model.multibody.n_joints
        if len(self.layout.thrusters) != m:
            raise ValueError(
                f"layout.thrusters must name the model's {m} thrusters, got "
                f"{len(self.layout.thrusters)}"
            )
        if len(self.layout.joints) != k:
            raise ValueError(
                f"layout.joints must name the crane's {k} joints, got {len(self.layout.joints)}"
            )

    def replace(self, **changes) -> Scenario:
        """A copy with `changes` (dataclasses.replace); `sea=`, `wind=` … as values."""
        return dataclasses.replace(self, **changes)

    def with_sea(self, **changes) -> Scenario:
        """A copy whose sea has `changes` (hs=, tp=, waves_from_deg=, seed=, …)."""
        return self.replace(sea=dataclasses.replace(self.sea, **changes))

    @property
    def wind_from_deg(self) -> float | None:
        """Where the wind comes from [deg, compass, in [0, 360)]; None without a wind."""
        if self.wind is None:
            return None
        deg = self.sea.waves_from_deg if self.wind.from_deg is None else self.wind.from_deg
        return float(deg) % 360.0

    def environment(self) -> Environment:
        """The sea (`Sea.state`), the current and the wind (gusts seeded by the sea's seed,
        folded with `WIND_KEY_SALT`)."""
        wind = None
        if self.wind is not None:
            key = jax.random.fold_in(jax.random.key(self.sea.seed), WIND_KEY_SALT)
            towards = self.sea.waves_from_deg if self.wind.from_deg is None else self.wind.from_deg
            wind = wind_field(self.wind.speed, np.deg2rad(towards), key, gusts=self.wind.gusts)
        return Environment(self.sea.state(), self.current, wind)

    def case(self, loaded: bool) -> VesselModel:
        """The model with its wire loaded (attached 1) or unloaded (0): the same states,
        so both cases share one compiled solve."""
        wire = self.model.wire
        if wire is None:
            return self.model
        attached = jnp.asarray(1.0 if loaded else 0.0)
        return eqx.tree_at(lambda m: m.wire.attached, self.model, attached)

    def dp_controller(self) -> DPController:
        """`dp` if given, else the DP designed for this scenario's model, thrusters and sea
        (`design_dp`)."""
        if self.dp is not None:
            return self.dp
        return design_dp(
            self.model,
            self.thrusters,
            tp=self.sea.tp,
            schedule=self.schedule,
            start=self.start,
            smooth=self.smooth,
            wind_feedforward=self.wind is not None and self.wind.feedforward,
        )


def design_mass_damping3(model: VesselModel) -> tuple[Float[Array, "3"], Float[Array, "3"]]:
    """3-DOF (surge, sway, yaw) design mass and linear damping of the vessel alone.

    M = rigid + added mass: (m + A11, m + A22, I_zz + A66) [kg, kg, kg·m²]; D = the linear
    damping of those DOFs [kg/s, kg/s, kg·m²/s]. Crane and payload are left out: a design
    model, not the plant. I_zz is taken about the CG, which lies on the body z axis.
    """
    vessel, hydro = model.multibody.vessel, model.hydro
    rigid = jnp.stack([vessel.mass, vessel.mass, vessel.inertia[2, 2]])
    idx = jnp.array([0, 1, 5])
    return rigid + hydro.added_mass[idx], hydro.linear_damping[idx]


def design_dp(
    model: VesselModel,
    thrusters: ThrusterParams,
    *,
    tp: float,
    schedule: StepSchedule | None = None,
    start=(0.0, 0.0, 0.0),
    smooth: bool = False,
    anti_windup: bool = True,
    wind_feedforward: bool = False,
) -> DPController:
    """The DP controller designed for `model` and `thrusters` by the default recipes.

    DP gains by pole placement on the 3-DOF design mass and damping
    (`design_mass_damping3`, `default_dp_gains`), the observer by Fossen's recipe for peak
    period `tp` [s], thrust PI from each unit's bollard point, allocation from the units'
    positions and directions. start (3,): [N m, E m, ψ rad]. schedule: the set-point steps
    (None: hold `start`). wind_feedforward: feed the anemometer's wind forward through the
    model's hull windage (`WindFeedforward`).
    """
    allocation = ThrustAllocation.from_thrusters(thrusters)
    mass3, damping3 = design_mass_damping3(model)
    # The command limit is what allocation can deliver on each axis alone.
    t_max = np.asarray(allocation.t_max)
    tau_max = np.abs(np.asarray(allocation.matrix)) @ t_max
    dp = default_dp_gains(mass3, damping3, tau_max=tau_max, smooth=smooth, anti_windup=anti_windup)
    start = jnp.asarray(start, dtype=float)
    if schedule is None:
        schedule = StepSchedule([1e9], [np.asarray(start)])
    wind = None
    if wind_feedforward:
        if model.windage is None:
            raise ValueError("wind_feedforward needs the model's windage (model.windage is None)")
        wind = WindFeedforward(model.windage.hull)
    return DPController(
        thrusters=thrusters,
        thrust_gains=default_thrust_gains(thrusters),
        allocation=allocation,
        reference=vessel_reference_filter(smooth=smooth),
        schedule=schedule,
        start=start,
        dp=dp,
        observer=default_observer_gains(mass3, damping3, tp),
        smooth=smooth,
        wind=wind,
    )
