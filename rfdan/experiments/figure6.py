"""The paper's Figure 6: hand-coded controllers against ConvLSTM-DAN (section 4.1).

Every controller expects spec A: random and scan (persistent state), scan-and-dwell and
the expert (both *assume* A's ranges and estimate each episode's parameters), and a
ConvLSTM-DAN trained on A only. (a) tests them on A, (b) on B1, out of distribution; the
plots are block IoU (block 5) against time, 100 test episodes per spec. The paper prints
no numbers for this figure; its text says the expert and scan-and-dwell "correctly
predict the signal from t = 35" on A, and that on B1 the hand-coded controllers degrade
more than the DAN. ``docs/results.md`` says which of the two hold here.

One grid cell (``rfdan/grid/runner.py``) per DAN seed (train on A, test on A and B1) and per
baseline and seed; the table gives mean ± sd over seeds of the cumulative and the late
block IoU, and the relative drop from A to B1 that the paper's claim is about.
"""
from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rfdan.atomic import atomic_write_json, atomic_write_text
from rfdan.dan.config import TrainConfig, load_config
from rfdan.experiments.artefact import Artefact, RunRequest
from rfdan.experiments.budgets import SHORT_BUDGET, Settings, open_experiment, overrides_text
from rfdan.experiments.report import InvocationClock, fmt, markdown_table, mean_curve, plot_curves, summarise
from rfdan.experiments.workspace import Workspace, read_curve
from rfdan.grid import Grid
from rfdan.grid.cells import Cell, cell_log
from rfdan.log import logger
from rfdan.world.spec_file import load_spec

LOG = logger("experiments")  # rfdan/log.py: a line at a time, through logging

TRAIN, TESTS = "A", ("A", "B1")
BASELINES = ("random", "scan", "scan-and-dwell", "expert")  # all assume spec A
DAN = "ConvLSTM-DAN"


@dataclass(frozen=True)
class FigureBudget:
    episodes: int        # DAN training episodes
    test_episodes: int   # per spec and seed
    seeds: tuple[int, ...]
    config: tuple[tuple[str, Any], ...] = ()  # overrides of configs/convlstm.yaml


BUDGETS = {
    "quick": FigureBudget(32, 16, (0,), (("batch_episodes", 16), ("learn_batch", 8),
                          ("replay_episodes", 64), ("channels", 8), ("layers", 1),
                          ("eval_every", 1), ("eval_episodes", 8))),
    # The lab model of the feedback experiments' default budget (Figures 7-8).
    "default": FigureBudget(2_000, 100, (0, 1, 2), SHORT_BUDGET),
    "long": FigureBudget(40_000, 100, (0, 1, 2)),
}


def dan_config(budget: FigureBudget, seed: int, threads: int) -> TrainConfig:
    # rfdan's all-action rule, named: the shipped figures were made with it (docs/dan.md).
    return load_config(None, "convlstm").replace(q_targets="all", episodes=budget.episodes,
                                                 seed=seed, threads=threads,
                                                 **dict(budget.config))


def dan_cell(root: str, seed: int, budget: FigureBudget, threads: int) -> dict[str, Any]:
    """A grid cell: train ConvLSTM-DAN on A, test it on A and B1."""
    from rfdan.dan.agent import load_agent
    ws = Workspace(root, 0, log=cell_log)
    model = ws.train(f"{DAN}-{TRAIN}-seed{seed}", load_spec(TRAIN), dan_config(budget, seed, threads))
    return {spec: ws.evaluate(f"{DAN}-seed{seed}-on-{spec}", lambda: load_agent(model),
                              load_spec(spec), budget.test_episodes, seed, DAN)
            for spec in TESTS}


def baseline_cell(root: str, name: str, seed: int, episodes: int) -> dict[str, Any]:
    """A grid cell: a hand-coded controller that assumes A, tested on A and B1."""
    from rfdan.registry import make_controller
    ws = Workspace(root, 0, log=cell_log)
    return {spec: ws.evaluate(f"{name}-seed{seed}-on-{spec}",
                              lambda: make_controller(name, load_spec(TRAIN)), load_spec(spec),
                              episodes, seed, name)
            for spec in TESTS}


def run_figure6(budget: str = "default", out: str | Path | None = None,
                grid: Grid | None = None, log: Callable[[str], None] = LOG, settings: Settings = ()) -> Path:
    """Train, test and plot every cell through ``grid``; returns the path of ``table.md``."""
    b, grid, root = open_experiment(BUDGETS, budget, out, f"results/figure6-{budget}", grid,
                                    log, figure=6, settings=settings)
    cells = [Cell(f"{DAN}-seed{seed}", dan_cell, dict(seed=seed, budget=b, threads=grid.threads))
             for seed in b.seeds]
    cells += [Cell(f"{name}-seed{seed}", baseline_cell,
                   dict(name=name, seed=seed, episodes=b.test_episodes))
              for name in BASELINES for seed in b.seeds]
    clock = InvocationClock(grid)
    log(f"Figure 6 ({budget} budget) in {root}")
    done = grid.run(root, cells)
    path = write_figure(root, b, budget, done, clock.text())
    log(f"wrote {path}")
    return path


def write_figure(root: Path, b: FigureBudget, budget: str, done: dict[str, Any],
                 timing: str) -> Path:
    rows: list[list[str]] = []
    data: dict[str, dict[str, Any]] = {}
    for name in (*BASELINES, DAN):
        per_spec = {spec: [done[f"{name}-seed{s}"][spec] for s in b.seeds] for spec in TESTS}
        data[name] = {spec: {"cumulative_iou": summarise([r["cumulative_iou"] for r in results]),
                             "block_iou_late": summarise([r["block_iou_late"] for r in results]),
                             "block_iou_curve": mean_curve(results)}
                      for spec, results in per_spec.items()}
        a, b1 = (data[name][spec]["block_iou_late"]["mean"] for spec in TESTS)
        data[name]["kept_on_B1"] = b1 / a if a > 0 else None
        kept = f"{b1 / a:.0%}" if a > 0 else "-"
        rows.append([name + (" (assumes A)" if name != DAN else " (trained on A)")]
                    + [f"{fmt(data[name][spec]['cumulative_iou'])} / "
                       f"{data[name][spec]['block_iou_late']['mean']:.3f}" for spec in TESTS]
                    + [kept])
    images = {}
    for panel, spec in zip("ab", TESTS):
        png = root / f"figure6{panel}.png"
        if plot_curves(png, f"Figure 6{panel}: tested on {spec}, every controller expects A",
                       {n: data[n][spec]["block_iou_curve"] for n in data}, "block IoU (block 5)"):
            images[spec] = png.name
    seeds = ", ".join(map(str, b.seeds))
    header = ["controller", *(f"{s}: cumulative IoU / late block IoU" for s in TESTS),
              "late block IoU kept on B1"]
    text = (f"# Figure 6: hand-coded controllers against ConvLSTM-DAN\n\n"
            f"Budget {budget}: the DAN (configs/convlstm.yaml, rfdan's all-action Q targets; "
            f"trainer overrides: {overrides_text(b.config)}) "
            f"trained on {b.episodes} episodes of A; mean ± standard deviation over seeds "
            f"{seeds}, {b.test_episodes} test episodes per spec and seed; late = mean block IoU "
            f"over steps 40..99. The paper's figure is curves only (no numbers). "
            f"{timing}\n\n"
            + markdown_table(header, rows)
            + "".join(f"\n![Figure 6{p}: {s}]({images[s]})\n" for p, s in zip("ab", TESTS)
                      if s in images))
    atomic_write_text(root / "table.md", text)
    atomic_write_json(root / "results.json", {
        "budget": budget, "seeds": list(b.seeds), "episodes": b.episodes, "rows": data,
        "learning_curves": {s: read_curve(root / "runs" / f"{DAN}-{TRAIN}-seed{s}")
                            for s in b.seeds}})
    return root / "table.md"


# -- the artefact -------------------------------------------------------------------------
CLAIM = ("Expert and Scan-and-Dwell (given A) correctly predict from t ~ 35 on A; on B1 the "
         "hand-coded controllers degrade significantly more than the DAN.")


def results_table(r: Mapping[str, Any]) -> str:
    """The table of a Figure 6 results.json: each controller on A and on B1."""
    rows = []
    for name, row in r["rows"].items():
        rows.append([name, f"{fmt(row['A']['cumulative_iou'])} / {row['A']['block_iou_late']['mean']:.3f}",
                     f"{fmt(row['B1']['cumulative_iou'])} / {row['B1']['block_iou_late']['mean']:.3f}",
                     f"{row['kept_on_B1']:.0%}"])
    return markdown_table(["controller", "A: cumulative / late block IoU",
                           "B1: cumulative / late block IoU", "late block IoU kept on B1"], rows)


def run_artefact(request: RunRequest) -> list[Path]:
    return [run_figure6(request.budget, request.out, request.grid, request.log, settings=request.settings)]


ARTEFACT = Artefact(
    name="fig6", title="Figure 6", section="4.1", budgets=tuple(BUDGETS), run=run_artefact,
    folders=("figure6",), claims={"figure6": CLAIM}, render=results_table)
