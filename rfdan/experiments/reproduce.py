"""Every table and figure of the paper in one command: ``rfdan reproduce``.

Not a paper concept but the paper's results section as one run: the artefacts of
``rfdan/experiments/paper.py`` (Tables 2, 3 and 4, Figures 6, 7a and 7b, and 8), each
through the same grid runner (``rfdan/grid/``: a local process pool or a Dask cluster),
each in its own folder under ``--out``; artefacts of one group (Figures 7 and 8 share
their lab models) run as one. Then one markdown report (``report.md``: for every number
the paper's beside ours, mean ± sd over seeds, and the PNG curves) and one JSON of
everything (``results.json``). Resumable like its parts: run it again and finished cells
are read back.
"""
from __future__ import annotations

import re
import time
from collections.abc import Callable
from pathlib import Path

from rfdan.atomic import atomic_write_json, atomic_write_text, claim_folder, read_json
from rfdan.errors import RfdanError
from rfdan.experiments import paper
from rfdan.experiments.artefact import Artefact, RunRequest
from rfdan.experiments.budgets import BUDGET_NAMES, Settings
from rfdan.grid import Grid
from rfdan.grid.kept import keep_tables
from rfdan.log import logger

LOG = logger("experiments")  # rfdan/log.py: a line at a time, through logging


def targets() -> tuple[str, ...]:
    """The artefacts ``rfdan reproduce`` runs, in the list's order."""
    return tuple(a.name for a in paper.ARTEFACTS if a.in_reproduce)


def paper_claims() -> dict[str, str]:
    """What the paper says of its figures, by results folder (``figure6``, ``estimate``,
    ...): Figures 6, 7a, 7b print curves and no numbers; Figure 8's text gives two
    detection rates. The verdicts on them are in docs/results.md."""
    return {folder: claim for a in paper.ARTEFACTS for folder, claim in a.claims.items()}


def _artefacts(names: list[str]) -> list[Artefact]:
    return [a for a in paper.ARTEFACTS if a.name in names]


def _section(table: Path, out: Path) -> str:
    """A table.md as a report section: headings one level down, images relative to ``out``."""
    folder = table.parent.relative_to(out).as_posix()
    text = re.sub(r"^#", "##", table.read_text(), flags=re.M)
    text = re.sub(r"!\[([^]]*)\]\(([^)/]+)\)", rf"![\1]({folder}/\2)", text)
    png = table.parent / "curves.png"
    if png.is_file():
        text += f"\n![curves]({folder}/curves.png)\n"
    return text


def check_request(names: list[str], budget: str) -> list[str]:
    """The targets named (``all`` or none: every one), or a one-line error for an unknown
    target or budget (before any grid is started)."""
    if budget not in BUDGET_NAMES:
        raise RfdanError(f"--budget: unknown budget {budget!r} (choose from "
                         f"{', '.join(BUDGET_NAMES)})")
    known = targets()
    names = list(known) if "all" in names or not names else names
    for name in names:
        if name not in known:
            raise RfdanError(f"unknown target {name!r} (choose from all, {', '.join(known)})")
    return list(dict.fromkeys(names))


def reproduce(names: list[str], budget: str = "default", out: str | Path | None = None,
              grid: Grid | None = None, log: Callable[[str], None] = LOG,
              agent: str = "predictive", q_targets: str = "taken",
              settings: Settings = ()) -> Path:
    """Run the targets ``names`` (or ``["all"]``) and write the report; returns
    ``report.md``'s path. ``agent`` and ``q_targets`` are Figures 7-8's (default: the
    paper's, section 4.3); ``settings`` (``--set``) override the trainer in every cell."""
    names = check_request(names, budget)
    grid = grid or Grid(log=log)
    chosen = _artefacts(names)  # the list's order
    if grid.keep is not None:
        for artefact in chosen:
            if not artefact.keepable:
                raise RfdanError(artefact.keep_refused)
    out = claim_folder(out or f"results/reproduce-{budget}", "--out")
    claims = paper_claims()
    sections, everything, times = [], {}, {}
    start = time.perf_counter()
    done_groups: set[str] = set()
    for artefact in chosen:
        if artefact.group is not None and artefact.group in done_groups:
            continue  # it ran with the first of its group
        together = tuple(a.name for a in chosen if a.group is not None and a.group == artefact.group)
        label = "+".join(together) if len(together) > 1 else artefact.name
        if artefact.group is not None:
            done_groups.add(artefact.group)
        began = time.perf_counter()
        log(f"reproduce: {label} ({budget} budget)")
        ran_before = len(grid.ran)
        request = RunRequest(budget, out / artefact.folders[0].split("/")[0], grid, log,
                             agent=agent, q_targets=q_targets, together=together or (artefact.name,),
                             settings=settings)
        tables = artefact.run(request)
        times[label] = time.perf_counter() - began
        if grid.keep is not None:  # the finished tables travel with the kept cells
            ran = len(grid.ran) > ran_before
            if not keep_tables(tables, out, grid.keep, replace=ran) and not ran:
                log(f"reproduce: {label}: the kept tables are left as they were (this "
                    "invocation ran none of its cells)")
        numbered = {f for a in paper.ARTEFACTS for f in a.claim_has_numbers}
        for table in tables:
            sections.append(_section(table, out))
            name = table.parent.name
            if name in claims:
                lead = ("The paper's text" if name in numbered else
                        "The paper's figure has no numbers; its claim")
                sections.append(f"{lead}: {claims[name]}\n")
            everything[table.parent.relative_to(out).as_posix()] = read_json(
                table.parent / "results.json", "a target's results file")
    where = f"dask at {grid.address}" if grid.address else f"{grid.backend}, {grid.jobs} jobs"
    changed = ("; trainer settings of every cell (--set): "
               + ", ".join(f"{k} {v}" for k, v in settings)) if settings else ""
    head = (f"# rfdan reproduce: {', '.join(names)} ({budget} budget{changed})\n\n"
            f"Grid backend {where}, {grid.threads} thread(s) per cell. Wall time of this "
            f"invocation: {time.perf_counter() - start:.0f} s ("
            + ", ".join(f"{t} {s:.0f} s" for t, s in times.items())
            + "; cells finished by an earlier invocation are read back, not rerun).\n")
    atomic_write_text(out / "report.md", "\n".join([head, *sections]))
    atomic_write_json(out / "results.json", {"budget": budget, "targets": names,
                                             "settings": [list(kv) for kv in settings],
                                             "seconds": times, "results": everything})
    log(f"wrote {out / 'report.md'}")
    return out / "report.md"
