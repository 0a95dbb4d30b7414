"""The report of Figures 7a, 7b and 8 (paper section 4.3): their tables and claims.

What ``figure7_8.py``'s experiments tabulate: each experiment's rows (:func:`rows_table`,
``table.md``), the results page's table of a results file (:func:`results_table`), the
kept report's section (:func:`kept_section`), and the paper's claims, which the
verdicts in ``docs/results.md`` answer.
"""
from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from rfdan.atomic import read_text
from rfdan.experiments.kept_target import KeptTarget
from rfdan.experiments.report import fmt, markdown_table, mean_curve, summarise
from rfdan.experiments.search_table import SEARCH_NOTE, search_figures, search_table
from rfdan.grid.cells import Cell
from rfdan.grid.kept import inside

# Section 4.3: "For these experiments, our Predictive-DAN is the ML-based controller used",
# with the paper's one-step DQN. ``--agent`` / ``--q-targets`` choose others, labelled.
PAPER_AGENT, PAPER_Q_TARGETS = "predictive", "taken"
EXPERIMENTS = ("estimate", "retrain", "bootstrap")
# What the paper says of them (by results folder); the verdicts are in docs/results.md.
CLAIMS = {
    "estimate": "Lab on Field cannot cope with the field; Field Est on Field performs like "
                "Field on Field; the hand-coded controller takes long to reduce uncertainty.",
    "retrain": "Controllers trained on one spec (Lab, Field) cannot cope with the mix; "
               "Re Lab Field Est copes best of the DANs.",
    "bootstrap": "the detection rate of Retrain Estimated (~60%) is close to that of Retrain "
                 "Ground Truth (~65%) after the third iteration, on all four specs; using "
                 "only the current estimated spec results in poor performance. (The paper's "
                 "percentages are detection rates, block IoU of 5 steps in its figure; "
                 "rfdan's table gives IoU, not a detection rate.)",
}
FEEDBACK_ROOT = "feedback"  # rfdan reproduce's folder of Figures 7-8
FEEDBACK_TITLES = {"estimate": "Figure 7a", "retrain": "Figure 7b", "bootstrap": "Figure 8"}
EXPERIMENTS_OF = {"fig7": ("estimate", "retrain"), "fig8": ("bootstrap",)}


def results_table(r: Mapping[str, Any]) -> str:
    """The table of one experiment's results.json (``feedback/estimate`` and the others):
    its agent and budget, and cumulative IoU per controller and test spec."""
    columns = [c for c in next(iter(r["rows"].values())) if c != "mean of the four"]
    rows = []
    for name, row in r["rows"].items():
        cells = [fmt(row[c]["cumulative_iou"]) for c in columns]
        if "mean of the four" in row:
            cells.append(f"{row['mean of the four']:.3f}")
        rows.append([name, *cells])
    extra = ["mean of the four"] if any("mean of the four" in v for v in r["rows"].values()) else []
    # Results made before --agent / --q-targets existed name no rule: ConvLSTM-DAN with
    # all-action targets, which the command then ran.
    rule = r.get("q_targets", "all")
    named = "the paper's taken-action DQN" if rule == "taken" else "rfdan's all-action Q targets"
    if (r["agent"], rule) != (PAPER_AGENT, PAPER_Q_TARGETS):
        named += "; the paper's agent is Predictive-DAN with the DQN, section 4.3"
    return (f"Agent: {r['agent']} ({named}); {r['budget']['train_episodes']:,} training and "
            f"{r['budget']['retrain_episodes']:,} retraining episodes, seeds "
            f"{', '.join(map(str, r['budget']['seeds']))}; cumulative IoU, mean ± sd over "
            f"seeds.\n\n" + markdown_table(["controller", *columns, *extra], rows))


def kept_section(keep: Path, labs: list[Cell],
                 experiments: list[Cell]) -> tuple[str, str, KeptTarget]:
    """Figures 7-8 from the cells kept under ``keep`` (``rfdan kept-report``): the cells
    finished, and each experiment's table where its finished target's ``table.md`` was
    kept (``KEEP/feedback/NAME/``)."""
    target = KeptTarget(keep, FEEDBACK_ROOT, labs + experiments)
    seeds = sorted({c.kwargs["seed"] for c in labs})
    text = ("## Figures 7a, 7b and 8: experience feedback (Predictive-DAN, the paper's Q "
            "rule)\n\n")
    for experiment, title in FEEDBACK_TITLES.items():
        table = inside(keep, f"{FEEDBACK_ROOT}/{experiment}/table.md", "--keep")
        cells = [f"{experiment}-seed{s}" for s in seeds]
        done = sum(n in target.results for n in cells)
        if table.is_file():
            text += f"### {title}\n\n" + read_text(table, "a kept table").split("\n", 1)[-1].lstrip() + "\n"
            if (table.parent / "curves.png").is_file():  # linked from KEEP/report.md
                text += f"\n![{title}]({FEEDBACK_ROOT}/{experiment}/curves.png)\n\n"
            text += (f"The paper's claim: {CLAIMS[experiment]} Verdicts, with their "
                     "figures: docs/results.md, section \"Figures 7a, 7b and 8\".\n\n")
        else:
            text += f"- {title} ({experiment}): {done} of {len(cells)} seeds finished.\n"
    labs_done = sum(c.name in target.results for c in labs)
    return ("Figures 7-8", text + f"- Lab models (shared): {labs_done} of {len(labs)} "
            "finished.\n", target)


def rows_table(rows: dict[str, dict[str, list[dict]]], columns: list[str]) -> tuple[str, dict]:
    """Markdown and JSON of ``rows[label][column] = [eval result per seed]``."""
    data: dict[str, dict[str, Any]] = {}
    lines: list[list[str]] = []
    for label, per_column in rows.items():
        data[label] = {}
        cells = [label]
        for column in columns:
            results = per_column[column]
            cum = summarise([r["cumulative_iou"] for r in results])
            late = summarise([r["block_iou_late"] for r in results])
            data[label][column] = {"cumulative_iou": cum, "block_iou_late": late,
                                   "block_iou_curve": mean_curve(results),
                                   "search": search_figures(results)}
            cells.append(f"{fmt(cum)} / {late['mean']:.3f}")
        lines.append(cells)
    header = ["controller"] + [f"{c}: cumulative IoU / late block IoU" for c in columns]
    # How they search on the first column's episodes (the field, or the mix of Figure 7b).
    search = (f"\n{SEARCH_NOTE} On the {columns[0]} episodes:\n\n"
              + search_table({label: per_column[columns[0]] for label, per_column in rows.items()}))
    return markdown_table(header, lines) + search, data
