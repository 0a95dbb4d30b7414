"""The paper's Table 3: four DAN configurations in three environments (section 4.2).

Rows: ConvLSTM-DAN with the ``db_iou`` reward, ConvLSTM-DAN with ``in_iou``,
Predictive-DAN and InfoMax-DAN, plus the scan and expert baselines and each world's
ceiling (``rfdan/world/ceiling.py``, computed from the test episodes' truth). Columns: the
stationary, non-stationary and multi-class environments (``specs/stationary.yaml``,
``specs/nonstationary.yaml``, ``specs/multiclass.yaml``). A cell is trained for each seed
and scored by cumulative IoU on fresh test episodes (in the multi-class world a detection
counts only with the right class, ``rfdan/world/multiclass.py``); the table gives the mean and
standard deviation over seeds. Each RL row is run twice, once per Q rule: rfdan's
all-action targets (``q_targets: all``, ``rfdan/dan/counterfactual.py``) and the paper's
one-step DQN on the taken action (``q_targets: taken``, ``rfdan/dan/dqn.py``, the trainer's
and the ConvLSTM and Predictive presets' default);
InfoMax-DAN has no RL, its Q is supervised. The ``Q rule`` column says which each row used.
The 20-band cells use the agent's preset (``configs/``) and the multi-class cells
``configs/multiclass.yaml`` with the row's agent and reward; a budget may override named
keys, and the table says which.

``rfdan table 3`` runs its cells through the grid runner (``rfdan/grid/runner.py``: a local
process pool or Dask), so it is resumable: finished cells are read back, an interrupted
one resumes from its checkpoint. Every cell's learning curve (evaluation IoU against
episodes and seconds) is kept in ``results.json``, to show how far from convergence the
budget stopped it.
"""
from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rfdan.atomic import atomic_write_json, atomic_write_text
from rfdan.dan.agents import agent_of
from rfdan.dan.config import TrainConfig, load_config
from rfdan.experiments.artefact import Artefact, RunRequest
from rfdan.experiments.budgets import SHORT_BUDGET, Settings, open_experiment
from rfdan.experiments.kept_target import KeptTarget, progress_note
from rfdan.experiments.report import InvocationClock, fmt, markdown_table, progress_marks, summarise
from rfdan.experiments.search_table import SEARCH_NOTE, search_figures, search_table
from rfdan.experiments.workspace import Workspace, read_curve
from rfdan.grid import Grid
from rfdan.grid.cells import Cell, cell_log
from rfdan.log import logger
from rfdan.world.spec_file import load_spec

LOG = logger("experiments")  # rfdan/log.py: a line at a time, through logging

ENVIRONMENTS = {"Stationary": "stationary", "Non-stationary": "nonstationary",
                "Multi": "multiclass"}
WORLDS = tuple(ENVIRONMENTS.values())
TAKEN = " (paper's DQN)"  # the label's suffix of a row trained by the paper's Q rule


def row_label(agent: str, reward: str, q_targets: str) -> str:
    """``ConvLSTM-DAN w/ db_iou``, ``Predictive-DAN (paper's DQN)``: the agent's display
    name (``rfdan/dan/agents.py``), its reward where the paper's rows name it (ConvLSTM-DAN
    only), and the suffix of the paper's Q rule."""
    name = agent_of(agent).display + (f" w/ {reward}" if agent == "convlstm" else "")
    return name + (TAKEN if q_targets == "taken" else "")


# The rows: rfdan's rule first, then the paper's (InfoMax-DAN is supervised: no Q rule).
AGENTS = {row_label(*choice): choice for choice in (  # row label -> (agent, reward, q_targets)
    ("convlstm", "db_iou", "all"), ("convlstm", "in_iou", "all"), ("predictive", "in_iou", "all"),
    ("infomax", "in_iou", "all"), ("convlstm", "db_iou", "taken"), ("convlstm", "in_iou", "taken"),
    ("predictive", "in_iou", "taken"))}
PAPER = {"ConvLSTM-DAN w/ db_iou": (0.62, 0.37, 0.50), "ConvLSTM-DAN w/ in_iou": (0.63, 0.38, 0.48),
         "Predictive-DAN": (0.68, 0.45, 0.44), "InfoMax-DAN": (0.75, 0.39, 0.52)}
RULE = {"all": "all-action (rfdan's)", "taken": "taken-action DQN (paper's rule)"}
BASELINES = ("scan", "expert")
# A reference row computed from the test episodes' truth, no cell (rfdan/world/ceiling.py).
CEILING = "ceiling (an oracle that saw every band before)"


def ceiling_row(b: TableBudget) -> dict[str, dict[str, Any]]:
    """The ceiling of each world on the seeds' test episodes (the very ones the cells are
    scored on): mean ± sd over seeds, as the rows are."""
    from rfdan.control.evaluate import ceiling_score
    return {env: {"cumulative_iou": summarise([ceiling_score(load_spec(env), b.test_episodes, s)
                                               for s in b.seeds])} for env in WORLDS}


def paper_figure(row: str) -> tuple[float, ...] | None:
    """The paper's number for a row: both Q rules' rows stand beside the same figure."""
    return PAPER.get(row.removesuffix(TAKEN))


def rule(row: str) -> str:
    """The Q rule a row used, as the table says it ("-" for a baseline)."""
    if row not in AGENTS:
        return "-"
    agent, _, q_targets = AGENTS[row]
    return "supervised (no RL)" if agent_of(agent).supervised else RULE[q_targets]


@dataclass(frozen=True)
class TableBudget:
    episodes: int            # training episodes per cell, 20-band environments
    multiclass_episodes: int  # ... in the 100-band multi-class world
    test_episodes: int
    seeds: tuple[int, ...]
    config: tuple[tuple[str, Any], ...] = ()             # overrides of the agents' presets
    multiclass_config: tuple[tuple[str, Any], ...] = ()  # ... of configs/multiclass.yaml


QUICK = (("replay_episodes", 64), ("channels", 8), ("layers", 1), ("eval_every", 1),
         ("eval_episodes", 8), ("threads", 1))
BUDGETS = {
    "quick": TableBudget(32, 16, 16, (0,), (("batch_episodes", 16), ("learn_batch", 8), *QUICK),
                         QUICK),
    # 2,304 twenty-band and 1,504 multi-class episodes (2,000 and 1,200 until 2026-12-19):
    # the sequence engine trains a twenty-band cell 1.12-1.28x faster than the step engine
    # did and a multi-class iteration 1.25x faster (benchmarks/cell_cost.py,
    # train_breakdown.py), so about the same time buys 15% and 25% more episodes (measured:
    # docs/results.md). Multi-class: epsilon decays over half the episodes, validation every 25.
    "default": TableBudget(2_304, 1_504, 100, (0, 1, 2), SHORT_BUDGET,
                           (("epsilon_decay_episodes", 752), ("eval_every", 25))),
    "long": TableBudget(40_000, 10_000, 100, (0, 1, 2)),
}


def cell_config(budget: TableBudget, row: str, env: str, seed: int,
                threads: int | None = None) -> TrainConfig:
    agent, reward, q_targets = AGENTS[row]
    if env == "multiclass":
        base, episodes, changes = load_config("multiclass"), budget.multiclass_episodes, \
            budget.multiclass_config
    else:
        base, episodes, changes = load_config(None, agent), budget.episodes, budget.config
    config = base.replace(agent=agent, reward=reward, q_targets=q_targets, episodes=episodes,
                          seed=seed, **dict(changes))
    return config.replace(threads=threads) if threads else config


def cell_name(row: str, env: str, seed: int) -> str:
    agent, reward, q_targets = AGENTS[row]
    rule_part = "-taken" if q_targets == "taken" else ""  # rfdan's rule keeps its old names
    return f"{env}-{agent}-{reward}{rule_part}-seed{seed}"


def train_and_test(root: str, row: str, env: str, seed: int, budget: TableBudget,
                   threads: int) -> dict[str, Any]:
    """One cell of the grid: train a DAN and test it (``rfdan/grid/runner.py`` runs it)."""
    from rfdan.dan.agent import load_agent
    ws = Workspace(root, 0, log=cell_log)
    spec = load_spec(env)
    name = cell_name(row, env, seed)
    model = ws.train(name, spec, cell_config(budget, row, env, seed, threads))
    return ws.evaluate(f"{name}-test", lambda: load_agent(model), spec, budget.test_episodes,
                       seed, row)


def test_baseline(root: str, name: str, env: str, seed: int, episodes: int) -> dict[str, Any]:
    """One cell of the grid: a hand-coded baseline on the test episodes."""
    from rfdan.registry import make_controller
    spec = load_spec(env)
    return Workspace(root, 0, log=cell_log).evaluate(
        f"{name}-{env}-seed{seed}", lambda: make_controller(name, spec), spec, episodes, seed,
        name)


def grid_cells(b: TableBudget, threads: int) -> list[Cell]:
    """Every cell of the table: the DANs', then the baselines'."""
    cells = [Cell(cell_name(row, env, seed), train_and_test,
                  dict(row=row, env=env, seed=seed, budget=b, threads=threads))
             for env in ENVIRONMENTS.values() for row in AGENTS for seed in b.seeds]
    cells += [Cell(f"{name}-{env}-seed{seed}", test_baseline,
                   dict(name=name, env=env, seed=seed, episodes=b.test_episodes))
              for name in BASELINES for env in ENVIRONMENTS.values() for seed in b.seeds]
    return cells


def run_table3(budget: str = "default", out: str | Path | None = None,
               grid: Grid | None = None, log: Callable[[str], None] = LOG, settings: Settings = ()) -> Path:
    """Train, test and tabulate every cell through ``grid``; returns the path of ``table.md``."""
    b, grid, root = open_experiment(BUDGETS, budget, out, f"results/table3-{budget}", grid,
                                    log, table=3, settings=settings)
    clock = InvocationClock(grid)
    log(f"Table 3 ({budget} budget) in {root}")
    done = grid.run(root, grid_cells(b, grid.threads))
    results = {}
    for env in ENVIRONMENTS.values():
        for seed in b.seeds:
            for row in AGENTS:
                results[row, env, seed] = done[cell_name(row, env, seed)]
            for name in BASELINES:
                results[name, env, seed] = done[f"{name}-{env}-seed{seed}"]
    path = write_table(root, b, budget, results, clock.text())
    log(f"wrote {path}")
    return path


def write_table(root: Path, b: TableBudget, budget: str, results: dict, timing: str) -> Path:
    data: dict[str, dict[str, Any]] = {}
    for row in [*AGENTS, *BASELINES]:
        data[row] = {}
        for env in WORLDS:
            values = [results[row, env, s] for s in b.seeds]
            entry: dict[str, Any] = {
                "cumulative_iou": summarise([r["cumulative_iou"] for r in values]),
                "block_iou_late": summarise([r["block_iou_late"] for r in values])}
            if "objectness_cumulative_iou" in values[0]:
                entry["objectness_cumulative_iou"] = summarise(
                    [r["objectness_cumulative_iou"] for r in values])
            entry["search"] = search_figures(values)
            if row in AGENTS:
                entry["learning_curves"] = {s: read_curve(root / "runs" / cell_name(row, env, s))
                                            for s in b.seeds}
            data[row][env] = entry
    data[CEILING] = ceiling_row(b)
    everything = {"budget": budget, "seeds": list(b.seeds), "episodes": b.episodes,
                  "multiclass_episodes": b.multiclass_episodes, "rows": data, "paper": PAPER}
    progress_rows = [[row, rule(row), *(progress_marks(list(data[row][env]["learning_curves"]
                                                            .values())) for env in WORLDS)]
                     for row in AGENTS]
    overrides = "; ".join(f"{what}: " + ", ".join(f"{k} {v}" for k, v in changes)
                          for what, changes in (("agent presets", b.config),
                                                ("configs/multiclass.yaml", b.multiclass_config))
                          if changes) or "none"
    seeds = ", ".join(map(str, b.seeds))
    text = (f"# Table 3: cumulative IoU per environment\n\n"
            f"Budget {budget}: {b.episodes} training episodes per cell ({b.multiclass_episodes} "
            f"in the 100-band multi-class world); mean ± standard deviation over seeds "
            f"{seeds}, {b.test_episodes} test episodes per seed; the paper's figures in the "
            f"last column. Multi: a detection counts only with the right class. "
            f"Q rule: the column says which each row used; the paper's figure stands beside "
            f"both rules' rows. Config overrides of this budget: {overrides}. "
            f"{timing}\n\n" + results_table(everything)
            + "\nHow far from convergence: validation cumulative IoU (mean over seeds, "
              "episodes of the training spec apart from the test seed) at a quarter, half, "
              "three quarters and all of the budget:\n\n"
            + markdown_table(["agent", "Q rule", *ENVIRONMENTS], progress_rows)
            + "\n" + search_section({(row, env): [results[row, env, s] for s in b.seeds]
                                     for row in [*AGENTS, *BASELINES] for env in WORLDS}))
    atomic_write_text(root / "table.md", text)
    atomic_write_json(root / "results.json", everything)
    return root / "table.md"


def search_section(results: Mapping[tuple[str, str], list[dict[str, Any]]]) -> str:
    """How the rows search, one table a world (``search_table.py``), from each (row, world)'s
    finished results (a row with none is left out)."""
    text = SEARCH_NOTE + "\n"
    for label, env in zip(("Stationary", "Non-stationary", "Multi-class"), WORLDS):
        rows = {row: found for (row, world), found in results.items() if world == env and found}
        if rows:
            text += f"\n{label}:\n\n" + search_table(rows)
    return text


# -- its one table, and where it is drawn from kept cells ---------------------------------
def results_table(r: Mapping[str, Any],
                  notes: Mapping[tuple[str, str], str] | None = None) -> str:
    """The table of Table 3 from its results (``rfdan table 3``'s ``results.json``, or the
    kept cells' so far): every row in the three worlds, its Q rule and the paper's three
    figures. ``table.md``, the results page and the kept report all draw it here.
    ``notes``: text after a cell, by (row, world) (the kept report's seeds finished and
    runs not yet flat)."""
    notes = notes or {}
    rows = []
    for name, row in r["rows"].items():
        base = name.replace(TAKEN, "")
        paper = r["paper"].get(base)
        cells = []
        for w in WORLDS:
            cum = row.get(w, {}).get("cumulative_iou")
            note = notes.get((name, w))
            cells.append((fmt(cum) if cum else "–") + (f" ({note})" if note else ""))
        rows.append([base, rule(name), *cells,
                     " / ".join(f"{p:.2f}" for p in paper) if paper else ""])
    return markdown_table(["agent", "Q rule", "Stationary", "Non-stationary", "Multi-class",
                           "paper (S / N / M)"], rows)


def kept_section(keep: Path, budget_name: str) -> tuple[str, str, KeptTarget]:
    """Table 3 from the cells kept under ``keep`` (``rfdan kept-report``)."""
    budget = BUDGETS[budget_name]
    names_of = {row: {env: [cell_name(row, env, s) for s in budget.seeds] for env in WORLDS}
                for row in AGENTS}
    names_of.update({name: {env: [f"{name}-{env}-seed{s}" for s in budget.seeds]
                            for env in WORLDS} for name in BASELINES})
    cells = {cell.name: cell for cell in grid_cells(budget, 1)}
    target = KeptTarget(keep, "table3", [cells[n] for row in names_of.values()  # row by row
                                         for env_names in row.values() for n in env_names])
    rows: dict[str, dict[str, Any]] = {}
    notes: dict[tuple[str, str], str] = {}
    finished: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for row, by_env in names_of.items():
        rows[row] = {}
        for env in WORLDS:
            values = target.values(by_env[env])
            if values:
                rows[row][env] = {"cumulative_iou": summarise(values)}
            notes[row, env] = progress_note(target, by_env[env])
            finished[row, env] = [target.results[n] for n in by_env[env] if n in target.results]
    rows[CEILING] = ceiling_row(budget)
    return "Table 3", ("## Table 3: cumulative IoU per environment\n\n"
                       f"{budget.episodes:,} training episodes a 20-band cell, "
                       f"{budget.multiclass_episodes:,} a multi-class cell; "
                       f"{budget.test_episodes} test episodes a seed; mean ± sd over seeds. "
                       f"Multi: a detection counts only with the right class. The paper's "
                       f"figures stand beside both Q rules' rows.\n\n"
                       + results_table({"rows": rows, "paper": PAPER}, notes)
                       + "\n" + search_section(finished)), target


def run_artefact(request: RunRequest) -> list[Path]:
    return [run_table3(request.budget, request.out, request.grid, request.log, settings=request.settings)]


ARTEFACT = Artefact(
    name="table3", title="Table 3", section="4.2", budgets=tuple(BUDGETS), run=run_artefact,
    folders=("table3",), paper=PAPER, table="3", kept=kept_section, render=results_table)
