"""The generated tables of docs/results.md, from the results.json files kept in docs/.

Not a paper concept: the results page's honesty. Every table between a pair of markers

    <!-- generated: NAME -->
    ...
    <!-- end generated -->

in docs/results.md is rewritten from the ``results.json`` that ``rfdan reproduce`` (or
``rfdan table N``) wrote and that is committed beside the page, with the commit that last
changed that file. Run ``python docs/make_results.py`` after committing a new
``results.json``; ``--check`` exits 1 when the page is not what the files say (the test
suite runs it, the commits aside). Standard library only.
"""
from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path
from typing import Any, Callable

DOCS = Path(__file__).resolve().parent
PAGE = DOCS / "results.md"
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


def ms(summary: dict[str, float] | float) -> str:
    """``mean ± sd`` over seeds (a bare number for a deterministic row)."""
    if isinstance(summary, (int, float)):
        return f"{summary:.3f}"
    return f"{summary['mean']:.3f} ± {summary['std']:.3f}"


def seeds(summary: dict[str, Any]) -> str:
    return " / ".join(f"{v:.3f}" for v in summary["values"])


def table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    return "\n".join(lines + ["| " + " | ".join(r) + " |" for r in rows]) + "\n"


def source_line(relative: str, command: str) -> str:
    return (f"From [{relative}]({relative}) (commit {commit_of(relative)}), made by "
            f"`{command}`.\n\n")


def figure6() -> str:
    f = "reproduce-default/results.json"
    r = load(f)["results"]["figure6"]
    rows = []
    for name, row in r["rows"].items():
        rows.append([name, f"{ms(row['A']['cumulative_iou'])} / {row['A']['block_iou_late']['mean']:.3f}",
                     f"{ms(row['B1']['cumulative_iou'])} / {row['B1']['block_iou_late']['mean']:.3f}",
                     f"{row['kept_on_B1']:.0%}"])
    return source_line(f, "rfdan reproduce table2 table4 fig6 fig7 fig8 --budget default --jobs 2") + table(
        ["controller", "A: cumulative / late block IoU", "B1: cumulative / late block IoU",
         "late block IoU kept on B1"], rows)


def table2(relative: str, command: str, key: str | None = "table2") -> Callable[[], str]:
    """Table 2 from a results.json: ``rfdan reproduce``'s (under ``results``) or the table's own."""
    def make() -> str:
        r = load(relative)
        r = r["results"][key] if key else r
        rows = [[name, ms(row["cumulative_iou"]), seeds(row["cumulative_iou"]),
                 f"{row['paper']['iou']:.2f}", f"{row['parameters']:,}",
                 f"{row['paper']['parameters']:,}"] for name, row in r["rows"].items()]
        return source_line(relative, command) + table(
            ["model", "rfdan: cumulative IoU", "seeds 0 / 1 / 2", "paper", "rfdan: parameters",
             "paper: parameters"], rows)
    return make


def table3() -> str:
    f = "table3-default/results.json"
    r = load(f)
    worlds = ("stationary", "nonstationary", "multiclass")
    rows = []
    for name, row in r["rows"].items():
        base = name.replace(" (paper's DQN)", "")
        rule = ("taken-action DQN (paper's rule)" if "paper's DQN" in name else
                "supervised (no RL)" if base == "InfoMax-DAN" else
                "-" if base in ("scan", "expert") else "all-action (rfdan's)")
        paper = r["paper"].get(base)
        rows.append([base, rule, *(ms(row[w]["cumulative_iou"]) for w in worlds),
                     " / ".join(f"{p:.2f}" for p in paper) if paper else ""])
    return source_line(f, "rfdan table 3 --budget default --jobs 2") + table(
        ["agent", "Q rule", "Stationary", "Non-stationary", "Multi-class", "paper (S / N / M)"], rows)


def feedback(key: str, columns: list[str]) -> Callable[[], str]:
    def make() -> str:
        f = "reproduce-feedback-default/results.json"
        r = load(f)["results"][key]
        rows = []
        for name, row in r["rows"].items():
            cells = [ms(row[c]["cumulative_iou"]) for c in columns]
            if "mean of the four" in row:
                cells.append(f"{row['mean of the four']:.3f}")
            rows.append([name, *cells])
        extra = ["mean of the four"] if any("mean of the four" in v for v in r["rows"].values()) else []
        # Results made before --agent / --q-targets existed name no rule: ConvLSTM-DAN,
        # all-action targets, which the command then ran (its flags say so now).
        rule = r.get("q_targets", "all")
        flags = f"--agent {r['agent']} --q-targets {rule} "
        named = ("the paper's taken-action DQN" if rule == "taken" else
                 "rfdan's all-action Q targets")
        if (r["agent"], rule) != ("predictive", "taken"):
            named += "; the paper's agent is Predictive-DAN with the DQN, section 4.3"
        return source_line(f, f"rfdan reproduce fig7 fig8 --budget default {flags}--jobs 2 "
                              "--out docs/reproduce-feedback-default") + (
            f"Agent: {r['agent']} ({named}); {r['budget']['train_episodes']:,} "
            f"training and {r['budget']['retrain_episodes']:,} retraining episodes, seeds "
            f"{', '.join(map(str, r['budget']['seeds']))}; cumulative IoU, mean ± sd over seeds.\n\n"
        ) + table(["controller", *columns, *extra], rows)
    return make


def table4(relative: str, command: str) -> Callable[[], str]:
    def make() -> str:
        r = load(relative)
        r = r["results"]["table4"] if "results" in r else r
        rows = []
        # The pooled reading (docs/metrics.md) is in results made since it was added.
        pooled = any("pooled_iou_last33" in row for row in r["rows"].values())
        for name, row in r["rows"].items():
            if name == "reconstruction":
                continue
            extra = []
            if pooled and isinstance(row.get("pooled_iou_last33"), dict):
                extra = [ms(row["pooled_iou_last33"])]
            elif pooled:
                extra = [f"{row['pooled_iou_last33']:.3f}"]
            if isinstance(row.get("block_iou_last33"), dict):
                rows.append([name, ms(row["block_iou_last33"]), seeds(row["block_iou_last33"]),
                             *extra, f"{r['paper'][name]:.2f}" if name in r["paper"] else "-"])
            else:
                rows.append([f"{name} (reference)", ms(row["block_iou_last33"]), "", *extra, ""])
        headers = ["row", "rfdan: block IoU, last 33 steps (mean of the 5-step curve)",
                   "seeds 0 / 1 / 2", *(["rfdan: IoU pooled over the last 33 steps"] if pooled
                                        else []), "paper"]
        steps = {n: row["gradient_steps"] for n, row in r["rows"].items()
                 if isinstance(row, dict) and "gradient_steps" in row}
        if steps:  # recorded since row 6 took row 4's (issue 30)
            headers.append("gradient steps, seeds 0 / 1 / 2")
            rows = [[*line, " / ".join(map(str, steps[name])) if name in steps else ""]
                    for line, name in zip(rows, [n for n in r["rows"] if n != "reconstruction"])]
        return source_line(relative, command) + table(headers, rows)
    return make


def table4_settings(relative: str, command: str) -> Callable[[], str]:
    def make() -> str:
        r = load(relative)
        recon = [[name, f"{v['reconstructor']['iou_all']:.3f}",
                  f"{v['reconstructor']['iou_unobserved']:.3f}",
                  f"{v['reconstructor']['brier_unobserved']:.4f}"]
                 for name, v in r["reconstructor"].items()]
        first = next(iter(r["reconstructor"].values()))
        recon += [[f"{m} (baseline)", f"{first[m]['iou_all']:.3f}",
                   f"{first[m]['iou_unobserved']:.3f}", f"{first[m]['brier_unobserved']:.4f}"]
                  for m in ("persistent state", "elimination (search space)")]
        a, i, k = r["chosen"]["reconstructor"]
        text = (source_line(relative, command)
                + f"S: {r['spec']} (drawn with seed {r['selection_seed']}).\n\n"
                + table(["reconstructor (architecture-iterations-looks), seed 0", "IoU, all",
                         "IoU, unobserved", "Brier, unobserved"], recon)
                + f"\nChosen: {a}, {i} iterations, looks {k}.\n")
        if r["lr"]:
            lrs = [[lr, ms(v["block_iou_last33"]), seeds(v["block_iou_last33"]),
                    ms(v["pooled_iou_last33"])] for lr, v in r["lr"].items()]
            text += ("\n" + table(["lr (short budget, 2,000 episodes of S)",
                                   "block IoU, last 33 (mean ± sd)", "seeds 0 / 1 / 2",
                                   "pooled IoU, last 33"], lrs)
                     + f"\nChosen: lr {r['chosen']['lr']:g}.\n")
        return text
    return make


GENERATORS: dict[str, Callable[[], str]] = {
    "figure6": figure6,
    "table2": table2("reproduce-default/results.json",
                     "rfdan reproduce table2 table4 fig6 fig7 fig8 --budget default --jobs 2"),
    "table2-long": table2("reproduce-long/table2/results.json",
                          "rfdan reproduce table2 table3 fig7 fig8 --budget long --jobs 2 "
                          "--threads 1 --keep docs/reproduce-long/cells", key=None),
    "table3": table3,
    "figure7a": feedback("feedback/estimate", ["test"]),
    "figure7b": feedback("feedback/retrain", ["mix", "A", "F1"]),
    "figure8": feedback("feedback/bootstrap", ["A", "F1", "F2", "F3"]),
    "table4-settings": table4_settings("table4-settings/results.json",
                                       "rfdan table 4-settings --budget default --jobs 2 "
                                       "--threads 1"),
    "table4-settings-long": table4_settings("table4-settings-long-warmup/results.json",
                                            "rfdan table 4-settings --budget long-warmup "
                                            "--jobs 2 --threads 1"),
    "table4-default": table4("table4-default/results.json",
                             "rfdan table 4 --budget default --jobs 2 --threads 1"),
    "table4-default-before": table4("reproduce-default/results.json",
                                    "rfdan reproduce table4 --budget default --jobs 2"),
    "table4-long-warmup": table4("table4-long-warmup/results.json",
                                 "rfdan table 4 --budget long-warmup --jobs 2 --threads 1"),
    "table4-long-rows-1-6": table4("table4-long-warmup-rows-1-6/results.json",
                                   "rfdan table 4 --budget long-warmup --rows 1,6 --jobs 2 "
                                   "--threads 1"),
}


def render(text: str) -> str:
    def replace(match: re.Match) -> str:
        name = match.group("name")
        if name not in GENERATORS:
            raise SystemExit(f"{PAGE}: unknown generated block {name!r} "
                             f"(known: {', '.join(GENERATORS)})")
        return match.group(1) + GENERATORS[name]() + match.group(4)
    return MARK.sub(replace, text)


def main(argv: list[str]) -> int:
    text = PAGE.read_text()
    new = render(text)
    if "--check" in argv:
        # The commit a file came from depends on the clone's history (a shallow clone knows
        # one commit): the check compares the tables, the generator writes the commits.
        def masked(s: str) -> str:
            return re.sub(r"\(commit (\w+)\)", "(commit -)", s)
        if masked(new) != masked(text):
            print(f"{PAGE}: not what the results.json files say; run python docs/make_results.py")
            return 1
        return 0
    temporary = PAGE.with_name(PAGE.name + ".tmp")  # atomically: the page is never half-written
    temporary.write_text(new)
    os.replace(temporary, PAGE)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
