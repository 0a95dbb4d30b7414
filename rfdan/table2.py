"""The paper's Table 2: four DAN configurations in three environments (section 4.2).

Rows: ConvLSTM-DAN with the ``db_iou`` reward, ConvLSTM-DAN with ``in_iou``,
Predictive-DAN and InfoMax-DAN, plus the scan and expert baselines. Columns: the
stationary, non-stationary and multi-class environments (``specs/stationary.yaml``,
``specs/nonstationary.yaml``, ``specs/multiclass.yaml``). A cell is trained for each seed
and scored by cumulative IoU on fresh test episodes (in the multi-class world a detection
counts only with the right class, ``rfdan/multiclass.py``); the table gives the mean and
standard deviation over seeds.

``rfdan table 2`` runs it through :class:`~rfdan.experiment.Workspace`, so it is resumable:
finished cells are read back, an interrupted one resumes from its checkpoint. Every
cell's learning curve (evaluation IoU against episodes and seconds) is kept in
``results.json``, to show how far from convergence the budget stopped it. ``--jobs 2``
trains two cells side by side with one torch thread each, which uses a 2-core machine
better than one cell with two threads.
"""
from __future__ import annotations

import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path
from typing import Any, Callable

from rfdan.atomic import atomic_write_json, atomic_write_text
from rfdan.config import TrainConfig, load_config
from rfdan.experiment import (Workspace, budget_settings, claim_workspace, fmt,
                              markdown_table, pick_budget, read_curve, summarise)
from rfdan.errors import RfdanError
from rfdan.spec import load_spec

ENVIRONMENTS = {"Stationary": "stationary", "Non-stationary": "nonstationary",
                "Multi": "multiclass"}
AGENTS = {  # row label -> (agent, reward)
    "ConvLSTM-DAN w/ db_iou": ("convlstm", "db_iou"),
    "ConvLSTM-DAN w/ in_iou": ("convlstm", "in_iou"),
    "Predictive-DAN": ("predictive", "in_iou"),
    "InfoMax-DAN": ("infomax", "in_iou"),
}
PAPER = {"ConvLSTM-DAN w/ db_iou": (0.62, 0.37, 0.50), "ConvLSTM-DAN w/ in_iou": (0.63, 0.38, 0.48),
         "Predictive-DAN": (0.68, 0.45, 0.44), "InfoMax-DAN": (0.75, 0.39, 0.52)}
BASELINES = ("scan", "expert")
# The 100-band world: counterfactual targets for 16 random actions of 96 per target step,
# and smaller batches (configs/multiclass.yaml).
MULTICLASS_CONFIG = (("counterfactual_actions", 16), ("batch_episodes", 8), ("learn_batch", 8),
                     ("eval_episodes", 50), ("epsilon_decay_episodes", 600))
# At budgets this short, 16-episode batches learn more per CPU second than 64.
SHORT_BUDGET = (("batch_episodes", 16), ("learn_batch", 16), ("eval_every", 25),
                ("epsilon_decay_episodes", 1000))


@dataclass(frozen=True)
class TableBudget:
    episodes: int            # training episodes per cell, 20-band environments
    multiclass_episodes: int  # ... in the 100-band multi-class world
    test_episodes: int
    seeds: tuple[int, ...]
    config: tuple[tuple[str, Any], ...] = ()


BUDGETS = {
    "quick": TableBudget(32, 16, 16, (0,), (("batch_episodes", 16), ("learn_batch", 8),
                         ("replay_episodes", 64), ("channels", 8), ("layers", 1),
                         ("eval_every", 1), ("eval_episodes", 8), ("threads", 1))),
    "default": TableBudget(2_000, 1_200, 100, (0, 1, 2), SHORT_BUDGET),
    "long": TableBudget(40_000, 10_000, 100, (0, 1, 2)),
}


def cell_config(budget: TableBudget, row: str, env: str, seed: int, threads: int | None) -> TrainConfig:
    agent, reward = AGENTS[row]
    episodes = budget.multiclass_episodes if env == "multiclass" else budget.episodes
    changes = {**dict(budget.config), **(dict(MULTICLASS_CONFIG) if env == "multiclass" else {})}
    config = load_config(None, agent).replace(agent=agent, reward=reward, episodes=episodes,
                                              seed=seed, **changes)
    return config.replace(threads=threads) if threads else config


def cell_name(row: str, env: str, seed: int) -> str:
    agent, reward = AGENTS[row]
    return f"{env}-{agent}-{reward}-seed{seed}"


def _run_cell(root: str, row: str, env: str, seed: int, budget: TableBudget,
              threads: int | None) -> dict[str, Any]:
    """Train and test one cell (in a worker process with ``--jobs``)."""
    from rfdan.agent import load_agent
    ws = Workspace(root, 0, log=lambda line: print(line, flush=True))
    spec = load_spec(env)
    name = cell_name(row, env, seed)
    model = ws.train(name, spec, cell_config(budget, row, env, seed, threads))
    return ws.evaluate(f"{name}-test", lambda: load_agent(model), spec, budget.test_episodes,
                       seed, row)


def run_table2(budget: str = "default", out: str | Path | None = None, jobs: int = 1,
               threads: int | None = None, log: Callable[[str], None] = print) -> Path:
    """Train, test and tabulate every cell; returns the path of ``table.md``."""
    b = pick_budget(BUDGETS, budget)
    if jobs < 1:
        raise RfdanError(f"--jobs: must be at least 1, got {jobs}")
    root = Path(out or f"results/table2-{budget}")
    claim_workspace(root, {"budget": budget, "table": 2, **budget_settings(b)})
    cells = [(row, env, seed) for env in ENVIRONMENTS.values() for row in AGENTS for seed in b.seeds]
    threads = threads or (1 if jobs > 1 else None)
    start = time.perf_counter()
    results: dict[tuple[str, str, int], dict] = {}
    log(f"Table 2 ({budget} budget): {len(cells)} cells, {jobs} at a time, in {root}")
    if jobs == 1:
        for i, (row, env, seed) in enumerate(cells, 1):
            log(f"cell {i}/{len(cells)}: {row}, {env}, seed {seed} "
                f"({time.perf_counter() - start:.0f} s so far)")
            results[row, env, seed] = _run_cell(str(root), row, env, seed, b, threads)
    else:
        with ProcessPoolExecutor(jobs, mp_context=get_context("spawn")) as pool:
            futures = {pool.submit(_run_cell, str(root), row, env, seed, b, threads): (row, env, seed)
                       for row, env, seed in cells}
            for i, future in enumerate(futures, 1):
                results[futures[future]] = future.result()
                log(f"cell {i}/{len(cells)} done: {', '.join(map(str, futures[future]))} "
                    f"({time.perf_counter() - start:.0f} s so far)")
    ws = Workspace(root, len(BASELINES) * len(ENVIRONMENTS) * len(b.seeds), log)
    for name in BASELINES:
        for env in ENVIRONMENTS.values():
            for seed in b.seeds:
                from rfdan.registry import make_controller
                results[name, env, seed] = ws.evaluate(
                    f"{name}-{env}-seed{seed}", lambda n=name, e=env: make_controller(n, load_spec(e)), load_spec(env),
                    b.test_episodes, seed, name)
    path = write_table(root, b, budget, results, time.perf_counter() - start)
    log(f"wrote {path}")
    return path


def write_table(root: Path, b: TableBudget, budget: str, results: dict, seconds: float) -> Path:
    rows, data = [], {}
    envs = list(ENVIRONMENTS.values())
    for row in [*AGENTS, *BASELINES]:
        cells, data[row] = [row], {}
        for env in envs:
            values = [results[row, env, s] for s in b.seeds]
            cum = summarise([r["cumulative_iou"] for r in values])
            entry: dict[str, Any] = {"cumulative_iou": cum,
                                     "block_iou_late": summarise([r["block_iou_late"] for r in values])}
            if "objectness_cumulative_iou" in values[0]:
                entry["objectness_cumulative_iou"] = summarise(
                    [r["objectness_cumulative_iou"] for r in values])
            if row in AGENTS:
                entry["learning_curves"] = {s: read_curve(root / "runs" / cell_name(row, env, s))
                                            for s in b.seeds}
            data[row][env] = entry
            paper = f" (paper {PAPER[row][envs.index(env)]:.2f})" if row in PAPER else ""
            cells.append(fmt(cum) + paper)
        rows.append(cells)
    header = ["agent", *ENVIRONMENTS]
    seeds = ", ".join(map(str, b.seeds))
    progress_rows = []
    for row in AGENTS:
        cells = [row]
        for env in envs:
            curves = list(data[row][env]["learning_curves"].values())
            marks = []
            for q in (0.25, 0.5, 0.75, 1.0):  # validation IoU a quarter, half ... into training
                points = [c[max(0, round(q * len(c)) - 1)]["eval_cumulative_iou"] for c in curves if c]
                marks.append(f"{sum(points) / len(points):.2f}" if points else "-")
            cells.append(" → ".join(marks))
        progress_rows.append(cells)
    text = (f"# Table 2: cumulative IoU per environment\n\n"
            f"Budget {budget}: {b.episodes} training episodes per cell ({b.multiclass_episodes} "
            f"in the 100-band multi-class world); mean ± standard deviation over seeds "
            f"{seeds}, {b.test_episodes} test episodes per seed; the paper's single numbers "
            f"in brackets. Multi: a detection counts only with the right class. "
            f"This invocation took {seconds:.0f} s (cells already finished are not rerun).\n\n"
            + markdown_table(header, rows)
            + "\nHow far from convergence: validation cumulative IoU (mean over seeds, "
              "episodes of the training spec apart from the test seed) at a quarter, half, "
              "three quarters and all of the budget:\n\n" + markdown_table(header, progress_rows))
    atomic_write_text(root / "table.md", text)
    atomic_write_json(root / "results.json", {"budget": budget, "seeds": list(b.seeds),
                                              "episodes": b.episodes,
                                              "multiclass_episodes": b.multiclass_episodes,
                                              "rows": data, "paper": PAPER})
    return root / "table.md"
