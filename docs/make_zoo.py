"""The zoo's scores: measured into rfdan/zoo/scores.json, and docs/zoo.md's table from them.

Not a paper concept: one source for the zoo's figures. ``python docs/make_zoo.py`` evaluates
every shipped agent as ``rfdan eval --controller zoo:NAME --spec S`` does (on each spec it
is scored on, 100 fresh episodes, seed 0; a few seconds), writes ``rfdan/zoo/scores.json`` (which ``rfdan zoo``
prints) and rewrites the table between ``<!-- generated: zoo-scores -->`` and
``<!-- end generated -->`` in docs/zoo.md from that file. ``--check`` measures nothing and
exits 1 when the page's table is not what the file says (the test suite runs it);
``tests/dan/test_zoo.py`` measures the scores again and holds them equal to the file.
"""
from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

from rfdan.atomic import atomic_write_json, atomic_write_text
from rfdan.dan.zoo import (
    ENTRIES,
    SCORE_EPISODES,
    SCORE_SEED,
    SCORES_PATH,
    cpu_capability,
    measure_scores,
    stored_scores,
)

PAGE = Path(__file__).resolve().parent / "zoo.md"
MARK = re.compile(r"(<!-- generated: zoo-scores -->\n)(?P<body>.*?)(<!-- end generated -->)", re.S)


def render_table(scores: dict) -> str:
    header = ["name", "config", "reward, Q rule", "weights", "scored on",
              "cumulative IoU (± s.e.)", "late block IoU"]
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    for e in ENTRIES:
        row = scores["agents"].get(e.name)
        if row is None:
            continue
        for spec in e.scored:
            config = f"`{e.config}` `--agent {e.agent}`" if e.agent else f"`{e.config}`"
            cells = [f"`zoo:{e.name}`", config,
                     f"{e.reward or 'preset'}, {e.q_targets}", e.weights, spec,
                     f"{row[spec]['cumulative_iou']:.3f} ± {row[spec]['cumulative_iou_sem']:.3f}",
                     f"{row[spec]['block_iou_late']:.3f}"]
            lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def render(page: str, scores: dict) -> str:
    if not MARK.search(page):
        raise SystemExit(f"{PAGE}: no '<!-- generated: zoo-scores -->' marker")
    return MARK.sub(lambda m: m.group(1) + render_table(scores) + m.group(3), page)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true",
                        help="exit 1 if docs/zoo.md's table is not what scores.json says")
    args = parser.parse_args()
    page = PAGE.read_text()
    if args.check:
        scores = stored_scores()
        if not scores:
            print(f"{SCORES_PATH}: missing; run python docs/make_zoo.py", file=sys.stderr)
            return 1
        if render(page, scores) != page:
            print(f"{PAGE}: the zoo table is not what {SCORES_PATH.name} says; "
                  "run python docs/make_zoo.py", file=sys.stderr)
            return 1
        return 0
    scores = {"episodes": SCORE_EPISODES, "seed": SCORE_SEED,
              "command": "rfdan eval --controller zoo:NAME --spec SPEC",
              "cpu_capability": cpu_capability(),
              "agents": {e.name: measure_scores(e.name) for e in ENTRIES}}
    atomic_write_json(SCORES_PATH, scores)
    # read again: the page may have been edited during the minutes of measuring
    atomic_write_text(PAGE, render(PAGE.read_text(), scores))
    print(f"wrote {SCORES_PATH} and the table of {PAGE}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
