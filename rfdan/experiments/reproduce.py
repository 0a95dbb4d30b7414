"""Every table and figure of the paper in one command: ``rfdan reproduce``.

Not a paper concept but the paper's results section as one run: Table 2
(``rfdan/experiments/table2.py``), Table 3 (``rfdan/experiments/table3.py``), Table 4 (``rfdan/experiments/table4.py``),
Figure 6 (``rfdan/experiments/figure6.py``),
Figures 7a and 7b and Figure 8 (``rfdan/experiments/figure7_8.py``), each through the same
grid runner (``rfdan/grid/runner.py``: a local process pool or a Dask cluster), each in its own
folder under ``--out``. Then one markdown report (``report.md``: for every number the
paper's beside ours, mean ± sd over seeds, and the PNG curves) and one JSON of everything
(``results.json``). Resumable like its parts: run it again and finished cells are read
back. Table 4 (field state estimation, paper 4.4) is ``rfdan/experiments/table4.py``.
"""
from __future__ import annotations

import re
import time
from pathlib import Path
from typing import Callable

from rfdan.atomic import atomic_write_json, atomic_write_text, claim_folder, read_json
from rfdan.errors import RfdanError
from rfdan.experiments.budgets import BUDGET_NAMES
from rfdan.experiments.table4 import KEEP_REFUSED
from rfdan.grid import Grid
from rfdan.grid.kept import keep_tables
from rfdan.log import logger

LOG = logger("experiments")  # rfdan/log.py: a line at a time, through logging

TARGETS = ("table2", "table3", "table4", "fig6", "fig7", "fig8")
# What the paper says of its figures (by folder): Figures 6, 7a, 7b print curves and no
# numbers; Figure 8's text gives two detection rates. The verdicts on them are in
# docs/results.md, written from the measured figures.
PAPER_CLAIMS = {
    "figure6": "Expert and Scan-and-Dwell (given A) correctly predict from t ~ 35 on A; on B1 "
               "the hand-coded controllers degrade significantly more than the DAN.",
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
NUMBERS = {"bootstrap"}  # the figures whose paper text gives numbers


FEEDBACK = {"fig7": ["estimate", "retrain"], "fig8": ["bootstrap"]}


def _run_target(target: str, targets: list[str], budget: str, out: Path, grid: Grid,
                log: Callable[[str], None], agent: str, q_targets: str) -> list[Path]:
    """The target's tables (``table.md`` paths), made under ``out``."""
    if target == "table2":
        from rfdan.experiments.table2 import run_table2
        return [run_table2(budget, out / "table2", grid, log)]
    if target == "table3":
        from rfdan.experiments.table3 import run_table3
        return [run_table3(budget, out / "table3", grid, log)]
    if target == "table4":
        from rfdan.experiments.table4 import run_table4
        return [run_table4(budget, out / "table4", grid, log)]
    if target == "fig6":
        from rfdan.experiments.figure6 import run_figure6
        return [run_figure6(budget, out / "figure6", grid, log)]
    # Figures 7 and 8 share their lab models and one grid: the longest cells (Figure 8's
    # bootstrap chains) go first, so the cores stay busy to the end.
    from rfdan.experiments.figure7_8 import EXPERIMENTS, run_feedback_experiments
    names = [n for t in ("fig8", "fig7") if t in targets for n in FEEDBACK[t]]
    paths = run_feedback_experiments(names, budget, out / "feedback", agent, grid, log,
                                     q_targets=q_targets)
    return sorted(paths, key=lambda path: EXPERIMENTS.index(path.parent.name))


def _section(table: Path, out: Path) -> str:
    """A table.md as a report section: headings one level down, images relative to ``out``."""
    folder = table.parent.relative_to(out).as_posix()
    text = re.sub(r"^#", "##", table.read_text(), flags=re.M)
    text = re.sub(r"!\[([^]]*)\]\(([^)/]+)\)", rf"![\1]({folder}/\2)", text)
    png = table.parent / "curves.png"
    if png.is_file():
        text += f"\n![curves]({folder}/curves.png)\n"
    return text


def check_request(targets: list[str], budget: str) -> list[str]:
    """The targets named (``all`` or none: every one), or a one-line error for an unknown
    target or budget (before any grid is started)."""
    if budget not in BUDGET_NAMES:
        raise RfdanError(f"--budget: unknown budget {budget!r} (choose from "
                         f"{', '.join(BUDGET_NAMES)})")
    targets = list(TARGETS) if "all" in targets or not targets else targets
    for target in targets:
        if target not in TARGETS:
            raise RfdanError(f"unknown target {target!r} (choose from all, "
                             f"{', '.join(TARGETS)})")
    return list(dict.fromkeys(targets))


def reproduce(targets: list[str], budget: str = "default", out: str | Path | None = None,
              grid: Grid | None = None, log: Callable[[str], None] = LOG,
              agent: str = "predictive", q_targets: str = "taken") -> Path:
    """Run ``targets`` (or ``["all"]``) and write the report; returns ``report.md``'s path.
    ``agent`` and ``q_targets`` are Figures 7-8's (default: the paper's, section 4.3)."""
    targets = check_request(targets, budget)
    grid = grid or Grid(log=log)
    if grid.keep is not None and "table4" in targets:
        raise RfdanError(KEEP_REFUSED)
    out = claim_folder(out or f"results/reproduce-{budget}", "--out",
                       only=("report.md", "results.json", "table2", "table3", "table4",
                             "figure6", "feedback"))  # a run of before the mark
    sections, everything, times = [], {}, {}
    start = time.perf_counter()
    order = [t for t in TARGETS if t in targets]  # the paper's order
    for target in [t for t in order if t != "fig8" or "fig7" not in order]:
        began = time.perf_counter()
        label = "fig7+fig8" if target == "fig7" and "fig8" in order else target
        log(f"reproduce: {label} ({budget} budget)")
        ran_before = len(grid.ran)
        tables = _run_target(target, order, budget, out, grid, log, agent, q_targets)
        times[label] = time.perf_counter() - began
        if grid.keep is not None:  # the finished tables travel with the kept cells
            ran = len(grid.ran) > ran_before
            if not keep_tables(tables, out, grid.keep, replace=ran) and not ran:
                log(f"reproduce: {label}: the kept tables are left as they were (this "
                    "invocation ran none of its cells)")
        for table in tables:
            sections.append(_section(table, out))
            name = table.parent.name
            if name in PAPER_CLAIMS:
                lead = ("The paper's text" if name in NUMBERS else
                        "The paper's figure has no numbers; its claim")
                sections.append(f"{lead}: {PAPER_CLAIMS[name]}\n")
            everything[table.parent.relative_to(out).as_posix()] = read_json(
                table.parent / "results.json", "a target's results file")
    where = f"dask at {grid.address}" if grid.address else f"{grid.backend}, {grid.jobs} jobs"
    head = (f"# rfdan reproduce: {', '.join(targets)} ({budget} budget)\n\n"
            f"Grid backend {where}, {grid.threads} thread(s) per cell. Wall time of this "
            f"invocation: {time.perf_counter() - start:.0f} s ("
            + ", ".join(f"{t} {s:.0f} s" for t, s in times.items())
            + "; cells finished by an earlier invocation are read back, not rerun).\n")
    atomic_write_text(out / "report.md", "\n".join([head, *sections]))
    atomic_write_json(out / "results.json", {"budget": budget, "targets": targets,
                                             "seconds": times, "results": everything})
    log(f"wrote {out / 'report.md'}")
    return out / "report.md"
