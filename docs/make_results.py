"""The generated tables of docs/results.md, from the results.json files kept in docs/.

Not a paper concept: the results page's honesty. Every table between a pair of markers

    <!-- generated: NAME -->
    ...
    <!-- end generated -->

in docs/results.md is rewritten from the ``results.json`` that ``rfdan reproduce`` (or
``rfdan table N``) wrote and that is committed beside the page, with the commit that last
changed that file, by the renderer of its artefact (``render`` of the artefact's value in
``rfdan/experiments/paper.py``'s list: the same function for every page that shows that
table). Run ``python docs/make_results.py`` after committing a new ``results.json`` (with
rfdan installed); ``--check`` exits 1 when the page is not what the files say (the test
suite runs it, the commits aside).
"""
from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

DOCS = Path(__file__).resolve().parent
PAGE = DOCS / "results.md"
# The short page and its long sections' pages (results-feedback.md, results-table4.md, ...).
PAGES = (PAGE, *sorted(DOCS.glob("results-*.md")))
MARK = re.compile(r"(<!-- generated: (?P<name>[\w-]+) -->\n)(?P<body>.*?)(<!-- end generated -->)",
                  re.S)


def load(relative: str) -> dict[str, Any]:
    return json.loads((DOCS / relative).read_text())


def commit_of(relative: str) -> str:
    """The commit that last changed a file (``uncommitted`` outside git or before a commit)."""
    try:
        out = subprocess.run(["git", "log", "-1", "--format=%h", "--", relative], cwd=DOCS,
                             capture_output=True, text=True, timeout=30).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        out = ""
    return out or "uncommitted"


def source_line(relative: str, command: str) -> str:
    return (f"From [{relative}]({relative}) (commit {commit_of(relative)}), made by "
            f"`{command}`.\n\n")


def feedback_command(r: dict[str, Any]) -> str:
    """The command that made a Figures 7-8 results file, with its agent and Q rule."""
    # Results made before --agent / --q-targets existed name no rule: ConvLSTM-DAN with
    # all-action targets, which the command then ran (its flags say so now).
    return (f"rfdan reproduce fig7 fig8 --budget default --agent {r['agent']} --q-targets "
            f"{r.get('q_targets', 'all')} --jobs 2 --out docs/reproduce-feedback-default")


@dataclass(frozen=True)
class Block:
    """One generated block of the page: the artefact whose renderer draws it, the committed
    results file, where in that file the artefact's results are (``rfdan reproduce``'s
    file holds several, under ``results``), and the command that made the file."""
    artefact: str
    relative: str
    key: str | None
    command: str | Callable[[dict[str, Any]], str]

    def text(self) -> str:
        from rfdan.experiments import paper
        from rfdan.experiments.artefact import by_name
        render = by_name(paper.ARTEFACTS, self.artefact).render
        assert render is not None, f"{self.artefact} has no renderer"
        r = load(self.relative)
        if self.key is not None and "results" in r:
            r = r["results"][self.key]
        command = self.command(r) if callable(self.command) else self.command
        return source_line(self.relative, command) + render(r)


DEFAULT = "rfdan reproduce table2 table4 fig6 fig7 fig8 --budget default --jobs 2"
GENERATORS: dict[str, Block] = {
    "figure6": Block("fig6", "reproduce-default/results.json", "figure6", DEFAULT),
    "table2": Block("table2", "reproduce-default/results.json", "table2", DEFAULT),
    "table2-long": Block("table2", "reproduce-long/table2/results.json", None,
                         "rfdan reproduce table2 table3 fig7 fig8 --budget long --jobs 2 "
                         "--threads 1 --keep docs/reproduce-long"),
    "table3": Block("table3", "table3-default/results.json", None,
                    "rfdan table 3 --budget default --jobs 2"),
    "figure7a": Block("fig7", "reproduce-feedback-default/results.json", "feedback/estimate",
                      feedback_command),
    "figure7b": Block("fig7", "reproduce-feedback-default/results.json", "feedback/retrain",
                      feedback_command),
    "figure8": Block("fig8", "reproduce-feedback-default/results.json", "feedback/bootstrap",
                     feedback_command),
    "table4-settings": Block("table4-settings", "table4-settings/results.json", None,
                             "rfdan table 4-settings --budget default --jobs 2 --threads 1"),
    "table4-settings-long": Block("table4-settings", "table4-settings-long-warmup/results.json",
                                  None, "rfdan table 4-settings --budget long-warmup --jobs 2 "
                                  "--threads 1"),
    "table4-reconstruction": Block("table4-reconstruction",
                                   "table4-reconstruction/results.json", None,
                                   "rfdan table 4-reconstruction --budget default --jobs 2"),
    "table4-default": Block("table4", "table4-default/results.json", "table4",
                            "rfdan table 4 --budget default --jobs 2 --threads 1"),
    "table4-default-before": Block("table4", "reproduce-default/results.json", "table4",
                                   "rfdan reproduce table4 --budget default --jobs 2"),
    "table4-long-warmup": Block("table4", "table4-long-warmup/results.json", "table4",
                                "rfdan table 4 --budget long-warmup --jobs 2 --threads 1"),
    "table4-long-rows-1-6": Block("table4", "table4-long-warmup-rows-1-6/results.json",
                                  "table4", "rfdan table 4 --budget long-warmup --rows 1,6 "
                                  "--jobs 2 --threads 1"),
}


def render(text: str) -> str:
    def replace(match: re.Match) -> str:
        name = match.group("name")
        if name not in GENERATORS:
            raise SystemExit(f"docs: unknown generated block {name!r} "
                             f"(known: {', '.join(GENERATORS)})")
        return match.group(1) + GENERATORS[name].text() + match.group(4)
    return MARK.sub(replace, text)


def main(argv: list[str]) -> int:
    # The commit a file came from depends on the clone's history (a shallow clone knows
    # one commit): the check compares the tables, the generator writes the commits.
    def masked(s: str) -> str:
        return re.sub(r"\(commit (\w+)\)", "(commit -)", s)
    stale = []
    for page in PAGES:
        text = page.read_text()
        new = render(text)
        if "--check" in argv:
            if masked(new) != masked(text):
                stale.append(page)
            continue
        temporary = page.with_name(page.name + ".tmp")  # atomically: never half-written
        temporary.write_text(new)
        os.replace(temporary, page)
    for page in stale:
        print(f"{page}: not what the results.json files say; run python docs/make_results.py")
    return 1 if stale else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
