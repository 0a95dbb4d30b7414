"""The leaderboard (docs/leaderboard.md): every controller on one metric, from committed files.

Not a paper concept: one score for every agent, rfdan's and outside ones. The rows are in
``docs/leaderboard/entries.yaml``; each controller of a row (one per seed) is scored by
``rfdan eval``'s function on the same episodes (spec, episodes and seed of the file), the
cumulative IoU of the report it makes, and its result is kept as
``docs/leaderboard/scores/ID-seedI.json`` (``rfdan eval --json``'s file). The page is
rendered from those files alone.

    python docs/make_leaderboard.py --score     # score the rows whose result files are missing
    python docs/make_leaderboard.py             # write docs/leaderboard.md from the files
    python docs/make_leaderboard.py --check     # exit 1 when the page is not what the files say

The test suite runs ``--check`` and holds each result file to its row (same controller,
spec, episodes and seed).
"""
from __future__ import annotations

import argparse
import json
import re
import statistics
import sys
from pathlib import Path
from typing import Any

import yaml

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
ENTRIES = DOCS / "leaderboard" / "entries.yaml"
RESULTS = DOCS / "leaderboard" / "scores"
PAGE = DOCS / "leaderboard.md"


def result_path(row: dict[str, Any], i: int) -> Path:
    """``scores/ID.json`` for a row of one controller, ``scores/ID-seedI.json`` else."""
    if not re.fullmatch(r"[a-z0-9][a-z0-9-]*", row["id"]):
        raise SystemExit(f"{ENTRIES}: rows: id {row['id']!r}: lower-case letters, digits, '-'")
    return RESULTS / (f"{row['id']}.json" if len(row["controllers"]) == 1
                      else f"{row['id']}-seed{i}.json")


def load_entries() -> dict[str, Any]:
    return yaml.safe_load(ENTRIES.read_text())


def score(entries: dict[str, Any], again: bool = False) -> None:
    """Score every controller whose result file is missing (``again``: every one)."""
    from rfdan.atomic import WRITTEN_BY, atomic_write_json
    from rfdan.control.evaluate import evaluate
    from rfdan.registry import make_controller
    from rfdan.world.sources import cover_of, load_source
    source = load_source(entries["spec"])
    for row in entries["rows"]:
        for i, name in enumerate(row["controllers"]):
            path = result_path(row, i)
            if path.is_file() and not again:
                continue
            ref = str(ROOT / name) if (ROOT / name).exists() else name
            result = evaluate(make_controller(ref, cover_of(source)), source,
                              episodes=entries["episodes"], seed=entries["seed"], label=name)
            path.parent.mkdir(parents=True, exist_ok=True)
            atomic_write_json(path, {"written_by": WRITTEN_BY, **result.to_json()})
            print(f"{name}: cumulative IoU {result.cumulative_iou:.3f} -> {path.relative_to(ROOT)}")


def row_results(row: dict[str, Any]) -> list[dict[str, Any]]:
    return [json.loads(result_path(row, i).read_text()) for i in range(len(row["controllers"]))]


def render(entries: dict[str, Any]) -> str:
    rows = []
    for row in entries["rows"]:
        results = row_results(row)
        ious = [r["cumulative_iou"] for r in results]
        late = [r["block_iou_late"] for r in results]
        rows.append((statistics.fmean(ious), row, ious, late))
    rows.sort(key=lambda r: -r[0])
    lines = [
        "# Leaderboard: every controller on one metric",
        "",
        "<!-- Written by docs/make_leaderboard.py from docs/leaderboard/; do not edit by hand. -->",
        "",
        f"Spec {entries['spec']}; each controller scored by `rfdan eval` on the same "
        f"{entries['episodes']} fresh episodes (seed {entries['seed']}, a stream no training "
        "run draws from): the **cumulative IoU of the report it makes**, the paper's metric "
        "(section 4.1). A controller that reports (rfdan's DANs: M's report; an outside agent "
        "with `report=\"agent\"`: its own) is scored on its report; one that only looks is "
        "scored on the persistent state, the environment's default report. The environment "
        "pays the same number per step (`tests/dan/test_policy.py`, [gym.md](gym.md)).",
        "",
        "| rank | controller | kind | report | seeds | cumulative IoU, mean ± sd | per seed "
        "| late block IoU, mean | made by |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for rank, (mean, row, ious, late) in enumerate(rows, 1):
        sd = f" ± {statistics.stdev(ious):.3f}" if len(ious) > 1 else ""
        per = " / ".join(f"{v:.3f}" for v in ious)
        made = row["made_by"] if row["made_by"] == "-" else f"`{row['made_by']}`"
        lines.append(f"| {rank} | {row['name']} | {row['kind']} | {row['report']} | "
                     f"{len(ious)} | {mean:.3f}{sd} | {per} | {statistics.fmean(late):.3f} | "
                     f"{made} |")
    lines += [
        "",
        "Scored with `python docs/make_leaderboard.py --score` (the same as `rfdan eval "
        f"--controller C --spec {entries['spec']} --episodes {entries['episodes']} --seed "
        f"{entries['seed']} --json FILE` for each controller); the rows are "
        "`docs/leaderboard/entries.yaml`, the results `docs/leaderboard/scores/`. A row of one "
        "seed has no spread: it is one run, not a mean. The budgets differ between rows (in "
        "the kind column): a row ranks what was trained, not what each method could reach.",
        "",
    ]
    if entries.get("notes"):
        lines += ["## Notes", ""] + [f"- {note}" for note in entries["notes"]] + [""]
    return "\n".join(lines)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--score", action="store_true", help="score missing result files first")
    parser.add_argument("--rescore", action="store_true", help="score every controller again")
    parser.add_argument("--check", action="store_true", help="exit 1 if the page is stale")
    args = parser.parse_args()
    entries = load_entries()
    if args.score or args.rescore:
        score(entries, again=args.rescore)
    page = render(entries)
    if args.check:
        if not PAGE.is_file() or PAGE.read_text() != page:
            print(f"{PAGE}: not what {RESULTS} says; run python docs/make_leaderboard.py",
                  file=sys.stderr)
            return 1
        return 0
    from rfdan.atomic import atomic_write_text
    atomic_write_text(PAGE, page)  # a temporary file, then a rename
    print(f"wrote {PAGE}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
