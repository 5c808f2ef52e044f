"""The `vesselsim` command: one subcommand per workflow.

`vesselsim case-study` is the main job: the DP manoeuvre of MODEL.md §13, loaded and
unloaded, with every output of the paper's Fig. 15–21. `vesselsim lowering` lowers the
payload through the splash zone to a depth with the winch (`studies.lowering`).
`vesselsim station-keeping` and `vesselsim manoeuvre` are the DP runs of
`studies.dp_runs`; `vesselsim demo` integrates the bare vessel + crane with no forces and
prints how well energy and momentum are kept.

Other packages add subcommands through the entry-point group `vesselsim.commands`
(`COMMANDS_GROUP`): the tuning, identification, Monte Carlo and cluster workflows of
`tuning` are found that way, so that this library never imports them. An entry point
names an object with the attributes of `Command`: `name` (the subcommand), `help` (its
one line in `vesselsim --help`), `description` (None: the help line), `add_arguments
(parser)` and `run(args) -> int`. `add_arguments` must import no model code: every
subcommand's parser is built for `vesselsim --help`.

Every command checks its options before anything is built or compiled: the shared groups
(sea, wind, load, output folder, cluster) with `vesselsim.options`, against its one table
of ranges; a command's own options where it defines them. The sea and the wind become a
`vesselsim.scenario.Sea` and `WindSpec`, and with the load a scenario
(`vesselsim.reference.reference_scenario`) that the study takes as it is. The output
folder (--out) is claimed then (`vesselsim.outputs.claim`: the user's files and a folder
another run is writing are refused) and the disk's room for the outputs checked
(`case_study_bytes`, `lowering_bytes`, `dp_run_bytes`).

Every message is prefixed with the command as typed (`vesselsim case-study: error: ...`,
`command_prog`). SIGINT and SIGTERM are taken before anything heavy is imported
(`console_main`); the compilation cache costs only itself when it cannot be written
(`enable_compilation_cache`).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass

from . import options
from . import user_input as ui

# The compilation cache's functions live in their own module (the stored programs use them
# too); `vesselsim.cli.enable_compilation_cache` stays where the commands find it.
from .compilation_cache import (  # noqa: F401
    CACHE_MIN_FREE_BYTES,
    cache_dir,
    cache_failed,
    cache_unwritable,
    enable_compilation_cache,
)

#: The entry-point group of the subcommands other packages add.
COMMANDS_GROUP = "vesselsim.commands"


# This module is imported before the signal watcher is installed (the `vesselsim` script's
# first line): what it needs beyond argparse is imported when used.
def _outputs():
    """`vesselsim.outputs`, imported on first use."""
    from . import outputs as module

    return module


def _entry_points():
    """The entry points of `COMMANDS_GROUP`."""
    from importlib.metadata import entry_points

    return entry_points(group=COMMANDS_GROUP)


@dataclass(frozen=True)
class Command:
    """One subcommand: its `name`, its one-line `help`, a `description` for its own --help
    (None: the help line), `add_arguments(parser)` (no model imports) and `run(args)`,
    which checks the parsed options and runs, returning the exit code (None: 0)."""

    name: str
    help: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int | None]
    description: str | None = None

    def parser(self, prog: str | None = None) -> argparse.ArgumentParser:
        """A parser of this command alone (its `python -m` alias)."""
        parser = ui.ArgumentParser(
            prog=prog or f"vesselsim {self.name}", description=self.description or self.help
        )
        self.add_arguments(parser)
        return parser


def run_demo(duration: float, out=sys.stdout) -> dict:
    """Free motion of the reference vessel + crane; returns the drift figures."""
    import diffrax
    import jax
    import jax.numpy as jnp
    import numpy as np

    import vesselsim as vs

    mb = vs.reference_multibody()
    q0 = jnp.zeros(mb.n).at[6:].set(vs.reference_crane_angles())
    omega0 = jnp.array([0.5, -0.2, 0.1, 0.02, -0.01, 0.03, 0.3, -0.2, 0.4])
    ts = jnp.linspace(0.0, duration, 61)
    options = dict(solver=diffrax.Dopri8(), rtol=1e-12, atol=1e-12)

    print(f"vesselsim {vs.__version__} demo: free vessel + 3-joint crane, {duration:g} s", file=out)
    # Same shapes, other numbers: compiles once, so the timed run below is pure run time.
    start = time.perf_counter()
    vs.simulate_multibody(mb, q0, omega0, ts * 1e-3, **options)
    compile_s = time.perf_counter() - start
    start = time.perf_counter()
    traj = vs.simulate_multibody(mb, q0, omega0, ts, **options)
    wall_s = time.perf_counter() - start

    energy = np.asarray(traj.kinetic_energy)
    lin, ang = jax.vmap(lambda q, w: vs.inertial_momentum(mb, q, w))(traj.q, traj.omega)
    lin, ang = np.asarray(lin), np.asarray(ang)
    figures = {
        "energy_drift": float(np.max(np.abs(energy / energy[0] - 1.0))),
        "linear_momentum_drift": float(
            np.max(np.linalg.norm(lin - lin[0], axis=1)) / np.linalg.norm(lin[0])
        ),
        "angular_momentum_drift": float(
            np.max(np.linalg.norm(ang - ang[0], axis=1)) / np.linalg.norm(ang[0])
        ),
        "steps": int(traj.num_steps),
        "compile_and_first_run_s": compile_s,
        "wall_time_s": wall_s,
        "real_time_factor": duration / wall_s,
    }
    print(f"  kinetic energy          {energy[0]:.6e} J", file=out)
    for key, value in figures.items():
        print(
            f"  {key:<24}{value:.3e}" if isinstance(value, float) else f"  {key:<24}{value}",
            file=out,
        )
    print(f"  (jax {jax.__version__}, {jax.devices()[0].platform})", file=out)
    return figures


# --- Room for the outputs -------------------------------------------------------------------

#: The built-in studies' save interval [s] (`scenario.Solver.dt`; the DP runs' is 0.25 or
#: 0.5, `studies.dp_runs`), repeated here so that the space check imports no model.
SAVE_INTERVAL = 0.5
#: The values results.nc keeps per saved sample and case, rounded up: the case study's
#: are 78 (vessel, crane, wire nodes, thrusters, signals), the lowering's 15.
CASE_STUDY_VALUES = 100
LOWERING_VALUES = 30
#: The figures each command draws, at most (a wind adds one).
CASE_STUDY_FIGURES, LOWERING_FIGURES, DP_FIGURES = 8, 5, 4
#: The lowering's settle at depth before its hold [s] (`studies.lowering.SETTLE`).
LOWERING_SETTLE = 30.0


def case_study_bytes(duration: float, cases: int) -> int:
    """The case study's outputs at most [bytes] (`outputs.estimated_bytes`, a factor of 2
    included): results.nc ≈ (duration / `SAVE_INTERVAL` + 1) samples × `CASE_STUDY_VALUES`
    × `cases` × 8 bytes (7.6 MB for both cases of 3000 s), and its figures."""
    samples = math.ceil(duration / SAVE_INTERVAL) + 1
    return _outputs().estimated_bytes(samples, CASE_STUDY_VALUES * cases, CASE_STUDY_FIGURES)


def lowering_bytes(depth, start_height, speed, hold) -> int | None:
    """The lowering's outputs at most [bytes], as `case_study_bytes`: its duration is the
    payout ((start height + depth) / speed [m, m/s]), the settle and the hold [s]. None
    where a value is not a usable number (the lowering's own checks refuse it next)."""
    try:
        values = [float(v) for v in (depth, start_height, speed, hold)]
    except (TypeError, ValueError):
        return None
    if not all(math.isfinite(v) and v > 0 for v in values):
        return None
    depth, start_height, speed, hold = values
    duration = (depth + start_height) / speed + LOWERING_SETTLE + hold
    samples = math.ceil(duration / SAVE_INTERVAL) + 1
    return _outputs().estimated_bytes(samples, LOWERING_VALUES, LOWERING_FIGURES)


def dp_run_bytes() -> int:
    """A DP run's outputs at most [bytes]: its figures and summary (no results.nc)."""
    return _outputs().estimated_bytes(0, 0, DP_FIGURES)


# --- What the commands print --------------------------------------------------------------


def _sea_text(sea) -> str:
    """The sea of a command's first line: "Hs 1.5 m, Tp 8 s, waves from 0°, seed 0"."""
    return f"Hs {sea.hs:g} m, Tp {sea.tp:g} s, waves from {sea.waves_from_deg:g}°, seed {sea.seed}"


def _wind_text(scenario) -> str:
    """The wind of a command's first line: "wind 12 m/s from 270° (gusts, DP feed-forward
    on)", or "no wind"."""
    wind = scenario.wind
    if wind is None:
        return "no wind"
    gusts = "gusts" if wind.gusts else "no gusts"
    return (
        f"wind {wind.speed:g} m/s from {scenario.wind_from_deg:g}° ({gusts}, DP feed-forward "
        f"{'on' if wind.feedforward else 'off'})"
    )


def _print_summary(summary: dict, out=sys.stdout) -> None:
    for key, value in summary.items():
        if isinstance(value, list) and not any(isinstance(v, dict) for v in value):
            value = ", ".join("n/a" if v is None else f"{v:.4g}" for v in value)
        elif isinstance(value, list):
            continue  # the validity entries: their failures are printed as warnings
        elif isinstance(value, float):
            value = f"{value:.4g}"
        print(f"  {key:<28}{value}", file=out)


def _warn_failed(entries, prefix: str = "") -> None:
    """Warn of the run's failed validity checks; the sea's were warned of up front, when
    --force let the sea through (`options.check_sea_validity`), so they are not repeated."""
    from .studies import validity

    for message in validity.failed([e for e in entries if e["check"] != "sea"]):
        ui.warn(f"{prefix}{message}")


# --- demo ---------------------------------------------------------------------------------


def _demo_arguments(parser) -> None:
    options.add_duration_argument(parser, 60.0)


def demo_command(args) -> int:
    """`demo`: --duration checked, then `run_demo`."""
    run_demo(options.duration(args))
    return ui.EXIT_OK


# --- station-keeping and manoeuvre ----------------------------------------------------------


def _dp_arguments(duration: float, name: str):
    def add(parser) -> None:
        options.add_duration_argument(parser, duration)
        options.add_sea_arguments(parser)
        options.add_wind_arguments(parser)
        options.add_out_argument(parser, f"results/{name}")

    return add


def _dp_scenario(args, manoeuvre: bool):
    """The reference scenario of a DP command's checked sea and wind."""
    sea = options.sea(args)
    wind = options.wind(args)
    from .reference import reference_scenario

    return reference_scenario(sea=sea, wind=wind, manoeuvre=manoeuvre)


def run_dp_command(kind: str, args) -> dict:
    """`station-keeping` or `manoeuvre`: check, simulate the reference scenario of the
    options, print the summary, write figures + JSON to --out."""
    from .json_files import dumps

    duration = options.duration(args)
    out = options.out_folder(args)  # claimed now, replaced as a set when written
    _outputs().check_free_space("--out", out, dp_run_bytes())
    scenario = _dp_scenario(args, manoeuvre=kind == "manoeuvre")
    from .studies import dp_runs, figures, validity

    print(
        f"vesselsim {kind}: {duration:g} s, reference vessel + crane; "
        f"{_sea_text(scenario.sea)}; {_wind_text(scenario)}"
    )
    start = time.perf_counter()
    runner = dp_runs.run_station_keeping if kind == "station-keeping" else dp_runs.run_manoeuvre
    run, summary = runner(scenario=scenario, duration=duration, progress=True)
    summary["wall_time_s"] = time.perf_counter() - start
    summary["steps"] = int(run.num_steps)
    _print_summary(summary)
    sea = scenario.sea
    summary["validity"] = validity.sea_entries(sea.hs, sea.tp, sea.gamma) + validity.run_entries(
        run, scenario.model.hydro.hull
    )
    _warn_failed(summary["validity"])
    with _outputs().replaced_folder("--out", out) as tmp:
        (tmp / "summary.json").write_text(dumps(summary), encoding="utf-8")  # NaN as null
        drawn = [
            ("fig15_position_heading_roll.png", figures.figure_positions),
            ("fig16_velocities.png", figures.figure_velocities),
            ("fig17_power_energy.png", lambda r: figures.figure_power(r, scenario.layout)),
        ]
        if figures.has_wind(run):
            drawn.append(("fig_wind.png", figures.figure_wind))
        for name, draw in drawn:
            fig = draw({kind: run})
            fig.savefig(tmp / name, dpi=110)
            figures.pyplot().close(fig)
    names = _outputs().written_files(out)
    print(f"  wrote {len(names)} files to {out}/: {', '.join(names)}")
    return summary


# --- case-study -----------------------------------------------------------------------------

#: `studies.case_study.CASES` and "both"; the parser imports no model.
CASE_CHOICES = ("loaded", "unloaded", "both")


def _case_study_arguments(parser) -> None:
    parser.add_argument(
        "--case", default="both", help="loaded, unloaded or both (default: both, one batch)"
    )
    options.add_duration_argument(parser, 3000.0)
    options.add_sea_arguments(parser)
    options.add_wind_arguments(parser)
    options.add_load_arguments(parser)
    parser.add_argument(
        "--wetted",
        choices=("bottom", "hull"),  # `reference.WETTED`; the parser imports no JAX
        default="bottom",
        help="where the wave pressure acts: bottom (the paper's flat bottom, default) or "
        "hull (bottom, sides and ends of the wetted box)",
    )
    options.add_out_argument(parser, "results/case-study")
    parser.add_argument(
        "--gains",
        default=None,
        metavar="FILE",
        help="DP and observer gains file (JSON, from vesselsim tune-dp); default: the "
        "pole-placement and observer-recipe gains",
    )
    parser.add_argument(
        "--crane-gains",
        default=None,
        metavar="FILE",
        help="crane drive and reference-model gains file (JSON, from vesselsim tune-crane); "
        "default: the pole-placement crane gains",
    )


def case_study_scenario(args):
    """The scenario of `case-study`'s options, each checked once: the sea, wind and load
    (`vesselsim.options`), the gains files read (a DP given to the case study is used as it
    is, so the gains are applied to the DP the scenario designs, wind feed-forward
    included)."""
    sea = options.sea(args)
    wind = options.wind(args)
    payload_mass, wire_length = options.load(args)
    paths = {"--gains": args.gains, "--crane-gains": args.crane_gains}
    for option, path in paths.items():
        if path is not None:
            ui.input_file(option, path)
    crane_design = None
    if args.crane_gains is not None:
        from .control.design import load_crane_gains

        try:
            crane_design = load_crane_gains(args.crane_gains)
        except ValueError as err:
            raise ValueError(f"--crane-gains: {err}") from None
    design = None
    if args.gains is not None:
        from .control.design import load_gains

        try:
            design = load_gains(args.gains, sea.tp)
        except ValueError as err:
            raise ValueError(f"--gains: {err}") from None
    from .reference import reference_scenario

    scenario = reference_scenario(
        sea=sea,
        wind=wind,
        payload_mass=payload_mass,
        wire_length=wire_length,
        wetted=args.wetted,
        crane_design=crane_design,
    )
    if design is not None:
        from .control.design import apply_design

        scenario = scenario.replace(dp=apply_design(design, scenario.dp_controller()))
    return scenario


def run_case_study_command(args) -> dict:
    """`case-study`: check, run, print the summary table, write results.nc, summary.json,
    figures and report.md to --out."""
    if args.case not in CASE_CHOICES:
        raise ValueError(f"--case must be loaded, unloaded or both, got {args.case!r}")
    duration = options.duration(args)
    out = options.out_folder(args)  # claimed now, replaced as a set when written
    cases = 2 if args.case == "both" else 1
    _outputs().check_free_space("--out", out, case_study_bytes(duration, cases))
    scenario = case_study_scenario(args)
    from .studies import case_study
    from .studies import io as case_study_io

    cases = list(case_study.CASES) if args.case == "both" else [args.case]
    enable_compilation_cache()
    payload = scenario.model.wire.payload
    print(
        f"vesselsim case-study: {', '.join(cases)}; {duration:g} s; {_sea_text(scenario.sea)}; "
        f"payload {float(payload.mass) / 1e3:g} t on {options.load(args)[1]:g} m of wire; "
        f"waves on the {args.wetted}; {_wind_text(scenario)}"
    )
    if args.gains is not None:
        print(f"  DP and observer gains from {args.gains}")
    if args.crane_gains is not None:
        print(f"  crane drive and reference-model gains from {args.crane_gains}")
    result = case_study.run_case_study(
        scenario=scenario, cases=cases, duration=duration, progress=True
    )
    # Which gains the run used goes into results.nc and report.md with its other parameters.
    result.info["dp_gains"] = str(args.gains) if args.gains else "default"
    result.info["crane_gains"] = str(args.crane_gains) if args.crane_gains else "default"
    case_study_io.write_results(result, out)
    print(case_study_io.format_summary_table(result.summary))
    info = result.info
    print(
        f"  wall {info['wall_time_s']:.1f} s, compile ≈ {info['compile_time_s']:.1f} s, "
        f"real-time factor {info['real_time_factor']:.2f} (simulated s per wall s, all cases), "
        f"jax {info['jax_version']} on {info['backend']}"
    )
    for case, timing in info.get("per_case", {}).items():
        print(
            f"  {case}: {info['steps'][case]} steps, stepping {timing['stepping_time_s']:.2f} s, "
            f"compile ≈ {timing['compile_time_s']:.1f} s, "
            f"real-time factor {timing['real_time_factor']:.1f}"
        )
    for case, values in result.summary.items():
        _warn_failed(values.get("validity", []), f"{case}: ")
    names = _outputs().written_files(out)
    print(f"  wrote {len(names)} files to {out}/: {', '.join(names)}")
    return result.summary


# --- lowering -------------------------------------------------------------------------------


def _lowering_arguments(parser) -> None:
    # The bounds as `studies.lowering` states them (MIN_DEPTH, MIN_SPEED, MIN_HOLD,
    # MAX_HOLD, MIN_START_HEIGHT), repeated so that the parser imports no model.
    parser.add_argument(
        "--depth",
        type=float,
        default=50.0,
        metavar="M",
        help="payload depth below the calm surface to reach [m], >= 1 and at most what the "
        "drum's wire reaches at rest (default 50)",
    )
    parser.add_argument(
        "--speed",
        type=float,
        default=0.5,
        metavar="M/S",
        help="payout speed [m/s], in [0.01, 2.5]: at most the drive's rated line speed "
        "(default 0.5)",
    )
    parser.add_argument(
        "--ahc",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="active heave compensation of the winch (default on)",
    )
    parser.add_argument(
        "--hold",
        type=float,
        default=120.0,
        metavar="S",
        help="time held at depth [s], in [1, 86400] (default 120)",
    )
    parser.add_argument(
        "--start-height",
        type=float,
        default=5.0,
        metavar="M",
        help="payload height above the calm surface at the start [m], >= 1 and at most its "
        "height on 1 m of wire below the crane tip (default 5)",
    )
    options.add_sea_arguments(parser)
    options.add_load_arguments(parser, wire=False)  # the winch pays the wire out
    options.add_wind_arguments(parser)
    options.add_out_argument(parser, "results/lowering")


#: The lowering's plan fields (`studies.lowering.PlanError.field`) as the command's options.
PLAN_OPTIONS = {
    "depth": "--depth",
    "speed": "--speed",
    "hold": "--hold",
    "start_height": "--start-height",
    "payload_mass": "--payload-mass",
}


def lowering_scenario(args):
    """The scenario of `lowering`'s options, each checked once, all before any solve is
    compiled. First what needs no model (`studies.lowering.check_numbers`, plain Python):
    --speed up to the default winch's rated line speed, --hold, and --depth and
    --start-height finite, at least 1 m and within the drum's wire; the sea, wind and
    load (`vesselsim.options`). Then, on the built scenario, --depth against the drum's
    wire, --payload-mass against the drive at that depth and --speed, and --start-height
    against the crane tip (`studies.lowering.check_plan`: this vessel's and winch's
    statics, a second or two once the static equilibrium's program is stored). A refusal
    names the option as typed (`PLAN_OPTIONS`) and its range for this vessel and winch;
    the statics' range lies within the first checks', so the two never disagree. The
    operation is `scenario.lowering`."""
    from .scenario import Lowering
    from .studies import lowering

    plan = Lowering(
        depth=float(args.depth),
        speed=float(args.speed),
        hold=float(args.hold),
        start_height=float(args.start_height),
        ahc=bool(args.ahc),
    )
    try:
        lowering.check_numbers(plan)
        payload_mass, _ = options.load(args)
        sea = options.sea(args)
        wind = options.wind(args)
        from .reference import reference_scenario

        scenario = reference_scenario(
            sea=sea, wind=wind, manoeuvre=False, payload_mass=payload_mass, lowering=plan
        )
        lowering.check_plan(scenario)
    except lowering.PlanError as err:
        raise ValueError(err.named(PLAN_OPTIONS)) from None
    return scenario


def run_lowering_command(args) -> dict:
    """`lowering`: check (`lowering_scenario`), run, print the summary table, write
    results.nc, summary.json, figures and report.md to --out; returns the summary.

    The run's failed checks (`summary["validity"]`) are warnings on stderr, but for the
    winch's `validity.OPERATION_CHECKS`: the drum paid out more wire than it holds
    (`drum`), the payload went deeper than asked (`payload_path`) or did not end at the
    depth (`depth_reached`). Those mean the lowering did not happen as asked, and the
    outputs describe another operation than the one asked for: the files are still
    written (they show the run as it went), one stderr line says the lowering did not
    happen as asked and why, and the command exits 3 (`ui.EXIT_SOLVE`,
    `lowering_command`). A line speed or drive power past the drive's rating, like the
    sea's and the DP's checks, leaves the payload where it was asked and the results
    standing, less certain: a warning, exit 0.
    """
    out = options.out_folder(args)  # claimed now, replaced as a set when written
    # On before the checks: their statics' program is then stored (`vesselsim.programs`).
    enable_compilation_cache()
    scenario = lowering_scenario(args)
    needed = lowering_bytes(args.depth, args.start_height, args.speed, args.hold)
    if needed is not None:
        _outputs().check_free_space("--out", out, needed)
    from .studies import lowering, lowering_io, validity

    plan = scenario.lowering
    mass = float(scenario.model.wire.payload.mass)
    print(
        f"vesselsim lowering: {mass / 1e3:g} t from {plan.start_height:g} m above the surface "
        f"to {plan.depth:g} m deep at {plan.speed:g} m/s, heave compensation "
        f"{'on' if plan.ahc else 'off'}, hold {plan.hold:g} s; {_sea_text(scenario.sea)}; "
        f"{_wind_text(scenario)}"
    )
    result = lowering.run_lowering(scenario=scenario, progress=True)
    lowering.write_lowering(result, out)
    s = result.summary
    print(lowering_io.format_table(s))
    print(
        f"  {s['duration_s']:g} s simulated in {s['steps']} steps: stepping "
        f"{s['stepping_time_s']:.2f} s, compile ≈ {s['compile_time_s']:.1f} s, real-time "
        f"factor {s['real_time_factor']:.1f} (simulated s per wall s, compile excluded), "
        f"jax {s['jax_version']} on {s['backend']} ({s['cpu']})"
    )
    entries = s.get("validity", [])
    not_done = validity.operation_failed(entries)
    _warn_failed([e for e in entries if e not in not_done])
    names = _outputs().written_files(out)
    print(f"  wrote {len(names)} files to {out}/: {', '.join(names)}")
    if not_done:
        why = "; ".join(e["message"] for e in not_done)
        print(f"{ui.prog()}: error: the lowering did not happen as asked: {why}", file=sys.stderr)
    return s


def lowering_command(args) -> int:
    """`vesselsim lowering`: `run_lowering_command`, exit 3 (`ui.EXIT_SOLVE`) where the
    lowering did not happen as asked (`validity.operation_failed`), else 0."""
    from .studies import validity

    summary = run_lowering_command(args)
    failed = validity.operation_failed(summary.get("validity", []))
    return ui.EXIT_SOLVE if failed else ui.EXIT_OK


# --- The command ----------------------------------------------------------------------------


def _returns_ok(run):
    def command(args) -> int:
        run(args)
        return ui.EXIT_OK

    return command


#: The subcommands of this library, in the order `vesselsim --help` lists them.
BUILTIN: tuple[Command, ...] = (
    Command(
        "case-study",
        "the paper's case study: DP manoeuvre loaded and unloaded, Fig. 15-21",
        _case_study_arguments,
        _returns_ok(lambda args: run_case_study_command(args)),
        "The DP manoeuvre of MODEL.md §13 (80 m north, 20 m east, heading -25° to +25°) "
        "for the loaded and unloaded crane vessel in the reference sea and current. Writes "
        "results.nc, summary.json, report.md and figures to --out.",
    ),
    Command(
        "lowering",
        "lower the payload through the splash zone to a depth with the winch",
        _lowering_arguments,
        lambda args: lowering_command(args),
        "The winch lowers the payload (hanging at rest in air) through the splash zone to "
        "a set depth below the calm surface and holds it there, with or without active "
        "heave compensation, the vessel on DP station keeping in the reference sea and "
        "current. Writes results.nc, summary.json, report.md and figures to --out.",
    ),
    Command(
        "demo",
        "free-floating vessel + crane; prints energy drift",
        _demo_arguments,
        lambda args: demo_command(args),
    ),
    Command(
        "station-keeping",
        "DP station keeping in the reference sea; figures 15-17",
        _dp_arguments(1000.0, "station-keeping"),
        _returns_ok(lambda args: run_dp_command("station-keeping", args)),
    ),
    Command(
        "manoeuvre",
        "the case-study DP manoeuvre; overshoot and settling",
        _dp_arguments(2500.0, "manoeuvre"),
        _returns_ok(lambda args: run_dp_command("manoeuvre", args)),
    ),
)


def plugin_commands() -> list:
    """The subcommands other packages add (entry points of `COMMANDS_GROUP`), in their
    order, without those whose name is taken; one that does not load is left out with a
    warning on stderr."""
    taken = {c.name for c in BUILTIN}
    found = []
    for point in _entry_points():
        try:
            command = point.load()
        except Exception as err:  # a broken plugin must not take the other commands down
            ui.warn(
                f"the command {point.name!r} ({point.value}) did not load: "
                f"{type(err).__name__}: {err}"
            )
            continue
        if command.name in taken:
            continue
        taken.add(command.name)
        found.append(command)
    return found


def commands() -> list:
    """Every subcommand: this library's (`BUILTIN`), then the entry points'."""
    return [*BUILTIN, *plugin_commands()]


def build_parser() -> argparse.ArgumentParser:
    """The `vesselsim` parser: one subparser per command; building it imports no model."""
    parser = ui.ArgumentParser(
        prog="vesselsim", description="Differentiable simulator of an offshore crane vessel."
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for command in commands():
        description = getattr(command, "description", None) or command.help
        cmd = sub.add_parser(command.name, help=command.help, description=description)
        command.add_arguments(cmd)
        cmd.set_defaults(_run=command.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Parse and run one command. Every check runs before anything is built or compiled;
    failures raise (ValueError: bad input, `SimulationError`: a failed solve), mapped to
    exit codes by `vesselsim.user_input.run_command`."""
    args = build_parser().parse_args(argv)
    code = args._run(args)
    return ui.EXIT_OK if code is None else int(code)


def command_prog(argv: list[str]) -> str:
    """The command as the user typed it, the prefix of its messages: "vesselsim
    case-study" for a subcommand this library or an entry point has, else "vesselsim"."""
    given = next((a for a in argv if not a.startswith("-")), None)
    if given is None:
        return "vesselsim"
    known = {c.name for c in BUILTIN} | {p.name for p in _entry_points()}
    return f"vesselsim {given}" if given in known else "vesselsim"


def run(argv: list[str] | None = None, *, interrupt: bool = False) -> int:
    """`main(argv)` under `vesselsim.user_input.run_command`, its messages prefixed with the
    command as typed (`command_prog`); the exit code."""
    argv = sys.argv[1:] if argv is None else list(argv)
    return ui.run_command(command_prog(argv), main, argv, interrupt=interrupt)


def console_main() -> int:
    """The installed `vesselsim` command and `python -m vesselsim`.

    SIGINT and SIGTERM are taken first (`vesselsim.user_input.watch_signals`), before any
    model code is imported: a signal at any moment ends the command with one line. For
    this library's commands, turns equinox's runtime error checks into NaNs
    (EQX_ON_ERROR=nan) before equinox is imported, unless the user chose a mode. The only
    checks in our solves are diffrax's checks that the save times are increasing and
    inside [t0, t1]; as runtime checks they are host callbacks, and JAX does not write a
    compiled solve with a host callback to the persistent cache, so every run would compile
    the batched solve again. Our save times are built by us and validated up front, and a
    failed or non-finite solve is still caught from diffrax's result codes and the state
    (`simulate.check_run`). Other packages' commands run in the mode they ran in before.
    """
    given = next((a for a in sys.argv[1:] if not a.startswith("-")), None)
    ui.watch_signals(f"vesselsim {given}" if given else "vesselsim")  # `run` checks the name
    if given in {c.name for c in BUILTIN} and "equinox" not in sys.modules:
        os.environ.setdefault("EQX_ON_ERROR", "nan")
    return run(sys.argv[1:], interrupt=True)


if __name__ == "__main__":
    sys.exit(console_main())
