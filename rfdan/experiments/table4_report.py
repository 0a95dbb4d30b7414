"""Table 4's report: the table, the reconstruction table and one field episode's picture.

Paper section 4.4, Table 4; the cells and the pipeline that fill it are in
``rfdan/experiments/table4.py``, which calls :func:`write_table` (``b``: its
``Table4Budget``) once every stage is done. The rows and the paper's figures are here.
The headline is block IoU over the last 33 steps (two readings, ``docs/metrics.md``); the
reconstruction table scores the reconstructor on the deployed field episodes, the truth
used for scoring only.
"""
from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from rfdan.atomic import atomic_write_json, atomic_write_text
from rfdan.errors import RfdanError
from rfdan.experiments.budgets import overrides_text
from rfdan.experiments.kept_target import KeptTarget, progress_note
from rfdan.experiments.report import fmt, markdown_table, save_png, seed_values, summarise
from rfdan.grid.cells import Cell

LAST = 33                     # block IoU over the last 33 steps
NOT_ROWS = ("reconstruction", "reconstruction_seeds")  # in results.json's "rows", not rows
PAPER = {"1 Lab spec only": 0.58, "2 Lab + 25 estimated field": 0.53,
         "3 Lab + 50 estimated field": 0.70, "4 Lab + 100 estimated field": 0.72,
         "5 Field spec, ground truth": 0.75, "6 Fine-tuned on partial field observations": 0.43}
ROWS = list(PAPER)
EXTRA = "G Lab + generated field"
# rfdan's reading check of rows 1 and 5's "1,000 unique episodes" (issue 49): the same
# training on fresh episodes of the spec, side by side.
FRESH = ["1F Lab spec, fresh episodes", "5F Field spec, fresh episodes"]
SLUG = dict(zip([*ROWS, EXTRA, *FRESH], ["lab-only", "est-25", "est-50", "est-100",
                                         "field-truth", "partial-finetune", "generated",
                                         "lab-fresh", "field-fresh"]))
ROW_KEYS = [*"123456", "G", "1F", "5F"]  # --rows
REFERENCES = ("scan", "expert")          # baselines on the same test episodes


def pick_rows(keys: tuple[str, ...] | None) -> list[str]:
    """Row names for ``rows`` keys, in the table's order; an unknown key is one line."""
    if keys is None:
        return [*ROWS, EXTRA, *FRESH]
    unknown = sorted(set(keys) - set(ROW_KEYS))
    if unknown or not keys:
        raise RfdanError(f"--rows: unknown row {unknown[0]!r} (choose from {', '.join(ROW_KEYS)})"
                         if unknown else "--rows: name at least one row")
    return [row for key, row in zip(ROW_KEYS, [*ROWS, EXTRA, *FRESH]) if key in keys]


def last_steps_readings(result: dict[str, Any]) -> dict[str, float]:
    """The two readings of "block IoU over the last 33 steps" (docs/metrics.md): the mean
    of the 5-step block IoU curve over steps 67-99 (the headline, as shipped since the
    table's first run), and one IoU pooled over those 33 steps (section 3.2.2's definition
    of a block IoU, computed by the evaluation), each averaged over the test episodes."""
    return {"block_iou_last33": float(np.mean(result["block_iou"][-LAST:])),
            "pooled_iou_last33": float(result["last_block_iou"])}


def write_table(root: Path, b: Any, budget: str, rows: list[str], done: dict,
                fields: dict, timing: str) -> Path:
    lines, data = [], {}
    for row in rows:
        results = [done[f"{SLUG[row]}-seed{s}"] for s in b.seeds]
        last = summarise([r["block_iou_last33"] for r in results])
        pooled = summarise([r["pooled_iou_last33"] for r in results])
        data[row] = {"block_iou_last33": last, "pooled_iou_last33": pooled,
                     "cumulative_iou": summarise([r["cumulative_iou"] for r in results]),
                     "gradient_steps": [r["gradient_steps"] for r in results]}
        rule = "taken-action DQN" if row == ROWS[5] else "all-action targets"
        paper = f"{PAPER[row]:.2f}" if row in PAPER else "- (rfdan's extra row)"
        lines.append([row, fmt(last), fmt(pooled), paper, rule])
    for name in REFERENCES:
        r = done[f"reference-{name}"]
        data[name] = {"block_iou_last33": r["block_iou_last33"],
                      "pooled_iou_last33": r["pooled_iou_last33"]}
        lines.append([f"{name} (reference{', assumes C2' if name == 'expert' else ''})",
                      f"{r['block_iou_last33']:.3f}", f"{r['pooled_iou_last33']:.3f}", "", ""])
    recon_rows = []
    methods = list(next(iter(fields.values()))["reconstruction"]) if fields else []
    for method in methods:
        per = [fields[f"field-data-seed{s}"]["reconstruction"][method] for s in b.seeds]
        means = {k: float(np.mean([p[k] for p in per])) for k in per[0]}
        data.setdefault("reconstruction", {})[method] = means
        # per seed too (since 2026-12-25): a claim of order needs its seeds
        data.setdefault("reconstruction_seeds", {})[method] = {k: [p[k] for p in per]
                                                               for k in per[0]}
        recon_rows.append([method] + [f"{means[k]:.3f}" for k in
                                      ("iou_all", "iou_unobserved", "brier_all", "brier_unobserved")]
                          + [" / ".join(f"{p['iou_unobserved']:.3f}" for p in per)])
    seeds = ", ".join(map(str, b.seeds))
    text = (f"# Table 4: field state estimation (block IoU over the last {LAST} steps)\n\n"
            f"Budget {budget}: lab C1, field C2, Predictive-DAN; rows 1 and 5 train on "
            f"{b.train_episodes} episodes drawn from {b.unique} stored episodes (rows 1F "
            f"and 5F, rfdan's: the same on {b.train_episodes} fresh episodes); rows 2-4 and G "
            f"retrain the lab model for {b.retrain_episodes} episodes, rows 2-4 on N = "
            f"{' / '.join(map(str, b.estimated))} reconstructed + N lab episodes (the paper's "
            f"25 / 50 / 100), row G on {b.generated} generated + {b.generated} lab episodes; "
            f"row 6 fine-tunes it on "
            f"{b.finetune_episodes} field episodes. Every row tested on the same "
            f"{b.test_episodes} held-out field episodes; mean ± sd over seeds {seeds}. "
            f"Trainer overrides of configs/predictive.yaml: "
            f"{overrides_text(b.config)}"
            + (" (rfdan's M warm-up, not the paper's: the expert looks at the first episodes "
               "of rows 1 and 5; retraining has none)" if dict(b.config).get("m_warmup_episodes")
               else "") + ". "
            f"{timing}\n\n"
            + "Two readings of the paper's \"block IoU over the last 33 steps\" "
              "(docs/metrics.md): the mean of the 5-step block IoU curve over steps "
              f"{'67-99' if LAST == 33 else f'the last {LAST}'} (the headline) and one IoU "
              "pooled over those steps (the paper's definition of a block IoU, section "
              "3.2.2).\n\n"
            + markdown_table(["row", "block IoU, last 33 steps (mean of 5-step curve)",
                              "pooled IoU, last 33 steps", "paper", "Q rule"], lines)
            + (f"\nReconstruction of the {b.deployed} deployed field episodes (the lab model's "
               f"looks; mean over seeds; binarised at 0.5):\n\n"
               + markdown_table(["estimate", "IoU, all cells", "IoU, unobserved cells",
                                 "Brier, all", "Brier, unobserved",
                                 f"IoU, unobserved, seeds {' / '.join(map(str, b.seeds))}"],
                                recon_rows)
               if recon_rows else "\nThe rows asked for (`--rows`) need no reconstruction.\n"))
    if fields and plot_example(root / "example.npz", root / "episode.png"):
        text += ("\n![one field episode: truth, looks, reconstruction, generated](episode.png)\n")
    atomic_write_text(root / "table.md", text)
    atomic_write_json(root / "results.json", {"budget": budget, "seeds": list(b.seeds),
                                              "rows": data, "paper": PAPER})
    return root / "table.md"


def plot_example(example: Path, png: Path) -> bool:
    """Four panels of one field episode (bands across, time down): the truth, the looks
    (detected / looked and nothing), the reconstruction P(signal), and a generated
    episode primed with its first 10 steps. False without matplotlib."""
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return False
    with np.load(example) as data:
        looks = data["looked"] * (1 + data["detected"])  # 0 unseen, 1 looked, 2 detected
        panels = [("truth (for the picture only)", data["truth"], "Greys"),
                  ("looks: grey looked, black detected", looks / 2, "Greys"),
                  ("reconstruction P(signal)", data["reconstruction"], "viridis"),
                  ("generated (primed with 10 steps)", data["generated"], "Greys")]
    fig, axes = plt.subplots(1, 4, figsize=(10, 5), sharey=True)
    for ax, (title, image, cmap) in zip(axes, panels):
        ax.imshow(image, aspect="auto", cmap=cmap, vmin=0, vmax=1, interpolation="nearest")
        ax.set_title(title, fontsize=8)
        ax.set_xlabel("band")
    axes[0].set_ylabel("time step")
    save_png(fig, png)
    return True


def results_table(r: Mapping[str, Any]) -> str:
    """The table of a Table 4 results.json (``rfdan table 4``'s or a reproduce target's):
    block IoU over the last 33 steps per row, both readings where recorded, the paper's
    figure, and each row's gradient steps where recorded."""
    rows = []
    # The pooled reading (docs/metrics.md) is in results made since it was added.
    pooled = any("pooled_iou_last33" in row for row in r["rows"].values())
    for name, row in r["rows"].items():
        if name in NOT_ROWS:
            continue
        extra = []
        if pooled and isinstance(row.get("pooled_iou_last33"), dict):
            extra = [fmt(row["pooled_iou_last33"])]
        elif pooled:
            extra = [f"{row['pooled_iou_last33']:.3f}"]
        if isinstance(row.get("block_iou_last33"), dict):
            rows.append([name, fmt(row["block_iou_last33"]), seed_values(row["block_iou_last33"]),
                         *extra, f"{r['paper'][name]:.2f}" if name in r["paper"] else "-"])
        else:
            rows.append([f"{name} (reference)", fmt(row["block_iou_last33"]), "", *extra, ""])
    headers = ["row", "rfdan: block IoU, last 33 steps (mean of the 5-step curve)",
               "seeds 0 / 1 / 2", *(["rfdan: IoU pooled over the last 33 steps"] if pooled
                                    else []), "paper"]
    steps = {n: row["gradient_steps"] for n, row in r["rows"].items()
             if isinstance(row, dict) and "gradient_steps" in row}
    if steps:  # recorded since row 6 took row 4's (issue 30)
        headers.append("gradient steps, seeds 0 / 1 / 2")
        rows = [[*line, " / ".join(map(str, steps[name])) if name in steps else ""]
                for line, name in zip(rows, [n for n in r["rows"] if n not in NOT_ROWS])]
    return markdown_table(headers, rows)


def kept_table(keep: Path, root: str, cells: list[Cell], b: Any) -> tuple[str, str, KeptTarget]:
    """Table 4 from a run's cells kept under ``keep`` (``rfdan kept-report``; ``root``: the
    run's folder name there, ``cells``: every cell of the whole table, ``b``: its budget):
    each row's two readings over the seeds finished so far, the references, and the
    reconstruction's unobserved IoU per finished seed. A row whose training had not
    flattened says so, as Table 3's do."""
    target = KeptTarget(keep, root, cells)
    seeds = " / ".join(map(str, b.seeds))
    lines = []
    for row in [*ROWS, EXTRA, *FRESH]:
        names = [f"{SLUG[row]}-seed{s}" for s in b.seeds]
        readings = [_kept_reading(target, names, key)
                    for key in ("block_iou_last33", "pooled_iou_last33")]
        note = progress_note(target, names)
        if row == ROWS[0]:  # row 1 tests the lab models, trained in their own cells
            lab_marks = target.not_flat([f"lab-seed{s}" for s in b.seeds])
            if lab_marks:
                note = "; ".join([*([note] if note else []), "not flat: " + ", ".join(lab_marks)])
        per_seed = " / ".join(_kept_reading(target, [n], "block_iou_last33") for n in names)
        lines.append([row, readings[0] + (f" ({note})" if note else ""), per_seed, readings[1],
                      f"{PAPER[row]:.2f}" if row in PAPER else "-"])
    for name in REFERENCES:
        names = [f"reference-{name}"]
        block, pooled = (_kept_reading(target, names, key)
                         for key in ("block_iou_last33", "pooled_iou_last33"))
        lines.append([f"{name} (reference{', assumes C2' if name == 'expert' else ''})",
                      block, "", pooled, ""])
    recon: dict[str, list[str]] = {}
    for s in b.seeds:
        found = target.results.get(f"field-data-seed{s}", {}).get("reconstruction", {})
        for method, scores in found.items():
            recon.setdefault(method, ["–"] * len(b.seeds))[b.seeds.index(s)] = \
                f"{scores['iou_unobserved']:.3f}"
    text = (f"## Table 4: field state estimation (`{root}`)\n\n"
            f"Block IoU over the last {LAST} steps on the {b.test_episodes} held-out field "
            f"episodes (both readings, docs/metrics.md); mean ± sd over the seeds finished "
            f"so far; rows 1, 5, 1F and 5F train {b.train_episodes:,} episodes, rows 2-4 and "
            f"G retrain for {b.retrain_episodes:,}.\n\n"
            + markdown_table(["row", "block IoU, last 33 steps (mean of 5-step curve)",
                              f"seeds {seeds}", "pooled IoU, last 33 steps", "paper"], lines)
            + (f"\nReconstruction of the deployed field episodes, IoU on unobserved cells, "
               f"seeds {seeds}:\n\n"
               + markdown_table(["estimate", f"seeds {seeds}"],
                                [[m, " / ".join(v)] for m, v in recon.items()])
               if recon else ""))
    return "Table 4", text, target


def _kept_reading(target: KeptTarget, names: list[str], key: str) -> str:
    values = target.values(names, key)
    if not values:
        return "–"
    return fmt(summarise(values)) if len(values) > 1 else f"{values[0]:.3f}"
