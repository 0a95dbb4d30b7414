"""The grid runner: many independent cells, on this machine or on a Dask cluster.

Not a paper concept but what every table and figure of the paper is made of: a grid of
independent training-and-test runs (Table 3 alone is 36). An experiment lists its
:class:`Cell` s; a cell is a plain module-level function ``function(root, **kwargs)`` that
writes what it makes under ``root`` (its run folder, its evaluations) and returns a
JSON-able dict. :meth:`Grid.run` runs them and returns the dicts by cell name:

- **Finished cells are read back, not rerun.** A cell's dict is written atomically to
  ``ROOT/cells/NAME.json`` when it ends; that file is the mark that it is done.
- **An interrupted cell resumes.** A cell is made of :class:`~rfdan.experiment.Workspace`
  steps, and an unfinished training step resumes from its checkpoint.
- **Results are gathered as cells complete**, not in submission order, and every start,
  end and failure logs a progress line: cells done, running, failed, waiting.
- **Backends.** ``local`` (default): a process pool (spawn), ``jobs`` at a time
  (default: the cores), each worker with ``threads`` torch and numba threads (default 1:
  two 1-thread cells use a 2-core machine better than one 2-thread cell); ``jobs == 1``
  runs the cells in this process. ``dask``: Dask distributed; with an ``address`` it joins
  a running cluster (its workers must see ``root`` at the same path), without one it
  starts a ``LocalCluster`` of ``jobs`` one-thread worker processes.
- **Faults.** A worker that dies mid-cell (killed, out of memory) does not lose the grid:
  its cell is run again (up to ``retries`` more times) and resumes from its checkpoint.
  The local pool is rebuilt; Dask's scheduler reschedules the cell by itself. A cell that
  *raises* is not retried (it would raise again): the others finish, then the grid
  raises one error naming every failed cell.
- **Refusals** in one line: an unreachable ``address`` (within ``connect_timeout``, 30 s),
  a missing ``[cluster]`` extra, a cluster without workers, or workers whose rfdan (its
  version and a hash of its source files) differs from this process's.
"""
from __future__ import annotations

import hashlib
import json
import os
import sys
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable

from rfdan.atomic import atomic_write_json
from rfdan.errors import Interrupted, RfdanError

BACKENDS = ("local", "dask")
Log = Callable[[str], None]


@dataclass(frozen=True)
class Cell:
    """One independent unit of a grid: ``function(root, **kwargs)`` -> JSON-able dict."""
    name: str  # unique in its grid, and a file name: ROOT/cells/NAME.json
    function: Callable[..., dict[str, Any]]
    kwargs: dict[str, Any] = field(default_factory=dict)


_CODE_VERSION: str | None = None


def _print_to_stderr(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


_cell_log: Log = _print_to_stderr


def cell_log(line: str) -> None:
    """Where a cell's own progress lines go: stderr in a worker, the grid's log when the
    cell runs in this process (``jobs == 1``)."""
    _cell_log(line)


def code_version() -> str:
    """rfdan's version and a hash of its source files: what a worker must share with us."""
    global _CODE_VERSION
    if _CODE_VERSION is None:
        import rfdan
        digest = hashlib.sha256()
        package = Path(rfdan.__file__).parent
        for path in sorted(package.rglob("*.py")) + sorted(package.rglob("*.yaml")):
            digest.update(path.relative_to(package).as_posix().encode())
            digest.update(path.read_bytes())
        _CODE_VERSION = f"{rfdan.__version__}+{digest.hexdigest()[:12]}"
    return _CODE_VERSION


def set_threads(threads: int) -> None:
    """Torch and numba threads of this process (numba's within its pool's size)."""
    import numba
    import torch
    torch.set_num_threads(threads)
    numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))


def result_path(root: str | Path, name: str) -> Path:
    return Path(root) / "cells" / f"{name}.json"


def run_cell(root: str, cell: Cell, threads: int, version: str | None = None) -> dict[str, Any]:
    """Run one cell here and write its result: what every backend's worker calls."""
    if version is not None and code_version() != version:
        raise RfdanError(f"--address: this worker runs rfdan {code_version()}, the client "
                         f"{version} (install the same rfdan on every worker)")
    set_threads(threads)
    result = cell.function(root, **cell.kwargs)
    atomic_write_json(result_path(root, cell.name), result)
    return result


def _timed_cell(root: str, cell: Cell, threads: int,
                version: str | None = None) -> tuple[dict[str, Any], float]:
    start = time.perf_counter()
    return run_cell(root, cell, threads, version), time.perf_counter() - start


def _worker_init(threads: int) -> None:
    # Before torch is imported in the worker (if it is not yet), so its pools start this
    # size. Not NUMBA_NUM_THREADS: the worker's main module (the `rfdan` script) may have
    # imported numba already, and numba refuses, at its next compile, a pool size changed
    # after its threads started; `set_threads` limits numba at run time instead.
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = str(threads)


class Progress:
    """The grid's progress lines: done, running, failed, waiting."""

    def __init__(self, total: int, log: Log):
        self.total, self.log, self.started = total, log, time.perf_counter()
        self.done = self.failed = self.running = 0

    def line(self, what: str) -> None:
        waiting = self.total - self.done - self.failed - self.running
        self.log(f"grid: {self.done}/{self.total} done, {self.running} running, "
                 f"{self.failed} failed, {waiting} waiting "
                 f"({time.perf_counter() - self.started:.0f} s): {what}")

    def start(self, name: str) -> None:
        self.running += 1
        self.line(f"started {name}")

    def finish(self, name: str, seconds: float) -> None:
        self.running -= 1
        self.done += 1
        self.line(f"finished {name} in {seconds:.0f} s")

    def fail(self, name: str, why: str) -> None:
        self.running -= 1
        self.failed += 1
        self.line(f"FAILED {name}: {why}")

    def requeue(self, name: str, why: str) -> None:
        self.running -= 1
        self.line(f"{name} again: {why}")


def _describe(exc: BaseException) -> str:
    if isinstance(exc, RfdanError):
        return str(exc)
    return "".join(traceback.format_exception(exc)).rstrip()


@dataclass
class Grid:
    """How to run a grid: backend, parallelism and threads; :meth:`run` runs one."""
    backend: str = "local"
    jobs: int | None = None        # default: the cores (local) or a LocalCluster's workers
    address: str | None = None     # a running Dask scheduler, tcp://HOST:8786
    threads: int = 1               # torch and numba threads per cell
    retries: int = 2               # more runs of a cell whose worker died
    connect_timeout: float = 30.0
    log: Log = _print_to_stderr
    _client: Any = field(default=None, init=False, repr=False)
    _pool: Any = field(default=None, init=False, repr=False)
    _opened: bool = field(default=False, init=False, repr=False)
    _cluster: Any = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        if self.backend not in BACKENDS:
            raise RfdanError(f"--backend: unknown backend {self.backend!r} "
                             f"(choose from {', '.join(BACKENDS)})")
        if self.jobs is None:
            self.jobs = os.cpu_count() or 1
        if self.jobs < 1:
            raise RfdanError(f"--jobs: must be at least 1, got {self.jobs}")
        if self.threads < 1:
            raise RfdanError(f"--threads: must be at least 1, got {self.threads}")
        if self.address and self.backend != "dask":
            raise RfdanError("--address: only with --backend dask")

    def run(self, root: str | Path, cells: Iterable[Cell]) -> dict[str, dict[str, Any]]:
        """Every cell's result by name: finished ones read back, the rest run."""
        root = str(Path(root).resolve())  # workers may start elsewhere
        cells = list(cells)
        names = [c.name for c in cells]
        if len(set(names)) != len(names):
            raise ValueError(f"grid: cell names repeat: {sorted(n for n in names if names.count(n) > 1)}")
        results: dict[str, dict[str, Any]] = {}
        todo = []
        for cell in cells:
            path = result_path(root, cell.name)
            if path.is_file():
                results[cell.name] = json.loads(path.read_text())
            else:
                todo.append(cell)
        if not todo:
            return results
        progress = Progress(len(todo), self.log)
        where = (f"dask at {self.address}" if self.address else
                 f"{self.backend}, {self.jobs} at a time")
        self.log(f"grid: {len(todo)} cells to run ({len(results)} read back), {where}, "
                 f"{self.threads} thread(s) each, in {root}")
        failures: dict[str, str] = {}
        if self.backend == "dask":
            self._run_dask(root, todo, results, failures, progress)
        elif self.jobs == 1:
            self._run_here(root, todo, results, failures, progress)
        else:
            self._run_pool(root, todo, results, failures, progress)
        if failures:
            raise RfdanError(f"grid: {len(failures)} of {len(cells)} cells failed ("
                             + "; ".join(f"{n}: {w.splitlines()[-1]}" for n, w in failures.items())
                             + f"); the finished ones are kept in {root}/cells, run again to retry")
        return results

    # -- backends ----------------------------------------------------------------------
    def _run_here(self, root: str, todo: list[Cell], results: dict, failures: dict,
                  progress: Progress) -> None:
        global _cell_log
        _cell_log = self.log
        try:
            for cell in todo:
                progress.start(cell.name)
                results[cell.name], seconds = _timed_cell(root, cell, self.threads)  # a bug stops it here
                progress.finish(cell.name, seconds)
        finally:
            _cell_log = _print_to_stderr

    def _local_pool(self) -> Any:
        """The spawned process pool, made once and kept while the grid is open."""
        if self._pool is None:
            from concurrent.futures import ProcessPoolExecutor
            from multiprocessing import get_context
            self._pool = ProcessPoolExecutor(self.jobs, mp_context=get_context("spawn"),
                                             initializer=_worker_init, initargs=(self.threads,))
        return self._pool

    def _run_pool(self, root: str, todo: list[Cell], results: dict, failures: dict,
                  progress: Progress) -> None:
        from collections import deque
        from concurrent.futures import FIRST_COMPLETED, wait
        from concurrent.futures.process import BrokenProcessPool
        runs = {cell.name: 0 for cell in todo}
        deaths = {cell.name: 0 for cell in todo}  # pool breaks while a cell ran alone
        alone: set[str] = set()  # lost with others: run alone until known innocent
        queue = deque(todo)
        try:
            while queue:
                lost: list[Cell] = []  # the cells a pool ran when one of its workers died
                broken = False
                pool = self._local_pool()
                running: dict[Any, Cell] = {}
                while queue or running:
                    # Submit no more than the pool runs, so "running" means running; a
                    # suspect runs alone, so that a death is charged to the cell that died.
                    while queue and len(running) < self.jobs and not broken:
                        if running and (queue[0].name in alone
                                        or any(c.name in alone for c in running.values())):
                            break
                        cell = queue.popleft()
                        try:
                            future = pool.submit(_timed_cell, root, cell, self.threads)
                        except BrokenProcessPool:
                            queue.appendleft(cell)
                            broken = True
                            break
                        runs[cell.name] += 1
                        running[future] = cell
                        progress.start(cell.name)
                    if not running:
                        break
                    finished, _ = wait(running, return_when=FIRST_COMPLETED)
                    for future in finished:
                        cell = running.pop(future)
                        exc = future.exception()
                        if exc is None:
                            results[cell.name], seconds = future.result()
                            progress.finish(cell.name, seconds)
                            alone.discard(cell.name)
                        elif isinstance(exc, BrokenProcessPool):
                            lost.append(cell)  # the pool is lost with every cell it ran
                            broken = True
                        elif isinstance(exc, Interrupted) and runs[cell.name] <= self.retries:
                            # Its worker alone was stopped (SIGTERM, SIGINT) and saved a
                            # checkpoint: run it again, and it resumes.
                            progress.requeue(cell.name, f"{exc}; it resumes")
                            queue.append(cell)
                        else:
                            failures[cell.name] = _describe(exc)
                            progress.fail(cell.name, failures[cell.name])  # a traceback whole
                if broken:
                    self._close_pool()
                # Which lost cell killed its worker is known only when it ran alone; a
                # cell lost beside others is not charged, and runs alone next time.
                for cell in lost:
                    if len(lost) == 1:
                        deaths[cell.name] += 1
                    else:
                        alone.add(cell.name)
                    if deaths[cell.name] > self.retries:
                        failures[cell.name] = f"its worker died {deaths[cell.name]} times"
                        progress.fail(cell.name, failures[cell.name])
                    else:
                        progress.requeue(cell.name, "a worker died; it resumes in a new pool")
                        queue.appendleft(cell)
        finally:
            if not self._opened:
                self._close_pool()

    def _close_pool(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    # -- keeping workers between runs; Dask ---------------------------------------------
    def __enter__(self) -> "Grid":
        self.open()
        return self

    def __exit__(self, *exc_info: Any) -> None:
        self.close()

    def open(self) -> None:
        """Keep the workers between runs until :meth:`close` (a ``with`` block does both);
        with Dask, connect now, so that a bad address or a wrong worker is refused before
        any work."""
        self._opened = True
        if self.backend != "dask" or self._client is not None:
            return
        try:
            import dask
            from distributed import Client, LocalCluster
        except ImportError:
            raise RfdanError("--backend dask: needs the cluster extra "
                             "(pip install -c constraints.txt 'rfdan[cluster]')") from None
        # How often a cell may lose its worker before it fails; for a LocalCluster (an
        # outside scheduler reads its own distributed.scheduler.allowed-failures).
        with dask.config.set({"distributed.scheduler.allowed-failures": self.retries}):
            if self.address:
                try:
                    client = Client(self.address, timeout=self.connect_timeout)
                except Exception as exc:  # refused, timed out, malformed: one line each
                    raise RfdanError(f"--address: no Dask scheduler answered at {self.address} "
                                     f"within {self.connect_timeout:.0f} s ({exc})") from None
            else:
                self._cluster = LocalCluster(n_workers=self.jobs, threads_per_worker=1,
                                             processes=True, dashboard_address=None)
                client = Client(self._cluster)
        self._client = client
        try:
            self._check_workers()
        except BaseException:
            self.close()
            raise

    def close(self) -> None:
        self._opened = False
        self._close_pool()
        if self._client is not None:
            self._client.close()
            self._client = None
        if self._cluster is not None:
            self._cluster.close()
            self._cluster = None

    def _check_workers(self) -> None:
        try:
            self._client.wait_for_workers(1, timeout=self.connect_timeout)
        except Exception:
            raise RfdanError(f"--address: the scheduler at {self.address} has no workers "
                             f"(none joined within {self.connect_timeout:.0f} s)") from None
        ours = code_version()
        wrong = {w: v for w, v in self._client.run(code_version).items() if v != ours}
        if wrong:
            worker, version = next(iter(wrong.items()))
            raise RfdanError(f"--address: {len(wrong)} worker(s) run another rfdan ({worker}: "
                             f"{version}; this client: {ours}); install the same on every worker")

    def _run_dask(self, root: str, todo: list[Cell], results: dict, failures: dict,
                  progress: Progress) -> None:
        opened_here = self._client is None
        self.open()  # first: it refuses a missing extra in one line
        from distributed import as_completed
        try:
            client = self._client
            futures = {}
            for cell in todo:
                # A cell that joins late is checked by the worker itself (run_cell).
                future = client.submit(_timed_cell, root, cell, self.threads, code_version(),
                                       pure=False, key=f"rfdan-cell-{cell.name}-{time.time_ns()}")
                futures[future] = cell
            # Dask starts the cells as its worker threads free up; we see them end, so
            # "running" is the smaller of the slots and the cells left.
            slots = sum(client.nthreads().values())
            progress.running = min(slots, len(todo))
            progress.line(f"{len(todo)} cells submitted to {len(client.nthreads())} worker(s)")
            runs = {cell.name: 1 for cell in todo}
            completed = as_completed(futures)
            for future in completed:
                cell = futures.pop(future)
                left = len(todo) - progress.done - progress.failed - 1
                progress.running = min(slots, left) + 1
                exc = future.exception() if future.status != "finished" else None
                if exc is None:
                    results[cell.name], seconds = future.result()
                    progress.finish(cell.name, seconds)
                elif isinstance(exc, Interrupted) and runs[cell.name] <= self.retries:
                    progress.requeue(cell.name, f"{exc}; it resumes")  # see _run_pool
                    runs[cell.name] += 1
                    again = client.submit(_timed_cell, root, cell, self.threads, code_version(),
                                          pure=False, key=f"rfdan-cell-{cell.name}-{time.time_ns()}")
                    futures[again] = cell
                    completed.add(again)
                else:
                    failures[cell.name] = _describe(exc)
                    progress.fail(cell.name, failures[cell.name])  # a traceback whole
        finally:
            if opened_here:
                self.close()
