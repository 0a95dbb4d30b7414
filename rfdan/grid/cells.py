"""A grid's cells, and what runs them wherever they run (the worker's side of the grid).

Not a paper concept. A :class:`Cell` is a plain module-level function ``function(root,
**kwargs)`` that writes what it makes under ``root`` and returns a JSON-able dict;
:func:`run_cell` is what every backend's worker calls (``local.py``, ``dask.py``): it
checks that the worker runs the client's rfdan, sets the worker's threads, runs the cell
and writes its result atomically to ``ROOT/cells/NAME.json``, the mark that the cell is
done. A cell logs through :func:`cell_log`, which writes to the log :func:`run_cell` was
given for that run (a context variable, set for the call and reset after it: no
module-global log is swapped, and two cells in two threads of one Dask worker each keep
their own). :class:`Progress` is the grid's progress lines.
"""
from __future__ import annotations

import contextlib
import contextvars
import hashlib
import os
import signal
import sys
import threading
import time
import traceback
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

try:
    import fcntl
except ImportError:  # Windows: no POSIX locks; the grid runs each cell once there anyway
    fcntl = None  # type: ignore[assignment]

from rfdan.atomic import atomic_write_json, read_json
from rfdan.errors import Interrupted, RfdanError
from rfdan.grid.kept import keep_cell, outputs_path
from rfdan.log import ensure_handler, logger
from rfdan.stop import clear_stop, request_stop

Log = Callable[[str], None]


@dataclass(frozen=True)
class Cell:
    """One independent unit of a grid: ``function(root, **kwargs)`` -> JSON-able dict."""
    name: str  # unique in its grid, and a file name: ROOT/cells/NAME.json
    function: Callable[..., dict[str, Any]]
    kwargs: dict[str, Any] = field(default_factory=dict)


_CODE_VERSION: str | None = None


grid_log: Log = logger("grid")  # the grid's lines and, in a worker, its cells' (rfdan/log.py)
_cell_log: contextvars.ContextVar[Log] = contextvars.ContextVar("rfdan_cell_log",
                                                               default=grid_log)


# Whether the running cell's training runs write TensorBoard files (run_cell's argument).
_tensorboard: contextvars.ContextVar[bool] = contextvars.ContextVar("rfdan_tensorboard",
                                                                    default=False)


def tensorboard_wanted() -> bool:
    """Whether the grid running this cell asked for TensorBoard files (``--tensorboard``)."""
    return _tensorboard.get()


def cell_log(line: str) -> None:
    """Where a cell's own progress lines go: the log its :func:`run_cell` was given (the
    grid's when the cell runs in this process, ``jobs == 1``; stderr in a worker)."""
    _cell_log.get()(line)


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
    """Torch and numba threads of this process (numba's within its pool's size). Torch is
    not imported for it: a cell that never uses torch (a hand-coded controller's test, a
    toy cell) would pay seconds of import in every fresh worker; a torch imported later
    starts its pool from OMP_NUM_THREADS, set here first. Numba before torch: numba's
    first ``set_num_threads`` starts its OpenMP pool, which puts torch's count back to the
    cores (measured: torch's 1 became 2)."""
    import numba
    _thread_variables(threads)
    numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))  # type: ignore[attr-defined]
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(threads)


def _thread_variables(threads: int) -> None:
    """The variables a torch (and MKL) imported after this reads its pool size from."""
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = str(threads)


def result_path(root: str | Path, name: str) -> Path:
    return Path(root) / "cells" / f"{name}.json"


_running = [0]  # cells running in this process (a Dask worker's stop waits for them)
_running_lock = threading.Lock()


def cells_running() -> int:
    return _running[0]


@contextlib.contextmanager
def one_run_at_a_time(root: str, name: str) -> Iterator[None]:
    """Hold ``ROOT/cells/NAME.lock`` while the cell runs. A scheduler that moves a cell off
    a retiring worker may start it elsewhere before the first run has saved and stopped;
    the second waits here, then resumes from what the first saved. POSIX locks (lockf),
    which NFS carries; a killed process lets go of its lock."""
    path = result_path(root, name).with_suffix(".lock")
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a+b") as handle:
        if fcntl is not None:
            fcntl.lockf(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            if fcntl is not None:
                fcntl.lockf(handle, fcntl.LOCK_UN)


# What the running cell's workspace steps made or read, per thread (a Dask worker may run
# cells in several threads).
_outputs = threading.local()


def record_output(root: str | Path, path: str | Path) -> None:
    """A workspace step's file or run folder, for the cell that is running (``kept.py``)."""
    made = getattr(_outputs, "paths", None)
    if made is not None:
        rel = Path(path).resolve().relative_to(Path(root).resolve()).as_posix()
        if rel not in made:
            made.append(rel)


def run_cell(root: str, cell: Cell, threads: int, version: str | None = None,
             keep: str | None = None, log: Log = grid_log,
             tensorboard: bool = False) -> dict[str, Any]:
    """Run one cell here and write its result: what every backend's worker calls. With
    ``keep``, the finished cell is also copied there (``kept.py``); the cell's lines go
    to ``log``; with ``tensorboard``, its training runs write TensorBoard files
    (:func:`tensorboard_wanted`): how it runs, not what it computes, so not its identity."""
    if version is not None and code_version() != version:
        raise RfdanError(f"--address: this worker runs rfdan {code_version()}, the client "
                         f"{version} (install the same rfdan on every worker)")
    set_threads(threads)
    ensure_handler()  # a worker's lines go to its stderr, at its parent's level
    with _running_lock:
        _running[0] += 1
    token = _cell_log.set(log)
    board = _tensorboard.set(tensorboard)
    try:
        with one_run_at_a_time(root, cell.name):
            done = result_path(root, cell.name)
            if done.is_file():  # a run before ours finished it while we waited
                return read_json(done, "a finished cell's result")
            _outputs.paths = []
            try:
                result = cell.function(root, **cell.kwargs)
                atomic_write_json(outputs_path(root, cell.name), _outputs.paths)
            finally:
                _outputs.paths = None
            atomic_write_json(done, result)
            if keep is not None:
                keep_cell(root, keep, cell.name, cell.function, cell.kwargs)
            return result
    finally:
        _tensorboard.reset(board)
        _cell_log.reset(token)
        with _running_lock:
            _running[0] -= 1


def timed_cell(root: str, cell: Cell, threads: int, version: str | None = None,
               keep: str | None = None, log: Log = grid_log,
               tensorboard: bool = False) -> tuple[dict[str, Any], float]:
    start = time.perf_counter()
    return (run_cell(root, cell, threads, version, keep, log, tensorboard),
            time.perf_counter() - start)


def worker_init(threads: int) -> None:
    # Before torch is imported in the worker (if it is not yet), so its pools start this
    # size. Not NUMBA_NUM_THREADS: the worker's main module (the `rfdan` script) may have
    # imported numba already, and numba refuses, at its next compile, a pool size changed
    # after its threads started; `set_threads` limits numba at run time instead.
    _thread_variables(threads)
    signal.signal(signal.SIGTERM, _worker_sigterm)
    # Ctrl-C reaches the whole process group; the client stops the workers (SIGTERM), so
    # an idle worker ignores it rather than print a traceback. A training run sets its own
    # handler while it runs, and saves its checkpoint on either signal (rfdan/dan/train.py).
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _worker_sigterm(signum: int, frame: Any) -> None:
    """SIGTERM to a local pool's worker (the grid's client sends it when it is stopped; the
    pool, when it breaks). Inside a cell, the cell ends with :class:`Interrupted` (a
    training step has its own handler, which saves a checkpoint first). Between cells the
    worker ends a moment later, not at once: it may be sending the last cell's result down
    the pool's one result pipe, and dying in mid-message would leave the pool's reader
    waiting for the rest of it forever (the grid's client then hung in its shutdown)."""
    request_stop("SIGTERM to the grid's worker")
    if _running[0]:
        raise Interrupted("stopped by SIGTERM")
    ending = threading.Timer(WORKER_GRACE, os._exit, args=(128 + signal.SIGTERM,))
    ending.daemon = True
    ending.start()


WORKER_GRACE = 1.0  # seconds: a result's message is long sent by then


def local_cell(root: str, cell: Cell, threads: int, version: str | None = None,
               keep: str | None = None, tensorboard: bool = False) -> tuple[dict[str, Any], float]:
    """What a local pool's worker runs: a stop asked for between two cells is not the
    next cell's (:func:`_worker_sigterm`)."""
    clear_stop()
    return timed_cell(root, cell, threads, version, keep, tensorboard=tensorboard)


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


def describe(exc: BaseException) -> str:
    if isinstance(exc, RfdanError):
        return str(exc)
    return "".join(traceback.format_exception(exc)).rstrip()
