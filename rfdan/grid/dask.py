"""The grid's Dask backend: the cells on a Dask distributed cluster.

Not a paper concept. With an ``address`` the grid joins a running scheduler (its workers
must see ``root`` at the same path); without one it starts a ``LocalCluster`` of ``jobs``
one-thread worker processes. Refused in one line: an unreachable address (within
``connect_timeout``), a missing ``[cluster]`` extra, a cluster without workers, or workers
whose rfdan (its version and a hash of its source files) differs from this process's. A
worker that dies mid-cell is Dask's to reschedule (``allowed-failures`` is the grid's
``retries``); a cell stopped by a signal saved a checkpoint and is reported ``STOPPED``,
and submitted again when the runner's retry rule allows it (``runner.py``).

**A worker asked to stop** (retired by ``adapt``, at its ``--lifetime``, closed) runs
:class:`StopCellsOnClose`'s teardown, which asks the process's cells to stop
(``rfdan/stop.py``): a training run saves a checkpoint at the end of its iteration. The
scheduler may already have moved the cell to another worker; that run waits for the first
to let go of the cell's lock (``cells.one_run_at_a_time``) and resumes from what it saved.
"""
from __future__ import annotations

import asyncio
import time
from collections.abc import Generator
from typing import Any

from rfdan.errors import Interrupted, RfdanError
from rfdan.grid.backend import Event, Outcome
from rfdan.grid.cells import Cell, Log, cells_running, code_version, describe, timed_cell
from rfdan.grid.settings import GridSettings
from rfdan.stop import clear_stop, request_stop

try:  # the [cluster] extra; without it the backend refuses in open()
    from distributed.diagnostics.plugin import WorkerPlugin
except ImportError:
    WorkerPlugin = object  # type: ignore[misc,assignment]


class DaskBackend:
    """A Dask client (and the LocalCluster it started, if any), kept while the grid is open."""

    def __init__(self, settings: GridSettings, log: Log):
        self.grid, self.log = settings, log
        self.client: Any = None
        self._cluster: Any = None
        self._completed: Any = None  # the run's as_completed, which a requeue joins
        self._futures: dict[Any, Cell] = {}
        self._waiting: list[str] = []  # submitted, not yet reported started
        self._root = ""

    def open(self) -> None:
        """Connect now (or start the LocalCluster), so that a bad address or a wrong worker
        is refused before any work; kept until :meth:`close`."""
        if self.client is not None:
            return
        try:
            import dask
            from distributed import Client, LocalCluster
        except ImportError:
            raise RfdanError("--backend dask: needs the cluster extra "
                             "(pip install -c constraints.txt 'rfdan[cluster]')") from None
        # How often a cell may lose its worker before it fails; for a LocalCluster (an
        # outside scheduler reads its own distributed.scheduler.allowed-failures).
        with dask.config.set({"distributed.scheduler.allowed-failures": self.grid.retries}):
            if self.grid.address:
                try:
                    client = Client(self.grid.address, timeout=self.grid.connect_timeout)
                except Exception as exc:  # refused, timed out, malformed: one line each
                    raise RfdanError(f"--address: no Dask scheduler answered at "
                                     f"{self.grid.address} within "
                                     f"{self.grid.connect_timeout:.0f} s ({exc})") from None
            else:
                # The dashboard needs bokeh (not in the cluster extra); on a free port if so.
                self._cluster = LocalCluster(n_workers=self.grid.jobs, threads_per_worker=1,
                                             processes=True,
                                             dashboard_address=":0" if _has_bokeh() else None)
                client = Client(self._cluster)
        self.client = client
        if self.grid.address or _has_bokeh():
            self.log(f"grid: Dask dashboard at {client.dashboard_link}")
        else:
            self.log("grid: no Dask dashboard for this LocalCluster (it needs bokeh: "
                          "pip install -c constraints.txt 'rfdan[dashboard]')")
        try:
            self._check_workers()
        except BaseException:
            self.close()
            raise

    def close(self) -> None:
        if self.client is not None:
            self.client.close()
            self.client = None
        if self._cluster is not None:
            self._cluster.close()
            self._cluster = None

    def _check_workers(self) -> None:
        try:
            self.client.wait_for_workers(1, timeout=self.grid.wait_for_workers)
        except Exception:
            raise RfdanError(f"--address: the scheduler at {self.grid.address} has no "
                             f"workers (none joined within {self.grid.wait_for_workers:g} s; "
                             "--wait-for-workers waits longer)") from None
        self.client.register_plugin(StopCellsOnClose(), name=StopCellsOnClose.name)
        ours = code_version()
        wrong = {w: v for w, v in self.client.run(code_version).items() if v != ours}
        if wrong:
            worker, version = next(iter(wrong.items()))
            raise RfdanError(f"--address: {len(wrong)} worker(s) run another rfdan ({worker}: "
                             f"{version}; this client: {ours}); install the same on every worker")

    def run(self, root: str, todo: list[Cell]) -> Generator[Outcome, None, None]:
        opened_here = self.client is None
        self.open()  # first: it refuses a missing extra in one line
        from distributed import as_completed  # the [cluster] extra, there since open()
        try:
            self._root, self._futures = root, {}
            for cell in todo:
                # A cell that joins late is checked by the worker itself (run_cell).
                self._futures[self._submit(root, cell)] = cell
            # Dask starts the cells as its worker threads free up and tells us only when
            # they end: they are reported started in submission order as slots free up (a
            # cell that ends before its turn was reported is reported started then).
            self.log(f"grid: {len(todo)} cells submitted to {len(self.client.nthreads())} "
                     "worker(s)")
            self._waiting = [cell.name for cell in todo]
            slots = sum(self.client.nthreads().values())
            for cell in todo[:slots]:
                self._waiting.remove(cell.name)
                yield Outcome(Event.STARTED, cell)
            self._completed = as_completed(self._futures)
            for future in self._completed:
                cell = self._futures.pop(future)
                early = cell.name in self._waiting
                if early:
                    self._waiting.remove(cell.name)
                    yield Outcome(Event.STARTED, cell)
                exc = future.exception() if future.status != "finished" else None
                if exc is None:
                    result, seconds = future.result()
                    yield Outcome(Event.FINISHED, cell, result, seconds)
                elif isinstance(exc, Interrupted):
                    # Its worker alone was stopped and saved a checkpoint: it may resume.
                    yield Outcome(Event.STOPPED, cell, why=f"{exc}; it resumes")
                else:
                    yield Outcome(Event.FAILED, cell, why=describe(exc))
                if self._waiting and not early:  # its slot went to the next one
                    name = self._waiting.pop(0)
                    yield Outcome(Event.STARTED, next(c for c in self._futures.values()
                                                      if c.name == name))
        finally:
            self._completed = None
            if opened_here:
                self.close()

    def requeue(self, outcome: Outcome) -> None:
        again = self._submit(self._root, outcome.cell)
        self._futures[again] = outcome.cell
        self._waiting.append(outcome.cell.name)
        self._completed.add(again)

    def _submit(self, root: str, cell: Cell) -> Any:
        """One run of a cell, under a key of its own (Dask would reuse a finished key)."""
        return self.client.submit(timed_cell, root, cell, self.grid.threads, code_version(),
                                  self.grid.keep, tensorboard=self.grid.tensorboard,
                                  pure=False, key=f"rfdan-cell-{cell.name}-{time.time_ns()}")


class StopCellsOnClose(WorkerPlugin):
    """On every worker: when it closes, its cells save and stop (within ``grace`` s)."""
    name = "rfdan-stop-cells-on-close"
    grace = 120.0  # an iteration and a checkpoint of the long budget's largest cell, with room

    async def teardown(self, worker: Any) -> None:
        request_stop(f"its Dask worker {worker.address} is closing")
        deadline = time.monotonic() + self.grace
        while cells_running() and time.monotonic() < deadline:
            await asyncio.sleep(0.1)
        clear_stop()


def _has_bokeh() -> bool:
    """Whether this process can serve a LocalCluster's dashboard (bokeh is optional)."""
    import importlib.util
    return importlib.util.find_spec("bokeh") is not None
