"""Monte Carlo of a lift in many sea states on a Dask cluster, and its operability table.

Every member is the loaded vessel of a scenario (`vesselsim.scenario.Scenario`, the paper's by
default: `vesselsim.reference.reference_scenario()`; full model: vessel, waves, DP, crane
drives, the lumped wire and the submerged payload) keeping station at the scenario's start
pose in one sea state. Sea states are the grid seeds × Hs × Tp × wave direction relative to
the heading. Statistics are taken after a `settle` time, while the start transient dies
out:

- roll: max |φ| [deg] (static heel from the load included);
- top tension: max and 95th percentile [kN];
- DP footprint: max and 95th percentile of the horizontal distance to the set-point [m];
- energy: thruster energy over the window [kWh].

A sea state (Hs, Tp, direction) is **operable** when every seed stays inside the limits
(max roll, max tension, max footprint): a lift goes ahead only if it is safe in all the
wave trains sampled for that weather.

Wind (`--wind-speed`, a grid axis of NPD mean speeds at 10 m, gusts from each member's
seed) comes from the waves' direction unless `--wind-relative` makes its direction an
axis of its own. A grid of several wind speeds is also a **DP capability** study after
DNV-ST-0111's idea: per wind direction, the largest wind speed at which every member at
that speed and at every lower one keeps its footprint within `--max-footprint`, drawn as
a polar plot (capability.csv, capability.png).

How it runs: the members are Dask tasks (`tuning.members.solve_members`) on a local
cluster of one single-threaded worker per CPU (`tuning.cluster`), or on the cluster of
`--scheduler`. A worker compiles the solve once and reuses it for every task it runs.
A task is a `vmap` of `--chunk` members (4 by default), the seeds of one sea state, which
take much the same steps: a vmapped adaptive solve steps until its slowest member is
done, but shares out the per-step overhead that bounds one member's solve on CPU
(`CHUNK`). Each member is written to the output folder the moment it finishes
(`tuning.study_store`), with a check of its inputs and outputs; a member that fails is
flagged with its reason and the others go on; a killed worker's members are run again by
Dask.

The output folder (`--out`), claimed up front (`vesselsim.outputs.claim`: a second run
into it is refused), holds one study, never parts of two:

- absent or empty: the study is written in place, the folder marked as its own from its
  first file, so an interrupted study goes on with `--resume`;
- `--resume`: the same grid and settings (`MemberStore.check_resumable`) go on in place:
  every earlier member file is kept, the members it lacks, and those whose file does not
  match its check, are computed and added whole;
- holding a study, without `--resume`: refused, unless `--overwrite`, with which the new
  study is written beside it (`vesselsim.outputs.replaced_folder`) and replaces it as a
  set once it is done: an interrupt at any moment leaves the earlier study as it was;
- holding an earlier run's other outputs: replaced as a set, the same way.

The results (members.csv, members.nc, operability.*, summary.json) are written with the
study's files beside the folder and replace it as a set, so they are never of two studies.
The free space the study needs is checked up front (`study_bytes`).

Run: vesselsim monte-carlo --out results/monte-carlo  (--help for the grid)
"""

from __future__ import annotations

import argparse
import csv
import io
import itertools
import os
import pathlib
import shutil
import sys
import time
from dataclasses import dataclass

import jax
import numpy as np

from vesselsim import options
from vesselsim.cli import enable_compilation_cache
from vesselsim.json_files import dumps
from vesselsim.outputs import (
    MANIFEST,
    check_free_space,
    claim,
    replaced_folder,
    write_manifest,
    written_files,
)
from vesselsim.reference import reference_scenario
from vesselsim.scenario import Lowering, Scenario, Solver, WindSpec
from vesselsim.studies.common import wetted_surface
from vesselsim.studies.lowering import MIN_DEPTH, MIN_SPEED
from vesselsim.user_input import compass, integer, number, run_command

from . import commands
from .cluster import (
    cluster_client,
    worker_count,
)
from .members import (
    GRID_COLUMNS,
    OUTCOME_COLUMNS,
    SERIES,
    START_HEIGHT,
    STATS,
    StudyConfig,
    solve_members,
)
from .study_store import MEMBERS_FOLDER, STUDY_ENTRIES, STUDY_FILE, MemberStore

# The options' ranges: generous for real use, they refuse what no lift or run could be.
# (The sea's, wind's, load's and horizon's are the command line's: `vesselsim.options`.)
CHUNK_MAX = 4096  # members per task (one vmapped solve)
MEMBERS_MAX = 100_000  # sea states (seeds x Hs x Tp x directions) in one run
ROLL_LIMIT_MAX = 90.0  # deg
TENSION_LIMIT_MAX = 1e5  # kN
FOOTPRINT_LIMIT_MAX = 1e3  # m
DEPTH_MAX = 250.0  # m: a lowering's depth, within the drum's wire from the tip's height
# The limits' lower bounds: the least a sensor on board resolves, so that a limit below
# one is a limit no measurement could check: 0.01 deg of roll (a motion reference unit),
# 1 kN of tension (a crane's load cell, 0.1 % of a 1000 kN hook load), 0.01 m of
# footprint (an RTK GNSS position).
ROLL_LIMIT_MIN = 0.01  # deg
TENSION_LIMIT_MIN = 1.0  # kN
FOOTPRINT_LIMIT_MIN = 0.01  # m
# A lowering's depth and speed from `vesselsim lowering`'s bounds: from 1 m deep (shallower,
# the payload is in the splash zone the whole hold) and 0.01 m/s (slower, the payout
# outlasts the longest run): `vesselsim.studies.lowering`'s MIN_DEPTH and MIN_SPEED.
DEPTH_MIN = MIN_DEPTH  # m
SPEED_MIN = MIN_SPEED  # m/s

DT = 0.5  # s: the save step of the statistics
# Members per task. One member's solve on CPU is bound by its per-step overhead (1.1 ms a
# step alone; a vmap of 4 steps in 1.9 ms, of 16 in 5 ms), which a vmap shares out; the
# price is lockstep, each chunk stepping until its slowest member is done, small when the
# chunk is the seeds of one sea state (`_chunks`). Measured on 16 members × 120 s, one
# worker: 147 (1 a task), 207 (2), 299-302 (4), 280-287 (16, all in one) simulated s per s.
CHUNK = 4
RTOL = 1e-4  # the solver's tolerance (relative and absolute)
#: The members' results and how they ran, in members.csv after the grid columns.
MEMBER_COLUMNS = (*GRID_COLUMNS, *STATS, *OUTCOME_COLUMNS)
# Unflagged members of earlier outputs lack these; a hand-made table may too.
_DEFAULTS = {"steps": 0, "reason": ""}


@dataclass(frozen=True)
class Limits:
    """Operability limits of the lift."""

    max_roll_deg: float = 3.0
    max_tension_kn: float = 1000.0
    max_footprint_m: float = 2.0

    def __post_init__(self):
        for name, value in vars(self).items():
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"limit {name} must be a finite number > 0, got {value}")


def sea_grid(
    seeds=(0, 1),
    hs=(1.0, 2.0),
    tp=(6.0, 8.0, 10.0),
    relative_deg=(0.0, 45.0, 90.0),
    wind_speed=(0.0,),
    wind_relative_deg=None,
):
    """All combinations, as a dict of (B,) arrays: seed, hs [m], tp [s], relative_deg
    (waves from, relative to the bow [deg]: 0 head seas, 90 beam seas), wind_speed (mean
    at 10 m [m/s]) and wind_relative_deg (wind from, relative to the bow [deg]; None: from
    the waves' direction, no axis of its own)."""
    seeds = [int(s) for s in np.atleast_1d(seeds)]
    values = {"hs": hs, "tp": tp, "relative_deg": relative_deg, "wind_speed": wind_speed}
    values = {k: [float(x) for x in np.atleast_1d(v)] for k, v in values.items()}
    if any(u < 0 or not np.isfinite(u) for u in values["wind_speed"]):
        raise ValueError(f"wind_speed must be >= 0 m/s, got {values['wind_speed']}")
    if any(h < 0 or not np.isfinite(h) for h in values["hs"]):
        raise ValueError(f"hs must be >= 0 m, got {values['hs']}")
    if any(t < 2.0 or not np.isfinite(t) for t in values["tp"]):
        raise ValueError(f"tp must be >= 2 s, got {values['tp']}")
    if len(seeds) == 0 or len(set(seeds)) != len(seeds):
        raise ValueError(f"seeds must be distinct and at least one, got {seeds}")
    winds = (
        [None]
        if wind_relative_deg is None
        else [float(x) for x in np.atleast_1d(wind_relative_deg)]
    )
    rows = [
        (s, h, t, r, u, r if w is None else w)
        for s, h, t, r, u, w in itertools.product(
            seeds, values["hs"], values["tp"], values["relative_deg"], values["wind_speed"], winds
        )
    ]
    cols = np.array(rows, dtype=float).T
    return {
        "seed": cols[0].astype(int),
        "hs": cols[1],
        "tp": cols[2],
        "relative_deg": cols[3],
        "wind_speed": cols[4],
        "wind_relative_deg": cols[5],
    }


def _members(grid, indices) -> list[dict]:
    return [{"index": int(i), **{c: grid[c][i].item() for c in GRID_COLUMNS}} for i in indices]


def _chunks(grid, indices, size):
    """`indices` in tasks of `size`, the seeds of one sea state side by side: members of
    a vmapped chunk step in lockstep, at the smallest step of any, and seeds of one
    (Hs, Tp, direction) take much the same steps (the grid's order mixes calm and rough
    seas). The order depends on the grid alone, not on the cluster."""
    ordered = sorted(
        indices,
        key=lambda i: tuple(
            grid[c][i]
            for c in ("hs", "tp", "relative_deg", "wind_speed", "wind_relative_deg", "seed")
        ),
    )
    chunks = [ordered[k : k + size] for k in range(0, len(ordered), size)]
    # The roughest seas first (they take the most steps: higher waves, more beam-on),
    # so that no long task is left to the end while the other workers idle.
    return sorted(chunks, key=lambda part: -max(_severity(grid, i) for i in part))


def _severity(grid, i) -> float:
    """A sea's expected cost, for the order of the tasks only: Hs [m] × (1 + |sin β|),
    β the wave direction off the bow, plus the wind speed [m/s] over 10."""
    waves = grid["hs"][i] * (1.0 + abs(np.sin(np.deg2rad(grid["relative_deg"][i]))))
    return float(waves + grid["wind_speed"][i] / 10.0)


def run_monte_carlo(
    scenario: Scenario,
    grid,
    horizon: float = 300.0,
    settle: float = 100.0,
    chunk: int = 64,
    progress: bool = True,
):
    """Simulate every member of `grid` (from `sea_grid`) of `scenario` in this process, in
    vmap chunks of `chunk` (at most the grid's size): the scenario's model with its wire
    and payload, its sea with each member's seed, Hs, Tp and direction, its solver's
    tolerances and save step (`StudyConfig`). A grid with any wind speed above 0 gives
    every member its wind (the scenario's `WindSpec` for its gusts and feed-forward, else
    the defaults: gusts, fed forward). `run_study` runs the same members on a cluster.

    Returns (stats, info) as `run_study`'s.
    """
    chunk = min(chunk, len(grid["seed"]))
    config = StudyConfig(scenario, horizon, settle, chunk, wind=has_wind(grid))
    bar = _progress(len(grid["seed"]), progress)
    records = []
    start = time.perf_counter()
    for part in _chunks(grid, list(range(len(grid["seed"]))), chunk):
        records += solve_members(config, _members(grid, part))
        if bar is not None:
            bar.update(len(part))
    wall = time.perf_counter() - start
    if bar is not None:
        bar.close()
    return _tables(grid, config, {r["index"]: r for r in records}, set(), wall, workers=1)


def has_wind(grid) -> bool:
    """Whether any member of `grid` has a wind."""
    return bool(np.any(np.asarray(grid["wind_speed"]) > 0.0))


def _progress(total, show):
    if not show:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total, unit="member", desc="monte carlo")


def run_study(
    client,
    grid,
    config: StudyConfig,
    store: MemberStore | None = None,
    resume: bool = False,
    progress: bool = True,
    on_record=None,
    done: dict | None = None,
):
    """Every member of `grid` as Dask tasks on `client`'s cluster (None: in this process,
    one task after another), `config.chunk` members a task; each finished member goes to
    `store` at once (if given). resume: members that `store` already holds, whole and
    matching their check, are read, not computed (the caller has checked the study with
    `MemberStore.check_resumable`); done: those members, if the caller has read them
    (`MemberStore.check_members`); else the store starts a new study, in a folder that
    holds none (`MemberStore.start`).

    A task whose worker died is run again by Dask (up to its allowed failures); a task
    lost for good flags its members (ok False, reason "lost: ...") and gets no file, so a
    resume computes them. on_record(record): called with each member's record as it
    arrives (after it is stored). Returns (stats, info): stats a dict of (B,) arrays (the
    grid columns, STATS, steps, ok, reason) in grid order; info the run's figures
    (`_tables`).
    """
    done = dict(done or {})
    if store is not None and resume and not done:
        done = store.finished(grid, config)
    elif store is not None and not resume:
        store.start(grid, config)
    resumed = set(done)
    todo = [i for i in range(len(grid["seed"])) if i not in done]
    workers = 1 if client is None else worker_count(client)
    startup = _start_up(client, config, _members(grid, todo[:1])) if todo and client else []
    bar = _progress(len(todo), progress)
    start = time.perf_counter()
    tasks = _chunks(grid, todo, config.chunk)
    results = (
        _solved_here(grid, config, tasks)
        if client is None
        else _solved_on(client, grid, config, tasks)
    )
    for part, records in results:
        if isinstance(records, Exception):
            records = _lost(grid, part, records)
        elif store is not None:
            for record in records:
                store.write(record, config)
        for record in records:
            record.pop("series", None)  # on disk now; a long study would hold them all
            done[record["index"]] = record
            if on_record is not None:
                on_record(record)
        if bar is not None:
            bar.update(len(part))
    wall = time.perf_counter() - start
    if bar is not None:
        bar.close()
    return _tables(grid, config, done, resumed, wall, workers, startup)


def _solved_here(grid, config: StudyConfig, tasks):
    """(task, its records) of each task, solved in this process one after another."""
    for part in tasks:
        yield part, solve_members(config, _members(grid, part), commands.prog())


def _solved_on(client, grid, config: StudyConfig, tasks):
    """(task, its records, or the exception that lost it) of each task, as the cluster of
    `client` finishes them."""
    from distributed import as_completed

    tasks = iter(tasks)
    futures = {}
    running = as_completed()

    def feed():
        # One task in flight per worker, the next sent when one finishes: the scheduler
        # queues tasks only for a group much larger than the cluster and otherwise deals
        # them out at once, round robin, whatever they cost. Fed one at a time, a worker
        # that finishes early takes the next (roughest first), so the workers finish
        # together, and a study of thousands of members holds only a few futures.
        while len(futures) < max(worker_count(client), 1):
            part = next(tasks, None)
            if part is None:
                return
            future = client.submit(
                solve_members,
                config,
                _members(grid, part),
                commands.prog(),
                pure=False,
                retries=2,
            )
            futures[future] = part
            running.add(future)

    feed()
    for future in running:
        part = futures.pop(future)
        feed()
        try:
            records = future.result()
        except Exception as err:  # noqa: BLE001 - lost to the cluster: flag, don't store
            records = err
        yield part, records


def _lost(grid, part, err: Exception) -> list[dict]:
    """The records of the members of task `part`, lost to the cluster with `err`: flagged,
    their statistics NaN."""
    return [
        {
            **m,
            **{k: float("nan") for k in STATS},
            "steps": 0,
            "ok": False,
            "reason": f"lost: {type(err).__name__}: {err}",
            "wall_s": 0.0,
            "compile_s": 0.0,
            "pid": -1,
            "backend": "",
        }
        for m in _members(grid, part)
    ]


def _start_up(client, config: StudyConfig, first: list[dict]) -> list[dict]:
    """`start_up` on every worker at once, each with the study's first member: the
    workers build the case and compile side by side before the members are timed. A
    worker that joins later (a restarted one) compiles in its first task instead."""
    from .members import start_up

    addresses = list(client.scheduler_info(n_workers=-1)["workers"])
    futures = [
        client.submit(start_up, config, first[0], commands.prog(), workers=[a], pure=False)
        for a in addresses
    ]
    return client.gather(futures, errors="skip")


def _tables(
    grid,
    config: StudyConfig,
    records: dict,
    resumed: set,
    wall: float,
    workers: int,
    startup: list[dict] = (),
):
    """(stats, info) of the study's records: stats as in `run_study`; info its figures:

    - startup_time_s: the longest any worker took to build the case and compile (or
      load) the solve before the first member, the workers side by side [s];
    - wall_time_s: from the first member's submission to the last result [s];
    - compile_time_s: the longest any one process spent in JAX's compiler, at start-up
      and in the members (a restarted worker compiles in its first member) [s];
    - aggregate_real_time_factor: simulated seconds of the members computed now over
      wall_time_s less the longest compile of any process within it;
    - member_real_time_factor_median: a member's horizon over its own solve time,
      compile excluded, the median over the members computed now;
    - members, computed, resumed, failed, workers, chunk, the study's configuration,
      steps_max, and the JAX version and backend.
    """
    ordered = [records[i] for i in range(len(grid["seed"]))]
    stats = {c: np.asarray(grid[c]) for c in GRID_COLUMNS}
    for k in (*STATS, "steps"):
        stats[k] = np.asarray([r[k] for r in ordered])
    stats["ok"] = np.asarray([bool(r["ok"]) for r in ordered])
    stats["reason"] = np.asarray([r["reason"] for r in ordered], dtype=object)
    stats["wall_s"] = np.asarray([r["wall_s"] for r in ordered])
    stats["compile_s"] = np.asarray([r["compile_s"] for r in ordered])
    computed = [r for i, r in enumerate(ordered) if i not in resumed]
    within = {}  # compile seconds of each process while the members ran
    for r in computed:
        within[r["pid"]] = within.get(r["pid"], 0.0) + r["compile_s"]
    before = {s["pid"]: s["compile_s"] for s in startup}
    compile_s = max(
        (within.get(p, 0.0) + before.get(p, 0.0) for p in {*within, *before}), default=0.0
    )
    stepping = wall - max(within.values(), default=0.0)
    solve = [
        config.horizon / (r["wall_s"] - r["compile_s"])
        for r in computed
        if r["ok"] and r["wall_s"] > r["compile_s"]
    ]
    info = {
        "workers": workers,
        "startup_time_s": max((s["wall_s"] for s in startup), default=0.0),
        "wall_time_s": wall,
        "compile_time_s": compile_s,
        "aggregate_real_time_factor": (
            len(computed) * config.horizon / stepping if computed and stepping > 0 else None
        ),
        "member_real_time_factor_median": float(np.median(solve)) if solve else None,
        "members": len(ordered),
        "computed": len(computed),
        "resumed": len(resumed),
        "failed": int(np.sum(~stats["ok"])),
        "chunk": config.chunk,
        "horizon_s": config.horizon,
        "settle_s": config.settle,
        "save_step_s": config.dt,
        "rtol": float(config.scenario.solver.rtol),
        "payload_mass_kg": float(config.scenario.model.wire.payload.mass),
        "wetted": wetted_surface(config.scenario.model),
        "wind": config.wind,
        "wind_feedforward": bool(config.wind and config.study_scenario().wind.feedforward),
        "steps_max": int(np.max(stats["steps"])) if len(ordered) else 0,
        "jax": jax.__version__,
        "backend": ",".join(sorted({r["backend"] for r in computed if r["backend"]})) or "-",
    }
    return stats, info


def operability(stats, limits: Limits):
    """Per sea state (Hs, Tp, direction): the worst seed's figures and whether every seed
    is inside the limits. Returns a list of dict rows."""
    names = ("hs", "tp", "relative_deg", "wind_speed", "wind_relative_deg")
    keys = sorted({tuple(row) for row in zip(*(stats[c] for c in names), strict=True)})
    rows = []
    for h, t, r, u, w in keys:
        sel = (
            (stats["hs"] == h)
            & (stats["tp"] == t)
            & (stats["relative_deg"] == r)
            & (stats["wind_speed"] == u)
            & (stats["wind_relative_deg"] == w)
        )
        worst = {
            "max_roll_deg": float(np.max(stats["max_roll_deg"][sel])),
            "max_tension_kn": float(np.max(stats["max_tension_kn"][sel])),
            "max_footprint_m": float(np.max(stats["max_footprint_m"][sel])),
            "min_tension_kn": float(np.min(stats["min_tension_kn"][sel])),
            "slack_events": float(np.max(stats["slack_events"][sel])),
        }
        # DNV-RP-H103's slack-sling criterion: no seed's wire falls below its line.
        inside = (
            worst["max_roll_deg"] <= limits.max_roll_deg
            and worst["max_tension_kn"] <= limits.max_tension_kn
            and worst["max_footprint_m"] <= limits.max_footprint_m
            and worst["slack_events"] == 0
            and bool(np.all(stats["ok"][sel]))
        )
        utilisation = max(
            worst["max_roll_deg"] / limits.max_roll_deg,
            worst["max_tension_kn"] / limits.max_tension_kn,
            worst["max_footprint_m"] / limits.max_footprint_m,
        )
        rows.append(
            {
                "hs": h,
                "tp": t,
                "relative_deg": r,
                "wind_speed": u,
                "wind_relative_deg": w,
                "seeds": int(np.sum(sel)),
                **worst,
                "utilisation": utilisation,
                "operable": bool(inside),
            }
        )
    return rows


def format_operability(rows, limits: Limits) -> str:
    """The operability table as text."""
    head = (
        f"limits: roll <= {limits.max_roll_deg:g} deg, tension <= {limits.max_tension_kn:g} kN,"
        f" footprint <= {limits.max_footprint_m:g} m, no slack sling (tension >= 10 % of the"
        " weight in air; worst of the seeds)\n"
        f"{'Hs m':>5s} {'Tp s':>5s} {'dir deg':>7s} {'wind m/s':>8s} {'from deg':>8s} "
        f"{'roll deg':>8s} {'T kN':>7s} "
        f"{'Tmin kN':>7s} {'slack':>5s} {'foot m':>7s} {'util':>5s}  operable"
    )
    lines = [head]
    for r in rows:
        lines.append(
            f"{r['hs']:5.2f} {r['tp']:5.1f} {r['relative_deg']:7.0f} {r['wind_speed']:8.1f} "
            f"{r['wind_relative_deg']:8.0f} {r['max_roll_deg']:8.2f} "
            f"{r['max_tension_kn']:7.1f} {r['min_tension_kn']:7.1f} {r['slack_events']:5.0f} "
            f"{r['max_footprint_m']:7.2f} {r['utilisation']:5.2f}  "
            f"{'yes' if r['operable'] else 'NO'}"
        )
    return "\n".join(lines)


def figure_operability(rows, limits: Limits):
    """Heat-map per wave direction: utilisation (worst ratio to a limit) over Hs × Tp, the
    worst of the winds where the grid has several; cells above 1 are not operable."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    dirs = sorted({r["relative_deg"] for r in rows})
    hs = sorted({r["hs"] for r in rows})
    tp = sorted({r["tp"] for r in rows})
    # Constrained layout keeps the colour bar and its label inside the figure.
    fig, axes = plt.subplots(
        1, len(dirs), figsize=(4.2 * len(dirs) + 1.4, 3.9), squeeze=False, layout="constrained"
    )
    image = None
    for ax, d in zip(axes[0], dirs, strict=True):
        grid = np.full((len(hs), len(tp)), -np.inf)
        # Not operable: a limit passed, a slack sling or a failed member (NO).
        operable = np.ones((len(hs), len(tp)), dtype=bool)
        for r in rows:
            if r["relative_deg"] == d:
                cell = hs.index(r["hs"]), tp.index(r["tp"])
                grid[cell] = max(grid[cell], r["utilisation"])
                operable[cell] &= r["operable"]
        grid[np.isneginf(grid)] = np.nan
        image = ax.imshow(grid, origin="lower", cmap="RdYlGn_r", vmin=0.0, vmax=2.0, aspect="auto")
        for i in range(len(hs)):
            for j in range(len(tp)):
                value = grid[i, j]
                ax.text(
                    j,
                    i,
                    f"{value:.2f}" + ("" if operable[i, j] else "\nNO"),
                    ha="center",
                    va="center",
                    fontsize=8,
                )
        ax.set_xticks(range(len(tp)), [f"{t:g}" for t in tp])
        ax.set_yticks(range(len(hs)), [f"{h:g}" for h in hs])
        ax.set_xlabel("Tp [s]")
        ax.set_ylabel("Hs [m]")
        ax.set_title(f"waves {d:g}° off the bow")
    fig.colorbar(
        image, ax=axes[0].tolist(), label="utilisation\n(worst of roll, tension, footprint)"
    )
    fig.suptitle(
        f"Operability of the lift: roll ≤ {limits.max_roll_deg:g}°, tension ≤ "
        f"{limits.max_tension_kn:g} kN, footprint ≤ {limits.max_footprint_m:g} m"
    )
    return fig


def capability(stats, limits: Limits) -> list[dict]:
    """Per wind direction relative to the bow: the largest wind speed held, the largest of
    the grid's speeds at which every member at it and at every lower speed solved and kept
    its footprint within the limit (None where the lowest speed already fails), the lowest
    speed that failed (None if none did) and the worst footprint [m] at each speed."""
    rows = []
    for d in sorted(set(np.asarray(stats["wind_relative_deg"]).tolist())):
        at = np.asarray(stats["wind_relative_deg"]) == d
        held, failed, worst = None, None, []
        for u in sorted(set(np.asarray(stats["wind_speed"])[at].tolist())):
            sel = at & (np.asarray(stats["wind_speed"]) == u)
            footprint = np.asarray(stats["max_footprint_m"])[sel]
            worst.append(float(np.max(footprint)))
            ok = bool(np.all(stats["ok"][sel])) and worst[-1] <= limits.max_footprint_m
            if failed is None and ok:
                held = u
            elif failed is None:
                failed = u
        rows.append(
            {
                "wind_relative_deg": d,
                "largest_wind_held_m_s": held,
                "lowest_wind_lost_m_s": failed,
                "worst_footprint_m": worst,
            }
        )
    return rows


def format_capability(rows, limits: Limits) -> str:
    """The capability table as text."""
    lines = [
        f"DP capability: the largest wind held with the footprint <= "
        f"{limits.max_footprint_m:g} m (every seed and sea state of the grid)",
        f"{'wind from deg':>13s} {'held m/s':>9s} {'lost m/s':>9s}  worst footprint per speed m",
    ]
    for r in rows:
        held, lost = r["largest_wind_held_m_s"], r["lowest_wind_lost_m_s"]
        lines.append(
            f"{r['wind_relative_deg']:13.0f} {'-' if held is None else f'{held:.1f}':>9s} "
            f"{'-' if lost is None else f'{lost:.1f}':>9s}  "
            + " ".join(f"{x:.2f}" for x in r["worst_footprint_m"])
        )
    return "\n".join(lines)


def figure_capability(rows, speeds, limits: Limits):
    """The capability as a polar plot: the largest wind held against the direction it
    comes from relative to the bow (the bow up, starboard to the right), the grid's
    speeds as rings."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.6, 5.6), subplot_kw={"projection": "polar"})
    ax.set_theta_zero_location("N")
    ax.set_theta_direction(-1)
    angles = np.deg2rad([r["wind_relative_deg"] for r in rows])
    # A direction that holds none of the grid's winds is drawn at the centre, marked.
    none = np.array([r["largest_wind_held_m_s"] is None for r in rows])
    held = np.array([r["largest_wind_held_m_s"] or 0.0 for r in rows], dtype=float)
    order = np.argsort(angles)
    closed = np.concatenate([order, order[:1]])
    ax.plot(angles[closed], held[closed], "o-", color="tab:blue", label="largest wind held")
    ax.fill(angles[closed], held[closed], color="tab:blue", alpha=0.15)
    if np.any(none):
        ax.plot(
            angles[none],
            held[none],
            "x",
            color="tab:red",
            ms=10,
            mew=2,
            label="not held at the lowest speed",
        )
    ax.set_rticks([s for s in sorted(speeds) if s > 0])
    ax.set_rlim(0.0, max(speeds) * 1.05)
    ax.set_title(
        f"DP capability: mean wind at 10 m [m/s] held within {limits.max_footprint_m:g} m,\n"
        "by the direction it comes from relative to the bow"
    )
    fig.legend(loc="lower left", bbox_to_anchor=(0.01, 0.01), fontsize=8)
    return fig


def write_results(stats, info, rows, limits: Limits, out) -> list[pathlib.Path]:
    """members.csv and members.nc (one row per member: its sea state, statistics, steps,
    ok and reason), operability.csv, summary.json (info's figures at the top level, the
    limits and the units) and operability.png in `out`."""
    out = pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    n = len(stats["seed"])
    columns = {c: stats.get(c, np.full(n, _DEFAULTS.get(c))) for c in MEMBER_COLUMNS}
    paths = [
        out / "members.csv",
        out / "members.nc",
        out / "operability.csv",
        out / "summary.json",
        out / "operability.png",
    ]
    text = io.StringIO()
    writer = csv.writer(text, lineterminator="\n")
    writer.writerow(MEMBER_COLUMNS)
    # repr of each float (str of a Python float): the file holds every bit of it.
    writer.writerows([_cell(columns[c][i]) for c in MEMBER_COLUMNS] for i in range(n))
    paths[0].write_text(text.getvalue())
    members_dataset(stats, info).to_netcdf(paths[1], engine="h5netcdf")
    op_cols = list(rows[0])
    paths[2].write_text(
        "\n".join([",".join(op_cols)] + [",".join(str(r[c]) for c in op_cols) for r in rows]) + "\n"
    )
    units = {
        "seed": "",
        "hs": "m",
        "tp": "s",
        "relative_deg": "deg",
        "wind_speed": "m/s",
        "wind_relative_deg": "deg",
        "ok": "",
    }
    paths[3].write_text(dumps({**info, "limits": vars(limits), "units": {**units, **STATS}}))
    fig = figure_operability(rows, limits)
    fig.savefig(paths[4], dpi=110)
    speeds = sorted(set(np.asarray(stats["wind_speed"]).tolist()))
    if len(speeds) > 1:
        table = capability(stats, limits)
        keys = ("wind_relative_deg", "largest_wind_held_m_s", "lowest_wind_lost_m_s")
        lines = [",".join(keys)] + [
            ",".join("" if r[k] is None else str(r[k]) for k in keys) for r in table
        ]
        paths += [out / "capability.csv", out / "capability.png"]
        paths[-2].write_text("\n".join(lines) + "\n")
        figure_capability(table, speeds, limits).savefig(paths[-1], dpi=110)
    return paths


def _cell(value) -> str:
    """A table cell: a number as the repr of its Python value, which holds every bit."""
    return value if isinstance(value, str) else str(np.asarray(value).item())


def members_dataset(stats, info):
    """The members as an xarray Dataset along dimension `member`: the grid as
    coordinates, STATS, steps, ok, reason and (where known) each member's wall and
    compile seconds, with units; info's numbers as attributes."""
    import xarray as xr

    n = len(stats["seed"])
    units = {
        "hs": "m",
        "tp": "s",
        "relative_deg": "deg",
        "wind_speed": "m s-1",
        "wind_relative_deg": "deg",
        "wall_s": "s",
        "compile_s": "s",
    }
    units.update({k: STATS[k].rsplit("[", 1)[1].rstrip("]") for k in STATS})
    coords = {c: ("member", np.asarray(stats[c])) for c in GRID_COLUMNS}
    data = {}
    for name in (*STATS, "steps", "ok", "wall_s", "compile_s"):
        if name in stats:
            data[name] = ("member", np.asarray(stats[name]))
    data["reason"] = ("member", np.asarray(stats.get("reason", [""] * n), dtype=str))
    ds = xr.Dataset(data, coords={"member": np.arange(n), **coords})
    for name, unit in units.items():
        if name in ds:
            ds[name].attrs["units"] = unit
    for name, text in STATS.items():
        if name in ds:
            ds[name].attrs["long_name"] = text
    # NetCDF has no booleans: a flag is stored as 0 or 1.
    ds.attrs.update(
        {
            k: int(v) if isinstance(v, bool) else v
            for k, v in info.items()
            if isinstance(v, (int, float, str)) and v is not None
        }
    )
    return ds


def build_parser() -> argparse.ArgumentParser:
    """The parser of `vesselsim monte-carlo` (`tuning.commands`), as `python -m
    tuning.monte_carlo`."""
    return commands.MONTE_CARLO_COMMAND.parser("python -m tuning.monte_carlo")


def _lowering_arguments(args, horizon: float) -> tuple[float, float]:
    """--depth and --speed, checked (for a lowering, also that --horizon covers it)."""
    from vesselsim.winch import rating

    # The default drive's rated speed, read off the field (`rating`): the checks compile
    # nothing.
    top = rating("max_line_speed")
    depth = number("--depth", args.depth, low=DEPTH_MIN, high=DEPTH_MAX, unit="m")
    speed = number("--speed", args.speed, low=SPEED_MIN, high=top, unit="m/s")
    # From 5 m above the surface to the depth, and the reference's approach after it.
    needed = (depth + START_HEIGHT) / speed + 10.0
    if args.scenario == "lowering" and horizon < needed:
        raise ValueError(
            f"--horizon {horizon:g} s is too short for a lowering to {depth:g} m at "
            f"{speed:g} m/s: it needs at least {needed:.0f} s"
        )
    return depth, speed


def main(argv=None) -> int:
    """`python -m tuning.monte_carlo`: `run` of the parsed command line."""
    return commands.run_as(run, build_parser().parse_args(argv))


def run(args) -> int:
    """`vesselsim monte-carlo`: every option is checked before a model is built
    (ValueError naming the option), and --out claimed and checked before a cluster
    starts: a folder holding a study takes --resume (the same grid) or --overwrite (see
    the module docstring)."""
    seeds = commands.seeds("--seeds", args.seeds)
    hs, tp, _ = options.seas(args)
    relative = options.check_each("--relative", args.relative)
    wind_speed = options.wind_speeds(args)
    wind_relative = None
    if args.wind_relative is not None:
        wind_relative = [
            compass(v) for v in options.check_each("--wind-relative", args.wind_relative)
        ]
    members = len(seeds) * len(hs) * len(tp) * len(relative) * len(wind_speed)
    members *= 1 if wind_relative is None else len(wind_relative)
    if members > MEMBERS_MAX:
        raise ValueError(
            f"--seeds x --hs x --tp x --relative x --wind-speed x --wind-relative is {members} "
            f"members; at most {MEMBERS_MAX} are allowed"
        )
    options.check_sea_validity([(h, t) for h in hs for t in tp], args.force, commands.prog())
    horizon = options.horizon(args)
    settle = number("--settle", args.settle, low=0.0, high=horizon, high_open=True, unit="s")
    chunk = integer("--chunk", args.chunk, low=1, high=CHUNK_MAX)
    payload_mass, _ = options.load(args)
    workers, scheduler = options.cluster(args)
    limits = Limits(
        number("--max-roll", args.max_roll, low=ROLL_LIMIT_MIN, high=ROLL_LIMIT_MAX, unit="deg"),
        number(
            "--max-tension",
            args.max_tension,
            low=TENSION_LIMIT_MIN,
            high=TENSION_LIMIT_MAX,
            unit="kN",
        ),
        number(
            "--max-footprint",
            args.max_footprint,
            low=FOOTPRINT_LIMIT_MIN,
            high=FOOTPRINT_LIMIT_MAX,
            unit="m",
        ),
    )
    depth, speed = _lowering_arguments(args, horizon)
    if args.resume and args.overwrite:
        raise ValueError(
            "--resume and --overwrite do not go together: --resume goes on with the study "
            "in --out, --overwrite replaces it with a new one"
        )
    out = claim("--out", args.out)
    _refuse_another_study(out, args.resume, args.overwrite)
    grid = sea_grid(seeds, hs, tp, relative, wind_speed, wind_relative)
    lowering = None
    if args.scenario == "lowering":
        lowering = Lowering(depth, speed, start_height=START_HEIGHT, ahc=bool(args.ahc))
    scenario = reference_scenario(
        payload_mass=payload_mass,
        wetted=args.wetted,
        manoeuvre=False,
        solver=Solver(RTOL, RTOL, DT),
        lowering=lowering,
        wind=WindSpec(0.0, feedforward=bool(args.wind_feedforward)),
    )
    config = StudyConfig(scenario, horizon, settle, chunk, args.series, wind=has_wind(grid))
    store = MemberStore(out)
    done, mismatched = {}, []
    if args.resume:
        store.check_resumable("--resume", grid, config)
        done, mismatched = store.check_members(grid, config)
    # A new study in a folder that holds other outputs (or, --overwrite, a study) is
    # written beside it and replaces it whole: an interrupt leaves the folder as it was.
    staged = not args.resume and _holds_files(out)
    todo = len(grid["seed"]) - len(done)
    check_free_space("--out", out, study_bytes(config, todo, len(grid["seed"])))
    if args.resume:
        # The members to come are the folder's too, whatever its manifest listed.
        write_manifest(out, list(dict.fromkeys([*written_files(out), *STUDY_ENTRIES])))
    if mismatched:
        many = len(mismatched) != 1
        commands.warn(
            f"{len(mismatched)} member file{'s' if many else ''} in {store.members} did not "
            f"match {'their' if many else 'its'} check (edited, truncated, another study's, or "
            "written before member files carried one); computing "
            f"{'them' if many else 'it'} again"
        )
    study = _Study(args, grid, config, limits, workers, scheduler)
    if staged:
        with replaced_folder("--out", out) as tmp:
            stats, info, rows = study.run(MemberStore(tmp), resume=False)
            info["mismatched"] = 0
            write_results(stats, info, rows, limits, tmp)
    else:
        stats, info, rows = study.run(store, resume=args.resume, done=done)
        info["mismatched"] = len(mismatched)
        with replaced_folder("--out", out) as tmp:
            write_results(stats, info, rows, limits, tmp)
            # The member files stay with the results: a later --resume reads them.
            _link_study(out, tmp)
    names = [n for n in written_files(out) if not n.startswith(f"{MEMBERS_FOLDER}/")]
    files = [str(out / n) for n in names]
    count = len([p for p in MemberStore(out).member_files() if p.suffix == ".json"])
    print(f"wrote {', '.join(files)}; {count} member files in {out / MEMBERS_FOLDER}")
    return 0


# Free space a study needs, over-estimated: a small file takes a block of the file system.
MEMBER_FILE_BYTES = 4096  # a member's record (under 1 kB)
SERIES_FILE_BYTES = 16_384  # a member's series file besides its samples (its HDF5 frame)
RESULT_BYTES_PER_MEMBER = 1024  # its rows of members.csv and members.nc
RESULT_BYTES = 4 * 2**20  # the figures, operability.csv, capability.csv and summary.json


def study_bytes(config: StudyConfig, todo: int, members: int) -> int:
    """The bytes a study writes: `todo` member files (and their series files, if it keeps
    them) and the results of all its `members`."""
    per_member = MEMBER_FILE_BYTES
    if config.series:
        samples = int(config.horizon / config.dt) + 1
        per_member += SERIES_FILE_BYTES + 8 * samples * (len(SERIES) + 1)
    return todo * per_member + members * RESULT_BYTES_PER_MEMBER + RESULT_BYTES


def _holds_files(folder: pathlib.Path) -> bool:
    """Whether `folder` holds any file but its manifest (its lock file lies beside it)."""
    if not folder.is_dir():
        return False
    return any(p.name != MANIFEST for p in folder.rglob("*") if not p.is_dir())


def _refuse_another_study(out: pathlib.Path, resume: bool, overwrite: bool) -> None:
    """ValueError naming --out where it holds a study and the run would start another
    one there without --overwrite: no study mixes with or loses another."""
    store = MemberStore(out)
    if resume or overwrite or not store.holds_study():
        return
    raise ValueError(
        f"--out {str(out)!r} holds {store.describe()}; give --resume to go on with it "
        "(same grid), --overwrite to replace it, or another folder"
    )


def _link_study(folder: pathlib.Path, into: pathlib.Path) -> None:
    """The study of `folder` (study.json, the member files) into the folder `into`, as
    hard links where the file system has them (no copy of a large study), else copies;
    a killed write's temporaries are left out."""
    shutil.copy2(folder / STUDY_FILE, into / STUDY_FILE)
    if not (folder / MEMBERS_FOLDER).is_dir():  # every member lost to the cluster
        return
    shutil.copytree(
        folder / MEMBERS_FOLDER,
        into / MEMBERS_FOLDER,
        dirs_exist_ok=True,
        ignore=shutil.ignore_patterns("*.partial"),
        copy_function=_link_or_copy,
    )


def _link_or_copy(source, target) -> None:
    try:
        os.link(source, target)
    except OSError:  # no hard links here (another file system, a FAT volume)
        shutil.copy2(source, target)


@dataclass(frozen=True)
class _Study:
    """What `run` runs: the grid of the command line's study and how to report it."""

    args: argparse.Namespace
    grid: dict
    config: StudyConfig
    limits: Limits
    workers: int | None
    scheduler: str | None

    def run(self, store: MemberStore, resume: bool, done: dict | None = None):
        """(stats, info, operability rows) of the study, its members in `store`, on the
        command line's cluster; prints its tables and figures."""
        with cluster_client(self.workers, self.scheduler, enable_compilation_cache()) as client:
            self.announce(client)
            stats, info = run_study(client, self.grid, self.config, store, resume, done=done)
        rows = operability(stats, self.limits)
        self.report(stats, info, rows)
        return stats, info, rows

    def announce(self, client) -> None:
        """The study's first line: its size and where it runs."""
        args, config = self.args, self.config
        where = self.scheduler or "a local cluster"
        n = 1 if client is None else worker_count(client)
        print(
            f"monte carlo: {len(self.grid['seed'])} sea states x {config.horizon:g} s "
            f"({args.scenario}) on {where} of {n} worker{'s' if n != 1 else ''}, "
            f"{config.chunk} member{'s' if config.chunk > 1 else ''} a task, waves on the "
            f"{args.wetted}"
        )

    def report(self, stats, info, rows) -> None:
        """The operability (and capability) tables, the run's figures, and a warning for
        the members that failed."""
        print(format_operability(rows, self.limits))
        if len(set(np.asarray(stats["wind_speed"]).tolist())) > 1:
            print(format_capability(capability(stats, self.limits), self.limits))
        rate = info["aggregate_real_time_factor"]
        print(
            f"aggregate real-time factor {'-' if rate is None else f'{rate:.1f}'} "
            f"({info['computed']} members computed, {info['resumed']} resumed, on "
            f"{info['workers']} worker{'s' if info['workers'] != 1 else ''}); "
            f"start-up {info['startup_time_s']:.1f} s (compile "
            f"{info['compile_time_s']:.1f} s), then {info['wall_time_s']:.1f} s for the "
            f"members; jax {info['jax']} on {info['backend']}"
        )
        if info["failed"]:
            reasons = sorted(set(stats["reason"][~stats["ok"]]))
            failed = info["failed"]
            commands.warn(
                f"{failed} member{'s' if failed != 1 else ''} failed ({'; '.join(reasons)}); "
                f"{'their sea states count' if failed != 1 else 'its sea state counts'} as not "
                "operable"
            )


if __name__ == "__main__":
    sys.exit(run_command("python -m tuning.monte_carlo", main, interrupt=True))
