"""A Dask cluster on Slurm (`dask_jobqueue.SLURMCluster`) for the batched workflows.

It submits `--jobs` batch jobs, each one Dask worker of one thread on one CPU (the
members' solves are single-threaded; one worker a CPU is what the local cluster does
too), prints the scheduler's address, and keeps the scheduler up until interrupted. The
workflows then run on it with `--scheduler ADDRESS`:

    vesselsim slurm --jobs 32 --queue normal --account myproject &
    vesselsim monte-carlo --scheduler tcp://10.1.2.3:8786 --out results/mc

`--dry-run` prints the job script it would submit and exits: check it before the first
real run. Each job activates the virtual environment of `--venv` (this one by default)
and runs its `bin/python`; it must be on a file system the compute nodes see, and a
`--venv` given is checked for `bin/activate` and `bin/python` before any job is made.

Run: vesselsim slurm --help
"""

from __future__ import annotations

import argparse
import os
import pathlib
import re
import shlex
import sys
import time

from vesselsim.user_input import integer, number, run_command

from .commands import SLURM_COMMAND, run_as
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
    worker per job on one CPU, in the environment of `venv` (its `bin/python` the
    worker's; None: this process's environment and Python)."""
    given = venv is not None
    venv = str(pathlib.Path(sys.prefix) if venv is None else pathlib.Path(venv))
    python = {"python": shlex.quote(f"{venv}/bin/python")} if given else {}
    return {
        **python,
        "queue": queue,
        "account": account,
        # One worker process of one thread a job (a member's solve is single-threaded);
        # dask-jobqueue turns these into --cpus-per-task=1 and the worker's --nthreads 1.
        "cores": 1,
        "processes": 1,
        "memory": f"{memory_gb:g}GB",
        "walltime": walltime,
        "job_script_prologue": [
            f"source {shlex.quote(f'{venv}/bin/activate')}",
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


def check_venv(name: str, venv) -> str:
    """The virtual environment folder `venv` (given as option `name`), holding the
    `bin/activate` a job sources and the `bin/python` it runs; ValueError naming `name`
    otherwise."""
    folder = pathlib.Path(venv)
    if not folder.is_dir():
        what = "is not a folder" if folder.exists() else "does not exist"
        raise ValueError(f"{name} {str(folder)!r} {what}; give a virtual environment's folder")
    for needed in ("bin/activate", "bin/python"):
        if not (folder / needed).is_file():
            raise ValueError(
                f"{name} {str(folder)!r} has no {needed}: not a virtual environment (make one "
                "with python -m venv)"
            )
    if not os.access(folder / "bin/python", os.X_OK):
        raise ValueError(f"{name} {str(folder)!r}: its bin/python cannot be run")
    return str(folder)


#: What a Slurm partition or account name may hold: they go into the job script's
#: `#SBATCH` lines, where a space, a quote or a newline would change the script itself.
SLURM_NAME = re.compile(r"^[A-Za-z0-9_.+-]{1,64}$")


def check_slurm_name(name: str, value: str | None) -> str | None:
    """A partition or account name (None: Slurm's default); ValueError naming `name`."""
    if value is not None and not SLURM_NAME.match(value):
        raise ValueError(
            f"{name} must be a Slurm name (1-64 letters, digits, '_', '.', '+' or '-'), "
            f"got {value!r}"
        )
    return value


def main(argv=None) -> int:
    """`python -m tuning.slurm`: `run` of the parsed command line."""
    return run_as(run, build_parser().parse_args(argv))


def run(args) -> int:
    """`vesselsim slurm`: the options checked, then the cluster (or, --dry-run, its job
    script)."""
    jobs = integer("--jobs", args.jobs, low=1, high=JOBS_MAX)
    memory = number("--memory-gb", args.memory_gb, low=MEMORY_GB_RANGE[0], high=MEMORY_GB_RANGE[1])
    parts = args.walltime.split(":")
    if len(parts) != 3 or not all(p.isdigit() for p in parts):
        raise ValueError(f"--walltime must be HH:MM:SS, got {args.walltime!r}")
    venv = None if args.venv is None else check_venv("--venv", args.venv)
    queue = check_slurm_name("--queue", args.queue)
    account = check_slurm_name("--account", args.account)
    from dask_jobqueue import SLURMCluster

    settings = slurm_settings(queue, account, memory, args.walltime, venv)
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
    sys.exit(run_command("python -m tuning.slurm", main, interrupt=True))
