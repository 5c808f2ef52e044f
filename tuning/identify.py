"""Identify model parameters from measured trajectories by least squares through the
simulator.

An experiment is a thruster test in calm water: the vessel, its crane held by the
drives and a load on the hook (as a quasi-static point mass at the tip, as in
`tuning.scenarios`), starts at rest in hydrostatic equilibrium. Known body-frame forces
τ(t) (surge force, sway force, yaw moment, as the thrusters delivered them) push it
about, and the current carries it. The data of one experiment are the time series

    t_s, north_m, east_m, heading_deg, roll_deg, surge_force_n, sway_force_n, yaw_moment_nm

(SI, angles in degrees), from a simulation with noise (`simulate_experiment`) or from a
user's CSV or NetCDF file (`load_measurements`). The fit (optimistix Levenberg–Marquardt)
minimises Σ ((y_sim − y) / σ)² over the chosen parameters, summed over one or several
experiments (each with its own time grid, inputs and length; the same vessel, load and
current in all):

- "damping": linear damping D_L in surge, sway, yaw [kg/s, kg/s, kg·m²/s];
- "added_mass": added mass A in surge, sway [kg] and yaw [kg·m²];
- "payload": the load's mass at the tip [kg];
- "current": current speed [m/s] and the direction it flows towards [deg].

Each experiment i contributes a block of the residual vector, r_i = ((y_sim − y)/σ)
raveled (4 T_i,), and of its Jacobian, J_i (4 T_i, p), from one forward-mode solve
(`experiment_block`); the fit's r and J stack the blocks in the order the experiments are
given. The blocks are computed in this process (all of them in one compiled program), or,
with a Dask client (`identify(..., client=)`, `--workers` / `--scheduler`), one task per
experiment on the cluster's workers at every Levenberg–Marquardt step, each worker
compiling a block once per experiment length. The blocks are the same to rounding
whichever computes them, and the same bit for bit on any number of workers (one program,
one thread each).

The vessel, its crane and load, and the current are a scenario's (`vesselsim.scenario.Scenario`:
the model without its wire, the load its quasi-static point mass; the paper's:
`vesselsim.reference.reference_scenario()`), and the "truth" of a simulated test is that
scenario's own values (`truth_parameters`).

Positive parameters are fitted as logarithms. Standard errors come from the Gauss–Newton
covariance s² (JᵀJ)⁻¹ at the optimum, s² = RSS / (n − p), mapped to physical units by the
delta method.

Run: vesselsim identify --help
"""

from __future__ import annotations

import argparse
import functools
import io
import pathlib
import sys
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from jax.flatten_util import ravel_pytree

from vesselsim import options
from vesselsim.hydro import Environment
from vesselsim.reference import reference_scenario
from vesselsim.scenario import Scenario
from vesselsim.simulate import solve_multibody
from vesselsim.system import (
    VesselModel,
    default_joint_hold,
    free_floating_force,
    solve_static_equilibrium,
)
from vesselsim.user_input import (
    input_file,
    number,
    output_file,
    run_command,
    write_file_atomically,
    written_atomically,
)
from vesselsim.user_input import seed as check_seed
from vesselsim.wire import PayloadParams, with_static_tip_load

from .scenarios import (
    cached_by_digest,
    digest,
    loaded_model,
    quasi_static_load_model,
    reference_pose,
    unloaded_model,
    with_tip_mass,
)

COLUMNS = (
    "t_s",
    "north_m",
    "east_m",
    "heading_deg",
    "roll_deg",
    "surge_force_n",
    "sway_force_n",
    "yaw_moment_nm",
)
OUTPUTS = COLUMNS[1:5]
INPUTS = COLUMNS[5:8]
# Measurement noise (1 sigma) of RTK GNSS, a gyro compass and a motion reference unit.
NOISE_SIGMA = np.array([0.05, 0.05, 0.05, 0.01])  # m, m, deg, deg
GROUPS = ("damping", "added_mass", "payload", "current")
DOF = np.array([0, 1, 5])  # surge, sway, yaw in the 6-DOF vessel vectors
# The solves. The held crane joints are stiff: explicit Tsit5 is held to 0.025 s steps by
# stability whatever the tolerance (12005 steps over 300 s at rtol 1e-6, 12695 at 1e-9).
# - Simulated data come from Tsit5 at rtol 1e-9: a tight solve, and not the fit's own.
# - The fit's model is the implicit Kvaerno5 at a fixed 1 s step (Newton at 1e-6): 4×
#   faster than Tsit5, and a fixed step makes the residuals smooth in the parameters, so
#   Levenberg–Marquardt converges instead of stalling on the step-size controller's
#   noise (it did, at a cost of 3e-4 with adaptive steps). Measured over the 300 s test
#   against the data solve: within 8.4e-5 m, 5.7e-5° heading and 3.7e-6° roll, far below
#   the measurement noise NOISE_SIGMA.
DATA_SOLVER, DATA_RTOL = diffrax.Tsit5(), 1e-9
FIT_SOLVER = diffrax.Kvaerno5(root_finder=optx.Newton(rtol=1e-6, atol=1e-6))
FIT_DT = 1.0
DURATION_RANGE = (50.0, 86_400.0)  # s: the simulated test (`main`)
#: The largest measurement file `load_measurements` reads [bytes], checked before it reads
#: one: a day's test (DURATION_RANGE's longest) at the finest sampling `check_measurements`
#: accepts (0.05 s) is about 160 MiB as `save_measurements` writes it.
MAX_DATA_BYTES = 256 * 2**20
#: The longest header line of a CSV measurement file [characters]: COLUMNS take 82.
MAX_HEADER_CHARS = 4096


@dataclass(frozen=True)
class Measurements:
    """A trajectory: t (T,) [s], outputs (T, 4) north [m], east [m], heading [deg],
    roll [deg]; inputs (T, 3) surge force [N], sway force [N], yaw moment [N·m]."""

    t: np.ndarray
    outputs: np.ndarray
    inputs: np.ndarray


def check_measurements(data: Measurements) -> Measurements:
    """ValueError saying what was expected if the data cannot be fitted."""
    t = np.asarray(data.t, dtype=float)
    if t.ndim != 1 or t.shape[0] < 50:
        raise ValueError(f"t_s must be 1-D with at least 50 samples, got shape {t.shape}")
    step = np.diff(t)
    if not np.all(step > 0):
        raise ValueError("t_s must be strictly increasing")
    if np.max(np.abs(step - step[0])) > 1e-6 * max(step[0], 1.0):
        raise ValueError(
            f"t_s must be uniformly sampled; steps range over [{step.min():g}, {step.max():g}] s"
        )
    if not 0.05 <= step[0] <= 10.0:
        raise ValueError(f"the sampling interval must lie in [0.05, 10] s, got {step[0]:g} s")
    if abs(t[0]) > 1e-9:
        raise ValueError(f"t_s must start at 0 (the start of the test, at rest), got {t[0]:g}")
    for name, arr, width in (("outputs", data.outputs, 4), ("inputs", data.inputs, 3)):
        arr = np.asarray(arr, dtype=float)
        if arr.shape != (t.shape[0], width):
            raise ValueError(f"{name} must have shape ({t.shape[0]}, {width}), got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} contain NaN or inf; fill or cut the gaps first")
    heading = np.asarray(data.outputs)[:, 2]
    if np.max(np.abs(np.diff(heading))) > 90.0:
        raise ValueError(
            "heading_deg jumps by more than 90° between samples: give it unwrapped, in degrees"
        )
    roll = np.asarray(data.outputs)[:, 3]
    if np.max(np.abs(roll)) > 45.0:
        raise ValueError("roll_deg exceeds 45°: is it in degrees?")
    return Measurements(t, np.asarray(data.outputs, float), np.asarray(data.inputs, float))


def load_measurements(path) -> Measurements:
    """Read a CSV (header row = COLUMNS, in any order) or NetCDF file (variables named by
    COLUMNS along one dimension, with `units` attributes m, deg, N, N m if present),
    checked by `check_measurements`; every ValueError names the file, and is one line.

    A file larger than `MAX_DATA_BYTES` (256 MiB) is refused before it is read, and so is a
    CSV header line longer than `MAX_HEADER_CHARS`."""
    path = pathlib.Path(path)
    if not path.exists():
        raise ValueError(f"measurement file {path} does not exist")
    size = path.stat().st_size
    if size > MAX_DATA_BYTES:
        raise ValueError(
            f"{path} is {size / 2**20:.1f} MiB; a measurement file is at most "
            f"{MAX_DATA_BYTES / 2**20:g} MiB (a day's test at 0.05 s is about 160 MiB)"
        )
    if path.suffix.lower() in (".nc", ".nc4", ".netcdf"):
        table = _read_netcdf(path)
    else:
        table = _read_csv(path)
    data = Measurements(
        table["t_s"],
        np.stack([table[c] for c in OUTPUTS], axis=1),
        np.stack([table[c] for c in INPUTS], axis=1),
    )
    try:
        return check_measurements(data)
    except ValueError as err:
        raise ValueError(f"{path}: {err}") from None


def _first_line(err: BaseException) -> str:
    """The first line of an error's message (xarray's and numpy's run to several)."""
    lines = [line.strip() for line in str(err).splitlines() if line.strip()]
    return lines[0].removesuffix(":") if lines else type(err).__name__


def _read_csv(path: pathlib.Path) -> dict[str, np.ndarray]:
    """COLUMNS of the CSV file `path` (a header row naming them, in any order)."""
    not_text = f"{path} is not a CSV file (not UTF-8 text)"
    try:
        with path.open(encoding="utf-8") as f:
            line = f.readline(MAX_HEADER_CHARS + 1)
    except UnicodeDecodeError:
        raise ValueError(not_text) from None
    if len(line) > MAX_HEADER_CHARS:
        raise ValueError(
            f"{path}: the header line is longer than {MAX_HEADER_CHARS} characters; expected "
            f"the columns {list(COLUMNS)}"
        )
    header = [h.strip() for h in line.split(",")]
    _check_columns(set(header), path)
    try:
        with warnings.catch_warnings():
            # A header and no rows: refused below, not warned of.
            warnings.filterwarnings("ignore", "loadtxt: input contained no data")
            raw = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2, encoding="utf-8")
    except UnicodeDecodeError:
        raise ValueError(not_text) from None
    except ValueError as err:  # a value that is not a number, a short row: no file named
        raise ValueError(f"{path}: {_first_line(err)}") from None
    if raw.size == 0:
        raise ValueError(f"{path}: no rows of values after the header")
    if raw.shape[1] != len(header):
        raise ValueError(f"{path}: rows have {raw.shape[1]} values, the header {len(header)}")
    return {name: raw[:, header.index(name)] for name in COLUMNS}


def _read_netcdf(path: pathlib.Path) -> dict[str, np.ndarray]:
    """COLUMNS of the NetCDF file `path`: 1-D variables of those names, their `units` if
    present checked."""
    import xarray as xr

    try:
        ds = xr.open_dataset(path)
    except (ValueError, OSError) as err:
        # xarray's message on a file no engine reads is three lines with links.
        why = _first_line(err).split(". ")[0]
        raise ValueError(f"{path} is not a NetCDF file xarray can read: {why}") from None
    with ds:
        _check_columns(set(ds.variables), path)
        table = {}
        for name in COLUMNS:
            var = ds[name]
            unit = var.attrs.get("units")
            want = _unit_of(name)
            if unit is not None and str(unit).replace(" ", "").replace("·", "") != want:
                raise ValueError(
                    f"{path}: variable {name} has units {str(unit)!r}, expected {want!r}"
                )
            if var.ndim != 1 or var.size > MAX_DATA_BYTES // 8:
                raise ValueError(
                    f"{path}: variable {name} must be 1-D, of at most {MAX_DATA_BYTES // 8} "
                    f"samples, got shape {var.shape}"
                )
            try:
                table[name] = np.asarray(var.values, dtype=float)
            except (ValueError, TypeError, OSError) as err:
                raise ValueError(f"{path}: variable {name}: {_first_line(err)}") from None
    lengths = {len(v) for v in table.values()}
    if len(lengths) > 1:
        raise ValueError(f"{path}: the variables {list(COLUMNS)} differ in length")
    return table


def _unit_of(name: str) -> str:
    return {"s": "s", "m": "m", "deg": "deg", "n": "N", "nm": "Nm"}[name.rsplit("_", 1)[1]]


def _check_columns(names: set, path) -> None:
    missing = [c for c in COLUMNS if c not in names]
    if missing:
        hints = []
        for c in missing:
            stem = c.rsplit("_", 1)[0]
            other = [n for n in names if str(n).startswith(stem + "_")]
            if other:
                hints.append(f"{other[0]} given but {c} expected (units in the name: SI, deg)")
        raise ValueError(
            f"{path}: missing columns {missing}; expected {list(COLUMNS)}"
            + (f" ({'; '.join(hints)})" if hints else "")
        )


def save_measurements(data: Measurements, path) -> pathlib.Path:
    """Write `data` as CSV (or NetCDF for a .nc path) in the COLUMNS layout."""
    path = pathlib.Path(path)
    table = np.column_stack([data.t, data.outputs, data.inputs])
    if path.suffix.lower() == ".nc":
        import xarray as xr

        ds = xr.Dataset(
            {
                name: ("time", table[:, i], {"units": _unit_of(name)})
                for i, name in enumerate(COLUMNS)
            }
        )
        with written_atomically(path) as tmp:
            ds.to_netcdf(tmp)
        return path
    text = io.StringIO()
    np.savetxt(text, table, delimiter=",", header=",".join(COLUMNS), comments="", fmt="%.10g")
    return write_file_atomically(path, text.getvalue())


# --- The model with the parameters ------------------------------------------------------


def truth_parameters(scenario: Scenario) -> dict[str, jnp.ndarray]:
    """The values in `scenario` of every identifiable parameter: its vessel's damping and
    added mass, its wire-and-payload's quasi-static load, its current (speed [m/s] and
    the direction it flows towards [deg, in [0, 360)])."""
    model = unloaded_model(scenario)
    loaded = quasi_static_load_model(scenario)
    tip_mass = loaded.multibody.links[-1].body.mass - model.multibody.links[-1].body.mass
    north, east = (float(c) for c in scenario.current[:2])
    return {
        "damping": model.hydro.linear_damping[DOF],
        "added_mass": model.hydro.added_mass[DOF],
        "payload": jnp.reshape(tip_mass, (1,)),
        "current": jnp.array([np.hypot(north, east), np.degrees(np.arctan2(east, north)) % 360]),
    }


def identified_payload(scenario: Scenario, params: dict) -> PayloadParams:
    """The `PayloadParams` whose wire-and-payload load on the tip equals the fitted
    quasi-static load `params["payload"]` [kg], on the scenario's wire and payload: the
    inverse of `tuning.scenarios.quasi_static_load_model`. The payload's volume is kept;
    its dry mass absorbs the change. The result runs in
    `vesselsim.run_case_study(payload=...)` and `vesselsim case-study --payload-mass`."""
    model = loaded_model(scenario)
    hydro = model.hydro
    tip = model.tip_position(reference_pose(model))
    load = jnp.asarray(params["payload"]).reshape(())
    return with_static_tip_load(model.wire, tip, load, hydro.rho, hydro.g).payload


def _current_vector(current):
    speed, towards = current[0], jnp.deg2rad(current[1])
    return jnp.stack([speed * jnp.cos(towards), speed * jnp.sin(towards), 0.0])


def build(params: dict, base: VesselModel) -> tuple[VesselModel, Environment]:
    """The model and (calm-sea) environment of a full parameter dict (see
    truth_parameters), on `base` (a scenario's model without its wire,
    `tuning.scenarios.unloaded_model`). Traceable."""
    hydro = eqx.tree_at(
        lambda h: (h.linear_damping, h.added_mass),
        base.hydro,
        (
            base.hydro.linear_damping.at[DOF].set(params["damping"]),
            base.hydro.added_mass.at[DOF].set(params["added_mass"]),
        ),
    )
    model = with_tip_mass(eqx.tree_at(lambda m: m.hydro, base, hydro), params["payload"][0])
    return model, Environment(None, _current_vector(params["current"]))


def excitation(t, amplitude=(1e5, 1e5, 1e6)):
    """A test thrust programme at the times t (T,) [s]: (T, 3) body-frame surge, sway
    force [N] and yaw moment [N·m].

    Sums of three sines per axis (periods 60–400 s), with the amplitudes given, so every
    axis is excited in the band of its mass (accelerating) and of its damping (steady).
    The default amplitudes move the reference vessel by some 10 m and 10°."""
    t = jnp.atleast_1d(jnp.asarray(t, dtype=float))
    periods = jnp.array([[400.0, 150.0, 60.0], [300.0, 120.0, 70.0], [350.0, 180.0, 80.0]])
    phases = jnp.array([[0.0, 1.0, 2.0], [0.5, 2.5, 1.5], [1.2, 0.3, 2.2]])
    waves = jnp.sin(2 * jnp.pi * t[:, None, None] / periods[None] + phases[None])
    return jnp.asarray(amplitude)[None, :] * jnp.sum(waves, axis=-1) / 3.0


def _simulate(params, base, ts, inputs, solver, rtol, dt):
    """Outputs (T, 4) of the model: north, east [m], heading, roll [deg]; `dt` [s] a
    fixed step or None (adaptive at `rtol`)."""
    model, env = build(params, base)
    mb = model.multibody
    guess = jnp.zeros(mb.n).at[6:].set(model.crane_pose)
    q0 = solve_static_equilibrium(model, guess)
    hold = default_joint_hold(model, q0[6:])
    force_of_t = diffrax.LinearInterpolation(ts, inputs)

    def forces(t, q, omega, args):
        tau = free_floating_force(t, q, omega, (model, env, hold))
        return tau.at[DOF].add(force_of_t.evaluate(t))

    traj = solve_multibody(
        mb,
        q0,
        jnp.zeros(mb.n),
        ts,
        forces,
        None,
        model.hydro.g,
        model.hydro.added_mass_matrix(mb.n),
        solver=solver,
        rtol=rtol,
        atol=rtol,
        dt=dt,
        max_steps=200_000,
        # Forward mode: the Jacobian has a column per parameter (<= 9) and a row per
        # sample (thousands), and Levenberg-Marquardt builds it with jvp.
        adjoint=diffrax.ForwardMode(),
    )
    q = traj.q
    return jnp.stack([q[:, 0], q[:, 1], jnp.rad2deg(q[:, 5]), jnp.rad2deg(q[:, 3])], axis=1)


def simulate_experiment(
    scenario: Scenario, duration=300.0, sample=1.0, noise=True, seed=0, params=None
) -> Measurements:
    """The thruster test of `scenario`'s vessel simulated at `params` (default: the
    scenario's own, `truth_parameters`), sampled every `sample` s, with Gaussian
    measurement noise NOISE_SIGMA if `noise` (DATA_SOLVER)."""
    params = truth_parameters(scenario) if params is None else params
    ts = jnp.arange(0.0, duration + sample / 2, sample)
    inputs = excitation(ts)
    base = unloaded_model(scenario)
    simulate = jax.jit(lambda p: _simulate(p, base, ts, inputs, DATA_SOLVER, DATA_RTOL, None))
    outputs = np.asarray(simulate(params))
    if noise:
        rng = np.random.default_rng(seed)
        outputs = outputs + rng.normal(size=outputs.shape) * NOISE_SIGMA
    return Measurements(np.asarray(ts), outputs, np.asarray(inputs))


# --- The fit ------------------------------------------------------------------------------

NAMES = {
    "damping": (["D_surge", "D_sway", "D_yaw"], ["kg/s", "kg/s", "kg m^2/s"]),
    "added_mass": (["A_surge", "A_sway", "A_yaw"], ["kg", "kg", "kg m^2"]),
    "payload": (["payload_mass"], ["kg"]),
    "current": (["current_speed", "current_towards"], ["m/s", "deg"]),
}
#: Parameter values as ((group, (value, ...)), ...), physical units: hashable (the key of
#: a process's compiled block) and picklable (a Dask task's argument), as a dict of arrays
#: is not.
FrozenParameters = tuple[tuple[str, tuple[float, ...]], ...]


def fixed_parameters(scenario: Scenario, groups, params=None) -> FrozenParameters:
    """The parameters the fit of `groups` holds fixed: every group not in `groups`, in
    GROUPS order, at `params` (a dict like truth_parameters; default: the scenario's)."""
    params = truth_parameters(scenario) if params is None else params
    return tuple(
        (g, tuple(float(v) for v in np.atleast_1d(np.asarray(params[g], dtype=float))))
        for g in GROUPS
        if g not in groups
    )


def _thaw(fixed: FrozenParameters) -> dict[str, jnp.ndarray]:
    return {g: jnp.asarray(values, dtype=float) for g, values in fixed}


def _to_theta(params, groups):
    theta = {}
    for g in groups:
        if g == "current":
            theta[g] = jnp.asarray(params[g], dtype=float)
        else:
            theta[g] = jnp.log(jnp.asarray(params[g], dtype=float))
    return theta


def _from_theta(theta, fixed):
    params = dict(fixed)
    for g, v in theta.items():
        params[g] = v if g == "current" else jnp.exp(v)
    return params


@functools.cache
def _unravel(groups: tuple[str, ...]):
    """x (p,) -> {group: values (k,)}: the layout of the fit's parameter vector, that of
    `ravel_pytree` (the groups in sorted order, each one's values in NAMES order)."""
    with jax.ensure_compile_time_eval():  # nothing of it in a caller's trace
        return ravel_pytree({g: np.zeros(len(NAMES[g][0])) for g in groups})[1]


def parameter_vector(params, groups) -> np.ndarray:
    """The fit's parameter vector x (p,) at `params` (a dict like truth_parameters): the
    natural logarithms of the positive groups' values and the current as it is (speed
    [m/s], towards [deg]), laid out as `_unravel(groups)` reads it."""
    for g in groups:
        want = (len(NAMES[g][0]),)
        if np.shape(params[g]) != want:
            raise ValueError(f"{g} must have shape {want}, got {np.shape(params[g])}")
    return np.asarray(ravel_pytree(_to_theta(params, groups))[0])


@cached_by_digest(maxsize=16)
def fit_model(scenario: Scenario) -> VesselModel:
    """The model `build` sets the parameters on: the scenario's without its wire (one a
    process for each scenario)."""
    # Concrete even when first asked for inside a trace: the cache must not keep tracers.
    with jax.ensure_compile_time_eval():
        return unloaded_model(scenario)


def experiment_residuals(
    scenario: Scenario, x, groups, fixed: FrozenParameters, data: Measurements, dt=FIT_DT
):
    """The residuals r (4 T,) of one experiment of `scenario`'s vessel at the parameter
    vector x (p,) (`parameter_vector`): the simulated minus the measured outputs over
    NOISE_SIGMA, dimensionless, raveled sample by sample (north, east, heading, roll at
    t[0], then at t[1], ...). The model is FIT_SOLVER at the fixed step `dt` [s], with
    `fixed` (as `fixed_parameters` gives it) for the groups not fitted. Traceable in x and
    in the arrays of `data`."""
    params = _from_theta(_unravel(tuple(groups))(x), _thaw(fixed))
    ts, inputs, y = (jnp.asarray(a) for a in (data.t, data.inputs, data.outputs))
    sim = _simulate(params, fit_model(scenario), ts, inputs, FIT_SOLVER, 1e-6, dt)
    return ((sim - y) / jnp.asarray(NOISE_SIGMA)[None, :]).ravel()


def _value_and_jacfwd(residuals):
    """(x, *args) -> (r, J): `residuals` and its Jacobian ∂r/∂x (a column per parameter)
    from one forward-mode pass."""

    def twice(x, *args):
        r = residuals(x, *args)
        return r, r

    def both(x, *args):
        jac, r = jax.jacfwd(twice, has_aux=True)(x, *args)
        return r, jac

    return both


#: The scenarios of this process's block programs, by their digest (`block_program`).
_SCENARIOS: dict[str, Scenario] = {}


@functools.lru_cache(maxsize=16)
def block_program(key: str, groups: tuple[str, ...], fixed: FrozenParameters, dt: float):
    """The compiled (x, t, outputs, inputs) -> (r, J) of one experiment of the scenario
    of digest `key`. The data are its arguments, not constants, so a process traces and
    compiles it once per experiment length T (jit's cache), not once per experiment."""
    scenario = _SCENARIOS[key]

    def residuals(x, t, outputs, inputs):
        data = Measurements(t, outputs, inputs)
        return experiment_residuals(scenario, x, groups, fixed, data, dt)

    return jax.jit(_value_and_jacfwd(residuals))


def experiment_block(
    scenario: Scenario, x, groups, fixed: FrozenParameters, data: Measurements, dt=FIT_DT
) -> tuple[np.ndarray, np.ndarray]:
    """One experiment's block of the fit at the parameter vector x (p,): its residuals
    r (4 T,) (`experiment_residuals`) and their Jacobian J = ∂r/∂x (4 T, p), float64 numpy
    arrays, from one forward-mode solve in this process.

    The task a Dask worker runs (`distributed_blocks`), so every argument pickles: the
    scenario, x a numpy array, groups a tuple of names, fixed as `fixed_parameters` gives
    it, data a `Measurements` of numpy arrays, dt a float [s]."""
    key = digest(scenario)
    _SCENARIOS.setdefault(key, scenario)
    program = block_program(key, tuple(groups), fixed, float(dt))
    r, jac = program(jnp.asarray(x, dtype=float), data.t, data.outputs, data.inputs)
    return np.asarray(r, dtype=np.float64), np.asarray(jac, dtype=np.float64)


def distributed_blocks(
    client,
    scenario: Scenario,
    x,
    groups,
    fixed: FrozenParameters,
    experiments: Sequence[Measurements],
    dt=FIT_DT,
) -> tuple[np.ndarray, np.ndarray]:
    """The stacked residuals r (n,) and Jacobian J (n, p) of `experiments` at x (p,),
    n = Σ 4 T_i: each experiment's block (`experiment_block`) a task on the workers of the
    Dask `client`, the blocks stacked in the order of `experiments` whichever worker
    computed each."""
    x = np.asarray(x, dtype=np.float64)
    futures = [
        client.submit(
            experiment_block, scenario, x, tuple(groups), fixed, data, float(dt), pure=False
        )
        for data in experiments
    ]
    return _stack(client.gather(futures))


def _stack(blocks) -> tuple[np.ndarray, np.ndarray]:
    rs, jacs = zip(*blocks, strict=True)
    return np.concatenate(rs), np.concatenate(jacs, axis=0)


def residuals_and_jacobian(
    scenario: Scenario,
    groups,
    fixed: FrozenParameters,
    experiments: Sequence[Measurements],
    dt=FIT_DT,
    client=None,
) -> Callable:
    """x (p,) -> (r (n,), J (n, p)): the stacked residuals of `experiments` of
    `scenario`'s vessel and their Jacobian, traceable, with J as the derivative of r (its
    JVP is J @ dx).

    client None: every experiment's residuals in one traced function, compiled into the
    caller's program. A Dask client: the blocks on its workers (`distributed_blocks`),
    reached from the caller's program through `jax.pure_callback`; the custom JVP is what
    lets Levenberg–Marquardt linearise a callback it cannot differentiate."""
    groups = tuple(groups)
    if client is None:

        def residuals(x):
            return jnp.concatenate(
                [experiment_residuals(scenario, x, groups, fixed, data, dt) for data in experiments]
            )

        return _with_jacobian(residuals)
    n = sum(4 * data.t.shape[0] for data in experiments)
    p = sum(len(NAMES[g][0]) for g in groups)
    shapes = (
        jax.ShapeDtypeStruct((n,), jnp.float64),
        jax.ShapeDtypeStruct((n, p), jnp.float64),
    )

    def on_workers(x):
        return distributed_blocks(client, scenario, x, groups, fixed, experiments, dt)

    def both(x):
        # Sequential under vmap: one distributed evaluation per point.
        return jax.pure_callback(on_workers, shapes, x, vmap_method="sequential")

    return _jacobian_as_derivative(both)


@dataclass
class Fit:
    """Estimates and standard errors per parameter (physical units), and the fit's
    figures: rss, dof = n − p, success."""

    names: list[str]
    units: list[str]
    estimate: np.ndarray
    std_error: np.ndarray
    rss: float
    dof: int
    success: bool

    def value(self, name: str) -> float:
        """The estimate of parameter `name` (one of `names`), physical units."""
        return float(self.estimate[self.names.index(name)])


def _experiments(data) -> tuple[Measurements, ...]:
    """`data` (one Measurements, or a sequence of them) as a tuple of checked experiments;
    a ValueError names the experiment that fails."""
    if isinstance(data, Measurements):
        return (check_measurements(data),)
    experiments = tuple(data)
    if not experiments:
        raise ValueError("no experiments: give a Measurements or a non-empty sequence of them")
    checked = []
    for i, one in enumerate(experiments):
        if not isinstance(one, Measurements):
            raise ValueError(f"experiment {i}: expected Measurements, got {type(one).__name__}")
        try:
            checked.append(check_measurements(one))
        except ValueError as err:
            raise ValueError(f"experiment {i}: {err}") from None
    return tuple(checked)


def identify(
    scenario: Scenario,
    data: Measurements | Sequence[Measurements],
    groups=GROUPS,
    initial=None,
    dt=FIT_DT,
    max_steps=60,
    progress=True,
    client=None,
) -> Fit:
    """Levenberg–Marquardt fit of the parameter `groups` of `scenario`'s vessel (its model
    without the wire, its load as the quasi-static point mass) to one experiment (`data` a
    `Measurements`) or several (a sequence of them, each with its own time grid, inputs
    and length, the same vessel, load and current): the residuals are the experiments'
    blocks stacked in the given order, their Jacobian the blocks' Jacobians stacked.

    initial: starting values (full dict like truth_parameters; default: the scenario's
    values scaled by 0.7 for the positive parameters and a current of 0.1 m/s towards
    150°, i.e. a poor first guess). Parameters not in `groups` stay at the scenario's.
    dt: the fit's fixed solver step [s].
    progress: print the cost of each Levenberg–Marquardt step.
    client: a Dask `distributed.Client`: each experiment's block is computed on its
    workers at every step (`distributed_blocks`); None: in this process.
    """
    experiments = _experiments(data)
    groups = tuple(groups)
    bad = [g for g in groups if g not in GROUPS]
    if not groups or bad:
        raise ValueError(f"groups must be a non-empty subset of {list(GROUPS)}, got {list(groups)}")
    truth = truth_parameters(scenario)
    if initial is None:
        initial = {
            g: (v * 0.7 if g != "current" else jnp.array([0.1, 150.0])) for g, v in truth.items()
        }
    fixed = fixed_parameters(scenario, groups, truth)
    x0 = jnp.asarray(parameter_vector(initial, groups))
    unravel = _unravel(groups)
    evaluate = residuals_and_jacobian(scenario, groups, fixed, experiments, dt, client)

    def fn(x, _):
        r, jac = evaluate(x)
        return r, (r, jac)

    verbose = _print_step if progress else False
    solver = optx.LevenbergMarquardt(rtol=1e-8, atol=1e-8, verbose=verbose)
    sol = optx.least_squares(fn, solver, x0, has_aux=True, max_steps=max_steps, throw=False)
    theta = unravel(sol.value)
    # (r, J) from the solver's aux: those of the accepted point before its last step
    # (optimistix returns the aux one step behind), the solution to within the fit's
    # tolerances once it has converged (a Cauchy stop on a step below rtol, atol).
    r, jac = sol.aux
    rss = float(r @ r)
    n, p = r.shape[0], x0.shape[0]
    cov_theta = (rss / (n - p)) * np.linalg.inv(np.asarray(jac.T @ jac))
    params = _from_theta(theta, _thaw(fixed))
    se_theta = unravel(jnp.sqrt(jnp.diag(jnp.asarray(cov_theta))))  # per group, as theta
    names, units, estimate, std = [], [], [], []
    for g in groups:
        gn, gu = NAMES[g]
        names += gn
        units += gu
        value = np.asarray(params[g], dtype=float)
        estimate += value.tolist()
        # Delta method: d(phys)/d(theta) is the value itself for log-parameters.
        scale = np.ones_like(value) if g == "current" else value
        std += (np.asarray(se_theta[g]) * np.abs(scale)).tolist()
    std = np.asarray(std)
    return Fit(
        names,
        units,
        np.asarray(estimate),
        std,
        rss,
        n - p,
        bool(sol.result == optx.RESULTS.successful),
    )


def _with_jacobian(residuals):
    """x -> (r, J): the residuals and their Jacobian from one forward-mode pass (`jacfwd`,
    a column per parameter), with J as the function's own derivative.

    Levenberg–Marquardt linearises the residuals at every step; with this rule its
    linearisation is a product with the matrix J, so the compiled fit holds one
    forward-mode solve, and the (r, J) it returns as aux give the standard errors
    without another compiled solve."""
    # jit: one trace, reused wherever the solver traces the residuals.
    return _jacobian_as_derivative(jax.jit(_value_and_jacfwd(residuals)))


def _jacobian_as_derivative(both):
    """x -> both(x) = (r, J), with J as the derivative of r: the JVP is (J @ dx, 0), so a
    caller's linearisation evaluates `both` once and never differentiates through it."""

    @jax.custom_jvp
    def residuals_and_jacobian(x):
        return both(x)

    @residuals_and_jacobian.defjvp
    def _jvp(primals, tangents):
        (x,), (dx,) = primals, tangents
        r, jac = both(x)
        return (r, jac), (jac @ dx, jnp.zeros_like(jac))

    return residuals_and_jacobian


def _print_step(**info):
    """One line per Levenberg–Marquardt step (optimistix's verbose hook, inside jit)."""
    jax.debug.print(
        "identify: step {} ({} accepted): cost {:.6g}, best {:.6g}, trust step {:.3g}",
        info["num_steps"][1],
        info["accepted_steps"][1],
        info["loss_this_step"][1],
        info["loss_last_accepted_step"][1],
        info["step_size"][1],
    )


def format_fit(fit: Fit, truth: dict | None = None, groups=GROUPS) -> str:
    """The table: estimate ± standard error, and with `truth` the error in % and in σ."""
    lines = [
        f"{'parameter':16s} {'estimate':>13s} {'std err':>11s} {'unit':9s}"
        + (f" {'truth':>13s} {'error %':>8s} {'z':>6s}" if truth else "")
    ]
    flat_truth = None
    if truth is not None:
        flat_truth = np.concatenate([np.atleast_1d(np.asarray(truth[g], float)) for g in groups])
    for i, name in enumerate(fit.names):
        row = f"{name:16s} {fit.estimate[i]:13.6g} {fit.std_error[i]:11.3g} {fit.units[i]:9s}"
        if flat_truth is not None:
            err = fit.estimate[i] - flat_truth[i]
            row += (
                f" {flat_truth[i]:13.6g} {100 * err / flat_truth[i]:+8.3f} "
                f"{err / fit.std_error[i]:+6.2f}"
            )
        lines.append(row)
    lines.append(
        f"RSS {fit.rss:.4g} on {fit.dof} degrees of freedom "
        f"(≈ 1 per degree when the noise model fits); converged: {fit.success}"
    )
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    """The parser of `vesselsim identify` (`tuning.commands`), as `python -m
    tuning.identify`."""
    from .commands import IDENTIFY_COMMAND

    return IDENTIFY_COMMAND.parser("python -m tuning.identify")


def _load_data_files(paths) -> list[Measurements]:
    """--data: each file checked and loaded, in the order given (each at most
    `MAX_DATA_BYTES`, checked before it is read); a ValueError names --data and the file,
    on one line. Reads no model: `run` calls it before one is built."""
    experiments = []
    for given in paths:
        path = input_file("--data", given)
        try:
            experiments.append(load_measurements(path))
        except (ValueError, OSError) as err:
            # load_measurements names the file in its errors; an OSError names it too.
            raise ValueError(f"--data: {_first_line(err)}") from None
    return experiments


def _experiments_text(count: int) -> str:
    return f"{count} experiment's block" if count == 1 else f"{count} experiments' blocks"


def _fit(scenario, experiments, groups, workers, scheduler) -> Fit:
    """`identify` in this process, or with --workers / --scheduler on a Dask cluster."""
    if workers is None and scheduler is None:
        print(f"identify: {_experiments_text(len(experiments))} in this process")
        return identify(scenario, experiments, groups)
    from vesselsim.cli import enable_compilation_cache

    from . import cluster

    # Local workers keep their compiled blocks in vesselsim's cache, as the tuners' do.
    with cluster.cluster_client(workers, scheduler, enable_compilation_cache()) as client:
        count = cluster.worker_count(client)
        where = f"{count} Dask worker{'s' if count != 1 else ''}"
        where += f" of the scheduler at {scheduler}" if scheduler else " of a local cluster"
        print(f"identify: {_experiments_text(len(experiments))} on {where}")
        return identify(scenario, experiments, groups, client=client)


def main(argv=None) -> int:
    """`python -m tuning.identify`: `run` of the parsed command line."""
    from .commands import run_as

    return run_as(run, build_parser().parse_args(argv))


def run(args) -> int:
    """`vesselsim identify`: every option is checked before a model is built or a cluster
    started (ValueError naming the option)."""
    duration = number(
        "--duration", args.duration, low=DURATION_RANGE[0], high=DURATION_RANGE[1], unit="s"
    )
    noise_seed = check_seed("--seed", args.seed)
    groups = list(dict.fromkeys(args.groups))
    workers, scheduler = options.cluster(args)
    save = None
    if args.save_data is not None:
        if args.data is not None:
            raise ValueError("--save-data writes a simulated test; it cannot go with --data")
        save = output_file("--save-data", args.save_data)
        if save.suffix.lower() not in (".csv", ".nc"):
            raise ValueError(f"--save-data {str(save)!r} must end in .csv or .nc")
    # The data files are read and checked before the model is built (seconds).
    experiments = _load_data_files(args.data) if args.data is not None else None
    scenario = reference_scenario()
    if experiments is not None:
        truth = None
    else:
        print(
            f"identify: simulating a {duration:g} s thruster test "
            f"({'no noise' if args.no_noise else 'with measurement noise'})"
        )
        data = simulate_experiment(scenario, duration, noise=not args.no_noise, seed=noise_seed)
        experiments = [data]
        truth = truth_parameters(scenario)
        if save is not None:
            print(f"  wrote {save_measurements(data, save)}")
    samples = sum(one.t.shape[0] for one in experiments)
    print(
        f"identify: fitting {', '.join(groups)} to {samples} samples of "
        f"{len(experiments)} experiment{'s' if len(experiments) > 1 else ''}"
    )
    fit = _fit(scenario, experiments, groups, workers, scheduler)
    print(format_fit(fit, truth, groups))
    if "payload" in groups:
        payload = identified_payload(scenario, {"payload": fit.value("payload_mass")})
        print(
            f"  payload for the case study: dry mass {float(payload.mass):.6g} kg "
            f"(vesselsim case-study --payload-mass {float(payload.mass):.6g})"
        )
    return 0


if __name__ == "__main__":
    sys.exit(run_command("python -m tuning.identify", main, interrupt=True))
