"""A toy artefact in one file, as docs/extending.md tells a newcomer to write one: its
cells, its runner, its kept section, its renderer and its ``ARTEFACT``. The test adds it
to ``rfdan.experiments.paper.ARTEFACTS`` (the one line) and finds it in all four readers.
(A module, so that the grid's cells are importable by name.)"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rfdan.atomic import atomic_write_json, atomic_write_text
from rfdan.experiments.artefact import Artefact, RunRequest
from rfdan.experiments.budgets import open_experiment
from rfdan.experiments.kept_target import KeptTarget, score
from rfdan.experiments.report import fmt, markdown_table, summarise
from rfdan.grid import Cell


@dataclass(frozen=True)
class ToyBudget:
    seeds: tuple[int, ...]


BUDGETS = {"quick": ToyBudget((0, 1)), "default": ToyBudget((0, 1, 2)),
           "long": ToyBudget((0, 1, 2))}
PAPER = {"square root": 0.5}


def seed_cell(root: str, seed: int) -> dict[str, Any]:
    """One cell: a number that depends on the seed."""
    return {"cumulative_iou": (seed + 1) / 4}


def results_table(r: Mapping[str, Any]) -> str:
    rows = [[name, fmt(row["cumulative_iou"]), f"{r['paper'][name]:.2f}"]
            for name, row in r["rows"].items()]
    return markdown_table(["row", "ours", "paper"], rows)


def grid_cells(seeds: tuple[int, ...]) -> list[Cell]:
    return [Cell(f"toy-seed{s}", seed_cell, {"seed": s}) for s in seeds]


def run(request: RunRequest) -> list[Path]:
    budget, grid, root = open_experiment(BUDGETS, request.budget, request.out,
                                        f"results/toy-{request.budget}", request.grid,
                                        request.log, table="toy")
    seeds = budget.seeds
    done = grid.run(root, grid_cells(seeds))
    results = {"budget": request.budget, "paper": PAPER, "rows": {"square root": {
        "cumulative_iou": summarise([done[f"toy-seed{s}"]["cumulative_iou"] for s in seeds])}}}
    atomic_write_json(root / "results.json", results)
    atomic_write_text(root / "table.md", "# Toy table\n\n" + results_table(results))
    return [root / "table.md"]


def kept_section(keep: Path, budget: str) -> tuple[str, str, KeptTarget]:
    cells = grid_cells(BUDGETS[budget].seeds)
    names = [c.name for c in cells]
    target = KeptTarget(keep, "toy", cells)
    return "Table 9", f"## Table 9: the toy\n\n{score(target, names, 0.5)}\n", target


ARTEFACT = Artefact(name="toy", title="Table 9", section="none", budgets=tuple(BUDGETS),
                    run=run, folders=("toy",), paper=PAPER, claims={"toy": "toys are fun."},
                    table="9", kept=kept_section, render=results_table)
