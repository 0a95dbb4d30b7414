"""The paper's Table 2: the original dense DANs against the shared ConvLSTM-DAN (section 4.2).

Paper section 4.2 ("ConvLSTM-DAN vs. original DAN") and Table 2: *Separate Dense* (M-net
and Q-net are separate networks, dense layers followed by an LSTM), *Shared Dense* (shared
initial layers, separate outputs; more layers than the separate one) and *Shared Conv.*
(ConvLSTM-DAN), with their IoU and parameter counts (paper: 0.17 / 0.25 / 0.35 and
82,216 / 89,858 / 39,234). The networks are ``rfdan/dan/networks.py``'s, sized by the presets in
``configs/`` (``dense-separate``, ``dense-shared``, ``convlstm-39k``) to the paper's counts;
the table prints ours beside the paper's.

The paper does not say on which spec, for how long, or which IoU; rfdan trains each
network on spec A (Table 1), for the budget's episodes, and scores the cumulative IoU on
fresh test episodes (mean and standard deviation over seeds; ``docs/worlds.md``). Every
row uses rfdan's all-action Q targets (``q_targets: all``). ``rfdan table 2`` runs its
cells through the grid runner (``rfdan/grid/runner.py``), so it is resumable.
"""
from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from rfdan.atomic import atomic_write_json, atomic_write_text
from rfdan.dan.config import TrainConfig, load_config
from rfdan.experiments.artefact import Artefact, RunRequest
from rfdan.experiments.budgets import Settings, open_experiment, overrides_text
from rfdan.experiments.kept_target import KeptTarget, progress_note
from rfdan.experiments.report import (
    InvocationClock,
    fmt,
    markdown_table,
    progress_marks,
    seed_values,
    summarise,
)
from rfdan.experiments.table3 import BUDGETS as TABLE3_BUDGETS
from rfdan.experiments.table3 import TableBudget
from rfdan.experiments.workspace import Workspace, read_curve
from rfdan.grid import Grid
from rfdan.grid.cells import Cell, cell_log
from rfdan.log import logger
from rfdan.world.spec_file import load_spec

LOG = logger("experiments")  # rfdan/log.py: a line at a time, through logging

MODELS = {"Sep. Dense": "dense-separate", "Shared Dense": "dense-shared",
          "Shared Conv.": "convlstm-39k"}  # row -> preset in configs/
PAPER = {"Sep. Dense": (0.17, 82_216), "Shared Dense": (0.25, 89_858),
         "Shared Conv.": (0.35, 39_234)}
SPEC = "A"
BUDGETS: dict[str, TableBudget] = TABLE3_BUDGETS  # the 20-band budgets of Table 3


def cell_config(budget: TableBudget, row: str, seed: int,
                threads: int | None = None) -> TrainConfig:
    config = load_config(MODELS[row]).replace(episodes=budget.episodes, seed=seed,
                                              **dict(budget.config))
    return config.replace(threads=threads) if threads else config


def parameters(row: str, budget: TableBudget) -> int:
    """The row's parameter count on spec A, as the budget builds it."""
    from rfdan.dan.learner import net_config_for
    from rfdan.dan.networks import build_network, parameter_count
    config = cell_config(budget, row, 0, None)
    return parameter_count(build_network(net_config_for(config, load_spec(SPEC))))


def cell_name(row: str, seed: int) -> str:
    return f"{SPEC}-{MODELS[row]}-seed{seed}"


def train_and_test(root: str, row: str, seed: int, budget: TableBudget,
                   threads: int) -> dict[str, Any]:
    """One cell of the grid: train a row's network and test it (``rfdan/grid/runner.py``)."""
    from rfdan.dan.agent import load_agent
    ws = Workspace(root, 0, log=cell_log)
    spec = load_spec(SPEC)
    model = ws.train(cell_name(row, seed), spec, cell_config(budget, row, seed, threads))
    return ws.evaluate(f"{cell_name(row, seed)}-test", lambda: load_agent(model), spec,
                       budget.test_episodes, seed, row)


def grid_cells(b: TableBudget, threads: int) -> list[Cell]:
    """Every cell of the table: a dense or shared DAN, trained and tested, per seed."""
    return [Cell(cell_name(row, seed), train_and_test,
                 dict(row=row, seed=seed, budget=b, threads=threads))
            for row in MODELS for seed in b.seeds]


def run_table2(budget: str = "default", out: str | Path | None = None,
               grid: Grid | None = None, log: Callable[[str], None] = LOG, settings: Settings = ()) -> Path:
    """Train, test and tabulate every cell through ``grid``; returns the path of ``table.md``."""
    b, grid, root = open_experiment(BUDGETS, budget, out, f"results/table2-{budget}", grid,
                                    log, table=2, settings=settings)
    cells = grid_cells(b, grid.threads)
    clock = InvocationClock(grid)
    log(f"Table 2 ({budget} budget) in {root}")
    done = grid.run(root, cells)
    results = {(row, seed): done[cell_name(row, seed)] for row in MODELS for seed in b.seeds}
    path = write_table(root, b, budget, results, clock.text())
    log(f"wrote {path}")
    return path


def write_table(root: Path, b: TableBudget, budget: str, results: dict, timing: str) -> Path:
    data: dict[str, dict[str, Any]] = {}
    for row in MODELS:
        values = [results[row, s] for s in b.seeds]
        data[row] = {"cumulative_iou": summarise([r["cumulative_iou"] for r in values]),
                     "parameters": parameters(row, b),
                     "block_iou_late": summarise([r["block_iou_late"] for r in values]),
                     "paper": {"iou": PAPER[row][0], "parameters": PAPER[row][1]},
                     "learning_curves": {s: read_curve(root / "runs" / cell_name(row, s))
                                         for s in b.seeds}}
    everything = {"budget": budget, "seeds": list(b.seeds), "episodes": b.episodes,
                  "spec": SPEC, "rows": data}
    progress = [[row, progress_marks(list(data[row]["learning_curves"].values()))]
                for row in MODELS]
    seeds = ", ".join(map(str, b.seeds))
    text = (f"# Table 2: the original dense DANs against the shared ConvLSTM-DAN\n\n"
            f"Spec {SPEC} (the paper does not name its spec), budget {budget}: {b.episodes} "
            f"training episodes per cell; cumulative IoU mean ± standard deviation over "
            f"seeds {seeds}, {b.test_episodes} test episodes per seed. Q rule of every row: "
            f"rfdan's all-action targets (q_targets: all). Trainer overrides: "
            f"{overrides_text(b.config)}. Parameters on 20 bands. "
            f"{timing}\n\n" + results_table(everything)
            + "\nHow far from convergence: validation cumulative IoU (mean over seeds) at a "
              "quarter, half, three quarters and all of the budget:\n\n"
            + markdown_table(["model", "validation IoU at 1/4, 1/2, 3/4, end"], progress))
    atomic_write_text(root / "table.md", text)
    atomic_write_json(root / "results.json", everything)
    return root / "table.md"


# -- its one table, and where it is drawn from kept cells ---------------------------------
def results_table(r: Mapping[str, Any], notes: Mapping[str, str] | None = None) -> str:
    """The table of Table 2 from its results (``rfdan table 2``'s ``results.json``, a
    reproduce target's, or the kept cells' so far): ``table.md``, the results page and the
    kept report all draw it here. ``notes``: a last column, by row (the kept report's
    seeds finished and runs not yet flat)."""
    rows = []
    for name, row in r["rows"].items():
        cum = row.get("cumulative_iou")
        rows.append([name, fmt(cum) if cum else "–", seed_values(cum) if cum else "",
                     f"{row['paper']['iou']:.2f}", f"{row['parameters']:,}",
                     f"{row['paper']['parameters']:,}",
                     *([notes.get(name, "")] if notes is not None else [])])
    return markdown_table(["model", "rfdan: cumulative IoU", "seeds", "paper",
                           "rfdan: parameters", "paper: parameters",
                           *(["so far"] if notes is not None else [])], rows)


def kept_section(keep: Path, budget_name: str) -> tuple[str, str, KeptTarget]:
    """Table 2 from the cells kept under ``keep`` (``rfdan kept-report``): the seeds
    finished so far, and the runs that had not flattened."""
    budget = BUDGETS[budget_name]
    target = KeptTarget(keep, "table2", grid_cells(budget, 1))
    rows: dict[str, dict[str, Any]] = {}
    notes: dict[str, str] = {}
    for row in MODELS:
        names = [cell_name(row, s) for s in budget.seeds]
        values = target.values(names)
        rows[row] = {"cumulative_iou": summarise(values) if values else None,
                     "parameters": parameters(row, budget),
                     "paper": {"iou": PAPER[row][0], "parameters": PAPER[row][1]}}
        notes[row] = progress_note(target, names)
    return "Table 2", ("## Table 2: the dense DANs against the shared ConvLSTM-DAN\n\n"
                       f"Spec A, {budget.episodes:,} training episodes a cell, "
                       f"{budget.test_episodes} test episodes a seed; cumulative IoU, mean ± "
                       f"sd over seeds. Every row used rfdan's all-action Q rule, not the "
                       f"paper's.\n\n" + results_table({"rows": rows}, notes)), target


def run_artefact(request: RunRequest) -> list[Path]:
    return [run_table2(request.budget, request.out, request.grid, request.log, settings=request.settings)]


ARTEFACT = Artefact(
    name="table2", title="Table 2", section="4.2", budgets=tuple(BUDGETS), run=run_artefact,
    folders=("table2",), paper=PAPER, table="2", kept=kept_section, render=results_table)
