"""The command line's shared options: defined once, checked once, against one table.

`RANGES` is the table: every number an option of a shared group takes, with its range,
unit and help. Each group has one function that adds its options to a (sub)parser and
one that checks them and builds what the library takes, so an option has the same
range, unit, default and message on every command that has it (`vesselsim case-study`,
`vesselsim lowering`, `vesselsim monte-carlo` …). Where a command takes a list
(`--hs 1 2 3`), the same entry checks each value.

The groups:

- sea: --hs, --tp, --waves-from/--heading, --seed, --force (`add_sea_arguments`; `sea`
  builds a `vesselsim.scenario.Sea`, `seas` checks lists). The sea's range of validity
  (`vesselsim.hydro.sea.sea_validity`) is refused unless --force, then warned about, in
  one place (`check_sea_validity`, which `sea` calls, and a command with lists of Hs and
  Tp calls on its grid).
- wind: --wind-speed, --wind-from, --wind-feedforward, --gusts (`add_wind_arguments`;
  `wind` builds a `vesselsim.scenario.WindSpec`, `wind_speeds` checks a list).
- load: --payload-mass, --wire-length (`add_load_arguments`, `load`).
- run: --duration (`add_duration_argument`, `duration`), --horizon (`horizon`).
- output folder: --out (`add_out_argument`, `out_folder`): a folder the run claims up
  front and replaces as a set (`vesselsim.outputs`).
- cluster: --workers, --scheduler (`add_cluster_arguments`, `cluster`).

No command takes the solver's tolerances, so there is no solver group.

One range per option, whichever command takes it: Hs in [0, 30] m (above 30 m no sea on
record; a steep one is refused by the validity check, not by the range), Tp in [1, 100] s
(shorter waves are ripples; outside the discretised band it is the validity check that
speaks), a wave and a wind direction in [-360, 360] deg (both wrapped onto the compass), the mean
wind in [0, 70] m/s, the payload's dry mass in [10, 1e6] kg (no payload is the unloaded
case, not a zero mass; below 10 kg the wire's own steel is the load), the wire in [5, 250]
m (the lumped elements stiffen as 1/l; the drum holds 300 m and a compensating winch needs
some of it to pay out), simulated time in [1, 86400] s and a cost or statistics horizon in
[1, 86400] s.

This module imports no model code, so that `vesselsim X --help` stays quick; the checks
import what they build when they run.
"""

from __future__ import annotations

import argparse
import os
import re
import sys
from dataclasses import dataclass

from . import user_input as ui

#: Defaults of the reference scenario (`vesselsim.reference`: SEA_HS, SEA_TP,
#: SEA_FROM_DEG, PAYLOAD_MASS, WIRE_LENGTH), repeated here so that parsing imports no model.
HS, TP, WAVES_FROM, PAYLOAD_MASS, WIRE_LENGTH = 1.5, 8.0, 0.0, 100e3, 40.0


@dataclass(frozen=True)
class Range:
    """The numbers an option takes: [low, high] (either end open, None: unbounded), in
    `unit`; `integer`: whole numbers only. `names`: the option's spellings, all of which a
    message names. `help`: what the value is, for --help."""

    names: tuple[str, ...]
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    unit: str = ""
    help: str = ""
    integer: bool = False

    @property
    def name(self) -> str:
        """The option as messages name it: every spelling ("--waves-from/--heading")."""
        return "/".join(self.names)

    def text(self) -> str:
        """The range as --help and messages state it: "in [0, 30] m"."""
        return ui.range_text(self.low, self.high, self.low_open, self.high_open, self.unit)

    def check(self, value):
        """`value` if it is in range (a float, or an int for `integer`); ValueError naming
        the option, its range and unit otherwise."""
        if self.integer:
            return ui.integer(self.name, value, low=self.low, high=self.high)
        return ui.number(
            self.name,
            value,
            low=self.low,
            high=self.high,
            low_open=self.low_open,
            high_open=self.high_open,
            unit=self.unit,
        )


def _table(*ranges: Range) -> dict[str, Range]:
    return {r.names[0]: r for r in ranges}


#: The one table of the shared options' ranges (first spelling → `Range`).
RANGES: dict[str, Range] = _table(
    # sea
    Range(("--hs",), 0.0, 30.0, unit="m", help="significant wave height"),
    # Below 1 s the waves are ripples 1.6 m long (g Tp² / 2π), no sea a vessel feels; from
    # 1 s up, Tp outside the discretised band is the validity check's (--force).
    Range(("--tp",), 1.0, 100.0, unit="s", help="peak period"),
    Range(
        ("--waves-from", "--heading"),
        -360.0,
        360.0,
        unit="deg",
        help="direction the waves come from (compass: 0 from the north, 90 from the east)",
    ),
    Range(("--seed",), 0, ui.SEED_MAX, integer=True, help="sea-state seed (wave phases)"),
    Range(
        ("--relative",),
        -360.0,
        360.0,
        unit="deg",
        help="wave direction relative to the bow",
    ),
    # wind
    Range(("--wind-speed",), 0.0, 70.0, unit="m/s", help="1-hour mean wind speed at 10 m"),
    # One turn either way, as for the waves: past it a float's angle loses its degrees
    # (1e308 mod 360 is noise), and no one means a wind from 10 turns round.
    Range(
        ("--wind-from",),
        -360.0,
        360.0,
        unit="deg",
        help="direction the wind comes from (compass, wrapped into [0, 360))",
    ),
    Range(
        ("--wind-relative",),
        -360.0,
        360.0,
        unit="deg",
        help="direction the wind comes from relative to the bow (wrapped into [0, 360))",
    ),
    # load
    # From 10 kg: below it the wire's own steel (a few kg a metre) is the load.
    Range(
        ("--payload-mass",),
        10.0,
        1e6,
        unit="kg",
        help="dry mass of the steel payload on the wire",
    ),
    Range(("--wire-length",), 5.0, 250.0, unit="m", help="wire paid out to the payload"),
    # run
    # From 1 s: the studies save every 0.5 s or so, and a shorter run has no statistics.
    Range(("--duration",), 1.0, 86_400.0, unit="s", help="simulated time"),
    Range(("--horizon",), 1.0, 86_400.0, unit="s", help="simulated time of each member"),
    # cluster (the upper end is the CPUs this process may use: `cluster`)
    Range(("--workers",), 1, None, integer=True, help="local worker processes, one CPU each"),
)


def check(option: str, value):
    """`value` of `option` checked against its `RANGES` entry."""
    return RANGES[option].check(value)


def check_each(option: str, values) -> list:
    """Each value of a list option checked against its `RANGES` entry."""
    return [check(option, v) for v in values]


def _help(option: str, default=None, many: bool = False, extra: str = "") -> str:
    r = RANGES[option]
    text = f"{r.help}, {r.text()}" if r.text() != "finite" else f"{r.help} [{r.unit}]"
    if many:
        text += ", one value or more"
    if default is not None:
        shown = " ".join(f"{v:g}" for v in default) if many else f"{default:g}"
        text += f" (default {shown})"
    return text + extra


def add_option(parser, option: str, default, *, many: bool = False, metavar=None, extra: str = ""):
    """Add `option` of the table to `parser`: its spellings, type, help (range, unit,
    default); many: it takes a list."""
    r = RANGES[option]
    parser.add_argument(
        *r.names,
        dest=r.names[0].removeprefix("--").replace("-", "_"),
        type=int if r.integer else float,
        nargs="+" if many else None,
        default=list(default) if many and default is not None else default,
        metavar=metavar,
        help=_help(option, default, many, extra),
    )


# --- sea ----------------------------------------------------------------------------------


def add_sea_arguments(
    parser,
    *,
    many: bool = False,
    hs=HS,
    tp=TP,
    waves_from=WAVES_FROM,
    direction: bool = True,
    seed: bool = True,
) -> None:
    """--hs, --tp, --waves-from/--heading, --seed and --force. many: --hs, --tp and the
    direction take lists (defaults as lists); direction, seed: add those options (a
    command with directions of its own, or seeds of its own, leaves them out)."""
    add_option(parser, "--hs", hs, many=many, metavar="M")
    add_option(parser, "--tp", tp, many=many, metavar="S")
    if direction:
        add_option(parser, "--waves-from", waves_from, many=many, metavar="DEG")
    if seed:
        add_option(parser, "--seed", 0, metavar="N")
    parser.add_argument(
        "--force",
        action="store_true",
        help="run a sea state outside the model's range of validity (Tp outside the "
        "discretised band, energy outside it, breaking steepness) with a warning",
    )


def check_sea_validity(pairs, force: bool, prog: str | None = None, gamma=None) -> list[str]:
    """The range-of-validity issues of the JONSWAP seas `pairs` ((Hs [m], Tp [s]), γ
    `gamma`, default the `Sea`'s): refused (ValueError naming --hs and --tp) unless
    `force`, in which case each is printed as a warning on stderr, prefixed with `prog`
    (None: the running command, `user_input.prog`); returns them."""
    from .hydro.sea import sea_validity
    from .scenario import Sea

    gamma = Sea().gamma if gamma is None else gamma
    pairs = list(dict.fromkeys((float(h), float(t)) for h, t in pairs))
    found = [(h, t, issues) for h, t in pairs if (issues := sea_validity(h, t, gamma))]
    if found and not force:
        h, t, issues = found[0]
        more = len(found) - 1
        rest = f"; and {more} more sea state{'s' if more > 1 else ''}" if more else ""
        raise ValueError(
            f"--hs {h:g} m, --tp {t:g} s is outside the model's range: "
            + "; ".join(issues)
            + rest
            + f" (--force runs {'them' if more else 'it'} anyway)"
        )
    warnings = []
    for h, t, issues in found:
        where = f"--hs {h:g} m, --tp {t:g} s: " if len(pairs) > 1 else ""
        warnings += [where + issue for issue in issues]
    for warning in warnings:
        print(f"{prog or ui.prog()}: warning: {warning}", file=sys.stderr)
    return warnings


def sea(args, prog: str | None = None):
    """The `vesselsim.scenario.Sea` of a command's sea options, every one checked (the
    table's ranges, then the range of validity: `check_sea_validity`). The direction is
    wrapped onto the compass, [0, 360)."""
    from .scenario import Sea

    value = Sea(
        hs=check("--hs", args.hs),
        tp=check("--tp", args.tp),
        waves_from_deg=ui.compass(check("--waves-from", args.waves_from)),
        seed=check("--seed", args.seed),
    )
    check_sea_validity([(value.hs, value.tp)], args.force, prog, value.gamma)
    return value


def seas(args) -> tuple[list[float], list[float], list[float] | None]:
    """(Hs, Tp, directions or None) of a command whose sea options take lists
    (`add_sea_arguments(many=True)`), each value checked against the table; directions as
    given (a grid's labels). The command then checks its grid's size, and every Hs × Tp
    pair with `check_sea_validity(pairs, args.force)`."""
    hs = check_each("--hs", args.hs)
    tp = check_each("--tp", args.tp)
    directions = getattr(args, "waves_from", None)
    directions = None if directions is None else check_each("--waves-from", directions)
    return hs, tp, directions


# --- wind ---------------------------------------------------------------------------------


def add_wind_arguments(
    parser, *, many: bool = False, direction: bool = True, gusts: bool = True, speed_help=""
) -> None:
    """--wind-speed, --wind-from, --wind-feedforward and --gusts: the NPD wind of
    `vesselsim.wind`. many: --wind-speed takes a list; direction, gusts: add --wind-from
    (default: where the waves come from) and --gusts; speed_help: more of --wind-speed's
    help."""
    add_option(
        parser,
        "--wind-speed",
        [0.0] if many else 0.0,
        many=many,
        metavar="M/S",
        extra="; 0: no wind" + speed_help,
    )
    if direction:
        add_option(
            parser,
            "--wind-from",
            None,
            metavar="DEG",
            extra=" (default: where the waves come from)",
        )
    parser.add_argument(
        "--wind-feedforward",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="the DP's wind feed-forward from the filtered anemometer reading (default on)",
    )
    if gusts:
        parser.add_argument(
            "--gusts",
            action=argparse.BooleanOptionalAction,
            default=True,
            help="NPD gusts about the mean wind (default on; --no-gusts: a steady wind)",
        )


def wind(args):
    """The `vesselsim.scenario.WindSpec` of a command's wind options, checked; None for no
    wind (--wind-speed 0). --wind-from is checked even then, and wrapped into [0, 360)."""
    speed = check("--wind-speed", args.wind_speed)
    from_deg = args.wind_from
    if from_deg is not None:
        from_deg = ui.compass(check("--wind-from", from_deg))
    if speed == 0.0:
        return None
    from .scenario import WindSpec

    return WindSpec(
        speed=speed,
        from_deg=from_deg,
        gusts=bool(getattr(args, "gusts", True)),
        feedforward=bool(args.wind_feedforward),
    )


def wind_speeds(args) -> list[float]:
    """--wind-speed of `add_wind_arguments(many=True)`, each value checked."""
    return check_each("--wind-speed", args.wind_speed)


# --- load ---------------------------------------------------------------------------------


def add_load_arguments(
    parser, *, payload_mass=PAYLOAD_MASS, wire_length=WIRE_LENGTH, wire: bool = True
) -> None:
    """--payload-mass and (wire) --wire-length."""
    add_option(parser, "--payload-mass", payload_mass, metavar="KG")
    if wire:
        add_option(parser, "--wire-length", wire_length, metavar="M")


def load(args) -> tuple[float, float | None]:
    """(payload mass [kg], wire length [m] or None without --wire-length), checked."""
    mass = check("--payload-mass", args.payload_mass)
    length = getattr(args, "wire_length", None)
    return mass, None if length is None else check("--wire-length", length)


# --- run ----------------------------------------------------------------------------------


def add_duration_argument(parser, default: float) -> None:
    """--duration: the simulated time [s]."""
    add_option(parser, "--duration", default, metavar="S")


def duration(args) -> float:
    """--duration, checked."""
    return check("--duration", args.duration)


def add_horizon_argument(parser, default: float, help: str | None = None) -> None:
    """--horizon: each member's (or the cost's) simulated time [s]."""
    r = RANGES["--horizon"]
    parser.add_argument(
        "--horizon",
        type=float,
        default=default,
        metavar="S",
        help=f"{help or r.help} [s], {r.text()} (default {default:g})",
    )


def horizon(args) -> float:
    """--horizon, checked."""
    return check("--horizon", args.horizon)


# --- output folder ------------------------------------------------------------------------


def add_out_argument(parser, default: str) -> None:
    """--out: the folder a run writes, replaced as a set."""
    parser.add_argument(
        "--out",
        default=default,
        metavar="DIR",
        help="output folder: new, empty, or one an earlier run wrote (its files are "
        f"replaced as a set; default {default})",
    )


def out_folder(args):
    """--out: absent, empty, or an earlier run's folder, claimed for this run's whole life
    (`vesselsim.outputs.claim`: the user's files and a folder another run is writing are
    refused here, up front, before anything is built)."""
    from .outputs import claim

    return claim("--out", args.out)


# --- cluster ------------------------------------------------------------------------------


def available_cpus() -> list[int]:
    """The CPUs this process may run on (its affinity), in order."""
    if hasattr(os, "sched_getaffinity"):
        return sorted(os.sched_getaffinity(0))
    return list(range(os.cpu_count() or 1))


_ADDRESS = re.compile(r"^(tcp|tls|inproc|ucx|ws|wss)://[^\s/]+(:\d+)?/?$|^[^\s:/]+:\d+$")


def add_cluster_arguments(parser) -> None:
    """--workers N and --scheduler ADDRESS, mutually exclusive."""
    group = parser.add_mutually_exclusive_group()
    group.add_argument(
        "--workers",
        type=int,
        default=None,
        metavar="N",
        help=f"{RANGES['--workers'].help}, in [1, {len(available_cpus())}] (the CPUs this "
        "process may use)",
    )
    group.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="run on the Dask cluster whose scheduler is at ADDRESS (tcp://host:port) "
        "instead of a local one",
    )


def cluster(args) -> tuple[int | None, str | None]:
    """(--workers, --scheduler), checked; both None: run in this process."""
    workers = args.workers
    if workers is not None:
        workers = ui.integer("--workers", workers, low=1, high=len(available_cpus()))
    scheduler = args.scheduler
    if scheduler is not None:
        text = str(scheduler).strip()
        if not _ADDRESS.match(text):
            raise ValueError(
                "--scheduler must be a Dask scheduler address such as tcp://10.0.0.5:8786, "
                f"got {scheduler!r}"
            )
        scheduler = text
    return workers, scheduler
