"""Which reconstructor Table 4 uses: the candidates on S, then three seeds (paper 4.4; issue 49).

Table 4's rows 2-4 retrain the lab model on field episodes reconstructed from its partial
looks (section 3.3.2), so the reconstruction must know more than the last thing seen.
This artefact chooses Table 4's reconstructor by the rule of
``docs/notebook/hindsight-reconstruction.md`` (written before any run) and tests the choice:

- ``lab-seedS``: Predictive-DAN trained on C1 with Table 4's settings (the deployed model;
  on fresh C1 episodes, where Table 4's row 1 draws from 1,000 stored ones);
- ``recon-seedS``: Table 4's learned reconstructor, trained as Table 4 trains it;
- ``score-WORLD-seedS``: lab model ``S`` looks at 100 episodes; every candidate and both
  baselines reconstruct them and are scored on the cells never looked at
  (``rfdan/fieldstate/train_reconstructor.py``'s :func:`score_reconstruction`). Worlds:
  ``S-validation`` (seed 0 only: the selection), ``S-test`` (held-out S) and ``C2``
  (C2's deployment stream, as Table 4 deploys).

Candidates: the hindsight reconstructor (``rfdan/fieldstate/hindsight.py``), with and
without the undiscovered pairs' term, and Table 4's learned ``birnn``. Baselines: the
persistent state and the causal elimination estimator. No C2 truth enters the choice.
"""
from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rfdan.atomic import atomic_write_json, atomic_write_text
from rfdan.experiments import table4
from rfdan.experiments.artefact import Artefact, RunRequest
from rfdan.experiments.budgets import Settings, open_experiment
from rfdan.experiments.report import InvocationClock, markdown_table, summarise
from rfdan.experiments.table4_settings import selection_spec
from rfdan.experiments.workspace import Workspace
from rfdan.grid import Grid
from rfdan.grid.cells import Cell, cell_log, record_output
from rfdan.log import logger
from rfdan.world.spec import Spec
from rfdan.world.spec_file import load_spec
from rfdan.world.streams import DEPLOY_TAG, TEST_SEED, VALIDATION_TAG, generators

LOG = logger("experiments")  # rfdan/log.py: a line at a time, through logging

# In the rule's order: a tie (within TIE) goes to the earlier.
CANDIDATES = ("hindsight", "hindsight+undiscovered", "birnn")
BASELINES = ("persistent state", "elimination (causal)")
TIE = 0.01
WORLDS = ("S-test", "C2")


@dataclass(frozen=True)
class ReconstructionBudget:
    lab_episodes: int
    episodes: int                  # scored episodes per world and seed
    seeds: tuple[int, ...]
    table_budget: str              # the Table 4 budget whose settings the lab models take
    config: tuple[tuple[str, Any], ...] = ()   # --set: the last word in the lab models' config


BUDGETS = {"quick": ReconstructionBudget(32, 4, (0,), "quick"),
           "default": ReconstructionBudget(2000, 100, (0, 1, 2), "default")}


def _lab_model(root: str, seed: int) -> Path:
    return Path(root) / "runs" / f"lab-C1-seed{seed}" / "best.pt"


def lab_cell(root: str, seed: int, budget: ReconstructionBudget, threads: int) -> dict[str, Any]:
    config = table4.config(table4.BUDGETS[budget.table_budget], seed, threads)
    ws = Workspace(root, 0, log=cell_log)
    model = ws.train(f"lab-C1-seed{seed}", load_spec(table4.LAB),
                     config.replace(episodes=budget.lab_episodes, **dict(budget.config)))
    return {"model": Path(model).relative_to(root).as_posix()}


def recon_cell(root: str, seed: int, budget: ReconstructionBudget, threads: int) -> dict[str, Any]:
    path = table4.train_seed_reconstructor(root, seed, _lab_model(root, seed),
                                           table4.BUDGETS[budget.table_budget], threads)
    record_output(root, path)  # kept with the cell (rfdan/grid/kept.py)
    return {"reconstructor": path.relative_to(root).as_posix()}


def _episodes(world: str, seed: int) -> tuple[Spec, list[np.random.Generator]]:
    """The world's spec and the generators of its episodes and looks."""
    if world == "S-validation":
        return selection_spec(), generators(VALIDATION_TAG + seed, 2)
    if world == "S-test":
        return selection_spec(), generators([TEST_SEED, seed], 2)
    return load_spec(table4.FIELD), generators(DEPLOY_TAG + seed, 3)[:2]   # Table 4's stream


def score_cell(root: str, world: str, seed: int, budget: ReconstructionBudget) -> dict[str, Any]:
    from rfdan.dan.agent import load_agent
    from rfdan.fieldstate.hindsight import hindsight_parts, with_undiscovered
    from rfdan.fieldstate.reconstructor import look_grid
    from rfdan.fieldstate.train_reconstructor import (
        elimination_state,
        load_reconstructor,
        looked_episodes,
        persistent_state,
        reconstruct,
        score_reconstruction,
    )
    spec, (env_rng, look_rng) = _episodes(world, seed)
    actions, observed, truth = looked_episodes(load_agent(_lab_model(root, seed)), spec,
                                               budget.episodes, env_rng, look_rng)
    net, _ = load_reconstructor(Path(root) / f"reconstructor-seed{seed}" / "reconstructor.pt")
    tracked, find = hindsight_parts(actions, observed, spec)   # one estimator pass, both
    estimates = {
        "hindsight": tracked,
        "hindsight+undiscovered": with_undiscovered(tracked, find),
        "birnn": reconstruct(net, actions, observed, spec.bands),
        "persistent state": persistent_state(actions, observed, spec.bands),
        "elimination (causal)": elimination_state(actions, observed, spec)}
    looked = look_grid(actions, observed, spec.bands)[:, 0]
    return {name: score_reconstruction(p, truth, looked) for name, p in estimates.items()}


def choose(selection: Mapping[str, Mapping[str, float]]) -> str:
    """The rule: the highest unobserved-cell IoU; within ``TIE`` of it, the earliest."""
    best = max(selection[c]["iou_unobserved"] for c in CANDIDATES)
    return next(c for c in CANDIDATES if selection[c]["iou_unobserved"] >= best - TIE)


def verdict(per_seed: list[Mapping[str, Mapping[str, float]]], chosen: str) -> dict[str, Any]:
    """Whether ``chosen`` beats both baselines on unobserved IoU in the mean and in at
    least two seeds of three (all seeds when fewer were run)."""
    def iou(r: Mapping[str, Mapping[str, float]], name: str) -> float:
        return r[name]["iou_unobserved"]
    wins = [all(iou(r, chosen) > iou(r, b) for b in BASELINES) for r in per_seed]
    means = {n: float(np.mean([iou(r, n) for r in per_seed])) for n in (chosen, *BASELINES)}
    in_mean = all(means[chosen] > means[b] for b in BASELINES)
    needed = min(2, len(per_seed))
    return {"seeds_won": int(sum(wins)), "in_mean": in_mean,
            "passes": bool(in_mean and sum(wins) >= needed)}


# -- the report ---------------------------------------------------------------------------
def run_reconstruction(budget: str = "default", out: str | Path | None = None,
                       grid: Grid | None = None, log: Callable[[str], None] = LOG,
                       settings: Settings = ()) -> Path:
    """The candidates on S, the choice by the rule, the test; returns ``table.md``."""
    b, grid, root = open_experiment(BUDGETS, budget, out, f"results/table4-reconstruction-{budget}",
                                    grid, log, table="4-reconstruction", settings=settings)
    clock = InvocationClock(grid)
    log(f"Table 4's reconstructor ({budget} budget) in {root}")
    t = grid.threads
    grid.run(root, [Cell(f"lab-seed{s}", lab_cell, dict(seed=s, budget=b, threads=t))
                    for s in b.seeds])
    grid.run(root, [Cell(f"recon-seed{s}", recon_cell, dict(seed=s, budget=b, threads=t))
                    for s in b.seeds])
    cells = [Cell(f"score-S-validation-seed{b.seeds[0]}", score_cell,
                  dict(world="S-validation", seed=b.seeds[0], budget=b))]
    cells += [Cell(f"score-{w}-seed{s}", score_cell, dict(world=w, seed=s, budget=b))
              for w in WORLDS for s in b.seeds]
    done = grid.run(root, cells)
    path = write_report(root, b, budget, done, clock.text())
    log(f"wrote {path}")
    return path


def _row(name: str, r: Mapping[str, float]) -> list[str]:
    return [name, f"{r['iou_all']:.3f}", f"{r['iou_unobserved']:.3f}", f"{r['brier_unobserved']:.4f}"]


def write_report(root: Path, b: ReconstructionBudget, budget: str, done: Mapping[str, Any],
                 timing: str) -> Path:
    selection = done[f"score-S-validation-seed{b.seeds[0]}"]
    chosen = choose(selection)
    tests = {w: [done[f"score-{w}-seed{s}"] for s in b.seeds] for w in WORLDS}
    data = {"budget": budget, "seeds": list(b.seeds), "rule": "docs/notebook/hindsight-reconstruction.md",
            "selection": selection, "chosen": chosen, "table4_reconstructor": table4.RECONSTRUCTOR,
            "test": {w: {name: {key: summarise([r[name][key] for r in rows])
                                for key in ("iou_unobserved", "brier_unobserved", "iou_all")}
                         for name in (*CANDIDATES, *BASELINES)} for w, rows in tests.items()},
            "verdict": {w: verdict(rows, chosen) for w, rows in tests.items()}}
    atomic_write_json(root / "results.json", data)
    atomic_write_text(root / "table.md", f"# Table 4's reconstructor ({budget} budget)\n\n"
                      f"{timing}\n\n" + results_table(data))
    return root / "table.md"


def results_table(r: Mapping[str, Any]) -> str:
    """The selection on S's validation episodes, the choice, and the test per world."""
    seeds = " / ".join(map(str, r["seeds"]))
    text = (f"Selection (S's validation stream, the seed-{r['seeds'][0]} lab model's looks; "
            f"rule: {r['rule']}):\n\n"
            + markdown_table(["estimate", "IoU, all", "IoU, unobserved", "Brier, unobserved"],
                             [_row(n, r["selection"][n]) for n in (*CANDIDATES, *BASELINES)])
            + f"\nChosen: {r['chosen']}. Table 4's reconstructor: {r['table4_reconstructor']}.\n")
    for world, rows in r["test"].items():
        v = r["verdict"][world]
        lines = [[name, _cell(s["iou_unobserved"]), _cell(s["brier_unobserved"], 4)]
                 for name, s in rows.items()]
        text += (f"\n{'Held-out S' if world == 'S-test' else 'C2, deployed looks'} (lab "
                 f"models seeds {seeds}; mean ± sd, then the seeds):\n\n"
                 + markdown_table(["estimate", "IoU, unobserved", "Brier, unobserved"], lines)
                 + f"\n{r['chosen']} beats both baselines in {v['seeds_won']} of "
                   f"{len(r['seeds'])} seeds, {'and' if v['in_mean'] else 'but not'} in the "
                   f"mean: {'passes' if v['passes'] else 'does not pass'}.\n")
    return text


def _cell(s: Mapping[str, Any], digits: int = 3) -> str:
    values = " / ".join(f"{v:.{digits}f}" for v in s["values"])
    return f"{s['mean']:.{digits}f} ± {s['std']:.{digits}f} ({values})"


def run_artefact(request: RunRequest) -> list[Path]:
    return [run_reconstruction(request.budget, request.out, request.grid, request.log,
                               settings=request.settings)]


# rfdan's own: how Table 4's reconstructor is chosen, and whether it earns its place.
ARTEFACT = Artefact(
    name="table4-reconstruction", title="Table 4's reconstructor", section="rfdan (for 4.4)",
    budgets=tuple(BUDGETS), run=run_artefact, folders=("table4-reconstruction",),
    table="4-reconstruction", in_reproduce=False,
    render=results_table)
