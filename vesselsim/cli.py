"""The `vesselsim` command.

`vesselsim case-study` is the main job: the DP manoeuvre of MODEL.md §13, loaded and
unloaded, with every output of the paper's Fig. 15–21. `vesselsim lowering` lowers the
payload through the splash zone to a depth with the winch (`studies.lowering`).
`vesselsim demo` integrates the bare vessel + crane with no forces and prints how well
energy and momentum are kept.
"""

from __future__ import annotations

import argparse
import os
import pathlib
import sys
import time

from . import user_input as ui

#: Longest simulated time a command takes [s] (a day of operation).
MAX_DURATION = 86_400.0
#: Strongest mean wind at 10 m a command takes [m/s] (well past a hurricane's 33 m/s).
MAX_WIND_SPEED = 70.0


def _check_run_arguments(args, *, sea: bool = True) -> None:
    """Every number of a simulation command (--duration, --seed, the sea state), before
    anything is built or compiled; ValueError naming the option."""
    ui.number("--duration", args.duration, low=0.0, high=MAX_DURATION, low_open=True, unit="s")
    if not sea:
        return
    ui.seed("--seed", args.seed)
    ui.number("--hs", args.hs, low=0.0, high=30.0, unit="m")
    ui.number("--tp", args.tp, low=0.0, high=100.0, low_open=True, unit="s")
    ui.number("--waves-from", args.waves_from, low=-360.0, high=360.0, unit="deg")
    _check_wind_arguments(args)


def _check_wind_arguments(args) -> None:
    """--wind-speed and --wind-from of a command with a wind; ValueError naming the option."""
    ui.number("--wind-speed", args.wind_speed, low=0.0, high=MAX_WIND_SPEED, unit="m/s")
    if args.wind_from is not None:
        ui.number("--wind-from", args.wind_from, unit="deg")


def _wind_from(args) -> float:
    """Where the wind comes from [deg, compass, in [0, 360)]: --wind-from, else the waves'."""
    return ui.compass(args.waves_from if args.wind_from is None else args.wind_from)


def _wind_keywords(args) -> dict:
    """The wind arguments of the studies' runs; empty without a wind (--wind-speed 0), whose
    defaults are no wind."""
    if args.wind_speed == 0.0:
        return {}
    return dict(
        wind_speed=args.wind_speed,
        wind_from_deg=_wind_from(args),
        wind_feedforward=args.wind_feedforward,
        gusts=args.gusts,
    )


def _wind_text(args) -> str:
    """The wind of the command's first line: "wind 12 m/s from 270° (gusts, DP
    feed-forward on)", or "no wind"."""
    if args.wind_speed == 0.0:
        return "no wind"
    gusts = "gusts" if args.gusts else "no gusts"
    return (
        f"wind {args.wind_speed:g} m/s from {_wind_from(args):g}° ({gusts}, DP feed-forward "
        f"{'on' if args.wind_feedforward else 'off'})"
    )


def _sea_warnings(args, prog: str = "vesselsim") -> list[str]:
    """The sea state's range-of-validity issues: refused (ValueError) unless --force, in
    which case they are printed as warnings and returned."""
    from .hydro.sea import sea_validity
    from .reference import SEA_GAMMA

    issues = sea_validity(args.hs, args.tp, SEA_GAMMA)
    if issues and not args.force:
        raise ValueError(
            f"Hs {args.hs:g} m, Tp {args.tp:g} s is outside the model's range: "
            + "; ".join(issues)
            + " (--force runs it anyway)"
        )
    for issue in issues:
        print(f"{prog}: warning: {issue}", file=sys.stderr)
    return issues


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


def _print_summary(summary: dict, out=sys.stdout) -> None:
    for key, value in summary.items():
        if isinstance(value, list) and not any(isinstance(v, dict) for v in value):
            value = ", ".join("n/a" if v is None else f"{v:.4g}" for v in value)
        elif isinstance(value, list):
            continue  # the validity entries: their failures are printed as warnings
        elif isinstance(value, float):
            value = f"{value:.4g}"
        print(f"  {key:<28}{value}", file=out)


def run_dp_command(kind: str, args) -> dict:
    """`station-keeping` or `manoeuvre`: simulate, print the summary, write figures + JSON."""
    import json
    import time

    from .studies import dp_runs, figures

    out = pathlib.Path(args.out)  # checked by `main`; replaced as a set when written
    print(
        f"vesselsim {kind}: {args.duration:g} s, reference vessel + crane, reference sea; "
        f"{_wind_text(args)}"
    )
    start = time.perf_counter()
    runner = dp_runs.run_station_keeping if kind == "station-keeping" else dp_runs.run_manoeuvre
    run, summary = runner(
        args.duration,
        args.seed,
        args.hs,
        args.tp,
        args.waves_from,
        progress=True,
        **_wind_keywords(args),
    )
    summary["wall_time_s"] = time.perf_counter() - start
    summary["steps"] = int(run.num_steps)
    _print_summary(summary)
    from .reference import SEA_GAMMA, reference_hull
    from .studies import validity

    summary["validity"] = validity.sea_entries(args.hs, args.tp, SEA_GAMMA) + validity.run_entries(
        run, reference_hull()
    )
    for message in validity.failed(summary["validity"]):
        print(f"vesselsim: warning: {message}", file=sys.stderr)
    with ui.replaced_folder("--out", out) as tmp:
        (tmp / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
        drawn = [
            ("fig15_position_heading_roll.png", figures.figure_positions),
            ("fig16_velocities.png", figures.figure_velocities),
            ("fig17_power_energy.png", figures.figure_power),
        ]
        if figures.has_wind(run):
            drawn.append(("fig_wind.png", figures.figure_wind))
        for name, draw in drawn:
            fig = draw({kind: run})
            fig.savefig(tmp / name, dpi=110)
            figures.pyplot().close(fig)
    names = ui.written_files(out)
    print(f"  wrote {len(names)} files to {out}/: {', '.join(names)}")
    return summary


def enable_compilation_cache() -> str:
    """Keep compiled solves on disk so that a second run in a new process skips compiling.

    The directory is $VESSELSIM_CACHE_DIR, else ~/.cache/vesselsim/jax.
    """
    import jax

    path = os.environ.get("VESSELSIM_CACHE_DIR") or str(
        pathlib.Path.home() / ".cache" / "vesselsim" / "jax"
    )
    jax.config.update("jax_compilation_cache_dir", path)
    # Small kernels too: a run compiles hundreds of them.
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    return path


def run_case_study_command(args) -> dict:
    """`case-study`: run, print the summary table, write results.nc, summary.json, figures
    and report.md to --out."""
    from .studies import case_study, validity
    from .studies import io as case_study_io

    out = pathlib.Path(args.out)  # checked by `main`; replaced as a set when written
    cases = list(case_study.CASES) if args.case == "both" else [args.case]
    enable_compilation_cache()
    print(
        f"vesselsim case-study: {', '.join(cases)}; {args.duration:g} s; Hs {args.hs:g} m, "
        f"Tp {args.tp:g} s, waves from {args.waves_from:g}°, seed {args.seed}; "
        f"payload {args.payload_mass / 1e3:g} t on {args.wire_length:g} m of wire; "
        f"waves on the {args.wetted}; {_wind_text(args)}"
    )
    dp = None
    if args.gains is not None:
        from .control.design import apply_design, load_gains
        from .reference import case_study_initial, case_study_schedule, default_dp_controller

        try:
            design = load_gains(args.gains, args.tp)
        except ValueError as err:
            raise ValueError(f"--gains: {err}") from None
        # A DP given to the case study is used as it is: the feed-forward goes in here.
        base = default_dp_controller(
            tp=args.tp,
            schedule=case_study_schedule(),
            start=case_study_initial(),
            wind_feedforward=args.wind_feedforward and args.wind_speed > 0.0,
        )
        dp = apply_design(design, base)
        print(f"  DP and observer gains from {args.gains}")
    crane_design = None
    if args.crane_gains is not None:
        from .control.design import load_crane_gains

        try:
            crane_design = load_crane_gains(args.crane_gains)
        except ValueError as err:
            raise ValueError(f"--crane-gains: {err}") from None
        print(f"  crane drive and reference-model gains from {args.crane_gains}")
    from .reference import reference_payload

    result = case_study.run_case_study(
        cases,
        args.duration,
        args.seed,
        args.hs,
        args.tp,
        args.waves_from,
        progress=True,
        dp=dp,
        crane_design=crane_design,
        payload=reference_payload(args.payload_mass),
        wire_length=args.wire_length,
        wetted=args.wetted,
        **_wind_keywords(args),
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
        for message in validity.failed(values.get("validity", [])):
            print(f"vesselsim: warning: {case}: {message}", file=sys.stderr)
    names = ui.written_files(out)
    print(f"  wrote {len(names)} files to {out}/: {', '.join(names)}")
    return result.summary


def _check_lowering_arguments(args) -> None:
    """Every number of `lowering`, before anything is built or compiled; ValueError naming
    the option. The speed and depth are bounded by the default winch's drive and drum."""
    from .winch import WinchParams

    winch = WinchParams()
    capacity, top_speed = float(winch.capacity), float(winch.max_line_speed)
    ui.number("--depth", args.depth, low=0.0, low_open=True, unit="m")
    if args.depth >= capacity:
        # The tip is above the water: a depth of the drum's capacity needs more wire still.
        raise ValueError(
            f"--depth {args.depth:g} m needs more wire than the drum's capacity {capacity:g} m: "
            f"--depth must be in (0, {capacity:g}) m"
        )
    ui.number("--speed", args.speed, low=0.0, high=top_speed, low_open=True, unit="m/s")
    ui.number("--hold", args.hold, low=0.0, high=MAX_DURATION, low_open=True, unit="s")
    ui.number("--start-height", args.start_height, low=0.0, low_open=True, unit="m")
    ui.number("--payload-mass", args.payload_mass, low=0.0, high=1e6, low_open=True, unit="kg")
    ui.seed("--seed", args.seed)
    ui.number("--hs", args.hs, low=0.0, high=30.0, unit="m")
    ui.number("--tp", args.tp, low=0.0, high=100.0, low_open=True, unit="s")
    ui.number("--heading", args.waves_from, low=-360.0, high=360.0, unit="deg")
    _check_wind_arguments(args)


def run_lowering_command(args) -> dict:
    """`lowering`: run, print the summary table, write results.nc, summary.json, figures
    and report.md to --out."""
    from .studies import lowering, lowering_io, validity

    out = pathlib.Path(args.out)  # checked by `main`; replaced as a set when written
    enable_compilation_cache()
    print(
        f"vesselsim lowering: {args.payload_mass / 1e3:g} t from {args.start_height:g} m above "
        f"the surface to {args.depth:g} m deep at {args.speed:g} m/s, heave compensation "
        f"{'on' if args.ahc else 'off'}, hold {args.hold:g} s; Hs {args.hs:g} m, Tp "
        f"{args.tp:g} s, waves from {args.waves_from:g}°, seed {args.seed}; {_wind_text(args)}"
    )
    result = lowering.run_lowering(
        depth=args.depth,
        speed=args.speed,
        ahc=args.ahc,
        hs=args.hs,
        tp=args.tp,
        heading=args.waves_from,
        payload_mass=args.payload_mass,
        seed=args.seed,
        hold=args.hold,
        start_height=args.start_height,
        progress=True,
        **_wind_keywords(args),
    )
    lowering.write_lowering(result, out)
    s = result.summary
    print(lowering_io.format_table(s))
    print(
        f"  {s['duration_s']:g} s simulated in {s['steps']} steps: stepping "
        f"{s['stepping_time_s']:.2f} s, compile ≈ {s['compile_time_s']:.1f} s, real-time "
        f"factor {s['real_time_factor']:.1f} (simulated s per wall s, compile excluded), "
        f"jax {s['jax_version']} on {s['backend']} ({s['cpu']})"
    )
    for message in validity.failed(s.get("validity", [])):
        print(f"vesselsim: warning: {message}", file=sys.stderr)
    names = ui.written_files(out)
    print(f"  wrote {len(names)} files to {out}/: {', '.join(names)}")
    return s


def _add_run_arguments(cmd, duration: float) -> None:
    """--duration, --seed and the sea state: the options every simulation command shares."""
    cmd.add_argument("--duration", type=float, default=duration, help="simulated time [s]")
    cmd.add_argument("--seed", type=int, default=0, help="sea-state seed (wave phases)")
    cmd.add_argument("--hs", type=float, default=1.5, help="significant wave height [m]")
    cmd.add_argument("--tp", type=float, default=8.0, help="peak period [s]")
    cmd.add_argument(
        "--waves-from",
        "--heading",
        dest="waves_from",
        type=float,
        default=0.0,
        help="direction the waves come from [deg, compass: 0 from the north, 90 from the "
        "east] (--heading is the same)",
    )
    cmd.add_argument(
        "--force",
        action="store_true",
        help="run a sea state outside the model's range of validity (Tp outside the "
        "discretised band, energy outside it, breaking steepness) with a warning",
    )


def _add_wind_arguments(cmd) -> None:
    """--wind-speed, --wind-from, --wind-feedforward and --gusts: the wind of every DP
    command (the NPD wind of `vesselsim.wind`)."""
    cmd.add_argument(
        "--wind-speed",
        type=float,
        default=0.0,
        metavar="M/S",
        help=f"1-hour mean wind speed at 10 m [m/s], in [0, {MAX_WIND_SPEED:g}] "
        "(default 0: no wind)",
    )
    cmd.add_argument(
        "--wind-from",
        type=float,
        default=None,
        metavar="DEG",
        help="direction the wind comes from [deg, compass: 0 from the north, 90 from the "
        "east]; any finite angle, wrapped into [0, 360) (default: where the waves come from)",
    )
    cmd.add_argument(
        "--wind-feedforward",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="the DP's wind feed-forward from the filtered anemometer reading (default on)",
    )
    cmd.add_argument(
        "--gusts",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="NPD gusts about the mean wind (default on; --no-gusts: a steady wind)",
    )


def _add_lowering_parser(sub) -> None:
    low = sub.add_parser(
        "lowering",
        help="lower the payload through the splash zone to a depth with the winch",
        description="The winch lowers the payload (hanging at rest in air) through the "
        "splash zone to a set depth below the calm surface and holds it there, with or "
        "without active heave compensation, the vessel on DP station keeping in the "
        "reference sea and current. Writes results.nc, summary.json, report.md and "
        "figures to --out.",
    )
    low.add_argument(
        "--depth", type=float, default=50.0, metavar="M", help="payload depth to reach [m]"
    )
    low.add_argument(
        "--speed", type=float, default=0.5, metavar="M/S", help="payout speed [m/s] (0.5)"
    )
    low.add_argument(
        "--ahc",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="active heave compensation of the winch (default on)",
    )
    low.add_argument("--hs", type=float, default=1.5, help="significant wave height [m]")
    low.add_argument("--tp", type=float, default=8.0, help="peak period [s]")
    low.add_argument(
        "--heading",
        "--waves-from",
        dest="waves_from",
        type=float,
        default=0.0,
        metavar="DEG",
        help="direction the waves come from [deg, compass: 0 from the north, 90 from the "
        "east] (--waves-from is the same)",
    )
    low.add_argument(
        "--payload-mass",
        type=float,
        default=100e3,
        metavar="KG",
        help="dry mass of the steel payload [kg] (default 100000)",
    )
    low.add_argument("--seed", type=int, default=0, help="sea-state seed (wave phases)")
    low.add_argument(
        "--hold", type=float, default=120.0, metavar="S", help="time held at depth [s] (120)"
    )
    low.add_argument(
        "--start-height",
        type=float,
        default=5.0,
        metavar="M",
        help="payload height above the calm surface at the start [m] (5)",
    )
    _add_wind_arguments(low)
    low.add_argument("--out", default="results/lowering", help="output directory")
    low.add_argument(
        "--force",
        action="store_true",
        help="run a sea state outside the model's range of validity with a warning",
    )


def build_parser() -> argparse.ArgumentParser:
    parser = ui.ArgumentParser(
        prog="vesselsim", description="Differentiable simulator of an offshore crane vessel."
    )
    sub = parser.add_subparsers(dest="command", required=True)
    case = sub.add_parser(
        "case-study",
        help="the paper's case study: DP manoeuvre loaded and unloaded, Fig. 15-21",
        description="The DP manoeuvre of MODEL.md §13 (80 m north, 20 m east, heading "
        "-25° to +25°) for the loaded and unloaded crane vessel in the reference sea and "
        "current. Writes results.nc, summary.json, report.md and figures to --out.",
    )
    case.add_argument(
        "--case", default="both", help="loaded, unloaded or both (default: both, one batch)"
    )
    _add_run_arguments(case, 3000.0)
    _add_wind_arguments(case)
    case.add_argument(
        "--payload-mass",
        type=float,
        default=100e3,
        metavar="KG",
        help="dry mass of the steel payload on the wire [kg] (default 100000)",
    )
    case.add_argument(
        "--wire-length", type=float, default=40.0, metavar="M", help="wire length [m]"
    )
    case.add_argument(
        "--wetted",
        choices=("bottom", "hull"),  # `reference.WETTED`; the parser imports no JAX
        default="bottom",
        help="where the wave pressure acts: bottom (the paper's flat bottom, default) or "
        "hull (bottom, sides and ends of the wetted box)",
    )
    case.add_argument("--out", default="results/case-study", help="output directory")
    case.add_argument(
        "--gains",
        default=None,
        metavar="FILE",
        help="DP and observer gains file (JSON, from python -m tuning.tune_dp); default: "
        "the pole-placement and observer-recipe gains",
    )
    case.add_argument(
        "--crane-gains",
        default=None,
        metavar="FILE",
        help="crane drive and reference-model gains file (JSON, from python -m "
        "tuning.tune_crane); default: the pole-placement crane gains",
    )
    _add_lowering_parser(sub)
    demo = sub.add_parser("demo", help="free-floating vessel + crane; prints energy drift")
    demo.add_argument("--duration", type=float, default=60.0, help="simulated time [s]")
    for name, duration, text in [
        ("station-keeping", 1000.0, "DP station keeping in the reference sea; figures 15-17"),
        ("manoeuvre", 2500.0, "the case-study DP manoeuvre; overshoot and settling"),
    ]:
        cmd = sub.add_parser(name, help=text)
        _add_run_arguments(cmd, duration)
        _add_wind_arguments(cmd)
        cmd.add_argument("--out", default=f"results/{name}", help="output directory")
    return parser


def main(argv: list[str] | None = None) -> int:
    """Parse and run one command. Every check runs before anything is built or compiled;
    failures raise (ValueError: bad input, `SimulationError`: a failed solve), mapped to
    exit codes by `vesselsim.user_input.run_command`."""
    args = build_parser().parse_args(argv)
    if args.command == "case-study":
        if args.case not in ("loaded", "unloaded", "both"):
            raise ValueError(f"--case must be loaded, unloaded or both, got {args.case!r}")
        _check_run_arguments(args)
        ui.number("--payload-mass", args.payload_mass, low=0.0, high=1e6, unit="kg")
        ui.number("--wire-length", args.wire_length, low=0.0, high=500.0, low_open=True, unit="m")
        for option, path in (("--gains", args.gains), ("--crane-gains", args.crane_gains)):
            if path is not None:
                ui.input_file(option, path)
        ui.check_replaceable("--out", args.out)
        _sea_warnings(args)
        run_case_study_command(args)
    elif args.command == "lowering":
        _check_lowering_arguments(args)
        ui.check_replaceable("--out", args.out)
        _sea_warnings(args)
        run_lowering_command(args)
    elif args.command == "demo":
        _check_run_arguments(args, sea=False)
        run_demo(args.duration)
    elif args.command in ("station-keeping", "manoeuvre"):
        _check_run_arguments(args)
        ui.check_replaceable("--out", args.out)
        _sea_warnings(args)
        run_dp_command(args.command, args)
    return ui.EXIT_OK


def console_main() -> int:
    """The installed `vesselsim` command and `python -m vesselsim`.

    Turns equinox's runtime error checks into NaNs (EQX_ON_ERROR=nan) before equinox is
    imported, unless the user chose a mode. The only checks in our solves are diffrax's
    checks that the save times are increasing and inside [t0, t1]; as runtime checks they
    are host callbacks, and JAX does not write a compiled solve with a host callback to
    the persistent cache, so every run would compile the batched solve again. Our save
    times are built by us and validated up front, and a failed or non-finite solve is
    still caught from diffrax's result codes and the state (`simulate.check_run`).
    """
    if "equinox" not in sys.modules:
        os.environ.setdefault("EQX_ON_ERROR", "nan")
    return ui.run_command("vesselsim", main, interrupt=True)


if __name__ == "__main__":
    sys.exit(console_main())
