"""The Dask cluster the batched workflows run on: an embedded `LocalCluster`, or one the
user already has (`--scheduler ADDRESS`, e.g. a `dask_jobqueue.SLURMCluster`'s).

The local cluster is one single-threaded worker process per CPU this process may use
(`--workers N` to choose fewer), each:

- started with spawn, never fork: a forked child of a process that ran JAX inherits its
  runtime's threads and locks half-taken;
- with float64 on and the BLAS/OpenMP and XLA:CPU thread settings in its environment
  before it starts (`worker_environment`; Dask sets them in this process's environment
  too, as it spawns);
- on a CPU of its own (`WorkerSetup`), the idlest ones when the cluster starts
  (`idlest_cpus`): XLA sizes its thread pool from the CPUs a process may run on, and two
  workers on one CPU would halve each other's speed.

A member's result is the same bit for bit on any worker of such a cluster: one compiled
program, one thread.

Bad input fails fast with a `ValueError` naming the option: `--workers` outside
[1, CPUs], an address no scheduler answers at within `CONNECT_TIMEOUT_S`.
"""

from __future__ import annotations

import contextlib
import os
import re
import sys
import time

from distributed.diagnostics.plugin import WorkerPlugin

from vesselsim.xla_flags import add_safe_cpu_flags

CONNECT_TIMEOUT_S = 3.0  # s: the wait for a --scheduler before giving up
# Set before the worker process starts: OpenMP and the BLAS libraries read them at load.
THREAD_VARIABLES = {
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
}


def available_cpus() -> list[int]:
    """The CPUs this process may run on (its affinity), in order."""
    if hasattr(os, "sched_getaffinity"):
        return sorted(os.sched_getaffinity(0))
    return list(range(os.cpu_count() or 1))


def proc_stat() -> str | None:
    """Linux's per-CPU time counters, or None where there are none."""
    if not os.path.exists("/proc/stat"):
        return None
    with open("/proc/stat") as f:
        return f.read()


def idlest_cpus(cpus: list[int], count: int, sample_s: float = 0.1, read=proc_stat) -> list[int]:
    """The `count` CPUs of `cpus` that were idlest over the next `sample_s` seconds
    (`read()`: /proc/stat's text; without it, the first `count`), idlest first, ties in
    `cpus`' order: a study started beside another, or beside a test run, takes the CPUs
    left free, where taking the first ones would put both on the same CPUs."""
    before = read() if count < len(cpus) else None
    if before is None:
        return list(cpus[:count])
    time.sleep(sample_s)
    busy = busy_fractions(before, read())
    return sorted(cpus, key=lambda c: busy.get(c, 0.0))[:count]


def busy_fractions(before: str, after: str) -> dict[int, float]:
    """Each CPU's busy share of the time between two /proc/stat texts, in [0, 1]."""

    def ticks(text):
        out = {}
        for line in text.splitlines():
            name, *fields = line.split()
            if name.startswith("cpu") and name[3:].isdigit():
                values = [int(v) for v in fields]
                idle = values[3] + (values[4] if len(values) > 4 else 0)  # idle + iowait
                out[int(name[3:])] = (sum(values[:8]), idle)
        return out

    start, end = ticks(before), ticks(after)
    fractions = {}
    for cpu in start.keys() & end.keys():
        total = end[cpu][0] - start[cpu][0]
        idle = end[cpu][1] - start[cpu][1]
        fractions[cpu] = 1.0 - idle / total if total > 0 else 0.0
    return fractions


def worker_environment(cache_dir: str | None = None) -> dict[str, str]:
    """The environment of a local worker: float64, one compute thread, vesselsim's XLA
    flags added to the user's XLA_FLAGS; with a compilation cache, equinox's runtime checks
    as NaNs (EQX_ON_ERROR=nan: a program without their host callbacks can be kept across
    processes, `vesselsim.programs`; a failed member is then flagged as non-finite)."""
    flags = add_safe_cpu_flags({"XLA_FLAGS": os.environ.get("XLA_FLAGS", "")})
    env = {"JAX_ENABLE_X64": "1", "XLA_FLAGS": flags, **THREAD_VARIABLES}
    if cache_dir is not None:
        env["EQX_ON_ERROR"] = "nan"
    return env


class WorkerSetup(WorkerPlugin):
    """A Dask worker plugin, run as a worker starts (and in a worker its nanny restarted),
    before any task: float64 on; with `cpus`, worker number i runs on the i-th of them,
    every thread of its process, including those started later (threads inherit their
    creator's CPUs), so JAX, started by the first task, sizes its pool to one CPU; with
    `cache_dir`, JAX's persistent compilation cache there, and the programs
    `vesselsim.programs` keeps beside it.

    The settings are made here rather than by environment variables, because the worker
    has imported JAX (with this plugin) before a variable could be read.
    """

    name = "vesselsim-worker-setup"

    def __init__(self, cpus=None, cache_dir: str | None = None):
        self.cpus = None if cpus is None else [int(c) for c in cpus]
        self.cache_dir = cache_dir

    def setup(self, worker):
        import jax

        jax.config.update("jax_enable_x64", True)
        if self.cache_dir is not None:
            jax.config.update("jax_compilation_cache_dir", self.cache_dir)
            # Small kernels too: a solve compiles hundreds of them.
            jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
            one_cache_warning(self.cache_dir)
        if self.cpus:
            pin_process({self.cpus[int(worker.name) % len(self.cpus)]})


#: The starts of JAX's warnings of a failed compilation-cache entry (`jax._src.compiler`):
#: one per compiled kernel, hundreds in a worker whose cache disk is full.
CACHE_WARNINGS = (
    "Error writing persistent compilation cache entry",
    "Error reading persistent compilation cache entry",
)


def one_cache_warning(path: str) -> None:
    """Show JAX's warnings of failed cache entries in this process as one warning line
    under the command's name (`tuning.commands.warn`), the first time only: a cache that
    cannot be written (a full disk, no permission) costs the worker its cache, never its
    members, and not a screen of warnings. Other warnings are shown as before."""
    import warnings

    from .commands import warn

    shown = warnings.showwarning
    if getattr(shown, "tuning_cache", None) == path:
        return

    def show(message, category, filename, lineno, file=None, line=None):
        text = str(message)
        if not text.startswith(CACHE_WARNINGS):
            shown(message, category, filename, lineno, file, line)
            return
        reason = text.split(": ", 1)[-1]
        warn(
            f"the compilation cache {path!r} cannot be written ({reason}); worker process "
            f"{os.getpid()} goes on without storing to it",
            once="worker-cache",
        )

    show.tuning_cache = path
    warnings.showwarning = show


def pin_process(cpus: set[int]) -> None:
    """Restrict every thread of this process to `cpus` (Linux: affinity is per thread)."""
    tasks = os.listdir("/proc/self/task") if os.path.isdir("/proc/self/task") else ["0"]
    for tid in tasks:
        with contextlib.suppress(ProcessLookupError):  # a thread that ended meanwhile
            os.sched_setaffinity(int(tid), cpus)


_ADDRESS = re.compile(r"^(tcp|tls|inproc|ucx|ws|wss)://[^\s/]+(:\d+)?/?$|^[^\s:/]+:\d+$")


def local_cluster(workers: int, cache_dir: str | None = None):
    """A `LocalCluster` of `workers` single-threaded, spawned, CPU-pinned processes, and
    its client; cache_dir: the workers' persistent compilation cache."""
    import dask
    from distributed import Client, LocalCluster

    # Chosen before the workers start, whose imports would make their own CPUs busy.
    cpus = idlest_cpus(available_cpus(), workers)
    _quiet_resource_tracker()
    config = {
        "distributed.worker.multiprocessing-method": "spawn",
        # Set before the process starts: a spawned worker first imports this program's
        # main module, and with it JAX and equinox, which read theirs at import.
        "distributed.nanny.pre-spawn-environ": worker_environment(cache_dir),
        # A worker compiling a solve holds the GIL for seconds at a time; that is not a
        # hung worker.
        "distributed.scheduler.worker-ttl": "10 minutes",
        # One task a worker at a time, the rest queued at the scheduler, for a group of
        # tasks larger than twice the workers (`run_study` feeds its own one at a time).
        "distributed.scheduler.worker-saturation": 1.0,
        "distributed.admin.tick.limit": "1 minute",
        # A worker's CPU is its task's: no stack sampling every 10 ms beside it.
        "distributed.worker.profile.enabled": False,
        "distributed.admin.system-monitor.gil.enabled": False,
    }
    with dask.config.set(config):
        cluster = LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            # Any free port: two studies side by side would warn over the default 8787.
            dashboard_address=":0",
        )
        client = Client(cluster)
    client.register_plugin(WorkerSetup(cpus, cache_dir), name=WorkerSetup.name)
    return client


def _quiet_resource_tracker() -> None:
    """Keep multiprocessing's resource tracker from warning of "leaked semaphore objects"
    when an interrupted command ends at once (`vesselsim.user_input`'s SIGINT watcher):
    the tracker frees the cluster's semaphores all the same. The tracker is a child
    interpreter that takes this one's -W options, so the filter goes there before it
    starts."""
    option = "ignore::UserWarning:multiprocessing.resource_tracker"
    if option not in sys.warnoptions:
        sys.warnoptions.append(option)


def connect(name: str, address: str):
    """A client of the scheduler at `address`; ValueError naming option `name` if none
    answers within CONNECT_TIMEOUT_S."""
    from distributed import Client

    try:
        client = Client(address, timeout=CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError) as err:
        raise ValueError(
            f"{name} {address}: no Dask scheduler answered within {CONNECT_TIMEOUT_S:g} s "
            f"({type(err).__name__})"
        ) from None
    # Float64 on the workers; their CPUs and caches are the cluster's own business.
    client.register_plugin(WorkerSetup(), name=WorkerSetup.name)
    return client


@contextlib.contextmanager
def cluster_client(
    workers: int | None = None, scheduler: str | None = None, cache_dir: str | None = None
):
    """The client of the study's cluster, closed (with a local cluster) on exit.

    scheduler: connect there; else start a local cluster of `workers` (default: one per
    available CPU) whose compilation cache is `cache_dir`.
    """
    if scheduler is not None:
        client = connect("--scheduler", scheduler)
    else:
        client = local_cluster(workers or len(available_cpus()), cache_dir)
    try:
        yield client
    finally:
        cluster = client.cluster
        client.close()
        if scheduler is None and cluster is not None:
            cluster.close()


def worker_count(client) -> int:
    """The workers the client's scheduler has now."""
    return len(client.scheduler_info(n_workers=-1)["workers"])


@contextlib.contextmanager
def optional_cluster(workers: int | None, scheduler: str | None, prog: str):
    """A client of the cluster of --workers / --scheduler, or None (in this process) when
    neither is given; says where the work runs. Local workers keep their compiled
    programs in vesselsim's compilation cache (`vesselsim.cli.enable_compilation_cache`)."""
    if workers is None and scheduler is None:
        yield None
        return
    from vesselsim.cli import enable_compilation_cache

    with cluster_client(workers, scheduler, enable_compilation_cache()) as client:
        where = f"the cluster at {scheduler}" if scheduler else "a local cluster"
        n = worker_count(client)
        print(f"{prog}: members on {where} of {n} Dask worker{'s' if n != 1 else ''}")
        yield client
