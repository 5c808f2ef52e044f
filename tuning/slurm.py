"""A Dask cluster on Slurm (`dask_jobqueue.SLURMCluster`) for the batched workflows.

It submits `--jobs` batch jobs, each one Dask worker of one thread on one CPU (the
members' solves are single-threaded; one worker a CPU is what the local cluster does
too), prints the scheduler's address, and keeps the scheduler up until interrupted. The
workflows then run on it with `--scheduler ADDRESS`:

    vesselsim slurm --jobs 32 --queue normal --account myproject &
    vesselsim monte-carlo --scheduler tcp://10.1.2.3:8786 --out results/mc

`--dry-run` prints the job script it would submit and exits: check it before the first
real run. Each job activates the virtual environment of `--venv` (this one by default),
which must be on a file system the compute nodes see.

Run: vesselsim slurm --help
"""

from __future__ import annotations

import argparse
import pathlib
import sys
import time

from vesselsim.user_input import integer, number, run_command

from .commands import SLURM_COMMAND
from .commands import SLURM_JOBS_MAX as JOBS_MAX
from .commands import SLURM_MEMORY_GB_RANGE as MEMORY_GB_RANGE
from .commands import SLURM_WALLTIME as WALLTIME

SCHEDULER_PORT = 8786


def slurm_settings(
    queue: str | None = None,
    account: str | None = None,
    memory_gb: float = 4.0,
    walltime: str = WALLTIME,
    venv: str | None = None,
) -> dict:
    """The keyword arguments of `dask_jobqueue.SLURMCluster` for one single-threaded
    worker per job on one CPU, in the environment of `venv`."""
    venv = str(pathlib.Path(sys.prefix) if venv is None else pathlib.Path(venv))
    return {
        "queue": queue,
        "account": account,
        # One worker process of one thread a job (a member's solve is single-threaded);
        # dask-jobqueue turns these into --cpus-per-task=1 and the worker's --nthreads 1.
        "cores": 1,
        "processes": 1,
        "memory": f"{memory_gb:g}GB",
        "walltime": walltime,
        "job_script_prologue": [
            f"source {venv}/bin/activate",
            "export OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1",
            # Programs without equinox's host callbacks, so a worker can keep them in a
            # compilation cache (`vesselsim.programs`).
            "export EQX_ON_ERROR=nan",
        ],
        "scheduler_options": {"port": SCHEDULER_PORT},
    }


def build_parser() -> argparse.ArgumentParser:
    """The parser of `vesselsim slurm` (`tuning.commands`), as `python -m tuning.slurm`."""
    return SLURM_COMMAND.parser("python -m tuning.slurm")


def main(argv=None) -> int:
    return run(build_parser().parse_args(argv))


def run(args) -> int:
    """`vesselsim slurm`: the options checked, then the cluster (or, --dry-run, its job
    script)."""
    jobs = integer("--jobs", args.jobs, low=1, high=JOBS_MAX)
    memory = number("--memory-gb", args.memory_gb, low=MEMORY_GB_RANGE[0], high=MEMORY_GB_RANGE[1])
    parts = args.walltime.split(":")
    if len(parts) != 3 or not all(p.isdigit() for p in parts):
        raise ValueError(f"--walltime must be HH:MM:SS, got {args.walltime!r}")
    from dask_jobqueue import SLURMCluster

    settings = slurm_settings(args.queue, args.account, memory, args.walltime, args.venv)
    cluster = SLURMCluster(**settings)
    if args.dry_run:
        print(cluster.job_script())
        cluster.close()
        return 0
    cluster.scale(jobs=jobs)
    print(f"slurm: {jobs} jobs submitted; scheduler at {cluster.scheduler_address}", flush=True)
    print(f"  run e.g.: vesselsim monte-carlo --scheduler {cluster.scheduler_address}")
    try:
        while True:
            time.sleep(60)
    finally:
        cluster.close()


if __name__ == "__main__":
    sys.exit(run_command("slurm", main, interrupt=True))
