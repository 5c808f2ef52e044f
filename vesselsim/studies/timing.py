"""The studies' one timer of a chunked solve: its compile time apart from its stepping.

`timed_chunks` runs `solve(state, ts_chunk)` over equal chunks of the save times
(`vesselsim.simulate.run_in_chunks`: equal chunks share one compilation). The compile is
timed on its own first: the same program over one chunk's times shrunk a millionfold
(the same shapes; a tiny step a save interval), so every chunk after it is stepping
only, whichever phase of the run it holds. A program that an earlier solve (or the
persistent cache) already compiled shows the short time of that tiny solve.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass

import jax
import numpy as np

from ..simulate import chunk_count, run_in_chunks
from ..system import ClosedLoopRun

#: The save times of the compile's own solve are one chunk's, scaled by this.
COMPILE_TIME_SCALE = 1e-6


@dataclass
class TimedRun:
    """A chunked solve's run (NumPy leaves, leading axis time) and its times [s]:
    compile (the program's compile and first call), stepping (the chunks' solves) and
    wall (both, and the checks between chunks)."""

    run: ClosedLoopRun
    compile_time_s: float
    stepping_time_s: float
    wall_time_s: float


def timed_chunks(
    solve,
    state,
    ts,
    *,
    most: int,
    least_length: int = 1,
    progress: bool = False,
    label: str = "the solve",
) -> TimedRun:
    """`solve(state, chunk)` over the equal chunks of `ts` (`chunk_count(len(ts) − 1,
    most, least_length)` of them), its compile timed apart (see the module docstring).

    The state is committed to the device first, as every later chunk's state is (a
    chunk's output): an exported program recompiles for a leaf whose placement changes
    between calls. With `progress`, a line names `label` while it compiles and a bar
    shows the simulated time.
    """
    tick = time.perf_counter()
    state = jax.device_put(state, jax.devices()[0])
    count = chunk_count(ts.shape[0] - 1, most, least_length)
    length = (ts.shape[0] - 1) // count
    if progress:
        print(f"compiling {label} …", file=sys.stderr, flush=True)
    jax.block_until_ready(solve(state, ts[: length + 1] * COMPILE_TIME_SCALE))
    compile_time = time.perf_counter() - tick
    times = []
    run = run_in_chunks(
        solve, state, ts, progress=progress, most=count, least_length=length, timings=times
    )
    run = jax.tree_util.tree_map(np.asarray, run)
    return TimedRun(run, compile_time, float(sum(times)), time.perf_counter() - tick)
