"""The grid's local backend: the cells on this machine, in this process or a process pool.

Not a paper concept. With ``jobs == 1`` the cells run one after another in this process
(their log lines go to the grid's log); otherwise in a spawned process pool of ``jobs``
workers, each with ``threads`` torch and numba threads. A worker that dies mid-cell (killed,
out of memory) breaks the pool: the pool is rebuilt and the cell runs again, up to
``retries`` more times, and resumes from its checkpoint. Which of the cells a broken pool
ran killed it is known only when a cell ran alone, so a cell lost beside others is not
charged and runs alone next time.
"""
from __future__ import annotations

import contextlib
import os
import signal

from typing import TYPE_CHECKING, Any

from rfdan.errors import Interrupted, Terminated
from rfdan.experiments.cells import Cell, Progress, describe, logging_to, timed_cell, worker_init

if TYPE_CHECKING:
    from rfdan.experiments.grid import Grid


class LocalBackend:
    """This machine's processes; the pool is kept between runs while the grid is open."""

    def __init__(self, grid: Grid):
        self.grid = grid
        self.kept = False  # keep the pool between runs (the grid is open)
        self._pool: Any = None

    def open(self) -> None:
        self.kept = True

    def close(self) -> None:
        self.kept = False
        self._close_pool()

    def run(self, root: str, todo: list[Cell], results: dict, failures: dict,
            progress: Progress) -> None:
        if self.grid.jobs == 1:
            self._run_here(root, todo, results, failures, progress)
        else:
            self._run_pool(root, todo, results, failures, progress)

    def _run_here(self, root: str, todo: list[Cell], results: dict, failures: dict,
                  progress: Progress) -> None:
        with logging_to(self.grid.log):
            for cell in todo:
                progress.start(cell.name)
                # A cell that raises here stops the grid, traceback and all (a bug).
                try:
                    results[cell.name], seconds = timed_cell(root, cell, self.grid.threads,
                                                            keep=self.grid.keep)
                except Interrupted as exc:
                    # A training cell stopped by Ctrl-C or SIGTERM says how to resume its own
                    # run; in a grid the way on is the same command, which resumes that run.
                    done = sum(1 for c in todo if c.name in results)
                    raise Interrupted(
                        f"grid: interrupted after {done} of {len(todo)} cells, in "
                        f"{cell.name} ({str(exc).split(';')[0]}; it continues from its "
                        f"checkpoint); the finished cells are kept in {root}/cells, run the "
                        "command again to continue") from None
                progress.finish(cell.name, seconds)

    def _local_pool(self) -> Any:
        """The spawned process pool, made once and kept while the grid is open."""
        if self._pool is None:
            from concurrent.futures import ProcessPoolExecutor
            from multiprocessing import get_context
            self._pool = ProcessPoolExecutor(self.grid.jobs, mp_context=get_context("spawn"),
                                             initializer=worker_init,
                                             initargs=(self.grid.threads,))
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
                    while queue and len(running) < self.grid.jobs and not broken:
                        if running and (queue[0].name in alone
                                        or any(c.name in alone for c in running.values())):
                            break
                        cell = queue.popleft()
                        try:
                            future = pool.submit(timed_cell, root, cell, self.grid.threads, None,
                                                     self.grid.keep)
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
                        elif isinstance(exc, Interrupted) and runs[cell.name] <= self.grid.retries:
                            # Its worker alone was stopped (SIGTERM, SIGINT) and saved a
                            # checkpoint: run it again, and it resumes.
                            progress.requeue(cell.name, f"{exc}; it resumes")
                            queue.append(cell)
                        else:
                            failures[cell.name] = describe(exc)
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
                    if deaths[cell.name] > self.grid.retries:
                        failures[cell.name] = f"its worker died {deaths[cell.name]} times"
                        progress.fail(cell.name, failures[cell.name])
                    else:
                        progress.requeue(cell.name, "a worker died; it resumes in a new pool")
                        queue.appendleft(cell)
        except Terminated:
            # SIGTERM to this process: its workers are told too (a training cell saves a
            # checkpoint and stops), and none is left running once the grid has gone.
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
