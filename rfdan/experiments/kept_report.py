"""The report of a kept grid: Tables 2-4 and Figures 7-8 from the cells committed so far.

Not a paper concept, but how the long grid of issue 34 (``rfdan reproduce table2 table3
fig7 fig8 --budget long --keep docs/reproduce-long``) is read while it runs over many
sessions, and once it is done. ``rfdan kept-report KEEP --budget long`` reads only what is committed
(``rfdan/grid/kept.py``): each target's finished cells, their results and their
runs' curves and ``done.json``. It writes, for the artefacts of
``rfdan/experiments/paper.py`` that have a kept section (each artefact's ``kept_section``,
in its own module; ``kept_target.py`` reads the cells):

- **Table 2 and Table 3** as the runners would (mean ± sd over the seeds finished so far,
  the paper's figure beside; a row with fewer seeds than the budget's says how many);
- **whether each DAN run had flattened** by the end of its budget (:func:`flattening`: the
  median validation IoU over the last fifth of the episodes against the fifth before; a
  change under 0.02 is flat), beside its number where it had not;
- **Figures 7-8**: the cells finished, and each experiment's table where the finished
  target's ``table.md`` was kept (``KEEP/feedback/NAME/table.md``), with its
  ``curves.png`` linked relative to ``KEEP``, where the report is written;
- **the cost**: per target, the training runs' wall seconds (``done.json``, carried across
  resumes) and their CPU seconds where the run recorded them (runs since 2026-12-20).
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

from rfdan.atomic import atomic_write_text, claim_file
from rfdan.errors import RfdanError
from rfdan.experiments import paper
from rfdan.experiments.flattening import (
    FIT_AFTER,
    FLAT_TOLERANCE,
    fit_saturation,
    fitted_change,
    is_flat,
    pooled_curve,
    proposed_budget,
)
from rfdan.experiments.kept_target import KeptTarget
from rfdan.experiments.report import markdown_table
from rfdan.grid.kept import check_layout


def flattening_section(targets: dict[str, KeptTarget]) -> str:
    rows = []
    for label, target in targets.items():
        for runs in target.runs.values():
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
    rows: list[list[str]] = []
    worst: dict[str, list[int | None]] = {}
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
    """The report's markdown, from the cells kept under ``keep``: a section for each
    artefact of ``rfdan/experiments/paper.py`` that has one, then the flattening, the
    budget proposals and the cost over all of them."""
    keep = Path(keep)
    if not keep.is_dir():
        raise RfdanError(f"{keep}: no such folder of kept cells")
    check_layout(keep)
    # The artefacts that know this budget (Table 4 alone knows long-warmup); of those, a
    # section that finds none of its runs kept here (Table 4's) is left out.
    kept = [a for a in paper.ARTEFACTS if a.kept is not None and budget in a.budgets]
    if not kept:
        known = dict.fromkeys(b for a in paper.ARTEFACTS if a.kept for b in a.budgets)
        raise RfdanError(f"--budget: unknown budget {budget!r} (choose from "
                         f"{', '.join(known)})")
    sections: list[str] = []
    targets: dict[str, KeptTarget] = {}
    for artefact in kept:
        assert artefact.kept is not None
        section = artefact.kept(keep, budget)
        if section is not None:
            label, text, target = section
            sections.append(text)
            targets[label] = target
    if not targets:
        raise RfdanError(f"{keep}: keeps no cells of a {budget} run of "
                         + ", ".join(a.title for a in kept))
    finished = sum(t.finished for t in targets.values())
    cells = sum(len(t.names) for t in targets.values())
    head = (f"# {_titles(list(targets))}, {budget} budget: {finished} of {cells} cells "
            f"finished\n\nWritten by `rfdan kept-report {keep.as_posix()} --budget {budget}` "
            f"from the cells kept in that folder.\n")
    return "\n".join([head, *sections, flattening_section(targets), budget_section(targets),
                      cost_section(targets)])


def _titles(labels: list[str]) -> str:
    """``Table 2``, ``Table 3``, ``Figures 7-8`` -> ``Tables 2-3 and Figures 7-8``."""
    tables = [label.split()[-1] for label in labels if label.startswith("Table ")]
    rest = [label for label in labels if not label.startswith("Table ")]
    parts = []
    if tables:
        parts.append(f"Table {tables[0]}" if len(tables) == 1 else
                     f"Tables {tables[0]}-{tables[-1]}" if len(tables) == 2 else
                     "Tables " + ", ".join(tables))
    return " and ".join(parts + rest)


def write_kept_report(keep: str | Path, out: str | Path, budget: str = "default",
                      force: bool = False) -> Path:
    claim_file(out, "--out", force)
    atomic_write_text(Path(out), kept_report(keep, budget))
    return Path(out)
