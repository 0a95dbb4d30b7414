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


def _long_cells() -> dict:
    from rfdan.experiments import figure7_8, table3
    labs, experiments = figure7_8.grid_cells(
        figure7_8.BUDGETS["long"], list(figure7_8.EXPERIMENTS), figure7_8.PAPER_AGENT,
        figure7_8.PAPER_Q_TARGETS, 1)
    return {c.name: c for c in [*table3.grid_cells(table3.BUDGETS["long"], 1), *labs,
                                *experiments]}


def _cell(keep, root_name, name, score, values=None, cpu_s=None, episodes=40_000,
          outputs=None):
    """A finished cell of the long grid, made in a scratch root and kept as a grid keeps it."""
    from rfdan.grid.kept import keep_cell
    root = keep.parent / "roots" / root_name
    (root / "cells").mkdir(parents=True, exist_ok=True)
    if values is not None:
        _run(root / "runs" / name, episodes, values, cpu_s)
    outputs = outputs if outputs is not None else [f"runs/{name}"] if values is not None else []
    (root / "cells" / f"{name}.json").write_text(json.dumps({"cumulative_iou": score}))
    (root / "cells" / f"{name}.outputs.json").write_text(json.dumps(outputs))
    cell = _long_cells()[name]
    keep_cell(root, keep, name, cell.function, cell.kwargs)


FLAT = [0.1] * 6 + [0.5, 0.5, 0.5, 0.5]
RISING = [0.1] * 6 + [0.4, 0.4, 0.5, 0.5]  # the last fifth moved +0.10


@pytest.fixture
def keep(tmp_path):
    keep = tmp_path / "keep"
    _cell(keep, "table3", "stationary-infomax-in_iou-seed0", 0.4, FLAT, cpu_s=390.0)
    _cell(keep, "table3", "stationary-infomax-in_iou-seed1", 0.6, RISING)
    _cell(keep, "table3", "scan-stationary-seed0", 0.3)
    _cell(keep, "table3", "scan-stationary-seed1", 0.3)
    _cell(keep, "table3", "scan-stationary-seed2", 0.3)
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
    folder = keep / "feedback" / "bootstrap"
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
    _cell(keep, "feedback", "lab-A-seed0", 0.5, RISING)
    _cell(keep, "feedback", "bootstrap-seed0", 0.6, FLAT,
          outputs=["runs/lab-A-seed0", "runs/bootstrap-seed0"])
    report = kept_report(keep, "long")
    assert report.count("| Figures 7-8 | lab-A-seed0 | 40,000 |") == 1
    assert "2 of 4 runs had flattened" in report  # two Table 3 runs, two Figure 7-8 runs
    assert "| Figures 7-8 | 2 of 12 | 2 | 2,000 |" in report


def test_runs_of_two_budgets_in_one_target_get_a_budget_proposal_each(keep):
    # Figures 7-8: lab models of 40,000 episodes, retrainings of 10,000.
    _cell(keep, "feedback", "lab-A-seed0", 0.5, RISING)
    _cell(keep, "feedback", "bootstrap-seed0", 0.6, RISING, episodes=10_000,
          outputs=["runs/lab-A-seed0", "runs/bootstrap-seed0"])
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


def test_a_report_of_another_budget_or_agent_than_the_cells_kept_is_refused(run_cli, keep):
    r = run_cli("kept-report", keep, "--budget", "quick")
    assert r.code == 2 and len(r.err.strip().splitlines()) == 1
    assert "kept from a cell with arguments.budget" in r.err


def test_damaged_kept_files_are_one_line(run_cli, keep):
    kept = keep / "cells" / "table3"
    done = kept / "runs" / "stationary-infomax-in_iou-seed1" / "done.json"
    done.write_text("{}")
    r = run_cli("kept-report", keep, "--budget", "long")
    assert r.code == 2 and "its SHA-256 differs" in r.err  # altered after it was kept
    table = keep / "feedback" / "bootstrap" / "table.md"
    table.parent.mkdir(parents=True)
    table.write_bytes(b"\xff\xfe not text")
    from rfdan.errors import RfdanError
    from rfdan.experiments.figure7_8_report import kept_section
    with pytest.raises(RfdanError, match="not UTF-8 text"):
        kept_section(keep, [], [])


# -- Table 4: a run kept in its own folder, whatever its --out was --------------------------
def _table4_cell(keep, root_name, name, result, values=None, budget="default"):
    """A finished cell of a Table 4 run (``root_name``: its --out folder's name), kept."""
    from rfdan.experiments import table4
    from rfdan.grid.kept import keep_cell
    root = keep.parent / "roots" / root_name
    (root / "cells").mkdir(parents=True, exist_ok=True)
    outputs = []
    if values is not None:
        _run(root / "runs" / name, 2_304, values)
        outputs = [f"runs/{name}"]
    (root / "cells" / f"{name}.json").write_text(json.dumps(result))
    (root / "cells" / f"{name}.outputs.json").write_text(json.dumps(outputs))
    cell = table4.table_cells(table4.BUDGETS[budget], 1)[name]
    keep_cell(root, keep, name, cell.function, cell.kwargs)


def _reading(block, pooled):
    return {"block_iou_last33": block, "pooled_iou_last33": pooled, "cumulative_iou": 0.5}


@pytest.fixture
def table4_keep(tmp_path):
    keep = tmp_path / "t4keep"
    _table4_cell(keep, "my-table4", "data", {"store": "stores/data.sqlite"})
    _table4_cell(keep, "my-table4", "field-truth-seed0", _reading(0.8, 0.7), FLAT)
    _table4_cell(keep, "my-table4", "field-truth-seed1", _reading(0.6, 0.5), RISING)
    _table4_cell(keep, "my-table4", "reference-expert", _reading(0.95, 0.9))
    _table4_cell(keep, "my-table4", "lab-seed0", {"model": "runs/lab-seed0/best.pt"}, RISING)
    _table4_cell(keep, "my-table4", "lab-only-seed0", _reading(0.3, 0.3))
    _table4_cell(keep, "my-table4", "field-data-seed1", {"store": "s", "reconstruction": {
        "reconstructor (hindsight)": {"iou_unobserved": 0.4},
        "persistent state": {"iou_unobserved": 0.2}}})
    return keep


def test_a_kept_table4_run_is_tabulated_with_both_readings_and_its_unflat_runs(table4_keep):
    report = kept_report(table4_keep, "default")
    assert "## Table 4: field state estimation (`my-table4`)" in report
    row5 = next(line for line in report.splitlines() if line.startswith("| 5 Field spec"))
    # block: mean 0.7, sample sd 0.1414 over two of three seeds; pooled 0.6 ± 0.1414
    assert row5 == ("| 5 Field spec, ground truth | 0.700 ± 0.141 (2 of 3 seeds; not flat: "
                    "seed 1 +0.100) | 0.800 / 0.600 / – | 0.600 ± 0.141 | 0.75 |")
    # row 1 tests the lab models: their runs' flattening is its
    assert ("| 1 Lab spec only | 0.300 (1 of 3 seeds; not flat: seed 0 +0.100) | 0.300 / – / – "
            "| 0.300 | 0.58 |") in report
    assert "| 2 Lab + 25 estimated field | – (0 of 3 seeds) | – / – / – | – | 0.53 |" in report
    assert "| expert (reference, assumes C2) | 0.950 |  | 0.900 |  |" in report
    assert "| reconstructor (hindsight) | – / 0.400 / – |" in report
    assert "| Table 4 | field-truth-seed1 | 2,304 | +0.100 | no |" in report
    assert "| Table 4 | 7 of 36 | 3 | 3,000 |" in report  # its cost line, beside the others'
    assert "## Table 3" in report  # the default budget's other kept sections stay


def test_table4_alone_knows_long_warmup_and_a_folder_without_its_runs_is_one_line(
        run_cli, table4_keep, keep):
    r = run_cli("kept-report", keep, "--budget", "long-warmup")  # Table 3's cells only
    assert r.code == 2 and len(r.err.strip().splitlines()) == 1
    assert "keeps no cells of a long-warmup run of Table 4" in r.err
    assert "## Table 4" not in kept_report(keep, "long")  # no Table 4 run kept there


def test_two_table4_runs_in_one_keep_folder_are_refused_in_one_line(run_cli, table4_keep):
    _table4_cell(table4_keep, "other-run", "data", {"store": "stores/data.sqlite"})
    r = run_cli("kept-report", table4_keep)
    assert r.code == 2 and len(r.err.strip().splitlines()) == 1
    assert "keeps 2 runs of rfdan.experiments.table4 (my-table4, other-run)" in r.err
