"""The bad-input sweep: every option of every `vesselsim` command given hostile values.

The commands and their options come from the real parser (`vesselsim.cli.build_parser`,
the tuning commands through their entry points), so a new option is swept without a
change here. Each case runs in this process through `vesselsim.user_input.run_command`,
as the installed command does, with the commands' first expensive step (building the
reference scenario, the demo's run, the Slurm cluster) replaced by one that raises
`Accepted`: a value that passes every check is recorded as accepted instead of running a
model. A refusal must be exit 2 and one stderr line naming the option as typed, with no
model built and nothing compiled (a `jax.monitoring` listener counts XLA compiles); no
case may end in a traceback; and an accepted value must be a sensible one (`absurd`).
The accepted cases are printed as a table for review (`pytest -s`).

The JSON files a user gives (gains files, and identify's data files) are swept too: a
missing file, a folder, an empty file, invalid JSON, NaN inside, 10 000-deep nesting, a
20 MB file and the wrong top-level type. Options given twice are refused.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import functools
import importlib
import io
import time
import traceback

import jax
import jax.monitoring
import pytest

from vesselsim import cli
from vesselsim import user_input as ui

#: The hostile values of every option that takes one; the negatives are given joined
#: (--hs=-1), since argparse takes "-inf" after a space for an option, and "-1" both ways.
VALUES = ("NaN", "inf", "-inf", "0", "-1", "1e-300", "1e308", "abc")
#: The directions, where any angle is wrapped onto the compass: -1 is 359.
DIRECTIONS = {"--waves-from", "--heading", "--relative", "--wind-from", "--wind-relative"}
#: jax._src.dispatch.BACKEND_COMPILE_EVENT: what jax.monitoring records for an XLA compile.
BACKEND_COMPILE = "/jax/core/compile/backend_compile_duration"

#: (module, name) of each command's first expensive step: a model or a cluster is built
#: there; the stand-in records that and raises `Accepted`.
FIRST_STEPS = (
    ("vesselsim.reference", "reference_scenario"),  # the library's simulations
    ("vesselsim.cli", "run_demo"),
    ("tuning.tune_dp", "reference_scenario"),
    ("tuning.tune_crane", "reference_scenario"),
    ("tuning.tune_ahc", "reference_scenario"),
    ("tuning.monte_carlo", "reference_scenario"),
    ("tuning.slurm", "slurm_settings"),  # the SLURMCluster comes next
    ("tuning.identify", "simulate_experiment"),
    ("tuning.identify", "_fit"),
)
#: The runs and clusters that come after the first steps, stood in for alike: should a
#: command reach one without its first step (a renamed or moved import), the sweep still
#: builds no more than a scenario.
BACKSTOPS = (
    ("vesselsim.studies.case_study", "run_case_study"),
    ("vesselsim.studies.dp_runs", "run_station_keeping"),
    ("vesselsim.studies.dp_runs", "run_manoeuvre"),
    ("vesselsim.studies.lowering", "run_lowering"),
    ("tuning.tune_dp", "optional_cluster"),
    ("tuning.tune_dp", "compare"),
    ("tuning.tune_crane", "optional_cluster"),
    ("tuning.tune_ahc", "optional_cluster"),
    ("tuning.monte_carlo", "cluster_client"),
)
#: identify builds its scenario before it reads --data: recorded, not stopped, so that the
#: data files' checks still run (a refusal after it counts as one after a model).
RECORDED_ONLY = (("tuning.identify", "reference_scenario"),)

#: The options that name a JSON file (or a data file) the command reads, by command; every
#: FILE option is one of these or of OUTPUT_FILES (checked, so a new one is not missed).
INPUT_FILES = {
    "case-study": {"--gains": "dp", "--crane-gains": "crane"},
    "tune-dp": {"--initial": "dp", "--evaluate": "dp"},
    "tune-crane": {"--initial": "crane"},
    "tune-ahc": {"--initial": "winch"},
    "identify": {"--data": "data"},
}
OUTPUT_FILES = {("identify", "--save-data")}


class Accepted(BaseException):
    """The command passed its checks and reached its first expensive step (a
    BaseException: no `except Exception` in a command takes it for a failure)."""


@dataclasses.dataclass
class Case:
    """One command line and how it ended: kind is "refused" (exit 2), "accepted" (the
    first expensive step reached), "traceback" or "exit N"."""

    command: str
    option: str
    argv: list[str]
    kind: str = ""
    lines: list[str] = dataclasses.field(default_factory=list)
    built: bool = False
    compiled: int = 0
    shown: str = ""  # what the last argument stands for, if not itself (a made file)

    @property
    def text(self) -> str:
        """The command line as a user types it."""
        argv = [*self.argv[:-1], f"<{self.shown}>"] if self.shown else self.argv
        return "vesselsim " + " ".join(argv)


class Sweep:
    """Runs cases in this process, the first steps stood in for, XLA compiles counted."""

    def __init__(self):
        self.built: list[str] = []
        self.compiles = 0

    def listen(self, event: str, duration: float, **kwargs) -> None:
        """jax.monitoring's listener: count the XLA compiles."""
        if event == BACKEND_COMPILE:
            self.compiles += 1

    def stand_in(self, where: str, stop: bool):
        """A stand-in for the step `where` that records it was reached, then raises
        `Accepted` (stop) or returns a placeholder."""

        def step(*args, **kwargs):
            self.built.append(where)
            if stop:
                raise Accepted(where)
            return object()

        return step

    def run(self, case: Case) -> Case:
        """Run `case` as the installed command does, its stdout dropped; fill in how it
        ended."""
        self.built.clear()
        before = self.compiles
        err = io.StringIO()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            try:
                code = ui.run_command("vesselsim", cli.main, case.argv)
                case.kind = "refused" if code == ui.EXIT_INPUT else f"exit {code}"
            except Accepted:
                case.kind = "accepted"
            except KeyboardInterrupt:
                raise
            except BaseException:
                case.kind = "traceback"
                err.write(traceback.format_exc())
        case.lines = [line for line in err.getvalue().splitlines() if line.strip()]
        case.built = bool(self.built)
        case.compiled = self.compiles - before
        return case


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    """A `Sweep` in a fresh working folder (the default --out folders land there), its
    stand-ins in place and the parser built once (its entry points are read once)."""
    runner = Sweep()
    listen = runner.listen
    jax.monitoring.register_event_duration_secs_listener(listen)
    parser = cli.build_parser()
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(tmp_path_factory.mktemp("sweep"))
        mp.setattr(cli, "build_parser", lambda: parser)
        for steps, stop in ((FIRST_STEPS + BACKSTOPS, True), (RECORDED_ONLY, False)):
            for module, name in steps:
                target = importlib.import_module(module)
                mp.setattr(target, name, runner.stand_in(f"{module}.{name}", stop))
        yield runner
    jax.monitoring.unregister_event_duration_listener(listen)


@functools.cache
def commands() -> dict[str, list[argparse.Action]]:
    """Every subcommand's options (help left out), from the real parser."""
    parser = cli.build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return {
        name: [
            a for a in p._actions if a.option_strings and not isinstance(a, argparse._HelpAction)
        ]
        for name, p in sub.choices.items()
    }


def value_cases() -> list[Case]:
    """Each command bare, then each spelling of each option with each hostile value (a
    flag alone and with a value joined to it)."""
    cases = []
    for command, actions in commands().items():
        cases.append(Case(command, "", [command]))
        for action in actions:
            for spelling in action.option_strings:
                if action.nargs == 0:
                    given = [[spelling], [f"{spelling}=abc"]]
                else:
                    given = [[f"{spelling}={v}"] if v[0] == "-" else [spelling, v] for v in VALUES]
                    given.append([spelling, "-1"])
                cases += [Case(command, spelling, [command, *argv]) for argv in given]
    return cases


def _is_text(action: argparse.Action) -> bool:
    """An option that takes any string: a path or a name."""
    return action.nargs != 0 and action.type is None and action.choices is None


def absurd(case: Case, action: argparse.Action, accepted: set[str]) -> bool:
    """An accepted value no user means: a non-finite number or 1e308, a negative number
    that is no direction, or 1e-300 where 0 itself is refused (an open bound at 0 that
    a tiny number passes). `accepted`: the values this spelling accepted. A path or a
    name may be any string."""
    if not case.option or action.nargs == 0 or _is_text(action):
        return False
    value = case.argv[-1].split("=", 1)[-1]
    if value in {"NaN", "inf", "-inf", "1e308"}:
        return True
    if value == "-1":
        return case.option not in DIRECTIONS
    return value == "1e-300" and "0" not in accepted


def problems(case: Case) -> list[str]:
    """What is wrong with how `case` ended, apart from an absurd acceptance. The checks
    compile nothing: JAX keeps what it compiled, so a check that runs JAX shows as the
    compiles of the first case that reaches it, accepted or refused."""
    if case.kind == "traceback":
        return ["a traceback: " + " | ".join(case.lines[-3:])]
    if case.kind == "accepted":
        return [f"{case.compiled} XLA compiles in its checks"] if case.compiled else []
    if case.kind != "refused":
        return [f"{case.kind}, not exit 2"]
    found = []
    if len(case.lines) != 1:
        found.append(f"{len(case.lines)} lines on stderr")
    if case.option and not any(case.option in line for line in case.lines):
        found.append("the message does not name the option")
    if case.built:
        found.append("refused after a model was built")
    if case.compiled:
        found.append(f"refused after {case.compiled} XLA compiles")
    return found


def said(case: Case) -> str:
    """What the case printed last on stderr, for a failure's line."""
    return f" | {case.lines[-1][:200]}" if case.lines and case.kind != "traceback" else ""


def report(cases: list[Case], failures: list[str], title: str) -> None:
    """Print the accepted cases and the failures (`pytest -s` shows them)."""
    accepted = [c for c in cases if c.kind == "accepted"]
    refused = sum(c.kind == "refused" for c in cases)
    tracebacks = sum(c.kind == "traceback" for c in cases)
    print(
        f"\n{title}: {len(cases)} cases, {refused} refused, {len(accepted)} accepted, "
        f"{tracebacks} tracebacks, {len(failures)} failures"
    )
    table: dict[tuple[str, str], list[str]] = {}
    for c in accepted:
        given = c.argv[-1] if c.option and c.argv[-1] != c.option else ""
        given = given.removeprefix(c.option) if given.startswith(c.option) else given
        table.setdefault((c.command, c.option or "(bare command)"), []).append(given or "(given)")
    if table:
        print(f"  {'accepted':16s} {'option':22s} values")
    for (command, option), values in table.items():
        print(f"  {command:16s} {option:22s} {'  '.join(values)}")
    for failure in failures:
        print(f"  FAILED: {failure}")


def test_every_option_of_every_command_refuses_hostile_values_by_name(sweep):
    start = time.perf_counter()
    cases = [sweep.run(c) for c in value_cases()]
    actions = {
        (cmd, s): a for cmd, acts in commands().items() for a in acts for s in a.option_strings
    }
    accepted: dict[tuple[str, str], set[str]] = {}
    for c in cases:
        if c.kind == "accepted" and c.option:
            accepted.setdefault((c.command, c.option), set()).add(c.argv[-1].split("=", 1)[-1])
    failures = [f"{c.text}: {p}{said(c)}" for c in cases for p in problems(c)]
    failures += [
        f"{c.text}: passes every check made before a model is built, an absurd value"
        for c in cases
        if c.kind == "accepted"
        and c.option
        and absurd(c, actions[c.command, c.option], accepted[c.command, c.option])
    ]
    failures += [
        f"{c.text}: the bare command is {c.kind}"
        for c in cases
        if not c.option and c.kind != "accepted"
    ]
    report(cases, failures, f"value sweep ({time.perf_counter() - start:.1f} s)")
    assert not failures, "\n".join(failures)


def test_the_compile_listener_hears_a_compile(sweep):
    before = sweep.compiles
    jax.jit(lambda x: x * 3.0 + 1.0)(jax.numpy.arange(7.0))
    assert sweep.compiles > before


def test_every_file_option_is_swept():
    for command, actions in commands().items():
        for action in actions:
            if action.metavar == "FILE":
                name = action.option_strings[0]
                assert name in INPUT_FILES.get(command, {}) or (command, name) in OUTPUT_FILES


# --- The files a user gives ---------------------------------------------------------------

#: The header of a data file of identify (tuning.identify.COLUMNS).
DATA_HEADER = "t_s,north_m,east_m,heading_deg,roll_deg,surge_force_n,sway_force_n,yaw_moment_nm"


def hostile_files(folder, kind: str) -> dict[str, str]:
    """name -> path of each hostile file of `kind` ("dp", "crane", "winch": a gains file;
    "data": identify's CSV), made in `folder`."""
    folder.mkdir()
    suffix = ".csv" if kind == "data" else ".json"
    made = {"missing": str(folder / f"missing{suffix}")}
    (folder / "folder").mkdir()
    made["folder"] = str(folder / "folder")
    fmt = "dp" if kind == "data" else kind
    contents = {
        "empty": b"",
        "invalid": b"{not json",
        "nan inside": f'{{"format": "vesselsim-{fmt}-gains/1", "omega_n": NaN}}'.encode(),
        "10 000 deep": b"[" * 10_000 + b"]" * 10_000,
        "20 MB": b"[" + b"0," * (10 * 2**20) + b"0]",
        "wrong type": b"[1, 2]",
    }
    if kind == "data":
        contents["nan inside"] = f"{DATA_HEADER}\n0,0,0,0,0,0,0,0\nNaN,0,0,0,0,0,0,0\n".encode()
        contents["wrong type"] = b"a,b\n1,2\n"
        contents["not netcdf"] = b"not a NetCDF file"
    for name, content in contents.items():
        path = folder / (f"{name.replace(' ', '_')}" + (".nc" if name == "not netcdf" else suffix))
        path.write_bytes(content)
        made[name] = str(path)
    return made


def test_every_file_option_refuses_hostile_files_by_name(sweep, tmp_path):
    start = time.perf_counter()
    cases, made = [], {}
    for command, files in INPUT_FILES.items():
        for option, kind in files.items():
            if kind not in made:
                made[kind] = hostile_files(tmp_path / kind, kind)
            for name, path in made[kind].items():
                case = sweep.run(Case(command, option, [command, option, path], shown=name))
                case.kind = case.kind if case.kind != "accepted" else "accepted (not refused)"
                cases.append(case)
    failures = [f"{c.text}: {p}{said(c)}" for c in cases for p in problems(c)]
    failures += [f"{c.text}: {c.kind}" for c in cases if c.kind.startswith("accepted")]
    report(cases, failures, f"file sweep ({time.perf_counter() - start:.1f} s)")
    assert not failures, "\n".join(failures)


# --- Options given twice ------------------------------------------------------------------


def _two_values(action: argparse.Action) -> tuple[str, str]:
    """Two values `action` parses: two of its choices, two names or two numbers."""
    if action.choices is not None:
        choices = list(action.choices)
        return choices[0], choices[-1]
    return ("a", "b") if action.type is None else ("1", "2")


def twice_cases() -> list[Case]:
    """Each option of each command given twice: the same spelling, each pair of
    spellings (a --x/--no-x pair too); and an abbreviation beside the full name."""
    cases = []
    for command, actions in commands().items():
        for action in actions:
            first = action.option_strings[0]
            if action.nargs == 0:
                pairs = [[first, first], *[[first, s] for s in action.option_strings[1:]]]
            else:
                a, b = _two_values(action)
                pairs = [
                    [s, a, t, b] for s in action.option_strings[:1] for t in action.option_strings
                ]
            cases += [Case(command, first, [command, *argv]) for argv in pairs]
    cases.append(Case("case-study", "--duration", ["case-study", "--dur", "5", "--duration", "6"]))
    return cases


def test_an_option_given_twice_is_refused_by_name(sweep):
    cases = [sweep.run(c) for c in twice_cases()]
    failures = [f"{c.text}: {p}{said(c)}" for c in cases for p in problems(c)]
    failures += [
        f"{c.text}: {c.kind}, {c.lines[-1:]}"
        for c in cases
        if c.kind != "refused" or not c.lines or "is given twice" not in c.lines[-1]
    ]
    assert not failures, "\n".join(failures)
    names = {c.text: c.lines[0] for c in cases}
    assert names["vesselsim case-study --hs 1 --hs 2"].endswith(
        "--hs is given twice (1, then 2); give it once"
    )
    assert (
        "--waves-from 1, then --heading 2"
        in names["vesselsim case-study --waves-from 1 --heading 2"]
    )
    assert "--ahc, then --no-ahc" in names["vesselsim lowering --ahc --no-ahc"]
    assert (
        "--duration is given twice (5, then 6)"
        in names["vesselsim case-study --dur 5 --duration 6"]
    )


def test_one_option_with_several_values_is_given_once(sweep):
    case = sweep.run(Case("monte-carlo", "--hs", ["monte-carlo", "--hs", "1", "2", "3"]))
    assert case.kind == "accepted", case.lines


def test_repeatable_options_repeat_and_a_group_s_option_is_given_once():
    parser = ui.ArgumentParser(prog="p")
    parser.add_argument("-v", action="count", default=0)
    parser.add_argument("--tag", action="append")
    parser.add_argument_group("a group").add_argument("--x", type=float)
    args = parser.parse_args(["-v", "-v", "--tag", "a", "--tag", "b", "--x", "1"])
    assert (args.v, args.tag, args.x) == (2, ["a", "b"], 1.0)
    with pytest.raises(ValueError, match=r"^--x is given twice \(1, then 2\); give it once$"):
        parser.parse_args(["--x", "1", "--x", "2"])
    assert parser.parse_args(["--x", "3"]).x == 3.0  # each parse counts afresh
