"""The grid runner: many independent cells, on this machine or on a Dask cluster.

Not a paper concept but what every table and figure of the paper is made of: a grid of
independent training-and-test runs (Table 3 alone is 36). An experiment lists its
:class:`~rfdan.grid.cells.Cell` s; a cell is a plain module-level function
``function(root, **kwargs)`` that writes what it makes under ``root`` (its run folder, its
evaluations) and returns a JSON-able dict. :meth:`Grid.run` runs them and returns the dicts
by cell name:

- **Finished cells are read back, not rerun.** A cell's dict is written atomically to
  ``ROOT/cells/NAME.json`` when it ends; that file is the mark that it is done.
- **An interrupted cell resumes.** A training cell's run resumes from its checkpoint.
- **Results are gathered as cells complete**, not in submission order, and every start,
  end and failure logs a progress line: cells done, running, failed, waiting.
- **Backends**, behind one interface (``backend.py``): ``local`` (default, ``local.py``):
  a process pool (spawn), ``jobs`` at a time (default: the cores), each worker with
  ``threads`` torch and numba threads (default 1: two 1-thread cells use a 2-core machine
  better than one 2-thread cell); ``jobs == 1`` runs the cells in this process. ``dask``
  (``dask.py``): Dask distributed; with an ``address`` it joins a running cluster (its
  workers must see ``root`` at the same path), without one it starts a ``LocalCluster`` of
  ``jobs`` one-thread worker processes.
- **One retry rule, here.** A cell whose run ends without a result through no fault of
  its own (its worker was stopped by a signal and saved a checkpoint, or its worker died
  while it ran alone) runs again, at most ``retries`` more times, and resumes from its
  checkpoint. A cell lost beside others when a pool broke is not charged (which of them
  killed it is unknown) and runs alone next time. A cell that *raises* is not retried (it
  would raise again): the others finish, then the grid raises one error naming every
  failed cell.
- **One interrupt message, here**: Ctrl-C in a cell run in this process, or SIGTERM to
  this process (its workers are stopped too), ends the grid with a line that says how
  far it got and that the same command continues.
- **Refusals** in one line (``settings.py``, ``dask.py``): a bad option, an unreachable
  ``address``, a missing ``[cluster]`` extra, a cluster no worker joins within
  ``wait_for_workers``, or workers whose rfdan differs from this process's.
- **Kept cells** (``keep``, ``--keep DIR``): each finished cell is also copied, as it
  finishes, to a folder small enough to commit, and a grid on a fresh clone restores the
  cells kept there instead of running them (``kept.py``).
"""
from __future__ import annotations

import contextlib
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from rfdan.atomic import read_json
from rfdan.errors import Interrupted, RfdanError, Terminated, file_name
from rfdan.grid.backend import Backend, Event
from rfdan.grid.cells import Cell, Log, Progress, grid_log, result_path
from rfdan.grid.kept import check_keep_folder, checked_restore
from rfdan.grid.local import LocalBackend
from rfdan.grid.settings import GridSettings
from rfdan.stop import terminate_raises


class Grid:
    """How to run a grid (a :class:`GridSettings`) and its log; :meth:`run` runs one.

    The keyword arguments are :meth:`GridSettings.checked`'s. What the grid ran and read
    back is kept across its runs, for the reports' "this invocation took" sentence."""

    def __init__(self, backend: str = "local", jobs: int | None = None,
                 address: str | None = None, threads: int = 1, retries: int = 2,
                 connect_timeout: float = 30.0, wait_for_workers: float = 600.0,
                 keep: str | Path | None = None, log: Log = grid_log, tensorboard: bool = False):
        self.settings = GridSettings.checked(backend, jobs, address, threads, retries,
                                             connect_timeout, wait_for_workers, keep, tensorboard)
        self.log = log
        self._backend: Backend
        if backend == "dask":  # distributed's import (a second) only for a grid that asks
            from rfdan.grid.dask import DaskBackend
            self._backend = DaskBackend(self.settings, log)
        else:
            self._backend = LocalBackend(self.settings, log)
        # The cells this grid ran, and those it read back that no run of it made (finished
        # by an earlier invocation), as ROOT/NAME: what a report's "this invocation took"
        # covers.
        self.ran: set[str] = set()
        self.read_back: set[str] = set()

    # What the experiments read of the settings.
    @property
    def backend(self) -> str:
        return self.settings.backend

    @property
    def jobs(self) -> int:
        return self.settings.jobs

    @property
    def threads(self) -> int:
        return self.settings.threads

    @property
    def address(self) -> str | None:
        return self.settings.address

    @property
    def keep(self) -> str | None:
        return self.settings.keep

    def run(self, root: str | Path, cells: Iterable[Cell]) -> dict[str, dict[str, Any]]:
        """Every cell's result by name: finished ones read back, the rest run."""
        root = str(Path(root).resolve())  # workers may start elsewhere
        cells = list(cells)
        names = [file_name(c.name, "grid: a cell's name") for c in cells]  # ROOT/cells/NAME.json
        if len(set(names)) != len(names):
            raise ValueError(f"grid: cell names repeat: {sorted(n for n in names if names.count(n) > 1)}")
        results: dict[str, dict[str, Any]] = {}
        todo, restored = [], 0
        if self.keep is not None:  # every kept cell checked before one is restored
            check_keep_folder(self.keep)
            restores = [checked_restore(root, self.keep, c.name, c.function, c.kwargs)
                        for c in cells if not result_path(root, c.name).is_file()]
            for restore in filter(None, restores):
                restore.write()  # finished elsewhere and committed: read back
                restored += 1
        for cell in cells:
            path = result_path(root, cell.name)
            if path.is_file():
                results[cell.name] = read_json(path, "a finished cell's result")
                if f"{root}/{cell.name}" not in self.ran:
                    self.read_back.add(f"{root}/{cell.name}")
            else:
                todo.append(cell)
        if not todo:
            return results
        kept = f", {restored} restored from {self.keep}" if restored else ""
        self.log(f"grid: {len(todo)} cells to run ({len(results)} read back{kept}), "
                 f"{self.settings.where()}, {self.threads} thread(s) each, in {root}")
        failures = self._run_todo(root, todo, results)
        self.ran.update(f"{root}/{c.name}" for c in todo if c.name not in failures)
        if failures:
            raise RfdanError(f"grid: {len(failures)} of {len(cells)} cells failed ("
                             + "; ".join(f"{n}: {w.splitlines()[-1]}" for n, w in failures.items())
                             + f"); the finished ones are kept in {root}/cells, run again to retry")
        return results

    def _run_todo(self, root: str, todo: list[Cell],
                  results: dict[str, dict[str, Any]]) -> dict[str, str]:
        """Run the cells left, filling ``results``; returns the failures' reasons."""
        progress = Progress(len(todo), self.log)
        failures: dict[str, str] = {}
        ends = {cell.name: 0 for cell in todo}  # charged runs that ended without a result
        running: list[str] = []
        events = self._backend.run(root, todo)
        try:
            with terminate_raises():
                for outcome in events:
                    name = outcome.cell.name
                    if outcome.event is Event.STARTED:
                        running.append(name)
                        progress.start(name)
                        continue
                    running.remove(name)
                    if outcome.event is Event.FINISHED:
                        results[name] = outcome.result
                        progress.finish(name, outcome.seconds)
                    elif outcome.event is Event.FAILED:
                        failures[name] = outcome.why
                        progress.fail(name, outcome.why)  # a traceback whole
                    else:  # STOPPED, DIED or LOST: the retry rule
                        ends[name] += outcome.event is not Event.LOST
                        if ends[name] <= self.settings.retries:
                            progress.requeue(name, outcome.why)
                            self._backend.requeue(outcome)
                        else:
                            failures[name] = (f"its worker died {ends[name]} times"
                                              if outcome.event is Event.DIED else outcome.why)
                            progress.fail(name, failures[name])
        except (Interrupted, Terminated, KeyboardInterrupt) as exc:
            if isinstance(exc, Terminated | KeyboardInterrupt):
                # Raised here, between two outcomes: the backend stops its workers too.
                with contextlib.suppress(Terminated, KeyboardInterrupt):
                    events.throw(exc)
            raise self._interrupted(root, todo, results, running, exc) from None
        return failures

    @staticmethod
    def _interrupted(root: str, todo: list[Cell], results: dict[str, dict[str, Any]],
                     running: list[str], exc: BaseException) -> Interrupted:
        """The grid's one interrupt message: how far it got, and that the same command
        continues (a training cell's own message would say ``rfdan train --resume``)."""
        done = sum(1 for c in todo if c.name in results)
        if isinstance(exc, Terminated | KeyboardInterrupt):
            by = "SIGTERM" if isinstance(exc, Terminated) else "Ctrl-C"
            how = (f"stopped by {by}", "; its workers were stopped too (a training cell "
                   "saves a checkpoint)")
        else:  # a cell run in this process was stopped by Ctrl-C or SIGTERM
            where = f", in {running[-1]}" if running else ""
            how = ("interrupted", f"{where} ({str(exc).split(';')[0]}; it continues from "
                   "its checkpoint)")
        return Interrupted(f"grid: {how[0]} after {done} of {len(todo)} cells{how[1]}; the "
                           f"finished cells are kept in {root}/cells, run the command again "
                           "to continue")

    # -- keeping workers between runs -----------------------------------------------------
    def __enter__(self) -> Grid:
        self.open()
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def open(self) -> None:
        """Keep the workers between runs until :meth:`close` (a ``with`` block does both);
        with Dask, connect now, so that a bad address or a wrong worker is refused before
        any work."""
        self._backend.open()

    def close(self) -> None:
        self._backend.close()
