"""A grid's backend: the interface every backend offers, and the outcomes it yields.

Not a paper concept. A backend runs cells somewhere (``local.py``: this machine;
``dask.py``: a cluster) and yields an :class:`Outcome` for each thing that happens to a
cell: it started, finished, failed, or ended without a result through no fault of its own
(its worker was stopped by a signal and saved a checkpoint, or its worker died). It
decides nothing about what follows: the runner (``runner.py``) holds the one retry rule
and the one interrupt message, and hands a cell that may run again back through
:meth:`Backend.requeue`. Between two outcomes the backend's generator is suspended, so a
requeued cell is in its queue before it looks for the next one.
"""
from __future__ import annotations

from collections.abc import Generator
from dataclasses import dataclass, field
from enum import Enum
from typing import Any, Protocol

from rfdan.grid.cells import Cell


class Event(Enum):
    STARTED = "started"
    FINISHED = "finished"    # result and seconds
    FAILED = "failed"        # the cell raised: ``why`` is its error (a traceback whole)
    STOPPED = "stopped"      # its worker alone was stopped and saved a checkpoint
    DIED = "died"            # its worker died while it ran alone: charged to this cell
    LOST = "lost"            # its worker died beside others: not charged, runs alone next


@dataclass(frozen=True)
class Outcome:
    """One thing that happened to one cell."""
    event: Event
    cell: Cell
    result: dict[str, Any] = field(default_factory=dict)
    seconds: float = 0.0
    why: str = ""


class Backend(Protocol):
    """Where a grid's cells run."""

    def open(self) -> None:
        """Keep workers (a pool, a Dask client) until :meth:`close`."""

    def run(self, root: str, todo: list[Cell]) -> Generator[Outcome, None, None]:
        """Run ``todo`` (and whatever is requeued meanwhile), yielding each outcome."""
        ...

    def requeue(self, outcome: Outcome) -> None:
        """Run this cell again (the runner's retry rule allowed it)."""

    def close(self) -> None:
        """Let the workers go."""
