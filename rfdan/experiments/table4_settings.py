"""How Table 4's settings are chosen without the field's truth (paper section 4.4; issue 30).

Rows 2-4 of Table 4 must use no ground truth of the field C2, so neither may the choices
they rest on: the reconstructor's architecture, its training length and the looks it
learns from, and the trainer's learning rate at the experiments' short budget. This file
makes those choices on a *selection world* S instead: a third spec drawn, with a fixed
seed, from the spec estimator's search space (``rfdan/feedback/estimate.py``), the
lab's prior knowledge of what a field may be, redrawn only if it equals C1 or C2. S's
truth is the simulator's, so using it costs the field nothing.

Cells (resumable, through the grid runner):

- ``lab``: Predictive-DAN trained on C1 as Table 4's row 1 is (seed 0), to make the
  deployed looks on S, as the lab model makes them on C2;
- ``recon-ARCH-ITERS-LOOKS``: a reconstructor per candidate, trained as Table 4 trains
  one (simulated C1 + search-space episodes, never S), scored on held-out S episodes
  looked at by the lab model, beside the persistent state and the elimination estimator;
- ``lr-LR-seedS``: Predictive-DAN trained on S from scratch at the short budget with
  each candidate learning rate, its best validated model tested on held-out S episodes
  by block IoU over the last 33 steps (both readings).

The rules, fixed before the run: the reconstructor with the highest IoU over unobserved
cells; the learning rate with the highest mean (over seeds) last-33-step block IoU (the
table's headline reading). The report says whether each choice is Table 4's setting.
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
from rfdan.experiments.budgets import SHORT_BUDGET, Settings, open_experiment
from rfdan.experiments.report import InvocationClock, fmt, markdown_table, seed_values, summarise
from rfdan.experiments.table4 import look_names
from rfdan.experiments.workspace import Workspace
from rfdan.feedback.estimate import SearchSpace
from rfdan.grid import Grid
from rfdan.grid.cells import Cell, cell_log, record_output
from rfdan.log import logger
from rfdan.world.spec import Spec
from rfdan.world.spec_file import load_spec, spec_from_dict
from rfdan.world.streams import TEST_SEED

LOG = logger("experiments")  # rfdan/log.py: a line at a time, through logging

SELECTION_SEED = 4       # the draw of S; fixed before any candidate was scored
LAST = 33

def current_settings(budget: str = "default") -> dict[str, Any]:
    """Table 4's settings as they stand (``rfdan/experiments/table4.py``) at ``budget``;
    ``lr`` None where the budget takes the trainer's own."""
    b = table4.BUDGETS[budget]
    return {"reconstructor": (table4.LEARNED_RECONSTRUCTOR, b.recon_iterations, table4.RECON_LOOKS),
            "lr": dict(b.config).get("lr")}


@dataclass(frozen=True)
class SettingsBudget:
    lab_episodes: int
    train_episodes: int                 # each learning-rate cell
    test_episodes: int
    architectures: tuple[str, ...]
    iterations: tuple[int, ...]
    lrs: tuple[float, ...]              # none: the budget's lr is not chosen here
    seeds: tuple[int, ...]
    config: tuple[tuple[str, Any], ...]
    looks: tuple[str, ...] = ("scan+random", "lab+scan+random")
    table_budget: str = "default"       # the Table 4 budget whose settings these are


BUDGETS = {
    "quick": SettingsBudget(32, 32, 8, ("birnn", "unet"), (4,), (0.005, 0.01), (0,),
                            (("batch_episodes", 8), ("learn_batch", 8), ("replay_episodes", 64),
                             ("channels", 8), ("layers", 1), ("eval_every", 2),
                             ("eval_episodes", 8))),
    "default": SettingsBudget(2000, 2000, 100, ("birnn", "unet"), (400, 1500),
                              (0.002, 0.005, 0.01), (0, 1, 2), SHORT_BUDGET),
    # The long budget's reconstructor length, on a lab model trained as long-warmup's row 1
    # (40,000 episodes, rfdan's M warm-up); its architecture and looks are the default's
    # choice, and its lr the trainer's (chosen on A), so neither is chosen again.
    "long-warmup": SettingsBudget(40_000, 0, 100, ("birnn",), (400, 1500, 4000), (), (0,),
                                  (("m_warmup_episodes", 9600),), ("lab+scan+random",),
                                  "long-warmup"),
}


def selection_spec(seed: int = SELECTION_SEED, space: SearchSpace | None = None) -> Spec:
    """S: a spec drawn from ``space`` in C2's geometry (start 0, C2's; not every spec of
    the paper's Table 1 has it: B2 draws its starts from [0, 10]), redrawn while it equals
    C1 or C2 in its pair parameters."""
    space = space or SearchSpace()
    rng = np.random.default_rng(seed)
    field = load_spec("C2")
    taken = [_pairs(load_spec("C1")), _pairs(field)]
    while True:
        period = sorted(int(v) for v in rng.integers(space.period[0], space.period[1] + 1, 2))
        duty = sorted(int(v) for v in rng.integers(1, period[0], 2))   # below every period
        data = {"name": "S", "description": f"Table 4's selection world: drawn from the "
                f"search space with seed {seed} (rfdan/experiments/table4_settings.py)",
                "number": sorted(int(v) for v in rng.integers(1, space.max_pairs + 1, 2)),
                "width": sorted(int(v) for v in rng.choice(space.width, 2)),
                "period": period, "duty_cycle": duty, "freq": "rand", "start": 0,
                "bands": field.bands, "steps": field.steps,
                "receiver_bands": field.receiver_bands}
        spec = spec_from_dict(data, source=f"<selection world, seed {seed}>")
        if _pairs(spec) not in taken:
            return spec


def _pairs(spec: Spec) -> tuple:
    return spec.number, spec.width, spec.period, spec.duty_cycle


# -- cells --------------------------------------------------------------------------------
def _config(b: SettingsBudget, seed: int, threads: int, episodes: int, **extra: Any):
    from rfdan.dan.config import load_config
    return load_config(None, "predictive").replace(q_targets="all", episodes=episodes, seed=seed,
                                                   threads=threads, **{**dict(b.config), **extra})


def lab_cell(root: str, budget: SettingsBudget, threads: int) -> dict[str, Any]:
    ws = Workspace(root, 0, log=cell_log)
    return {"model": str(ws.train("lab-C1", load_spec("C1"),
                                  _config(budget, 0, threads, budget.lab_episodes)))}


def recon_cell(root: str, architecture: str, iterations: int, looks: str, spec: Spec,
               budget: SettingsBudget, threads: int) -> dict[str, Any]:
    from rfdan.dan.agent import load_agent
    from rfdan.fieldstate.reconstructor import ReconConfig
    from rfdan.fieldstate.train_reconstructor import score_against_baselines, train_reconstructor
    from rfdan.registry import make_controllers
    lab = Path(root) / "runs" / "lab-C1" / "best.pt"
    names = look_names(looks, lab)
    config = ReconConfig(architecture=architecture, iterations=iterations, seed=0,
                         threads=threads, looks=names)
    path = train_reconstructor(config, Path(root) / f"recon-{architecture}-{iterations}-{looks}",
                               lambda g: make_controllers(names, g, "looks"), cell_log)
    record_output(root, path)  # kept with the cell (rfdan/grid/kept.py)
    return score_against_baselines(path, spec, load_agent(lab), budget.test_episodes, TEST_SEED)


def lr_cell(root: str, lr: float, seed: int, spec: Spec, budget: SettingsBudget,
            threads: int) -> dict[str, Any]:
    from rfdan.dan.agent import load_agent
    ws = Workspace(root, 0, log=cell_log)
    name = f"lr{lr:g}-seed{seed}"
    model = ws.train(name, spec, _config(budget, seed, threads, budget.train_episodes, lr=lr))
    result = ws.evaluate(f"{name}-test", lambda: load_agent(model), spec, budget.test_episodes,
                         TEST_SEED, name, last_block=LAST)
    return {"block_iou_last33": float(np.mean(result["block_iou"][-LAST:])),
            "pooled_iou_last33": float(result["last_block_iou"])}


# -- the report ---------------------------------------------------------------------------
def run_table4_settings(budget: str = "default", out: str | Path | None = None,
                        grid: Grid | None = None, log: Callable[[str], None] = LOG, settings: Settings = ()) -> Path:
    """The candidates on S, the choices by the stated rules; returns ``settings.md``."""
    b, grid, root = open_experiment(BUDGETS, budget, out, f"results/table4-settings-{budget}",
                                    grid, log, table="4-settings", settings=settings)
    clock = InvocationClock(grid)
    spec, t = selection_spec(), grid.threads
    log(f"Table 4's settings ({budget} budget) on the selection world in {root}")
    lr_cells = [Cell(f"lr{lr:g}-seed{s}", lr_cell, dict(lr=lr, seed=s, spec=spec, budget=b,
                                                        threads=t))
                for lr in b.lrs for s in b.seeds]
    recon_cells = [Cell(f"recon-{a}-{i}-{k}", recon_cell,
                        dict(architecture=a, iterations=i, looks=k, spec=spec, budget=b, threads=t))
                   for a in b.architectures for i in b.iterations for k in b.looks]
    grid.run(root, [Cell("lab", lab_cell, dict(budget=b, threads=t)), *lr_cells])
    done = grid.run(root, [*recon_cells, *lr_cells])
    path = write_settings(root, b, budget, spec, done, clock.text())
    log(f"wrote {path}")
    return path


def choose(done: dict[str, Any], b: SettingsBudget) -> dict[str, Any]:
    """The stated rules: the reconstructor by IoU on unobserved cells, the lr by the mean
    last-33-step block IoU."""
    recon = {(a, i, k): done[f"recon-{a}-{i}-{k}"]["reconstructor"]["iou_unobserved"]
             for a in b.architectures for i in b.iterations for k in b.looks}
    lrs = {lr: float(np.mean([done[f"lr{lr:g}-seed{s}"]["block_iou_last33"] for s in b.seeds]))
           for lr in b.lrs}
    return {"reconstructor": max(recon, key=lambda key: recon[key]),
            "lr": max(lrs, key=lambda key: lrs[key]) if lrs else None}


def write_settings(root: Path, b: SettingsBudget, budget: str, spec: Spec, done: dict,
                   timing: str) -> Path:
    chosen = choose(done, b)
    recon_lines: list[list[str]] = []
    data: dict[str, dict[str, Any]] = {}
    baselines_of: dict[str, Any] = {}
    for a in b.architectures:
        for i in b.iterations:
            for k in b.looks:
                r = done[f"recon-{a}-{i}-{k}"]
                data.setdefault("reconstructor", {})[f"{a}-{i}-{k}"] = r
                baselines_of = baselines_of or r
                recon_lines.append([f"{a}, {i} iterations, looks {k}",
                                    f"{r['reconstructor']['iou_all']:.3f}",
                                    f"{r['reconstructor']['iou_unobserved']:.3f}",
                                    f"{r['reconstructor']['brier_unobserved']:.4f}"])
    for method in ("persistent state", "elimination (search space)"):
        r = baselines_of[method]
        recon_lines.append([f"{method} (baseline)", f"{r['iou_all']:.3f}",
                            f"{r['iou_unobserved']:.3f}", f"{r['brier_unobserved']:.4f}"])
    lr_lines = []
    for lr in b.lrs:
        per = [done[f"lr{lr:g}-seed{s}"] for s in b.seeds]
        last = summarise([p["block_iou_last33"] for p in per])
        pooled = summarise([p["pooled_iou_last33"] for p in per])
        data.setdefault("lr", {})[f"{lr:g}"] = {"block_iou_last33": last, "pooled_iou_last33": pooled}
        lr_lines.append([f"{lr:g}", fmt(last), " / ".join(f"{v:.3f}" for v in last["values"]),
                         fmt(pooled)])
    a, i, k = chosen["reconstructor"]
    current = current_settings(b.table_budget)
    verdict = {name: "is" if chosen[name] == current[name] else "is not" for name in current}
    spec_text = (f"number {spec.number.to_yaml()}, width {spec.width.to_yaml()}, period "
                 f"{spec.period.to_yaml()}, duty cycle {spec.duty_cycle.to_yaml()}, start 0, "
                 f"{spec.bands} bands, {spec.steps} steps")
    atomic_write_text(root / "S.yaml", spec.to_yaml())
    text = (f"# Table 4's settings, chosen on the selection world S ({budget} budget)\n\n"
            f"S (drawn from the spec estimator's search space with seed {SELECTION_SEED}; "
            f"neither C1 nor C2): {spec_text}. No C2 episode is used. {timing}\n\n"
            f"Reconstructors (trained on simulated C1 + search-space episodes, seed 0), scored "
            f"on {b.test_episodes} held-out S episodes looked at by the lab model (trained on "
            f"C1 for {b.lab_episodes} episodes, seed 0). Rule: the highest IoU on unobserved "
            f"cells.\n\n"
            + markdown_table(["estimate", "IoU, all", "IoU, unobserved", "Brier, unobserved"],
                             recon_lines)
            + f"\nChosen: {a}, {i} iterations, looks {k}; Table 4's setting at its "
              f"{b.table_budget} budget ({', '.join(map(str, current['reconstructor']))}) "
              f"{verdict['reconstructor']} the choice.\n"
            + (f"\nLearning rates (Predictive-DAN, rfdan's all-action targets, the "
               f"experiments' short budget, {b.train_episodes} episodes of S from scratch; "
               f"best validated model on {b.test_episodes} held-out S episodes; seeds "
               f"{', '.join(map(str, b.seeds))}). Rule: the highest mean block IoU over the "
               f"last {LAST} steps (mean of the 5-step curve).\n\n"
               + markdown_table(["lr", "block IoU, last 33 (mean ± sd)", "seeds",
                                 "pooled IoU, last 33"], lr_lines)
               + f"\nChosen: lr {chosen['lr']:g}; Table 4's setting ({current['lr']:g}) "
                 f"{verdict['lr']} the choice.\n" if b.lrs else
               f"\nNo learning rate is chosen at this budget (Table 4's {b.table_budget} "
               f"budget takes the trainer's, chosen on spec A).\n"))
    atomic_write_text(root / "settings.md", text)
    atomic_write_json(root / "results.json", {
        "budget": budget, "seeds": list(b.seeds), "selection_seed": SELECTION_SEED,
        "spec": spec_text, "chosen": {"reconstructor": list(chosen["reconstructor"]),
                                      "lr": chosen["lr"]},
        "current": {"reconstructor": list(current["reconstructor"]), "lr": current["lr"]},
        "reconstructor": data.get("reconstructor", {}), "lr": data.get("lr", {})})
    return root / "settings.md"


def results_table(r: Mapping[str, Any]) -> str:
    """The tables of a settings results.json: each reconstructor candidate on S beside the
    two baselines, the choice, and the learning rates tried."""
    recon = [[name, f"{v['reconstructor']['iou_all']:.3f}",
              f"{v['reconstructor']['iou_unobserved']:.3f}",
              f"{v['reconstructor']['brier_unobserved']:.4f}"]
             for name, v in r["reconstructor"].items()]
    first = next(iter(r["reconstructor"].values()))
    recon += [[f"{m} (baseline)", f"{first[m]['iou_all']:.3f}",
               f"{first[m]['iou_unobserved']:.3f}", f"{first[m]['brier_unobserved']:.4f}"]
              for m in ("persistent state", "elimination (search space)")]
    a, i, k = r["chosen"]["reconstructor"]
    text = (f"S: {r['spec']} (drawn with seed {r['selection_seed']}).\n\n"
            + markdown_table(["reconstructor (architecture-iterations-looks), seed 0",
                              "IoU, all", "IoU, unobserved", "Brier, unobserved"], recon)
            + f"\nChosen: {a}, {i} iterations, looks {k}.\n")
    if r["lr"]:
        lrs = [[lr, fmt(v["block_iou_last33"]), seed_values(v["block_iou_last33"]),
                fmt(v["pooled_iou_last33"])] for lr, v in r["lr"].items()]
        text += ("\n" + markdown_table(["lr (short budget, 2,000 episodes of S)",
                                        "block IoU, last 33 (mean ± sd)", "seeds 0 / 1 / 2",
                                        "pooled IoU, last 33"], lrs)
                 + f"\nChosen: lr {r['chosen']['lr']:g}.\n")
    return text


def run_artefact(request: RunRequest) -> list[Path]:
    return [run_table4_settings(request.budget, request.out, request.grid, request.log, settings=request.settings)]


# rfdan's own: how Table 4's settings are chosen on a world that is not the field.
ARTEFACT = Artefact(
    name="table4-settings", title="Table 4's settings", section="rfdan (for 4.4)",
    budgets=tuple(BUDGETS), run=run_artefact, folders=("table4-settings",),
    table="4-settings", in_reproduce=False, render=results_table)
