"""A grid's settings: what a grid is asked to do, as one frozen value every backend reads.

Not a paper concept. Which backend (``local``: this machine's processes; ``dask``: a Dask
cluster), how many cells at a time (``jobs``), torch and numba threads per cell
(``threads``), how often a cell whose run ended without a result may run again
(``retries``), a Dask scheduler's ``address`` with its two waits, and the ``keep`` folder
of kept cells (``kept.py``). :meth:`GridSettings.checked` refuses a bad value in one line
naming its option, before any work starts.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from rfdan.errors import RfdanError
from rfdan.limits import check_threads

BACKENDS = ("local", "dask")


def usable_cores() -> int:
    """The cores this process may run on: its CPU affinity where the OS has one (a SLURM
    job's allocation, a ``taskset``), else the machine's."""
    try:
        return len(os.sched_getaffinity(0)) or 1
    except AttributeError:  # macOS and Windows have no affinity call
        return os.cpu_count() or 1


@dataclass(frozen=True)
class GridSettings:
    """How to run a grid (checked: build it with :meth:`checked`)."""
    backend: str = "local"
    jobs: int = 1                  # cells at a time (local) or a LocalCluster's workers
    address: str | None = None     # a running Dask scheduler, tcp://HOST:8786
    threads: int = 1               # torch and numba threads per cell
    retries: int = 2               # more runs of a cell whose run ended without a result
    connect_timeout: float = 30.0  # for a scheduler to answer
    wait_for_workers: float = 600.0  # for its first worker to join
    keep: str | None = None        # a folder to commit: finished cells kept, and restored
    tensorboard: bool = False      # cells' training runs write RUN/tensorboard/ (not in a cell's identity)

    @classmethod
    def checked(cls, backend: str = "local", jobs: int | None = None,
                address: str | None = None, threads: int = 1, retries: int = 2,
                connect_timeout: float = 30.0, wait_for_workers: float = 600.0,
                keep: str | Path | None = None, tensorboard: bool = False) -> GridSettings:
        """The settings, each value checked (one line naming the option at fault); ``jobs``
        defaults to the usable cores."""
        if backend not in BACKENDS:
            raise RfdanError(f"--backend: unknown backend {backend!r} "
                             f"(choose from {', '.join(BACKENDS)})")
        jobs = usable_cores() if jobs is None else jobs
        if jobs < 1:
            raise RfdanError(f"--jobs: must be at least 1, got {jobs}")
        if threads < 1:
            raise RfdanError(f"--threads: must be at least 1, got {threads}")
        check_threads(threads, "--threads")
        if not address and jobs * threads > 4 * usable_cores():
            # Cells are CPU-bound: beyond this they only thrash (and each job is a process).
            raise RfdanError(f"--jobs: {jobs} jobs x {threads} thread(s) on "
                             f"{usable_cores()} usable core(s); at most 4 threads a core")
        if not 0 < wait_for_workers < float("inf"):
            raise RfdanError(f"--wait-for-workers: must be a positive number of seconds, got "
                             f"{wait_for_workers}")
        if address and backend != "dask":
            raise RfdanError("--address: only with --backend dask")
        # Resolved: workers may start in another folder.
        kept = None if keep is None else str(Path(keep).resolve())
        return cls(backend, jobs, address, threads, retries, connect_timeout,
                   wait_for_workers, kept, tensorboard)

    def where(self) -> str:
        """Where the cells run, as a progress line says it."""
        return (f"dask at {self.address}" if self.address else
                f"{self.backend}, {self.jobs} at a time")
