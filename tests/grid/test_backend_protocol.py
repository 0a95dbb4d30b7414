"""The runner's one retry rule and one interrupt message (rfdan/grid/runner.py), against a
scripted backend: a backend only reports outcomes; the runner decides what follows."""
from __future__ import annotations

from collections import deque

import pytest

from rfdan.errors import Interrupted, RfdanError
from rfdan.grid import Cell, Grid
from rfdan.grid.backend import Event, Outcome


def nothing(root: str) -> dict:
    return {}


class Scripted:
    """A backend that plays each cell's scripted runs: one event per run, in order."""

    def __init__(self, script: dict[str, list[Event]]):
        self.script = {name: deque(events) for name, events in script.items()}
        self.runs: list[str] = []
        self.queue: deque[Cell] = deque()

    def open(self) -> None: ...

    def close(self) -> None: ...

    def requeue(self, outcome: Outcome) -> None:
        self.queue.append(outcome.cell)

    def run(self, root, todo):
        self.queue.extend(todo)
        while self.queue:
            cell = self.queue.popleft()
            self.runs.append(cell.name)
            yield Outcome(Event.STARTED, cell)
            event = self.script[cell.name].popleft()
            if event is Event.FINISHED:
                yield Outcome(event, cell, {"ok": True}, 1.0)
            else:
                yield Outcome(event, cell, why=f"{event.value} once")


def grid_with(script: dict[str, list[Event]], retries: int = 2) -> tuple[Grid, Scripted]:
    grid = Grid(jobs=1, retries=retries, log=lambda line: None)
    grid._backend = backend = Scripted(script)
    return grid, backend


def test_a_cell_runs_again_at_most_retries_times_and_a_lost_run_is_not_charged(tmp_path):
    E = Event
    grid, backend = grid_with({
        "stopped": [E.STOPPED, E.STOPPED, E.FINISHED],   # two charged ends: retries 2 allow it
        "lost": [E.LOST, E.LOST, E.LOST, E.FINISHED],     # lost beside others: never charged
        "dies": [E.DIED, E.DIED, E.DIED],                 # the third charged end is one too many
        "raises": [E.FAILED]})                           # a cell that raises is not retried
    cells = [Cell(name, nothing) for name in backend.script]
    with pytest.raises(RfdanError) as failed:
        grid.run(tmp_path, cells)
    message = str(failed.value)
    assert message.startswith("grid: 2 of 4 cells failed")
    assert "dies: its worker died 3 times" in message and "raises: failed once" in message
    assert backend.runs.count("stopped") == 3 and backend.runs.count("lost") == 4
    assert backend.runs.count("dies") == 3 and backend.runs.count("raises") == 1
    assert grid.ran == {f"{tmp_path.resolve()}/{n}" for n in ("stopped", "lost")}


def test_an_interrupt_in_this_process_ends_the_grid_with_its_one_message(tmp_path):
    class Interrupting(Scripted):
        def run(self, root, todo):
            yield Outcome(Event.STARTED, todo[0])
            raise Interrupted("interrupted after 3 of 9 steps; saved a resumable checkpoint")

    grid = Grid(jobs=1, log=lambda line: None)
    grid._backend = Interrupting({})
    with pytest.raises(Interrupted) as stopped:
        grid.run(tmp_path, [Cell("a", nothing), Cell("b", nothing)])
    assert str(stopped.value) == (
        f"grid: interrupted after 0 of 2 cells, in a (interrupted after 3 of 9 steps; it "
        f"continues from its checkpoint); the finished cells are kept in "
        f"{tmp_path.resolve()}/cells, run the command again to continue")
