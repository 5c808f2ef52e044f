"""The `vesselsim` subcommands of tuning: tune-dp, tune-crane, tune-ahc, identify,
monte-carlo and slurm.

Each is a `vesselsim.cli.Command` that pyproject.toml's entry-point group
`vesselsim.commands` names, so that `vesselsim` finds them without importing tuning. Their
parsers are built here, from `vesselsim.options`' shared groups (sea, wind, load, output
folder, cluster: one table of ranges, one check each) and the tuners' own group below
(seeds, held-out seeds, horizon, iterations, learning rate); building them imports no
model, so `vesselsim X --help` is quick. `run` imports the workflow's module and calls its
`run(args)`, which checks the options and runs; `python -m tuning.X` parses with the same
parser (`Command.parser`) and runs the same `run`.

Every message a command prints under its name (an error, a warning) names it as the user
typed it: `vesselsim monte-carlo: error: ...`, or `python -m tuning.monte_carlo: error:
...` (`run_as`, `prog`, `warn`).

The numbers the parsers print (a default step, a step bound) are the modules' own,
repeated here so that --help imports no model; tests/tuning/test_cli_inputs.py checks
that they agree.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib

from vesselsim import options
from vesselsim import user_input as ui
from vesselsim.cli import Command

# --- The tuners' group --------------------------------------------------------------------

ITERATIONS_MAX = 10_000
LEARNING_RATE_MAX = 1.0  # in θ: the relative change of a gain per step
# Adam moves θ (a gain's log) by about the learning rate a step, so below 1e-6 even
# ITERATIONS_MAX steps change a gain by less than 1 %: a run that tunes nothing.
LEARNING_RATE_MIN = 1e-6
SEEDS_MAX = 1_000  # values per seed option
#: tuning.scenarios.MODES and CASES
MODES = ("unloaded", "robust")
CASES = ("unloaded", "loaded")


def add_tuning_arguments(
    parser, *, horizon: float, iterations: int, learning_rate: float, wire: bool = False
):
    """--seeds, --heldout-seeds, --horizon, --iterations and --learning-rate, and the load
    (`vesselsim.options`' group: the payload of the loaded case, with `wire` the wire
    length too)."""
    parser.add_argument(
        "--seeds",
        type=int,
        nargs="+",
        default=[0, 1],
        metavar="N",
        help="tuning seeds, in [0, 2^32 - 1], distinct",
    )
    parser.add_argument(
        "--heldout-seeds",
        type=int,
        nargs="+",
        default=[100, 101],
        metavar="N",
        help="seeds never seen in tuning, for the comparison with the defaults",
    )
    options.add_horizon_argument(parser, horizon, help="cost horizon")
    options.add_load_arguments(parser, wire=wire)
    parser.add_argument(
        "--iterations",
        type=int,
        default=iterations,
        help=f"descent steps, in [1, {ITERATIONS_MAX}] (default {iterations})",
    )
    parser.add_argument(
        "--learning-rate",
        type=float,
        default=learning_rate,
        help=f"Adam step in θ (the relative change of a gain), in [{LEARNING_RATE_MIN:g}, "
        f"{LEARNING_RATE_MAX:g}] (default {learning_rate:g})",
    )


def seeds(name: str, values) -> list[int]:
    """The seeds of option `name`: each in [0, 2³² − 1], distinct, at most SEEDS_MAX."""
    values = list(values)
    if len(values) > SEEDS_MAX:
        raise ValueError(f"{name} takes at most {SEEDS_MAX} seeds, got {len(values)}")
    checked = [ui.seed(name, v) for v in values]
    repeated = sorted({s for s in checked if checked.count(s) > 1})
    if repeated:
        raise ValueError(f"{name} must not repeat a seed, got {repeated} more than once")
    return checked


def tuning(args, tuning: bool = True) -> tuple[list[int], list[int], float, int, float]:
    """(seeds, held-out seeds, horizon, iterations, learning rate) of
    `add_tuning_arguments`, checked. tuning: the run tunes on --seeds, so the held-out
    seeds must differ from them (False: it only evaluates on the held-out seeds)."""
    tuned = seeds("--seeds", args.seeds)
    heldout = seeds("--heldout-seeds", args.heldout_seeds)
    shared = sorted(set(tuned) & set(heldout))
    if shared and tuning:
        raise ValueError(f"--heldout-seeds must not repeat a tuning seed, got {shared} in both")
    horizon = options.horizon(args)
    iterations = ui.integer("--iterations", args.iterations, low=1, high=ITERATIONS_MAX)
    rate = ui.number(
        "--learning-rate", args.learning_rate, low=LEARNING_RATE_MIN, high=LEARNING_RATE_MAX
    )
    return tuned, heldout, horizon, iterations, rate


def step_count(horizon: float, dt: float, most: int, dt_name: str = "--dt") -> None:
    """ValueError naming --horizon and `dt_name` if the fixed steps over the horizon are
    more than `most` (the solve's step bound) or the step is longer than the horizon."""
    if dt > horizon:
        raise ValueError(f"{dt_name} ({dt:g} s) must not exceed --horizon ({horizon:g} s)")
    steps = horizon / dt
    if steps > most:
        raise ValueError(
            f"--horizon {horizon:g} s at {dt_name} {dt:g} s is {steps:.0f} fixed steps; at most "
            f"{most} are allowed (a shorter --horizon or a longer {dt_name})"
        )


def _dt_argument(parser, default, dt_max, most, extra=""):
    shown = f"default {default:g}" if default is not None else extra
    parser.add_argument(
        "--dt",
        type=float,
        default=default,
        metavar="S",
        help=f"fixed solver step [s], in (0, {dt_max:g}], at most {most} steps over "
        f"--horizon ({shown})",
    )


# --- tune-dp ------------------------------------------------------------------------------

#: tuning.tune_dp's DT_MAX, MAX_FIXED_STEPS, LOADED_DT and tuning.cost.DEFAULT_DT.
TUNE_DP = {"dt_max": 1.0, "max_fixed_steps": 200_000, "loaded_dt": 0.02, "default_dt": 0.05}


def _tune_dp_arguments(parser) -> None:
    parser.add_argument(
        "--mode",
        default="unloaded",
        choices=MODES,
        help="unloaded: tune on the unloaded vessel, as the paper did; robust: the loaded and "
        "unloaded vessel in one batch (default unloaded)",
    )
    add_tuning_arguments(parser, horizon=300.0, iterations=20, learning_rate=0.05)
    parser.add_argument(
        "--out",
        default="results/tuning/dp_gains.json",
        metavar="FILE.json",
        help="gains file to write (checked before the tuning starts)",
    )
    parser.add_argument(
        "--initial",
        default=None,
        metavar="FILE",
        help="start from these gains (default: the pole-placement and observer-recipe defaults)",
    )
    _dt_argument(
        parser,
        None,
        TUNE_DP["dt_max"],
        TUNE_DP["max_fixed_steps"],
        f"default {TUNE_DP['default_dt']:g}; robust {TUNE_DP['loaded_dt']:g}: the load at the "
        "crane tip makes the crane modes faster",
    )
    parser.add_argument(
        "--evaluate",
        nargs="+",
        metavar="FILE",
        default=None,
        help="no tuning: compare these gains files with the defaults on --heldout-seeds "
        "and --cases",
    )
    parser.add_argument(
        "--cases",
        nargs="+",
        default=None,
        choices=CASES,
        help="cases for --evaluate (default: those of --mode)",
    )
    options.add_cluster_arguments(parser)


# --- tune-crane ---------------------------------------------------------------------------

#: tuning.tune_crane's DEFAULT_HORIZON, DEFAULT_DT, DT_MAX and MAX_FIXED_STEPS.
TUNE_CRANE = {"horizon": 40.0, "default_dt": 0.02, "dt_max": 0.5, "max_fixed_steps": 100_000}


def _tune_crane_arguments(parser) -> None:
    add_tuning_arguments(parser, horizon=TUNE_CRANE["horizon"], iterations=10, learning_rate=0.1)
    _dt_argument(
        parser, TUNE_CRANE["default_dt"], TUNE_CRANE["dt_max"], TUNE_CRANE["max_fixed_steps"]
    )
    parser.add_argument(
        "--out",
        default="results/tuning/crane_gains.json",
        metavar="FILE.json",
        help="gains file to write (checked before the tuning starts)",
    )
    parser.add_argument("--initial", default=None, metavar="FILE", help="start from these gains")
    options.add_cluster_arguments(parser)


# --- tune-ahc -----------------------------------------------------------------------------

#: tuning.tune_ahc's DEFAULT_HORIZON, DEFAULT_SETTLE, MIN_WINDOW, DEFAULT_DT, DT_MAX,
#: MAX_FIXED_STEPS, AHCWeights().power, POWER_WEIGHT_MAX and HS_MIN.
TUNE_AHC = {
    "horizon": 60.0,
    "settle": 5.0,
    "min_window": 10.0,
    "default_dt": 0.05,
    "dt_max": 0.5,
    "max_fixed_steps": 100_000,
    "power_weight": 1e-3,
    "power_weight_max": 1e3,
    "hs_min": 0.1,
}


def _tune_ahc_arguments(parser) -> None:
    add_tuning_arguments(
        parser, horizon=TUNE_AHC["horizon"], iterations=10, learning_rate=0.1, wire=True
    )
    options.add_sea_arguments(parser, many=True, hs=[1.5], tp=[8.0], waves_from=[0.0], seed=False)
    hs = parser._option_string_actions["--hs"]
    hs.help += f"; here at least {TUNE_AHC['hs_min']:g} m (the cost divides by the tip's heave)"
    parser.add_argument(
        "--settle",
        type=float,
        default=TUNE_AHC["settle"],
        metavar="S",
        help="start of the cost's hold window [s], at least "
        f"{TUNE_AHC['min_window']:g} s before --horizon (default {TUNE_AHC['settle']:g})",
    )
    _dt_argument(parser, TUNE_AHC["default_dt"], TUNE_AHC["dt_max"], TUNE_AHC["max_fixed_steps"])
    parser.add_argument(
        "--power-weight",
        type=float,
        default=TUNE_AHC["power_weight"],
        help=f"weight of the drum power term, in [0, {TUNE_AHC['power_weight_max']:g}] "
        f"(default {TUNE_AHC['power_weight']:g})",
    )
    parser.add_argument("--washout", action="store_true", help="tune the washout time T_h too")
    parser.add_argument(
        "--out",
        default="results/tuning/ahc",
        metavar="DIR",
        help="folder for winch_gains.json, history.csv and history.png (checked before the "
        "tuning starts)",
    )
    parser.add_argument(
        "--initial",
        default=None,
        metavar="FILE",
        help="start from these winch gains (a winch_gains.json; default: WinchGains())",
    )
    options.add_cluster_arguments(parser)


# --- identify -----------------------------------------------------------------------------

#: tuning.identify's COLUMNS, GROUPS, DURATION_RANGE and MAX_DATA_BYTES.
IDENTIFY = {
    "columns": (
        "t_s",
        "north_m",
        "east_m",
        "heading_deg",
        "roll_deg",
        "surge_force_n",
        "sway_force_n",
        "yaw_moment_nm",
    ),
    "groups": ("damping", "added_mass", "payload", "current"),
    "duration": (50.0, 86_400.0),
    "max_data_bytes": 256 * 2**20,
}


def _identify_arguments(parser) -> None:
    parser.add_argument(
        "--data",
        nargs="+",
        default=None,
        metavar="FILE",
        help=f"measurement files (CSV or .nc), one experiment each, with columns "
        f"{', '.join(IDENTIFY['columns'])}, each at most "
        f"{IDENTIFY['max_data_bytes'] / 2**20:g} MiB; default: simulate one test",
    )
    groups = IDENTIFY["groups"]
    parser.add_argument("--groups", nargs="+", default=list(groups), choices=groups)
    low, high = IDENTIFY["duration"]
    parser.add_argument(
        "--duration",
        type=float,
        default=300.0,
        metavar="S",
        help=f"simulated test [s], in [{low:g}, {high:g}] (default 300)",
    )
    parser.add_argument("--no-noise", action="store_true", help="simulate without noise")
    parser.add_argument("--seed", type=int, default=0, help="noise seed, in [0, 2^32 - 1]")
    parser.add_argument(
        "--save-data",
        default=None,
        metavar="FILE",
        help="write the simulated test here (.csv, or .nc for NetCDF)",
    )
    options.add_cluster_arguments(parser)


# --- monte-carlo --------------------------------------------------------------------------

#: tuning.monte_carlo's CHUNK, CHUNK_MAX, ROLL_LIMIT_MIN/MAX, TENSION_LIMIT_MIN/MAX,
#: FOOTPRINT_LIMIT_MIN/MAX, DEPTH_MIN/MAX, SPEED_MIN and tuning.members.SCENARIOS.
MONTE_CARLO = {
    "chunk": 4,
    "chunk_max": 4096,
    "roll_limit_min": 0.01,  # a motion reference unit's resolution
    "roll_limit_max": 90.0,
    "tension_limit_min": 1.0,  # a crane load cell's
    "tension_limit_max": 1e5,
    "footprint_limit_min": 0.01,  # an RTK GNSS position's
    "footprint_limit_max": 1e3,
    "depth_min": 1.0,  # shallower, the payload is in the splash zone the whole hold
    "depth_max": 250.0,
    "speed_min": 0.01,  # slower, the payout outlasts the longest run
    "scenarios": ("lift", "lowering"),
}


def _monte_carlo_arguments(parser) -> None:
    mc = MONTE_CARLO
    parser.add_argument(
        "--seeds",
        type=int,
        nargs="+",
        default=[0, 1, 2, 3],
        metavar="N",
        help="sea-state seeds, distinct",
    )
    options.add_sea_arguments(
        parser, many=True, hs=[1.0, 2.0], tp=[6.0, 8.0, 10.0, 12.0], direction=False, seed=False
    )
    options.add_option(parser, "--relative", [0.0, 90.0], many=True, metavar="DEG")
    options.add_wind_arguments(
        parser,
        many=True,
        direction=False,
        gusts=False,
        speed_help="; several make a DP capability study (capability.csv, capability.png)",
    )
    options.add_option(
        parser,
        "--wind-relative",
        None,
        many=True,
        metavar="DEG",
        extra=" (default: the waves' direction of each member)",
    )
    options.add_horizon_argument(parser, 300.0)
    parser.add_argument(
        "--settle",
        type=float,
        default=100.0,
        metavar="S",
        help="start transient left out of the statistics [s], >= 0 and < --horizon (default 100)",
    )
    parser.add_argument(
        "--chunk",
        type=int,
        default=mc["chunk"],
        help=f"members per task, solved as one vmap in lockstep (the seeds of one sea state "
        f"together), in [1, {mc['chunk_max']}] (default {mc['chunk']}, the fastest measured on "
        "CPU)",
    )
    options.add_cluster_arguments(parser)
    options.add_load_arguments(parser, wire=False)
    parser.add_argument(
        "--wetted",
        choices=("bottom", "hull"),  # vesselsim.reference.WETTED
        default="bottom",
        help="where the wave pressure acts: bottom (the paper's, default) or hull (the "
        "whole wetted box)",
    )
    parser.add_argument(
        "--scenario",
        choices=mc["scenarios"],
        default="lift",
        help="each member: the loaded lift (default: the case study's, a fixed wire) or a "
        "lowering (the payload from 5 m above the surface through the splash zone to "
        "--depth at --speed, then held there by the winch)",
    )
    parser.add_argument(
        "--depth",
        type=float,
        default=30.0,
        help=f"lowering: set depth [m], in [{mc['depth_min']:g}, {mc['depth_max']:g}] (default 30)",
    )
    parser.add_argument(
        "--speed",
        type=float,
        default=0.5,
        help=f"lowering: payout speed [m/s], in [{mc['speed_min']:g}, the drive's rated line "
        "speed] (default 0.5)",
    )
    parser.add_argument(
        "--ahc",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="lowering: active heave compensation on (default) or off",
    )
    parser.add_argument(
        "--max-roll",
        type=float,
        default=3.0,
        help=f"limit [deg], in [{mc['roll_limit_min']:g}, {mc['roll_limit_max']:g}] (default 3)",
    )
    parser.add_argument(
        "--max-tension",
        type=float,
        default=1000.0,
        help=f"limit [kN], in [{mc['tension_limit_min']:g}, {mc['tension_limit_max']:g}] "
        "(default 1000)",
    )
    parser.add_argument(
        "--max-footprint",
        type=float,
        default=2.0,
        help=f"limit [m], in [{mc['footprint_limit_min']:g}, {mc['footprint_limit_max']:g}] "
        "(default 2)",
    )
    parser.add_argument(
        "--out",
        default="results/monte-carlo",
        metavar="DIR",
        help="output folder: new, empty, or one an earlier run wrote (replaced as a set); "
        "one that holds a study takes --resume or --overwrite (default results/monte-carlo)",
    )
    parser.add_argument(
        "--series",
        action="store_true",
        help="also keep each member's time series (position, attitude, top tension) in "
        "members/NNNNNN.nc of --out",
    )
    parser.add_argument(
        "--resume",
        action="store_true",
        help="go on with the interrupted study in --out: compute only the members it lacks "
        "or whose files do not match their check (the grid and settings must be the same)",
    )
    parser.add_argument(
        "--overwrite",
        action="store_true",
        help="replace the study in --out with this new one: it is written beside it and "
        "replaces it whole once it is done (until then, and if interrupted, the earlier "
        "study stays as it was)",
    )


# --- slurm --------------------------------------------------------------------------------


#: `vesselsim slurm`'s bounds and default, here rather than in tuning.slurm, which
#: imports this module for its parser.
SLURM_JOBS_MAX = 10_000
SLURM_MEMORY_GB_RANGE = (1.0, 1024.0)  # per worker: a compile of the loaded solve peaks ~2 GB
SLURM_WALLTIME = "04:00:00"


def _slurm_arguments(parser) -> None:
    parser.add_argument(
        "--jobs", type=int, default=8, help=f"workers, in [1, {SLURM_JOBS_MAX}] (default 8)"
    )
    parser.add_argument("--queue", default=None, help="Slurm partition (sbatch -p)")
    parser.add_argument("--account", default=None, help="Slurm account (sbatch -A)")
    low, high = SLURM_MEMORY_GB_RANGE
    parser.add_argument(
        "--memory-gb",
        type=float,
        default=4.0,
        help=f"memory per worker [GB], in [{low:g}, {high:g}] (default 4)",
    )
    parser.add_argument(
        "--walltime", default=SLURM_WALLTIME, help=f"per job, HH:MM:SS (default {SLURM_WALLTIME})"
    )
    parser.add_argument(
        "--venv", default=None, help="virtual environment the jobs activate (default: this one)"
    )
    parser.add_argument(
        "--dry-run", action="store_true", help="print the job script and exit, submit nothing"
    )


# --- The command as typed ------------------------------------------------------------------


def prog() -> str:
    """The command as the user typed it, the prefix of its messages: "vesselsim
    monte-carlo", "python -m tuning.monte_carlo" (`vesselsim.user_input.prog`, which
    `run_command` and `run_as` set)."""
    return ui.prog()


def warn(message: str, once: str | None = None) -> None:
    """`message` as one warning line on stderr under the command's name (`prog`); once: a
    key, and a second warning of it in this process is not printed."""
    ui.warn(message, once)


@contextlib.contextmanager
def running_as(name: str | None):
    """`prog` is `name` inside the block (None: unchanged): a Dask worker's task runs
    under the command that sent it."""
    before = ui.prog()
    ui.set_prog(before if name is None else name)
    try:
        yield
    finally:
        ui.set_prog(before)


def run_as(run, args) -> int:
    """`run(args)` with `prog` the command as the user typed it (`args.typed_as`, which
    every tuning parser sets: its own prog)."""
    with running_as(getattr(args, "typed_as", None)):
        return run(args)


def _typed(add_arguments):
    """`add_arguments` that also records the parser's prog (the command as typed:
    "vesselsim tune-dp" for the subcommand, "python -m tuning.tune_dp" for the module) as
    the default of `typed_as`."""

    def add(parser) -> None:
        parser.set_defaults(typed_as=parser.prog)
        add_arguments(parser)

    return add


# --- The commands -------------------------------------------------------------------------


def _runner(module: str):
    """run(args) of `tuning.<module>`, imported when the command runs, under the command
    as typed (`run_as`)."""

    def run(args) -> int:
        return run_as(importlib.import_module(f"tuning.{module}").run, args)

    run.__qualname__ = f"run_{module}"
    return run


TUNE_DP_COMMAND = Command(
    "tune-dp",
    "tune the DP and observer gains by gradient descent through the closed loop",
    _typed(_tune_dp_arguments),
    _runner("tune_dp"),
    "Tune the DP PID and observer gains through the closed-loop simulation; writes a gains "
    "file for vesselsim case-study --gains.",
)
TUNE_CRANE_COMMAND = Command(
    "tune-crane",
    "tune the crane drive and reference-model gains on the loaded case",
    _typed(_tune_crane_arguments),
    _runner("tune_crane"),
    "Tune the crane drive and reference-model gains on the loaded case, by gradient "
    "descent through the closed-loop simulation; writes a gains file for vesselsim "
    "case-study --crane-gains.",
)
TUNE_AHC_COMMAND = Command(
    "tune-ahc",
    "tune the winch's active heave compensation on a payload held in waves",
    _typed(_tune_ahc_arguments),
    _runner("tune_ahc"),
    "Tune the winch's heave compensation (payout feedback, drum-speed PI) by gradient "
    "descent through the closed-loop simulation of a payload held on the wire in waves.",
)
IDENTIFY_COMMAND = Command(
    "identify",
    "identify damping, added mass, payload and current from thruster tests",
    _typed(_identify_arguments),
    _runner("identify"),
    "Least-squares identification of damping, added mass, payload mass and current from "
    "one or more thruster tests (simulated, or your CSV / NetCDF files), in this process "
    "or on a Dask cluster.",
)
MONTE_CARLO_COMMAND = Command(
    "monte-carlo",
    "Monte Carlo of the lift over sea states: operability table and heat-map",
    _typed(_monte_carlo_arguments),
    _runner("monte_carlo"),
    "Monte Carlo of the loaded lift over sea states on a Dask cluster (a local one by "
    "default), with the operability table and heat-map.",
)
SLURM_COMMAND = Command(
    "slurm",
    "start a Dask cluster of Slurm jobs for --scheduler",
    _typed(_slurm_arguments),
    _runner("slurm"),
    "Start a Dask cluster of Slurm jobs for --scheduler of the Monte Carlo, the tuners and "
    "the identification.",
)
