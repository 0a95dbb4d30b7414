"""The paper's experience-feedback experiments (section 4.3, Figures 7a, 7b and 8).

Each is a function of one seed over a :class:`~rfdan.experiments.workspace.Workspace` (its steps in
order: train, deploy, estimate, retrain, test), run as one cell per seed by the grid runner
(``rfdan/grid/runner.py``), and a function that tabulates the seeds. So it is cached and
resumable, and all three share one workspace: the lab model of a seed is trained once, by
a first grid of one cell per seed.

- ``estimate`` (Figure 7a, "Estimating Spec from Feedback"): the expert, assuming only the
  search space, is deployed in field F3; a DAN is trained from scratch on the estimated
  spec alone. Rows: Lab on Lab, Lab on Field, Field on Field, Field Est on Field, and, as
  row 5, the paper's hand-coded row: scan-and-dwell given the large search space ("takes
  a long time to reduce uncertainty"). rfdan adds the expert that assumes the exact field
  ranges as a labelled extra row.
- ``retrain`` (Figure 7b, "Estimating Spec for Retraining"): lab A (2 pairs, width 2),
  field F1 (1 pair, width 3). The lab DAN is deployed in the field; it is fine-tuned on
  the estimate alone and on the pool estimate 0.7 + lab 0.3. Tested on an even mix of A
  and F1 (and on each). Row 5 is scan-and-dwell over the search space, as in 7a; the
  expert assuming the smallest spec covering A and F1 is rfdan's extra row.
- ``bootstrap`` (Figure 8): lab A, then fields F1, F2, F3 in turn; at each, the current
  DAN is deployed, the field spec estimated, and the DAN fine-tuned on lab 0.3 plus 0.7
  shared by the estimates so far ("estimated"), by the current estimate only
  ("current"), or by the true field specs so far ("truth"). Tested on all four specs.

Every experiment runs the paper's agent by default, Predictive-DAN with the paper's Q rule
(section 4.3); another agent or rule is named in each report section. Choices where the
paper is silent are in ``docs/feedback.md``.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rfdan.atomic import atomic_write_json, atomic_write_text
from rfdan.dan.agents import agent_of
from rfdan.dan.config import TrainConfig, load_config
from rfdan.errors import RfdanError
from rfdan.experiments import figure7_8_report as report
from rfdan.experiments.artefact import Artefact, RunRequest
from rfdan.experiments.budgets import (
    SHORT_BUDGET,
    Settings,
    budget_settings,
    claim_workspace,
    overrides_text,
    pick_budget,
)
from rfdan.experiments.figure7_8_report import (
    EXPERIMENTS,
    EXPERIMENTS_OF,
    PAPER_AGENT,
    PAPER_Q_TARGETS,
    rows_table,
)
from rfdan.experiments.kept_target import KeptTarget
from rfdan.experiments.report import markdown_table, plot_curves
from rfdan.experiments.workspace import Workspace, read_curve
from rfdan.feedback.estimate import SearchSpace
from rfdan.grid import Grid
from rfdan.grid.cells import Cell, cell_log
from rfdan.log import logger
from rfdan.world.pool import cover_spec, make_pool
from rfdan.world.sources import Source, load_source
from rfdan.world.spec import Spec
from rfdan.world.spec_file import load_spec
from rfdan.world.streams import DEPLOY_TAG

LOG = logger("experiments")  # rfdan/log.py: a line at a time, through logging

LAB_WEIGHT = 0.3


@dataclass(frozen=True)
class FeedbackBudget:
    train_episodes: int     # a DAN trained from scratch
    retrain_episodes: int   # a fine-tuning run
    deploy_episodes: int    # field episodes per deployment
    test_episodes: int      # per evaluation
    seeds: tuple[int, ...]
    config: tuple[tuple[str, Any], ...] = ()  # overrides of the agent's preset


BUDGETS = {
    # A smoke test (CI): tiny networks, a few episodes, one seed; 8 test episodes, as
    # scan-and-dwell over the search space takes about half a second an episode here.
    "quick": FeedbackBudget(64, 32, 8, 8, (0,), (("batch_episodes", 16), ("learn_batch", 8),
                            ("replay_episodes", 64), ("channels", 8), ("layers", 1),
                            ("eval_every", 2), ("eval_episodes", 8), ("threads", 1))),
    # At budgets this short, 16-episode batches learn more per CPU second than the
    # trainer's default 64 (docs/notebook/table3.md, "short budgets"). 2,304 and 928
    # episodes (2,000 and 800 until 2026-12-18): the sequence engine trains such a cell
    # 1.12-1.16x faster than the step engine did (benchmarks/cell_cost.py), so about the
    # same time buys 16% more episodes (measured: docs/results.md).
    "default": FeedbackBudget(2_304, 928, 50, 100, (0, 1, 2), SHORT_BUDGET),
    "long": FeedbackBudget(40_000, 10_000, 50, 100, (0, 1, 2)),
}


class Context:
    """What the three experiments share: workspace, budget, agent and its Q rule,
    controller makers."""

    def __init__(self, ws: Workspace, budget: FeedbackBudget, agent: str,
                 q_targets: str = PAPER_Q_TARGETS):
        self.ws, self.budget, self.agent, self.q_targets = ws, budget, agent, q_targets
        self.space = SearchSpace().as_spec(20, 100, 1)

    def config(self, seed: int) -> TrainConfig:
        return load_config(None, self.agent).replace(
            agent=self.agent, q_targets=self.q_targets, episodes=self.budget.train_episodes,
            seed=seed, **dict(self.budget.config))

    def describe(self) -> str:
        """The agent, Q rule and budget, as every report section names them."""
        rule = ("supervised, no Q rule" if agent_of(self.agent).supervised else
                "the paper's taken-action DQN" if self.q_targets == "taken" else
                "rfdan's all-action targets")
        paper = " (the paper's agent and rule)" if (self.agent, self.q_targets) == (
            PAPER_AGENT, PAPER_Q_TARGETS) else " (not the paper's agent and rule)"
        return (f"Agent: {agent_of(self.agent).display} (`{self.agent}`), Q rule: "
                f"{rule}{paper}; {self.budget.train_episodes:,} training and "
                f"{self.budget.retrain_episodes:,} retraining episodes.")

    def lab_model(self, seed: int) -> Path:
        return self.ws.train(f"lab-A-seed{seed}", load_spec("A"), self.config(seed))

    def dan(self, path: Path) -> Callable:
        def make():
            from rfdan.dan.agent import load_agent
            return load_agent(path)
        return make

    @staticmethod
    def expert(assume: Spec) -> Callable:
        def make():
            from rfdan.control.expert import ExpertController
            return ExpertController(assume)
        return make

    @staticmethod
    def dwell(assume: Spec) -> Callable:
        def make():
            from rfdan.control.expert import ScanAndDwellController
            return ScanAndDwellController(assume)
        return make

    def test(self, name: str, make: Callable, source: Source, seed: int, label: str) -> dict:
        return self.ws.evaluate(name, make, source, self.budget.test_episodes, seed, label)

    def deploy(self, name: str, make: Callable, field: Spec, seed: int) -> Spec:
        path = self.ws.estimate(name, make, field, self.budget.deploy_episodes, DEPLOY_TAG + seed)
        estimate = load_source(path)
        assert isinstance(estimate, Spec)  # an estimate is one spec
        return estimate


def _write(ctx: Context, name: str, title: str, table: str, data: dict, runs: list[str],
           curves: dict[str, list[float]], note: str) -> Path:
    folder = ctx.ws.root / name
    seeds = ", ".join(map(str, ctx.budget.seeds))
    text = (f"# {title}\n\n{ctx.describe()} {note}\n\n"
            f"Mean ± standard deviation over seeds {seeds}; "
            f"{ctx.budget.test_episodes} test episodes per seed; late block IoU = mean block "
            f"IoU (block 5) over steps 40..99; trainer overrides: "
            f"{overrides_text(ctx.budget.config)}.\n\n{table}")
    atomic_write_text(folder / "table.md", text)
    curves_of_runs = {r: read_curve(ctx.ws.root / "runs" / r) for r in runs}
    atomic_write_json(folder / "results.json", {"title": title, "budget": ctx.budget.__dict__,
                                                "agent": ctx.agent, "q_targets": ctx.q_targets,
                                                "rows": data,
                                                "learning_curves": curves_of_runs})
    plot_curves(folder / "curves.png", title, curves, "block IoU (block 5)")
    return folder / "table.md"


def gather(per_seed: list[dict[str, Any]]) -> tuple[dict[str, dict[str, list]], list[str]]:
    """The seeds' rows ``{label: {column: result}}`` as ``{label: {column: [results]}}``."""
    rows: dict[str, dict[str, list]] = {}
    for part in per_seed:
        for label, columns in part["rows"].items():
            for column, result in columns.items():
                rows.setdefault(label, {}).setdefault(column, []).append(result)
    return rows, [run for part in per_seed for run in part["runs"]]


ESTIMATE_ROWS = ["1 Lab on Lab", "2 Lab on Field", "3 Field on Field", "4 Field Est on Field",
                 "5 Expert on Field (scan-and-dwell, search space)",
                 "extra: expert, exact field ranges (rfdan)"]


def estimate_seed(ctx: Context, seed: int) -> dict[str, Any]:
    """Figure 7a for one seed: train on the spec estimated from the expert's deployment."""
    lab, field = load_spec("A"), load_spec("F3")
    labels = ESTIMATE_ROWS
    lab_model = ctx.lab_model(seed)
    field_model = ctx.ws.train(f"field-F3-seed{seed}", field, ctx.config(seed))
    estimated = ctx.deploy(f"F3-by-expert-seed{seed}", ctx.expert(ctx.space), field, seed)
    est_model = ctx.ws.train(f"est-F3-by-expert-seed{seed}", estimated, ctx.config(seed))
    cases = [(labels[0], "lab-A", ctx.dan(lab_model), lab),
             (labels[1], "lab-A", ctx.dan(lab_model), field),
             (labels[2], "field-F3", ctx.dan(field_model), field),
             (labels[3], "est-F3-by-expert", ctx.dan(est_model), field),
             (labels[4], "dwell-space", ctx.dwell(ctx.space), field),
             (labels[5], "expert-F3", ctx.expert(field), field)]
    rows = {label: {"test": ctx.test(f"{model}-seed{seed}-on-{spec.name}", make, spec, seed,
                                     label)} for label, model, make, spec in cases}
    return {"rows": rows, "runs": [f"lab-A-seed{seed}", f"field-F3-seed{seed}",
                                   f"est-F3-by-expert-seed{seed}"]}


def estimate_table(ctx: Context, per_seed: list[dict[str, Any]]) -> Path:
    rows, runs = gather(per_seed)
    table, data = rows_table(rows, ["test"])
    curves = {k: v["test"]["block_iou_curve"] for k, v in data.items()}
    return _write(ctx, "estimate", "Estimating spec from feedback (Figure 7a)", table, data,
                  runs, curves, "Lab spec A, field spec F3 (hidden). The expert assumes only the "
                  "search space while deployed. Row 5 is the paper's: scan-and-dwell given the large "
                  "search space; the extra row is rfdan's expert assuming the exact field "
                  "ranges.")


RETRAIN_ROWS = ["1 Lab", "2 Field", "3 Re Field Est", "4 Re Lab Field Est",
                "5 Expert (scan-and-dwell, search space)",
                "extra: expert, covering A and F1 (rfdan)"]
RETRAIN_COLUMNS = ["mix", "A", "F1"]


def retrain_seed(ctx: Context, seed: int) -> dict[str, Any]:
    """Figure 7b for one seed: fine-tune the lab DAN on estimate 0.7 + lab 0.3."""
    lab, field = load_spec("A"), load_spec("F1")
    mix = make_pool([lab, field], [0.5, 0.5], "mix-A-F1")
    labels = RETRAIN_ROWS
    lab_model = ctx.lab_model(seed)
    field_model = ctx.ws.train(f"field-F1-seed{seed}", field, ctx.config(seed))
    estimated = ctx.deploy(f"F1-by-lab-seed{seed}", ctx.dan(lab_model), field, seed)
    n = ctx.budget.retrain_episodes
    re_est = ctx.ws.retrain(f"re-est-F1-seed{seed}", lab_model, estimated, n, seed)
    pool = make_pool([estimated, lab], [1 - LAB_WEIGHT, LAB_WEIGHT], "est-F1+A")
    re_mix = ctx.ws.retrain(f"re-lab-est-F1-seed{seed}", lab_model, pool, n, seed)
    makers = {labels[0]: ("lab-A", ctx.dan(lab_model)),
              labels[1]: ("field-F1", ctx.dan(field_model)),
              labels[2]: ("re-est-F1", ctx.dan(re_est)),
              labels[3]: ("re-lab-est-F1", ctx.dan(re_mix)),
              labels[4]: ("dwell-space", ctx.dwell(ctx.space)),
              labels[5]: ("expert-cover-A-F1", ctx.expert(cover_spec([lab, field], "A+F1")))}
    sources: tuple[Source, ...] = (mix, lab, field)
    rows = {label: {column: ctx.test(f"{model}-seed{seed}-on-{column}", make, source, seed, label)
                    for column, source in zip(RETRAIN_COLUMNS, sources)}
            for label, (model, make) in makers.items()}
    return {"rows": rows, "runs": [f"field-F1-seed{seed}", f"re-est-F1-seed{seed}",
                                   f"re-lab-est-F1-seed{seed}"]}


def retrain_table(ctx: Context, per_seed: list[dict[str, Any]]) -> Path:
    rows, runs = gather(per_seed)
    table, data = rows_table(rows, RETRAIN_COLUMNS)
    curves = {k: v["mix"]["block_iou_curve"] for k, v in data.items()}
    return _write(ctx, "retrain", "Estimating spec for retraining (Figure 7b)", table, data,
                  runs, curves, "Lab spec A (2 pairs, width 2), field spec F1 (1 pair, width 3); "
                  "the lab DAN is deployed in the field. Test: an even mix of A and F1. Row 5 is "
                  "the paper's scan-and-dwell given the large search space; the extra row is "
                  "rfdan's expert assuming the smallest spec covering both.")


def bootstrap_chain(ctx: Context, chain: str, seed: int, fields: list[Spec],
                    lab: Spec, start: Path) -> tuple[Path, list[str]]:
    """One bootstrap loop from model ``start``; returns the final model and its runs."""
    model, estimates, runs = start, [], []
    for i, field in enumerate(fields, start=1):
        # The first iteration of "estimated" and "current" is the same run: share it.
        tag = "estimated" if chain == "current" and i == 1 else chain
        if chain != "truth":
            estimates.append(ctx.deploy(f"boot-{tag}-{i}-{field.name}-seed{seed}",
                                        ctx.dan(model), field, seed))
        members = {"estimated": estimates, "current": estimates[-1:],
                   "truth": fields[:i]}[chain]
        share = (1 - LAB_WEIGHT) / len(members)
        pool = make_pool([lab, *members], [LAB_WEIGHT] + [share] * len(members),
                         f"boot-{chain}-{i}")
        name = f"boot-{tag}-{i}-seed{seed}"
        model = ctx.ws.retrain(name, model, pool, ctx.budget.retrain_episodes, seed)
        runs.append(name)
    return model, runs


BOOTSTRAP_CHAINS = {"estimated": "1 Retrain Estimated", "current": "2 Retrain Current Estimate",
                    "truth": "3 Retrain Ground Truth"}
BOOTSTRAP_TESTS = ("A", "F1", "F2", "F3")


def bootstrap_seed(ctx: Context, seed: int) -> dict[str, Any]:
    """Figure 8 for one seed: three bootstrap iterations (F1, F2, F3), three chains."""
    tests = [load_spec(n) for n in BOOTSTRAP_TESTS]
    lab, fields = tests[0], tests[1:]
    lab_model = ctx.lab_model(seed)
    makers = {"0 Lab only": ("lab-A", ctx.dan(lab_model))}
    runs = []
    for chain, label in BOOTSTRAP_CHAINS.items():
        final, chain_runs = bootstrap_chain(ctx, chain, seed, fields, lab, lab_model)
        makers[label] = (f"boot-{chain}-final", ctx.dan(final))
        runs += chain_runs
    makers["extra: expert, covering A, F1-F3 (rfdan)"] = (
        "expert-cover-A-F", ctx.expert(cover_spec(tests, "A+F1+F2+F3")))
    rows = {label: {spec.name: ctx.test(f"{model}-seed{seed}-on-{spec.name}", make, spec, seed,
                                        label) for spec in tests}
            for label, (model, make) in makers.items()}
    return {"rows": rows, "runs": runs}


def bootstrap_table(ctx: Context, per_seed: list[dict[str, Any]]) -> Path:
    rows, runs = gather(per_seed)
    tests = BOOTSTRAP_TESTS
    table, data = rows_table(rows, list(tests))
    mean_rows = []
    for label, per in data.items():
        means = [per[s]["cumulative_iou"]["mean"] for s in tests]
        per["mean of the four"] = sum(means) / len(means)
        mean_rows.append([label, f"{per['mean of the four']:.3f}"])
    table += "\nMean cumulative IoU over the four specs:\n\n" + markdown_table(
        ["controller", "mean over A, F1, F2, F3"], mean_rows)
    curves = {k: [sum(v[s]["block_iou_curve"][t] for s in tests) / len(tests)
                  for t in range(len(v["A"]["block_iou_curve"]))] for k, v in data.items()}
    return _write(ctx, "bootstrap", "Bootstrapping (Figure 8)", table, data, runs, curves,
                  "Lab spec A, then fields F1, F2, F3; each iteration retrains the previous "
                  "model on lab 0.3 + 0.7 shared by its field specs. Curves: block IoU "
                  "averaged over the four test specs.")


def run_bootstrap(lab_ref: str, field_refs: list[str], out: str | Path, budget: str = "default",
                  agent: str = PAPER_AGENT, start: str | None = None, seed: int = 0,
                  log: Callable[[str], None] = LOG, q_targets: str = PAPER_Q_TARGETS,
                  settings: Settings = ()) -> Path:
    """The bootstrap loop for any lab and fields (``rfdan feedback bootstrap``): train on
    the lab (or start from ``start``), then per field deploy, estimate, pool, retrain.
    ``settings``: ``--set``'s trainer overrides (``budgets.grid_settings``)."""
    b = pick_budget(BUDGETS, budget, settings)
    lab, fields = load_spec(lab_ref), [load_spec(f) for f in field_refs]
    tests = [lab, *fields]
    ws = Workspace(out, (0 if start else 1) + 2 * len(fields) + 2 * len(tests), log)
    claim_workspace(ws.root, {"budget": budget, "agent": agent, "q_targets": q_targets,
                              **budget_settings(b), "lab": lab.name,
                              "fields": [f.name for f in fields], "from": start})
    ctx = Context(ws, FeedbackBudget(b.train_episodes, b.retrain_episodes, b.deploy_episodes,
                                     b.test_episodes, (seed,), b.config), agent, q_targets)
    first = Path(start) if start else ws.train(f"lab-{lab.name}-seed{seed}", lab, ctx.config(seed))
    final, runs = bootstrap_chain(ctx, "estimated", seed, fields, lab, first)
    rows = {label: {s.name: [ctx.test(f"{tag}-on-{s.name}", ctx.dan(model), s, seed, label)]
                    for s in tests}
            for label, tag, model in (("start", "start", first), ("bootstrapped", "final", final))}
    table, data = rows_table(rows, [s.name for s in tests])
    curves = {k: v[lab.name]["block_iou_curve"] for k, v in data.items()}
    return _write(ctx, "bootstrap-loop", f"Bootstrap from {lab.name} through "
                  + ", ".join(f.name for f in fields), table, data, runs, curves,
                  "The start model and the model after the last retraining, on every spec.")


EXPERIMENT_STEPS = {"estimate": (estimate_seed, estimate_table),
                    "retrain": (retrain_seed, retrain_table),
                    "bootstrap": (bootstrap_seed, bootstrap_table)}


def lab_cell(root: str, seed: int, budget: FeedbackBudget, agent: str, q_targets: str,
             threads: int) -> dict[str, Any]:
    """A grid cell: the lab model of a seed, which the three experiments share."""
    ctx = Context(Workspace(root, 0, cell_log, threads), budget, agent, q_targets)
    return {"model": str(ctx.lab_model(seed))}


def experiment_cell(root: str, experiment: str, seed: int, budget: FeedbackBudget, agent: str,
                    q_targets: str, threads: int) -> dict[str, Any]:
    """A grid cell: one experiment for one seed, its steps in order."""
    ctx = Context(Workspace(root, 0, cell_log, threads), budget, agent, q_targets)
    return EXPERIMENT_STEPS[experiment][0](ctx, seed)


def grid_cells(b: FeedbackBudget, names: list[str], agent: str, q_targets: str,
               threads: int) -> tuple[list[Cell], list[Cell]]:
    """The lab models' cells (one per seed), then one cell per experiment and seed."""
    settings = dict(budget=b, agent=agent, q_targets=q_targets, threads=threads)
    return ([Cell(f"lab-A-seed{seed}", lab_cell, dict(seed=seed, **settings)) for seed in b.seeds],
            [Cell(f"{name}-seed{seed}", experiment_cell, dict(experiment=name, seed=seed, **settings))
             for name in names for seed in b.seeds])


def run_feedback_experiments(names: list[str], budget: str = "default", out: str | Path =
                             "results/feedback", agent: str = PAPER_AGENT,
                             grid: Grid | None = None, log: Callable[[str], None] = LOG,
                             q_targets: str = PAPER_Q_TARGETS,
                             settings: Settings = ()) -> list[Path]:
    """Run the named experiments (or ``all``) in one shared, resumable workspace: the lab
    models first (one cell per seed), then one cell per experiment and seed. ``settings``:
    ``--set``'s trainer overrides of every cell (``budgets.grid_settings``)."""
    b = pick_budget(BUDGETS, budget, settings)
    grid = grid or Grid(jobs=1, log=log)
    names = list(EXPERIMENTS) if names == ["all"] else names
    for name in names:
        if name not in EXPERIMENTS:
            raise RfdanError(f"experiment: unknown experiment {name!r} "
                             f"(choose from {', '.join(EXPERIMENTS)}, all)")
    root = Path(out)
    claim_workspace(root, {"budget": budget, "agent": agent, "q_targets": q_targets,
                           **budget_settings(b)})
    labs, experiments = grid_cells(b, names, agent, q_targets, grid.threads)
    grid.run(root, labs)
    done = grid.run(root, experiments)
    ctx = Context(Workspace(root, 0, log, grid.threads), b, agent, q_targets)
    written = []
    for name in names:
        path = EXPERIMENT_STEPS[name][1](ctx, [done[f"{name}-seed{seed}"] for seed in b.seeds])
        log(f"wrote {path}")
        written.append(path)
    return written


# -- the artefacts: Figures 7a and 7b, and Figure 8, one grid and one workspace ------------
def kept_section(keep: Path, budget_name: str) -> tuple[str, str, KeptTarget]:
    """Figures 7-8 from the cells kept under ``keep`` (``figure7_8_report.kept_section``)."""
    labs, experiments = grid_cells(BUDGETS[budget_name], list(EXPERIMENTS), PAPER_AGENT,
                                   PAPER_Q_TARGETS, 1)
    return report.kept_section(keep, labs, experiments)


def run_artefacts(request: RunRequest) -> list[Path]:
    """Figures 7 and 8 (those of ``request.together``) in one grid: they share their lab
    models. The longest cells (Figure 8's bootstrap chains) go first, so the cores stay
    busy to the end; the tables come back in the paper's order."""
    names = [n for t in ("fig8", "fig7") if t in request.together for n in EXPERIMENTS_OF[t]]
    paths = run_feedback_experiments(names, request.budget, request.out or "results/feedback",
                                     request.agent, request.grid, request.log,
                                     q_targets=request.q_targets, settings=request.settings)
    return sorted(paths, key=lambda path: EXPERIMENTS.index(path.parent.name))


FIGURE7 = Artefact(
    name="fig7", title="Figures 7a and 7b", section="4.3", budgets=tuple(BUDGETS),
    run=run_artefacts, folders=("feedback/estimate", "feedback/retrain"),
    claims={k: report.CLAIMS[k] for k in EXPERIMENTS_OF["fig7"]}, options=frozenset({"agent", "q_targets"}),
    group="feedback", kept=kept_section, render=report.results_table)
FIGURE8 = Artefact(
    name="fig8", title="Figure 8", section="4.3", budgets=tuple(BUDGETS), run=run_artefacts,
    folders=("feedback/bootstrap",), claims={"bootstrap": report.CLAIMS["bootstrap"]},
    claim_has_numbers=frozenset({"bootstrap"}), options=frozenset({"agent", "q_targets"}),
    group="feedback", render=report.results_table)  # its kept cells: FIGURE7's section
