"""An artefact of the paper: one table or figure as one value (paper section 4).

Not a paper concept but how the paper's results section is held: each table or figure is
one :class:`Artefact` (its name, budgets, result folders, how it runs, the paper's figures
and claims, whether its cells can be kept, its section of the kept report, its renderer),
and ``rfdan/experiments/paper.py`` lists them in one ordered tuple. ``rfdan reproduce``,
``rfdan table``, ``rfdan kept-report`` and ``docs/make_results.py`` read that list and
nothing else, so adding a table is one new file (its cells, its runner, its
``ARTEFACT``) and one line in the list (``docs/extending.md``).
"""
from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rfdan.grid import Grid

Log = Callable[[str], None]


@dataclass(frozen=True)
class RunRequest:
    """What a run of an artefact is asked for: the options every artefact takes, and the
    few only some take (each artefact says which in ``options``)."""
    budget: str
    out: Path | None          # its results folder (None: the artefact's default)
    grid: Grid
    log: Log
    agent: str = "predictive"   # Figures 7-8's DAN (option "agent")
    q_targets: str = "taken"    # ... and its Q rule
    rows: tuple[str, ...] | None = None  # Table 4's rows (option "rows")
    together: tuple[str, ...] = ()  # the artefacts of this one's group that also run now
    settings: tuple[tuple[str, Any], ...] = ()  # --set: trainer overrides of every cell


Runner = Callable[[RunRequest], list[Path]]        # -> the table.md files it wrote
Renderer = Callable[[Mapping[str, Any]], str]      # a results.json -> its markdown table
# (keep, budget) -> (label, text, target), or None where none of its cells are kept there
KeptSection = Callable[[Path, str], tuple[str, str, Any] | None]


@dataclass(frozen=True)
class Artefact:
    """One table or figure of the paper (or of rfdan's own, where ``section`` says so)."""
    name: str                  # the target of `rfdan reproduce`: table2, fig7, ...
    title: str                 # as a report heads it: "Table 2", "Figures 7a and 7b"
    section: str               # the paper's section ("4.2"), or "rfdan" for our own
    budgets: tuple[str, ...]   # the budget names it knows
    run: Runner
    folders: tuple[str, ...]   # its results folders under `rfdan reproduce --out`
    paper: Mapping[str, Any] = field(default_factory=dict)  # the paper's figures by row
    claims: Mapping[str, str] = field(default_factory=dict)  # the paper's claims by folder
    claim_has_numbers: frozenset[str] = frozenset()  # folders whose claim the text numbers
    keepable: bool = True      # whether --keep may carry its cells
    keep_refused: str = ""     # the line --keep gets when it may not
    table: str | None = None   # `rfdan table NUMBER` (None: not one of its numbers)
    in_reproduce: bool = True  # whether `rfdan reproduce` runs it
    options: frozenset[str] = frozenset()  # RunRequest fields beyond the common ones
    group: str | None = None   # artefacts sharing a workspace run as one (Figures 7-8)
    kept: KeptSection | None = None  # its section of `rfdan kept-report`
    render: Renderer | None = None   # its table from a results.json (docs/results.md)

    def default_out(self, budget: str) -> Path:
        return Path(f"results/{self.folders[0].split('/')[0]}-{budget}")


def by_name(artefacts: tuple[Artefact, ...], name: str) -> Artefact:
    """The artefact of that name (a KeyError for a name no artefact has)."""
    for artefact in artefacts:
        if artefact.name == name:
            return artefact
    raise KeyError(name)
