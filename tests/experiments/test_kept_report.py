"""The report of a kept grid (rfdan/experiments/kept_report.py), read from a small kept folder
made here (the flattening rules themselves: test_flattening.py)."""
from __future__ import annotations

import csv
import json

import pytest

from rfdan.experiments.kept_report import kept_report


def _run(folder, episodes, values, cpu_s=None):
    """A finished run folder as the trainer leaves it: validations every tenth of the budget."""
    folder.mkdir(parents=True)
    with (folder / "metrics.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, ["iteration", "episodes", "eval_cumulative_iou",
                                    "eval_block_iou_late"])
        writer.writeheader()
        for i, v in enumerate(values, 1):
            writer.writerow({"iteration": i, "episodes": episodes * i // len(values),
                             "eval_cumulative_iou": v, "eval_block_iou_late": v})
    (folder / "done.json").write_text(json.dumps(
        {"episodes": episodes, "wall_s": 100.0 * len(values), "cpu_s": cpu_s,
         "eval_cumulative_iou": values[-1]}))


def _cell(root, name, score, values=None, cpu_s=None, episodes=40_000):
    (root / "cells").mkdir(parents=True, exist_ok=True)
    outputs = []
    if values is not None:
        _run(root / "runs" / name, episodes, values, cpu_s)
        outputs.append(f"runs/{name}")
    (root / "cells" / f"{name}.json").write_text(json.dumps({"cumulative_iou": score}))
    (root / "cells" / f"{name}.outputs.json").write_text(json.dumps(outputs))


FLAT = [0.1] * 6 + [0.5, 0.5, 0.5, 0.5]
RISING = [0.1] * 6 + [0.4, 0.4, 0.5, 0.5]  # the last fifth moved +0.10


@pytest.fixture
def keep(tmp_path):
    keep = tmp_path / "cells"
    t3 = keep / "table3"
    _cell(t3, "stationary-infomax-in_iou-seed0", 0.4, FLAT, cpu_s=390.0)
    _cell(t3, "stationary-infomax-in_iou-seed1", 0.6, RISING)
    _cell(t3, "scan-stationary-seed0", 0.3)
    _cell(t3, "scan-stationary-seed1", 0.3)
    _cell(t3, "scan-stationary-seed2", 0.3)
    return keep


def test_a_kept_report_tabulates_the_finished_seeds_and_marks_what_had_not_flattened(keep):
    report = kept_report(keep, "long")
    assert "5 of 102 cells finished" in report
    row = next(line for line in report.splitlines() if line.startswith("| InfoMax-DAN |"))
    # mean 0.5, sample sd 0.1414 over two of three seeds; seed 1's last fifth rose 0.10
    assert "| 0.500 ± 0.141 (2 of 3 seeds; not flat: seed 1 +0.100) |" in row
    assert row.endswith("| 0.75 / 0.39 / 0.52 |")  # the paper's figures, as the results page
    scan = next(line for line in report.splitlines() if line.startswith("| scan |"))
    assert "| 0.300 ± 0.000 |" in scan  # three seeds: no count, no paper figure
    assert "| Table 3 | stationary-infomax-in_iou-seed0 | 40,000 | +0.000 | yes |" in report
    assert "1 of 2 runs had flattened" in report
    # the budget proposal pools the two seeds; measured mean change (0.000 + 0.100) / 2
    assert "| Table 3 | stationary-infomax-in_iou | 2 | no | +0.050 |" in report
    assert "- Table 3, stationary: " in report
    # cost: two runs of 1,000 s; CPU seconds only where the run recorded them
    assert "| Table 3 | 5 of 81 | 2 | 2,000 | 0.56 | 390 (1 of 2 runs) |" in report
    assert "- Figure 8 (bootstrap): 0 of 3 seeds finished." in report


def test_a_finished_figure_copied_beside_the_cells_is_shown_with_its_curves(keep):
    folder = keep.parent / "feedback" / "bootstrap"
    folder.mkdir(parents=True)
    (folder / "table.md").write_text("## Figure 8\n\n| controller | test |\n|---|---|\n"
                                     "| 1 Lab | 0.300 ± 0.010 |\n")
    report = kept_report(keep, "long")
    assert "### Figure 8\n\n| controller | test |" in report and "(bootstrap): 0 of" not in report
    assert "![Figure 8]" not in report  # no curves.png yet
    assert "The paper's claim: the detection rate of Retrain Estimated" in report
    (folder / "curves.png").write_bytes(b"\x89PNG")
    assert "![Figure 8](feedback/bootstrap/curves.png)" in kept_report(keep, "long")


def test_a_run_listed_by_two_cells_counts_once_in_its_own_cell(keep):
    # Figure 8's bootstrap cell lists the lab model it started from among its outputs.
    fb = keep / "feedback"
    _cell(fb, "lab-A-seed0", 0.5, RISING)
    _cell(fb, "bootstrap-seed0", 0.6, FLAT)
    listed = fb / "cells" / "bootstrap-seed0.outputs.json"
    listed.write_text(json.dumps(["runs/lab-A-seed0", "runs/bootstrap-seed0"]))
    report = kept_report(keep, "long")
    assert report.count("| Figures 7-8 | lab-A-seed0 | 40,000 |") == 1
    assert "2 of 4 runs had flattened" in report  # two Table 3 runs, two Figure 7-8 runs
    assert "| Figures 7-8 | 2 of 12 | 2 | 2,000 |" in report


def test_runs_of_two_budgets_in_one_target_get_a_budget_proposal_each(keep):
    # Figures 7-8: lab models of 40,000 episodes, retrainings of 10,000.
    fb = keep / "feedback"
    _cell(fb, "lab-A-seed0", 0.5, RISING)
    _cell(fb, "bootstrap-seed0", 0.6, RISING, episodes=10_000)
    (fb / "cells" / "bootstrap-seed0.outputs.json").write_text(
        json.dumps(["runs/lab-A-seed0", "runs/bootstrap-seed0"]))
    report = kept_report(keep, "long")
    assert "- Figures 7-8, runs of 40,000 episodes: " in report
    assert "- Figures 7-8, runs of 10,000 episodes: " in report
    assert "- Table 3, stationary: " in report  # one budget: no episodes named


def test_kept_report_on_the_command_line(run_cli, keep, tmp_path):
    out = tmp_path / "report.md"
    r = run_cli("kept-report", keep, "--budget", "long", "--out", out)
    assert r.code == 0, r.err
    assert out.read_text() == kept_report(keep, "long")
    r = run_cli("kept-report", tmp_path / "nowhere")
    assert r.code == 2 and len(r.err.strip().splitlines()) == 1 and "nowhere" in r.err
