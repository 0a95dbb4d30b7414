"""The grid's local backend: the cells on this machine, in this process or a process pool.

Not a paper concept. With ``jobs == 1`` the cells run one after another in this process
(their log lines go to the grid's log); otherwise in a spawned process pool of ``jobs``
workers, each with ``threads`` torch and numba threads. A worker that dies mid-cell (killed,
out of memory) breaks the pool: the pool is rebuilt and the cells it ran are handed to the
runner, whose retry rule decides (``runner.py``). Which of the cells a broken pool ran
killed it is known only when a cell ran alone, so a cell lost beside others is reported
``LOST`` (not charged) and runs alone next time.
"""
from __future__ import annotations

import contextlib
import os
import signal
from collections import deque
from collections.abc import Generator
from typing import Any

from rfdan.errors import Interrupted, Terminated
from rfdan.grid.backend import Event, Outcome
from rfdan.grid.cells import Cell, Log, describe, local_cell, timed_cell, worker_init
from rfdan.grid.settings import GridSettings


class LocalBackend:
    """This machine's processes; the pool is kept between runs while the grid is open."""

    def __init__(self, settings: GridSettings, log: Log):
        self.settings, self.log = settings, log
        self.kept = False  # keep the pool between runs (the grid is open)
        self._pool: Any = None
        self._queue: deque[Cell] = deque()
        self._alone: set[str] = set()  # lost with others: run alone until known innocent

    def open(self) -> None:
        self.kept = True

    def close(self) -> None:
        self.kept = False
        self._close_pool()

    def requeue(self, outcome: Outcome) -> None:
        # A cell whose worker died goes first (it resumes); one stopped by a signal last.
        if outcome.event is Event.STOPPED:
            self._queue.append(outcome.cell)
        else:
            self._queue.appendleft(outcome.cell)

    def run(self, root: str, todo: list[Cell]) -> Generator[Outcome, None, None]:
        if self.settings.jobs == 1:
            return self._run_here(root, todo)
        return self._run_pool(root, todo)

    def _run_here(self, root: str, todo: list[Cell]) -> Generator[Outcome, None, None]:
        # A cell that raises here stops the grid, traceback and all (a bug); one stopped by
        # Ctrl-C or SIGTERM raises Interrupted, which the runner turns into its message.
        for cell in todo:
            yield Outcome(Event.STARTED, cell)
            result, seconds = timed_cell(root, cell, self.settings.threads,
                                         keep=self.settings.keep, log=self.log,
                                         tensorboard=self.settings.tensorboard)
            yield Outcome(Event.FINISHED, cell, result, seconds)

    def _local_pool(self) -> Any:
        """The spawned process pool, made once and kept while the grid is open."""
        if self._pool is None:
            from concurrent.futures import ProcessPoolExecutor
            from multiprocessing import get_context
            self._pool = ProcessPoolExecutor(self.settings.jobs, mp_context=get_context("spawn"),
                                             initializer=worker_init,
                                             initargs=(self.settings.threads,))
        return self._pool

    def _run_pool(self, root: str, todo: list[Cell]) -> Generator[Outcome, None, None]:
        from concurrent.futures import FIRST_COMPLETED, wait
        from concurrent.futures.process import BrokenProcessPool
        jobs, queue = self.settings.jobs, self._queue
        queue.clear()
        queue.extend(todo)
        try:
            while queue:
                lost: list[Cell] = []  # the cells a pool ran when one of its workers died
                broken = False
                pool = self._local_pool()
                running: dict[Any, Cell] = {}
                while queue or running:
                    # Submit no more than the pool runs, so "running" means running; a
                    # suspect runs alone, so that a death is charged to the cell that died.
                    while queue and len(running) < jobs and not broken:
                        if running and (queue[0].name in self._alone
                                        or any(c.name in self._alone for c in running.values())):
                            break
                        cell = queue.popleft()
                        try:
                            future = pool.submit(local_cell, root, cell, self.settings.threads,
                                                 None, self.settings.keep,
                                                 self.settings.tensorboard)
                        except BrokenProcessPool:
                            queue.appendleft(cell)
                            broken = True
                            break
                        running[future] = cell
                        yield Outcome(Event.STARTED, cell)
                    if not running:
                        break
                    finished, _ = wait(running, return_when=FIRST_COMPLETED)
                    for future in finished:
                        cell = running.pop(future)
                        exc = future.exception()
                        if exc is None:
                            result, seconds = future.result()
                            self._alone.discard(cell.name)
                            yield Outcome(Event.FINISHED, cell, result, seconds)
                        elif isinstance(exc, BrokenProcessPool):
                            lost.append(cell)  # the pool is lost with every cell it ran
                            broken = True
                        elif isinstance(exc, Interrupted):
                            # Its worker alone was stopped (SIGTERM, SIGINT) and saved a
                            # checkpoint: it may run again, and resume.
                            yield Outcome(Event.STOPPED, cell, why=f"{exc}; it resumes")
                        else:
                            yield Outcome(Event.FAILED, cell, why=describe(exc))
                if broken:
                    self._close_pool()
                # Which lost cell killed its worker is known only when it ran alone; a
                # cell lost beside others is not charged, and runs alone next time.
                for cell in lost:
                    if len(lost) > 1:
                        self._alone.add(cell.name)
                    yield Outcome(Event.DIED if len(lost) == 1 else Event.LOST, cell,
                                  why="a worker died; it resumes in a new pool")
        except (Terminated, KeyboardInterrupt):
            # SIGTERM or Ctrl-C to this process: its workers are told (SIGTERM: a training
            # cell saves a checkpoint and stops; an idle worker ignores Ctrl-C itself), and
            # none is left running once the grid has gone.
            self._close_pool(terminate=True)
            raise
        finally:
            if not self.kept:
                self._close_pool()

    def _close_pool(self, terminate: bool = False) -> None:
        if self._pool is not None:
            if terminate:
                for process in list((self._pool._processes or {}).values()):
                    with contextlib.suppress(ProcessLookupError):
                        os.kill(process.pid, signal.SIGTERM)
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None
