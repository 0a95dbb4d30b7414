"""The report of a kept grid: Tables 2-3 and Figures 7-8 from the cells committed so far.

Not a paper concept, but how the long grid of issue 34 (``rfdan reproduce table2 table3
fig7 fig8 --budget long --keep docs/reproduce-long/cells``) is read while it runs over many
sessions, and once it is done. ``rfdan kept-report KEEP --budget long`` reads only what is committed
(``rfdan/grid/kept.py``): each target's finished cells, their results and their
runs' curves and ``done.json``. It writes:

- **Table 2 and Table 3** as the runners would (mean ± sd over the seeds finished so far,
  the paper's figure beside; a row with fewer seeds than the budget's says how many);
- **whether each DAN run had flattened** by the end of its budget (:func:`flattening`: the
  median validation IoU over the last fifth of the episodes against the fifth before; a
  change under 0.02 is flat), beside its number where it had not;
- **Figures 7-8**: the cells finished, and each experiment's table where the finished
  target's ``table.md`` was copied beside the cells (``KEEP/../feedback/NAME/table.md``),
  with its ``curves.png`` linked relative to ``KEEP/..``, where the report is written;
- **the cost**: per target, the training runs' wall seconds (``done.json``, carried across
  resumes) and their CPU seconds where the run recorded them (runs since 2026-12-20).
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

from rfdan.atomic import atomic_write_text, read_json
from rfdan.dan.curves import read_curve
from rfdan.errors import RfdanError
from rfdan.experiments import figure7_8, table2, table3
from rfdan.experiments.flattening import (FIT_AFTER, FLAT_TOLERANCE, fit_saturation,
                                          fitted_change, flattening, is_flat, pooled_curve,
                                          proposed_budget)
from rfdan.experiments.report import markdown_table, summarise
from rfdan.experiments.reproduce import PAPER_CLAIMS

FEEDBACK_ROOT = "feedback"  # rfdan reproduce's folder of Figures 7-8
FEEDBACK_TITLES = {"estimate": "Figure 7a", "retrain": "Figure 7b", "bootstrap": "Figure 8"}


class KeptTarget:
    """One grid root's kept cells (``KEEP/ROOT``): results, runs, flattening and cost."""

    def __init__(self, keep: Path, root: str, names: list[str]):
        self.folder, self.names = keep / root, names
        self.results: dict[str, dict[str, Any]] = {}
        self.runs: dict[str, list[dict[str, Any]]] = {}  # cell -> its training runs
        listed: dict[str, list[str]] = {}
        owner: dict[str, str] = {}  # run -> the one cell it is counted in
        for name in names:
            path = self.folder / "cells" / f"{name}.json"
            if path.is_file():
                self.results[name] = read_json(path, "a kept cell's result")
                listed[name] = [rel for rel in self._outputs(name) if rel.startswith("runs/")]
                for rel in listed[name]:
                    # A later cell also lists the runs it started from (Figure 8's lab
                    # model): a run counts once, in its own cell where there is one.
                    if rel not in owner or rel == f"runs/{name}":
                        owner[rel] = name
        for name, rels in listed.items():
            self.runs[name] = [self._run(rel) for rel in rels if owner[rel] == name]

    def _outputs(self, name: str) -> list[str]:
        path = self.folder / "cells" / f"{name}.outputs.json"
        return read_json(path, "a kept cell's list of outputs") if path.is_file() else []

    def _run(self, rel: str) -> dict[str, Any]:
        folder = self.folder / rel
        done = read_json(folder / "done.json", "a kept run's summary")
        curve = read_curve(folder)
        change = flattening(curve, int(done["episodes"]))
        return {"name": folder.name, "episodes": int(done["episodes"]),
                "wall_s": float(done["wall_s"]), "cpu_s": done.get("cpu_s"), "change": change,
                "curve": curve}

    @property
    def finished(self) -> int:
        return len(self.results)

    def values(self, names: list[str]) -> list[float]:
        """The cumulative IoU of each of these cells that is finished."""
        return [self.results[n]["cumulative_iou"] for n in names if n in self.results]

    def not_flat(self, names: list[str]) -> list[str]:
        """``seed N +0.031`` for each run of these cells that had not flattened."""
        marks = []
        for name in names:
            for run in self.runs.get(name, []):
                if not is_flat(run["change"]):
                    seed = name.rsplit("seed", 1)[-1]
                    how = "too few validations" if run["change"] is None else \
                        f"{run['change']:+.3f}"
                    marks.append(f"seed {seed} {how}")
        return marks


def score(target: KeptTarget, names: list[str], paper: float | None = None) -> str:
    """``mean ± sd`` of the finished cells, with how many where not all, the paper's
    figure, and the runs that had not flattened."""
    values = target.values(names)
    spread = summarise(values) if values else None
    text = "–" if spread is None else f"{spread['mean']:.3f}" + (
        f" ± {spread['std']:.3f}" if len(values) > 1 else "")
    if values and len(values) < len(names):
        text += f" ({len(values)} of {len(names)} seeds)"
    if paper is not None:
        text += f" (paper {paper:.2f})"
    marks = target.not_flat(names)
    return text + (f"; not flat: {', '.join(marks)}" if marks else "")


def table2_section(keep: Path, budget: table3.TableBudget) -> tuple[str, KeptTarget]:
    target = KeptTarget(keep, "table2", [table2.cell_name(r, s) for r in table2.MODELS
                                         for s in budget.seeds])
    rows = []
    for row in table2.MODELS:
        names = [table2.cell_name(row, s) for s in budget.seeds]
        paper_iou, paper_count = table2.PAPER[row]
        rows.append([row, score(target, names), f"{paper_iou:.2f}",
                     f"{table2.parameters(row, budget):,}", f"{paper_count:,}",
                     " / ".join(f"{v:.3f}" for v in target.values(names))])
    return ("## Table 2: the dense DANs against the shared ConvLSTM-DAN\n\n"
            f"Spec A, {budget.episodes:,} training episodes a cell, {budget.test_episodes} "
            f"test episodes a seed; cumulative IoU, mean ± sd over seeds. Every row used "
            f"rfdan's all-action Q rule, not the paper's.\n\n"
            + markdown_table(["model", "ours", "paper", "parameters", "paper's parameters",
                              "seeds"], rows)), target


def table3_section(keep: Path, budget: table3.TableBudget) -> tuple[str, KeptTarget]:
    envs = list(table3.ENVIRONMENTS.values())
    names_of = {row: {env: [table3.cell_name(row, env, s) for s in budget.seeds]
                      for env in envs} for row in table3.AGENTS}
    names_of.update({name: {env: [f"{name}-{env}-seed{s}" for s in budget.seeds]
                            for env in envs} for name in table3.BASELINES})
    target = KeptTarget(keep, "table3", [n for row in names_of.values()
                                         for env_names in row.values() for n in env_names])
    rows = []
    for row, by_env in names_of.items():
        figure = table3.paper_figure(row) if row in table3.AGENTS else None
        rule = table3.rule(row) if row in table3.AGENTS else "-"
        rows.append([row, rule, *(score(target, by_env[env],
                                        figure[i] if figure else None)
                                  for i, env in enumerate(envs))])
    return ("## Table 3: cumulative IoU per environment\n\n"
            f"{budget.episodes:,} training episodes a 20-band cell, "
            f"{budget.multiclass_episodes:,} a multi-class cell; {budget.test_episodes} test "
            f"episodes a seed; mean ± sd over seeds. Multi: a detection counts only with the "
            f"right class. The paper's figure stands beside both Q rules' rows.\n\n"
            + markdown_table(["agent", "Q rule", *table3.ENVIRONMENTS], rows)), target


def feedback_section(keep: Path, budget: figure7_8.FeedbackBudget) -> tuple[str, KeptTarget]:
    labs = [f"lab-A-seed{s}" for s in budget.seeds]
    target = KeptTarget(keep, FEEDBACK_ROOT, labs + [f"{e}-seed{s}" for e in figure7_8.EXPERIMENTS
                                                     for s in budget.seeds])
    text = ("## Figures 7a, 7b and 8: experience feedback (Predictive-DAN, the paper's Q "
            "rule)\n\n")
    for experiment, title in FEEDBACK_TITLES.items():
        table = keep.parent / FEEDBACK_ROOT / experiment / "table.md"
        cells = [f"{experiment}-seed{s}" for s in budget.seeds]
        done = sum(n in target.results for n in cells)
        if table.is_file():
            text += f"### {title}\n\n" + table.read_text().split("\n", 1)[-1].lstrip() + "\n"
            if (table.parent / "curves.png").is_file():  # linked from KEEP/../report.md
                text += f"\n![{title}]({FEEDBACK_ROOT}/{experiment}/curves.png)\n\n"
            text += (f"The paper's claim: {PAPER_CLAIMS[experiment]} Verdicts, with their "
                     "figures: docs/results.md, section \"Figures 7a, 7b and 8\".\n\n")
        else:
            text += f"- {title} ({experiment}): {done} of {len(cells)} seeds finished.\n"
    labs_done = sum(n in target.results for n in labs)
    return text + f"- Lab models (shared): {labs_done} of {len(labs)} finished.\n", target


def flattening_section(targets: dict[str, KeptTarget]) -> str:
    rows = []
    for label, target in targets.items():
        for name, runs in target.runs.items():
            for run in runs:
                change = run["change"]
                rows.append([label, run["name"], f"{run['episodes']:,}",
                             "-" if change is None else f"{change:+.3f}",
                             "yes" if is_flat(change) else "no"])
    flat = sum(r[-1] == "yes" for r in rows)
    return ("## Had each run flattened?\n\n"
            f"The median validation IoU over the last fifth of a run's episodes minus the "
            f"median over the fifth before; flat when it moved less than "
            f"{FLAT_TOLERANCE}. {flat} of {len(rows)} runs had flattened.\n\n"
            + markdown_table(["target", "run", "episodes", "last fifth moved", "flat"], rows))


def _scope(label: str, group: str) -> str:
    """Where a configuration's proposal is pooled: Table 3 per world, else per target."""
    return f"{label}, {group.split('-')[0]}" if label == "Table 3" else label


def budget_section(targets: dict[str, KeptTarget]) -> str:
    """Per configuration (a cell without its seed), the saturating fit to the seeds' mean
    curve and the budget at which it would flatten (``rfdan/experiments/flattening.py``)."""
    rows, worst = [], {}
    for label, target in targets.items():
        groups: dict[str, list[dict[str, Any]]] = {}
        for runs in target.runs.values():
            for run in runs:
                groups.setdefault(run["name"].rsplit("-seed", 1)[0], []).append(run)
        # Figures 7-8 mix 40,000-episode training runs with 10,000-episode retrainings: a
        # proposal is in its own runs' episodes, so each budget gets its own line.
        budgets: dict[str, set[int]] = {}
        for group, runs in groups.items():
            budgets.setdefault(_scope(label, group), set()).add(runs[0]["episodes"])
        for group, runs in groups.items():
            budget = runs[0]["episodes"]
            episodes, iou = pooled_curve([r["curve"] for r in runs], budget)
            if len(episodes) < 3:
                continue
            fit = fit_saturation(episodes, iou, budget)
            proposal = proposed_budget(fit, budget)
            flat = all(is_flat(r["change"]) for r in runs)
            scope = _scope(label, group)
            if len(budgets[scope]) > 1:
                scope += f", runs of {budget:,} episodes"
            if not flat:
                worst.setdefault(scope, []).append(proposal)
            changes = [r["change"] for r in runs if r["change"] is not None]
            rows.append([label, group, str(len(runs)), "yes" if flat else "no",
                         f"{sum(changes) / len(changes):+.3f}" if changes else "-",
                         f"{fitted_change(fit, budget):+.3f}",
                         f"{fit.plateau:.3f}" if fit.bend_seen else "-",
                         f"{fit.tau:,.0f}" if fit.bend_seen else "no bend",
                         "-" if proposal is None else f"{proposal:,}"])
    lines = []
    for scope, proposals in worst.items():
        known = [p for p in proposals if p is not None]
        unknown = len(proposals) - len(known)
        if not known:
            lines.append(f"- {scope}: no budget (none of the {unknown} configurations not "
                         "yet flat shows a bend).")
            continue
        text = f"{max(known):,} episodes"
        if unknown:
            text += (f" ({unknown} of the {len(proposals)} configurations not yet flat: "
                     "no bend in sight)")
        lines.append(f"- {scope}: {text}.")
    return ("## What budget would flatten them?\n\n"
            f"An extrapolation, not a measurement. For each configuration, the seeds' mean "
            f"validation curve after the first {FIT_AFTER:.0%} of the budget is fitted with "
            f"`plateau - rise * exp(-episodes / tau)`; the proposal is the smallest budget, "
            f"in steps of a twentieth of this one, at which the fitted curve's last fifth "
            f"would move less than {FLAT_TOLERANCE}. \"Fitted change\" is that move at this "
            f"budget, beside the seeds' measured one; \"no bend\": the best fit is a "
            f"straight line, and no budget is proposed.\n\n"
            + markdown_table(["target", "configuration", "seeds", "all flat",
                              "last fifth moved (mean)", "fitted change", "plateau",
                              "tau (episodes)", "proposed budget"], rows)
            + ("\nThe largest proposal among the configurations that had not flattened:\n\n"
               + "\n".join(lines) + "\n" if lines else ""))


def cost_section(targets: dict[str, KeptTarget]) -> str:
    rows, total = [], 0.0
    for label, target in targets.items():
        runs = [r for rs in target.runs.values() for r in rs]
        wall = sum(r["wall_s"] for r in runs)
        cpus = [r["cpu_s"] for r in runs if r["cpu_s"] is not None]
        total += wall
        rows.append([label, f"{target.finished} of {len(target.names)}", str(len(runs)),
                     f"{wall:,.0f}", f"{wall / 3600:.2f}",
                     f"{sum(cpus):,.0f} ({len(cpus)} of {len(runs)} runs)" if cpus else "-"])
    return ("## Cost\n\n"
            "Training runs of the finished cells: wall seconds (each run one thread, two "
            "side by side on this machine's 2 cores) and the runs' process CPU seconds where "
            "recorded. Tests and baselines (seconds a cell) are not counted.\n\n"
            + markdown_table(["target", "cells finished", "training runs", "wall s",
                              "core-hours", "CPU s"], rows)
            + f"\nIn all {total:,.0f} s of one-thread training: {total / 3600:.1f} core-hours.\n")


def kept_report(keep: str | Path, budget: str = "default") -> str:
    """The report's markdown, from the cells kept under ``keep``."""
    keep = Path(keep)
    if not keep.is_dir():
        raise RfdanError(f"{keep}: no such folder of kept cells")
    if budget not in table3.BUDGETS or budget not in figure7_8.BUDGETS:
        raise RfdanError(f"--budget: unknown budget {budget!r} (choose from quick, default, "
                         "long)")
    sections, targets = [], {}
    for label, (text, target) in (
            ("Table 2", table2_section(keep, table2.BUDGETS[budget])),
            ("Table 3", table3_section(keep, table3.BUDGETS[budget])),
            ("Figures 7-8", feedback_section(keep, figure7_8.BUDGETS[budget]))):
        sections.append(text)
        targets[label] = target
    finished = sum(t.finished for t in targets.values())
    cells = sum(len(t.names) for t in targets.values())
    head = (f"# Tables 2-3 and Figures 7-8, {budget} budget: {finished} of {cells} cells "
            f"finished\n\nWritten by `rfdan kept-report {keep.as_posix()} --budget {budget}` "
            f"from the cells kept in that folder.\n")
    return "\n".join([head, *sections, flattening_section(targets), budget_section(targets),
                      cost_section(targets)])


def write_kept_report(keep: str | Path, out: str | Path, budget: str = "default") -> Path:
    atomic_write_text(Path(out), kept_report(keep, budget))
    return Path(out)
