"""The grid runner: many independent cells, on this machine or on a Dask cluster.

Not a paper concept but what every table and figure of the paper is made of: a grid of
independent training-and-test runs (Table 3 alone is 36). An experiment lists its
:class:`~rfdan.experiments.cells.Cell` s; a cell is a plain module-level function ``function(root, **kwargs)`` that
writes what it makes under ``root`` (its run folder, its evaluations) and returns a
JSON-able dict. :meth:`Grid.run` runs them and returns the dicts by cell name:

- **Finished cells are read back, not rerun.** A cell's dict is written atomically to
  ``ROOT/cells/NAME.json`` when it ends; that file is the mark that it is done.
- **An interrupted cell resumes.** A cell is made of :class:`~rfdan.experiments.workspace.Workspace`
  steps, and an unfinished training step resumes from its checkpoint.
- **Results are gathered as cells complete**, not in submission order, and every start,
  end and failure logs a progress line: cells done, running, failed, waiting.
- **Backends**, behind one small interface (:class:`Backend`: ``open``, ``run``,
  ``close``). ``local`` (default, ``grid_local.py``): a process pool (spawn), ``jobs`` at a time
  (default: the cores), each worker with ``threads`` torch and numba threads (default 1:
  two 1-thread cells use a 2-core machine better than one 2-thread cell); ``jobs == 1``
  runs the cells in this process. ``dask`` (``grid_dask.py``): Dask distributed; with an ``address`` it joins
  a running cluster (its workers must see ``root`` at the same path), without one it
  starts a ``LocalCluster`` of ``jobs`` one-thread worker processes.
- **Faults.** A worker that dies mid-cell (killed, out of memory) does not lose the grid:
  its cell is run again (up to ``retries`` more times) and resumes from its checkpoint.
  The local pool is rebuilt; Dask's scheduler reschedules the cell by itself. A cell that
  *raises* is not retried (it would raise again): the others finish, then the grid
  raises one error naming every failed cell.
- **Refusals** in one line: an unreachable ``address`` (within ``connect_timeout``, 30 s),
  a missing ``[cluster]`` extra, a cluster that no worker joins within
  ``wait_for_workers`` (600 s by default: a batch queue may hold workers' jobs that long),
  or workers whose rfdan (its version and a hash of its source files) differs from this
  process's.
- **Kept cells** (``keep``, ``--keep DIR``): each finished cell is also copied, as it
  finishes, to a folder small enough to commit, and a grid on a fresh clone restores the
  cells kept there instead of running them (``rfdan/experiments/kept.py``).
- **Jobs** default to the cores this process may run on (its CPU affinity, which a
  batch scheduler such as SLURM sets to the job's allocation), not the machine's cores.
"""
from __future__ import annotations

import contextlib
import os
import signal
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Iterator, Protocol

from rfdan.atomic import read_json
from rfdan.errors import Interrupted, RfdanError, Terminated, file_name
from rfdan.limits import check_threads
from rfdan.experiments.cells import Cell, Log, Progress, grid_log, result_path
from rfdan.experiments.grid_dask import DaskBackend
from rfdan.experiments.grid_local import LocalBackend
from rfdan.experiments.kept import restore_cell

BACKENDS = ("local", "dask")


def usable_cores() -> int:
    """The cores this process may run on: its CPU affinity where the OS has one (a SLURM
    job's allocation, a ``taskset``), else the machine's."""
    try:
        return len(os.sched_getaffinity(0)) or 1
    except AttributeError:  # macOS and Windows have no affinity call
        return os.cpu_count() or 1


@contextlib.contextmanager
def _terminate_raises() -> Iterator[None]:
    """While a grid runs, SIGTERM raises :class:`Terminated` in this (main) thread instead
    of ending the process at once, which would leave its worker processes running."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: Any) -> None:
        raise Terminated()
    old = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


class Backend(Protocol):
    """Where a grid's cells run: ``run`` fills ``results`` (and ``failures``) by cell name."""

    def open(self) -> None: ...

    def run(self, root: str, todo: list[Cell], results: dict[str, dict[str, Any]],
            failures: dict[str, str], progress: Progress) -> None: ...

    def close(self) -> None: ...


@dataclass
class Grid:
    """How to run a grid: backend, parallelism and threads; :meth:`run` runs one."""
    backend: str = "local"
    jobs: int | None = None        # default: the usable cores (local) or a LocalCluster's workers
    address: str | None = None     # a running Dask scheduler, tcp://HOST:8786
    threads: int = 1               # torch and numba threads per cell
    retries: int = 2               # more runs of a cell whose worker died
    connect_timeout: float = 30.0  # for a scheduler to answer
    wait_for_workers: float = 600.0  # for its first worker to join
    keep: str | None = None        # a folder to commit: finished cells kept, and restored (kept.py)
    log: Log = grid_log
    _backend: Backend = field(init=False, repr=False)
    # The cells this grid ran, and those it read back that no run of it made (finished by
    # an earlier invocation), as ROOT/NAME: what a report's "this invocation took" covers.
    ran: set[str] = field(default_factory=set, init=False, repr=False)
    read_back: set[str] = field(default_factory=set, init=False, repr=False)
    restored: int = field(default=0, init=False, repr=False)  # cells restored from ``keep``

    def __post_init__(self) -> None:
        if self.backend not in BACKENDS:
            raise RfdanError(f"--backend: unknown backend {self.backend!r} "
                             f"(choose from {', '.join(BACKENDS)})")
        if self.jobs is None:
            self.jobs = usable_cores()
        if self.jobs < 1:
            raise RfdanError(f"--jobs: must be at least 1, got {self.jobs}")
        if self.threads < 1:
            raise RfdanError(f"--threads: must be at least 1, got {self.threads}")
        check_threads(self.threads, "--threads")
        if not self.address and self.jobs * self.threads > 4 * usable_cores():
            # Cells are CPU-bound: beyond this they only thrash (and each job is a process).
            raise RfdanError(f"--jobs: {self.jobs} jobs x {self.threads} thread(s) on "
                             f"{usable_cores()} usable core(s); at most 4 threads a core")
        if not 0 < self.wait_for_workers < float("inf"):
            raise RfdanError(f"--wait-for-workers: must be a positive number of seconds, got "
                             f"{self.wait_for_workers}")
        if self.keep is not None:
            self.keep = str(Path(self.keep).resolve())  # workers may start elsewhere
        if self.address and self.backend != "dask":
            raise RfdanError("--address: only with --backend dask")
        self._backend = DaskBackend(self) if self.backend == "dask" else LocalBackend(self)

    def run(self, root: str | Path, cells: Iterable[Cell]) -> dict[str, dict[str, Any]]:
        """Every cell's result by name: finished ones read back, the rest run."""
        root = str(Path(root).resolve())  # workers may start elsewhere
        cells = list(cells)
        names = [file_name(c.name, "grid: a cell's name") for c in cells]  # ROOT/cells/NAME.json
        if len(set(names)) != len(names):
            raise ValueError(f"grid: cell names repeat: {sorted(n for n in names if names.count(n) > 1)}")
        results: dict[str, dict[str, Any]] = {}
        todo = []
        for cell in cells:
            path = result_path(root, cell.name)
            if not path.is_file() and self.keep is not None and \
                    restore_cell(root, self.keep, cell.name):
                self.restored += 1  # finished elsewhere and committed: read back
            if path.is_file():
                results[cell.name] = read_json(path, "a finished cell's result")
                if f"{root}/{cell.name}" not in self.ran:
                    self.read_back.add(f"{root}/{cell.name}")
            else:
                todo.append(cell)
        if not todo:
            return results
        progress = Progress(len(todo), self.log)
        where = (f"dask at {self.address}" if self.address else
                 f"{self.backend}, {self.jobs} at a time")
        restored = f", {self.restored} restored from {self.keep}" if self.restored else ""
        self.restored = 0
        self.log(f"grid: {len(todo)} cells to run ({len(results)} read back{restored}), {where}, "
                 f"{self.threads} thread(s) each, in {root}")
        failures: dict[str, str] = {}
        try:
            with _terminate_raises():
                self._backend.run(root, todo, results, failures, progress)
        except Terminated:
            done = sum(1 for c in todo if c.name in results)
            raise Interrupted(f"grid: stopped by SIGTERM after {done} of {len(todo)} cells; "
                              f"its workers were stopped too (a training cell saves a "
                              f"checkpoint); the finished cells are kept in {root}/cells, run "
                              "the command again to continue") from None
        self.ran.update(f"{root}/{c.name}" for c in todo if c.name not in failures)
        if failures:
            raise RfdanError(f"grid: {len(failures)} of {len(cells)} cells failed ("
                             + "; ".join(f"{n}: {w.splitlines()[-1]}" for n, w in failures.items())
                             + f"); the finished ones are kept in {root}/cells, run again to retry")
        return results

    # -- keeping workers between runs -----------------------------------------------------
    def __enter__(self) -> "Grid":
        self.open()
        return self

    def __exit__(self, *exc_info: Any) -> None:
        self.close()

    def open(self) -> None:
        """Keep the workers between runs until :meth:`close` (a ``with`` block does both);
        with Dask, connect now, so that a bad address or a wrong worker is refused before
        any work."""
        self._backend.open()

    def close(self) -> None:
        self._backend.close()
