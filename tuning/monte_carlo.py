"""Batched Monte Carlo of a lift in many sea states, and its operability table.

Every member is the loaded reference vessel (full model: vessel, waves, DP, crane drives,
the lumped wire and the submerged payload) keeping station at the case study's start pose
in one sea state. Sea states are the grid seeds × Hs × Tp × wave direction relative to
the heading. Members run as one `vmap` of one IMEX solve per chunk of `chunk` members.
Statistics are taken after a `settle` time, while the start transient dies out:

- roll: max |φ| [deg] (static heel from the load included);
- top tension: max and 95th percentile [kN];
- DP footprint: max and 95th percentile of the horizontal distance to the set-point [m];
- energy: thruster energy over the window [kWh].

A sea state (Hs, Tp, direction) is **operable** when every seed stays inside the limits
(max roll, max tension, max footprint): a lift goes ahead only if it is safe in all the
wave trains sampled for that weather.

Run: python -m tuning.monte_carlo --out results/monte-carlo  (--help for the grid)
"""

from __future__ import annotations

import argparse
import itertools
import json
import pathlib
import sys
import time
from dataclasses import dataclass

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from vesselsim.control.crane import default_crane_controller
from vesselsim.reference import (
    WETTED,
    default_dp_controller,
    reference_environment,
    reference_model,
    reference_wire,
)
from vesselsim.simulate import canonical, default_solver, solve_closed_loop
from vesselsim.system import initial_closed_loop_state
from vesselsim.user_input import (
    ArgumentParser,
    check_replaceable,
    integer,
    number,
    replaced_folder,
    run_command,
    written_files,
)
from vesselsim.wire import PayloadParams

from .scenarios import (
    HORIZON_MAX,
    add_payload_argument,
    payload_argument,
    seeds_argument,
)

# The options' ranges: generous for real use, they refuse what no lift or run could be.
HS_RANGE = (0.0, 20.0)  # m: significant wave height
TP_RANGE = (2.0, 30.0)  # s: peak period
RELATIVE_MAX = 360.0  # deg: wave direction relative to the bow, either sense
CHUNK_MAX = 4096  # members per batched solve
MEMBERS_MAX = 100_000  # sea states (seeds x Hs x Tp x directions) in one run
ROLL_LIMIT_MAX = 90.0  # deg
TENSION_LIMIT_MAX = 1e5  # kN
FOOTPRINT_LIMIT_MAX = 1e3  # m

STATS = {
    "max_roll_deg": "max |roll| [deg]",
    "max_tension_kn": "max top tension [kN]",
    "p95_tension_kn": "95th percentile top tension [kN]",
    "max_footprint_m": "max horizontal distance to the set-point [m]",
    "p95_footprint_m": "95th percentile horizontal distance to the set-point [m]",
    "energy_kwh": "thruster energy over the window [kWh]",
}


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


def sea_grid(seeds=(0, 1), hs=(1.0, 2.0), tp=(6.0, 8.0, 10.0), relative_deg=(0.0, 45.0, 90.0)):
    """All combinations, as a dict of (B,) arrays: seed, hs [m], tp [s], relative_deg
    (waves from, relative to the bow [deg]: 0 head seas, 90 beam seas)."""
    seeds = [int(s) for s in np.atleast_1d(seeds)]
    values = {"hs": hs, "tp": tp, "relative_deg": relative_deg}
    values = {k: [float(x) for x in np.atleast_1d(v)] for k, v in values.items()}
    if any(h < 0 or not np.isfinite(h) for h in values["hs"]):
        raise ValueError(f"hs must be >= 0 m, got {values['hs']}")
    if any(t < 2.0 or not np.isfinite(t) for t in values["tp"]):
        raise ValueError(f"tp must be >= 2 s, got {values['tp']}")
    if len(seeds) == 0 or len(set(seeds)) != len(seeds):
        raise ValueError(f"seeds must be distinct and at least one, got {seeds}")
    rows = list(itertools.product(seeds, values["hs"], values["tp"], values["relative_deg"]))
    cols = np.array(rows, dtype=float).T
    return {"seed": cols[0].astype(int), "hs": cols[1], "tp": cols[2], "relative_deg": cols[3]}


def _setup(payload: PayloadParams | None = None, wetted: str = "bottom"):
    """The loaded case of the case study with `payload` (default: the reference 100 t),
    the waves on the `wetted` surface (`vesselsim.reference.WETTED`)."""
    model = reference_model(wire=reference_wire(payload=payload), wetted=wetted)
    ctrl = default_dp_controller()
    q0 = initial_closed_loop_state(
        reference_model(wire=reference_wire(attached=0.0, payload=payload), wetted=wetted), ctrl
    ).q
    crane = default_crane_controller(model.multibody, q0[6:])
    state0 = initial_closed_loop_state(model, ctrl, None, crane)
    return model, ctrl, crane, state0


def _environments(grid, heading_rad):
    envs = [
        reference_environment(int(s), h, t, float(np.rad2deg(heading_rad)) + r)
        for s, h, t, r in zip(
            grid["seed"], grid["hs"], grid["tp"], grid["relative_deg"], strict=True
        )
    ]
    return jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *envs)


@eqx.filter_jit
def _batch_stats(model, envs, ctrl, state0, crane, ts, settle, solver, rtol):
    """Window statistics (see STATS) of each member, and its ok flag, all (B,)."""

    def one(env):
        run = solve_closed_loop(
            model, env, ctrl, state0, ts, crane, solver=solver, rtol=rtol, atol=rtol
        )
        keep = ts >= settle
        roll = jnp.rad2deg(jnp.abs(run.state.q[:, 3]))
        tension = run.signals.tension[:, 0] / 1e3
        offset = run.state.q[:, 0:2] - ctrl.start[None, 0:2]
        footprint = jnp.sqrt(jnp.sum(offset**2, axis=1))
        # Percentiles over the window: move the samples before `settle` to -inf.
        low = jnp.where(keep, 0.0, -jnp.inf)
        i0 = jnp.argmax(keep)  # the first sample of the window
        stats = {
            "max_roll_deg": jnp.max(jnp.where(keep, roll, 0.0)),
            "max_tension_kn": jnp.max(jnp.where(keep, tension, 0.0)),
            "p95_tension_kn": _window_percentile(tension + low, keep, 95.0),
            "max_footprint_m": jnp.max(jnp.where(keep, footprint, 0.0)),
            "p95_footprint_m": _window_percentile(footprint + low, keep, 95.0),
            "energy_kwh": (run.state.energy[-1] - run.state.energy[i0]) / 3.6e6,
        }
        ok = (run.result == diffrax.RESULTS.successful) & jnp.all(jnp.isfinite(run.state.q))
        return stats, ok, run.num_steps

    return jax.vmap(one)(envs)


def _window_percentile(x, keep, p):
    """p-th percentile of x over the samples where keep (the others are -inf)."""
    n = jnp.sum(keep)
    ordered = jnp.sort(x)
    # The window's samples sit at the end of the sorted array.
    start = x.shape[0] - n
    pos = start + (p / 100.0) * (n - 1)
    lo = jnp.floor(pos).astype(int)
    hi = jnp.minimum(lo + 1, x.shape[0] - 1)
    frac = pos - lo
    return ordered[lo] * (1.0 - frac) + ordered[hi] * frac


def run_monte_carlo(
    grid,
    horizon: float = 300.0,
    settle: float = 100.0,
    dt: float = 0.5,
    chunk: int = 64,
    rtol: float = 1e-4,
    progress: bool = True,
    payload: PayloadParams | None = None,
    wetted: str = "bottom",
):
    """Simulate every member of `grid` (from `sea_grid`) in vmap chunks of `chunk`, with
    `payload` on the wire (default: `reference_payload()`, 100 t) and the waves on the
    `wetted` surface ("bottom", the paper's, or "hull", the whole wetted box).

    Returns (stats, info): stats a dict of (B,) arrays (STATS, plus the grid columns and
    "ok"), info the timings: wall and compile time [s], aggregate and single-run
    real-time factors, steps.
    """
    size = len(grid["seed"])
    if not horizon > settle >= 0:
        raise ValueError(f"need horizon > settle >= 0 s, got horizon {horizon}, settle {settle}")
    if not (isinstance(chunk, int) and chunk >= 1):
        raise ValueError(f"chunk must be an integer >= 1, got {chunk!r}")
    if wetted not in WETTED:
        raise ValueError(f"wetted must be one of {list(WETTED)}, got {wetted!r}")
    model, ctrl, crane, state0 = _setup(payload, wetted)
    heading = float(ctrl.start[2])
    solver = default_solver(model, rtol)
    ts = jnp.arange(0.0, horizon + dt / 2, dt)
    chunk = min(chunk, size)
    args = canonical((model, ctrl, state0, crane))
    pieces, steps, times = [], [], []
    compile_s = 0.0
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=size, unit="sea state", desc="monte carlo")
    start = time.perf_counter()
    for first in range(0, size, chunk):
        part = {k: v[first : first + chunk] for k, v in grid.items()}
        n = len(part["seed"])
        if n < chunk:  # pad the last chunk to the compiled size
            part = {k: np.concatenate([v, np.repeat(v[-1:], chunk - n)]) for k, v in part.items()}
        envs = _environments(part, heading)
        tick = time.perf_counter()
        compiled_before = _compile_seconds[0]
        m, c, s0, cr = args
        stats, ok, nsteps = jax.block_until_ready(
            _batch_stats(m, envs, c, s0, cr, ts, settle, solver, rtol)
        )
        times.append(time.perf_counter() - tick)
        compile_s += _compile_seconds[0] - compiled_before
        stats = {k: np.asarray(v)[:n] for k, v in stats.items()}
        stats["ok"] = np.asarray(ok)[:n]
        pieces.append(stats)
        steps.append(np.asarray(nsteps)[:n])
        if bar is not None:
            bar.update(n)
    if bar is not None:
        bar.close()
    wall = time.perf_counter() - start
    out = {k: np.concatenate([p[k] for p in pieces]) for k in pieces[0]}
    out.update({k: np.asarray(v) for k, v in grid.items()})
    info = {
        "wall_time_s": wall,
        "solve_time_s": float(np.sum(times)),
        "compile_time_s": compile_s,  # JAX tracing and compiling inside the solve calls
        "chunk": chunk,
        "members": size,
        "horizon_s": horizon,
        "wetted": wetted,
    }
    info["steps_max"] = int(np.max(np.concatenate(steps)))
    return out, info


_COMPILE_EVENTS = (
    "/jax/core/compile/jaxpr_trace_duration",
    "/jax/core/compile/jaxpr_to_mlir_module_duration",
    "/jax/core/compile/backend_compile_duration",
)
_compile_seconds = [0.0]


def _count_compile(event, duration, **_):
    if event in _COMPILE_EVENTS:
        _compile_seconds[0] += duration


jax.monitoring.register_event_duration_secs_listener(_count_compile)


def measure_real_time_factors(
    grid,
    horizon=300.0,
    settle=100.0,
    chunk=64,
    rtol=1e-4,
    payload: PayloadParams | None = None,
    wetted: str = "bottom",
):
    """One member alone, then the whole grid in chunks; returns (stats, info) with the
    single-run and aggregate real-time factors (simulated s per wall s, compile time
    excluded) and the compile time [s], read from JAX's tracing and compile events."""
    one = {k: v[:1] for k, v in grid.items()}
    options = dict(rtol=rtol, payload=payload, wetted=wetted)
    _, single = run_monte_carlo(one, horizon, settle, chunk=1, progress=False, **options)
    stats, info = run_monte_carlo(grid, horizon, settle, chunk=chunk, **options)
    run = info["solve_time_s"] - info["compile_time_s"]
    single_run = single["solve_time_s"] - single["compile_time_s"]
    info["single_run_real_time_factor"] = horizon / single_run
    info["aggregate_real_time_factor"] = len(grid["seed"]) * horizon / run
    info["single_run_compile_time_s"] = single["compile_time_s"]
    return stats, info


def operability(stats, limits: Limits):
    """Per sea state (Hs, Tp, direction): the worst seed's figures and whether every seed
    is inside the limits. Returns a list of dict rows."""
    keys = sorted(
        {(h, t, r) for h, t, r in zip(stats["hs"], stats["tp"], stats["relative_deg"], strict=True)}
    )
    rows = []
    for h, t, r in keys:
        sel = (stats["hs"] == h) & (stats["tp"] == t) & (stats["relative_deg"] == r)
        worst = {
            "max_roll_deg": float(np.max(stats["max_roll_deg"][sel])),
            "max_tension_kn": float(np.max(stats["max_tension_kn"][sel])),
            "max_footprint_m": float(np.max(stats["max_footprint_m"][sel])),
        }
        inside = (
            worst["max_roll_deg"] <= limits.max_roll_deg
            and worst["max_tension_kn"] <= limits.max_tension_kn
            and worst["max_footprint_m"] <= limits.max_footprint_m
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
        f" footprint <= {limits.max_footprint_m:g} m (worst of the seeds)\n"
        f"{'Hs m':>5s} {'Tp s':>5s} {'dir deg':>7s} {'roll deg':>8s} {'T kN':>7s} "
        f"{'foot m':>7s} {'util':>5s}  operable"
    )
    lines = [head]
    for r in rows:
        lines.append(
            f"{r['hs']:5.2f} {r['tp']:5.1f} {r['relative_deg']:7.0f} {r['max_roll_deg']:8.2f} "
            f"{r['max_tension_kn']:7.1f} {r['max_footprint_m']:7.2f} {r['utilisation']:5.2f}  "
            f"{'yes' if r['operable'] else 'NO'}"
        )
    return "\n".join(lines)


def figure_operability(rows, limits: Limits):
    """Heat-map per wave direction: utilisation (worst ratio to a limit) over Hs × Tp;
    cells above 1 are not operable and are hatched."""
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
        grid = np.full((len(hs), len(tp)), np.nan)
        for r in rows:
            if r["relative_deg"] == d:
                grid[hs.index(r["hs"]), tp.index(r["tp"])] = r["utilisation"]
        image = ax.imshow(grid, origin="lower", cmap="RdYlGn_r", vmin=0.0, vmax=2.0, aspect="auto")
        for i in range(len(hs)):
            for j in range(len(tp)):
                value = grid[i, j]
                ax.text(
                    j,
                    i,
                    f"{value:.2f}" + ("" if value <= 1 else "\nNO"),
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


def write_results(stats, info, rows, limits: Limits, out) -> list[pathlib.Path]:
    """members.csv (one row per sea state and seed), operability.csv, summary.json and
    operability.png in `out`."""
    out = pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    columns = ["seed", "hs", "tp", "relative_deg", *STATS, "ok"]
    units = {"seed": "", "hs": "m", "tp": "s", "relative_deg": "deg", "ok": ""}
    header = ",".join(f"{c}" for c in columns)
    lines = [header] + [
        ",".join(str(np.asarray(stats[c])[i].item()) for c in columns)
        for i in range(len(stats["seed"]))
    ]
    paths = [
        out / "members.csv",
        out / "operability.csv",
        out / "summary.json",
        out / "operability.png",
    ]
    paths[0].write_text("\n".join(lines) + "\n")
    op_cols = list(rows[0])
    paths[1].write_text(
        "\n".join([",".join(op_cols)] + [",".join(str(r[c]) for c in op_cols) for r in rows]) + "\n"
    )
    paths[2].write_text(
        json.dumps({"info": info, "limits": vars(limits), "units": {**units, **STATS}}, indent=2)
        + "\n"
    )
    fig = figure_operability(rows, limits)
    fig.savefig(paths[3], dpi=110)
    return paths


def build_parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(
        prog="python -m tuning.monte_carlo",
        description="Batched Monte Carlo of the loaded lift over sea states, with the "
        "operability table and heat-map.",
    )
    parser.add_argument(
        "--seeds", type=int, nargs="+", default=[0, 1, 2, 3], help="sea-state seeds, distinct"
    )
    parser.add_argument(
        "--hs",
        type=float,
        nargs="+",
        default=[1.0, 2.0],
        help=f"significant wave heights [m], in [{HS_RANGE[0]:g}, {HS_RANGE[1]:g}]",
    )
    parser.add_argument(
        "--tp",
        type=float,
        nargs="+",
        default=[6.0, 8.0, 10.0, 12.0],
        help=f"peak periods [s], in [{TP_RANGE[0]:g}, {TP_RANGE[1]:g}]",
    )
    parser.add_argument(
        "--relative",
        type=float,
        nargs="+",
        default=[0.0, 90.0],
        help=f"wave direction relative to the bow [deg], in [-{RELATIVE_MAX:g}, {RELATIVE_MAX:g}]",
    )
    parser.add_argument(
        "--horizon",
        type=float,
        default=300.0,
        help=f"simulated time [s], in (0, {HORIZON_MAX:g}]",
    )
    parser.add_argument(
        "--settle",
        type=float,
        default=100.0,
        help="start transient left out of the statistics [s], >= 0 and < --horizon",
    )
    parser.add_argument(
        "--chunk", type=int, default=64, help=f"members per batched solve, in [1, {CHUNK_MAX}]"
    )
    add_payload_argument(parser)
    parser.add_argument(
        "--wetted",
        choices=WETTED,
        default="bottom",
        help="where the wave pressure acts: bottom (the paper's, default) or hull (the "
        "whole wetted box)",
    )
    parser.add_argument(
        "--max-roll", type=float, default=3.0, help=f"limit [deg], in (0, {ROLL_LIMIT_MAX:g}]"
    )
    parser.add_argument(
        "--max-tension",
        type=float,
        default=1000.0,
        help=f"limit [kN], in (0, {TENSION_LIMIT_MAX:g}]",
    )
    parser.add_argument(
        "--max-footprint",
        type=float,
        default=2.0,
        help=f"limit [m], in (0, {FOOTPRINT_LIMIT_MAX:g}]",
    )
    parser.add_argument(
        "--out",
        default="results/monte-carlo",
        help="output folder: new, empty, or one an earlier run wrote (its files are replaced)",
    )
    return parser


def _values(name: str, values, low: float, high: float, unit: str) -> list[float]:
    return [number(name, v, low=low, high=high, unit=unit) for v in values]


def main(argv=None) -> int:
    """The command line; every argument is checked before a model is built (ValueError
    naming the option)."""
    args = build_parser().parse_args(argv)
    seeds = seeds_argument("--seeds", args.seeds)
    hs = _values("--hs", args.hs, *HS_RANGE, "m")
    tp = _values("--tp", args.tp, *TP_RANGE, "s")
    relative = _values("--relative", args.relative, -RELATIVE_MAX, RELATIVE_MAX, "deg")
    members = len(seeds) * len(hs) * len(tp) * len(relative)
    if members > MEMBERS_MAX:
        raise ValueError(
            f"--seeds x --hs x --tp x --relative is {members} sea states; at most "
            f"{MEMBERS_MAX} are allowed"
        )
    horizon = number("--horizon", args.horizon, low=0.0, low_open=True, high=HORIZON_MAX, unit="s")
    settle = number("--settle", args.settle, low=0.0, high=horizon, high_open=True, unit="s")
    chunk = integer("--chunk", args.chunk, low=1, high=CHUNK_MAX)
    payload = payload_argument(args)
    limits = Limits(
        number(
            "--max-roll", args.max_roll, low=0.0, low_open=True, high=ROLL_LIMIT_MAX, unit="deg"
        ),
        number(
            "--max-tension",
            args.max_tension,
            low=0.0,
            low_open=True,
            high=TENSION_LIMIT_MAX,
            unit="kN",
        ),
        number(
            "--max-footprint",
            args.max_footprint,
            low=0.0,
            low_open=True,
            high=FOOTPRINT_LIMIT_MAX,
            unit="m",
        ),
    )
    out = check_replaceable("--out", args.out)
    grid = sea_grid(seeds, hs, tp, relative)
    print(
        f"monte carlo: {len(grid['seed'])} sea states x {horizon:g} s, "
        f"chunks of {min(chunk, len(grid['seed']))}, waves on the {args.wetted}"
    )
    stats, info = measure_real_time_factors(
        grid, horizon, settle, chunk, payload=payload, wetted=args.wetted
    )
    rows = operability(stats, limits)
    print(format_operability(rows, limits))
    print(
        f"aggregate real-time factor {info['aggregate_real_time_factor']:.1f} "
        f"({info['members']} members in one batch of {info['chunk']}), single run "
        f"{info['single_run_real_time_factor']:.1f}; compile {info['compile_time_s']:.0f} s; "
        f"jax {jax.__version__} on {jax.default_backend()}"
    )
    failed = int(np.sum(~stats["ok"]))
    if failed:
        print(
            f"monte carlo: {failed} members failed to solve; their sea states count as "
            "not operable",
            file=sys.stderr,
        )
    with replaced_folder("--out", out) as tmp:
        write_results(stats, info, rows, limits, tmp)
    print(f"wrote {', '.join(str(out / name) for name in written_files(out))}")
    return 0


if __name__ == "__main__":
    sys.exit(run_command("monte_carlo", main, interrupt=True))
