"""The artefact list (rfdan/experiments/paper.py): one list that reproduce, table,
kept-report and the results page read; a toy artefact added in one line shows in all four."""
from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import pytest
import toy_artefact

from rfdan.experiments import paper

DOCS = Path(__file__).resolve().parents[2] / "docs"


@pytest.fixture
def with_toy(monkeypatch):
    monkeypatch.setattr(paper, "ARTEFACTS", (*paper.ARTEFACTS, toy_artefact.ARTEFACT))  # the line


def test_the_list_names_each_artefact_once_in_the_papers_numbering():
    names = [a.name for a in paper.ARTEFACTS]
    assert len(set(names)) == len(names)
    assert [a.name for a in paper.ARTEFACTS if a.in_reproduce] == [
        "table2", "table3", "table4", "fig6", "fig7", "fig8"]
    assert [a.table for a in paper.ARTEFACTS if a.table] == ["2", "3", "4", "4-settings",
                                                             "4-reconstruction"]
    for artefact in paper.ARTEFACTS:
        assert artefact.render is not None and artefact.budgets
        assert artefact.keepable or artefact.keep_refused


def test_a_toy_artefact_in_one_line_is_run_by_reproduce_and_table(with_toy, run_cli, tmp_path):
    r = run_cli("reproduce", "toy", "--budget", "quick", "--jobs", "1", "--out", tmp_path / "r")
    assert r.code == 0, r.err
    report = (tmp_path / "r" / "report.md").read_text()
    assert "## Toy table" in report and "its claim: toys are fun." in report
    results = json.loads((tmp_path / "r" / "results.json").read_text())
    assert results["targets"] == ["toy"]
    assert results["results"]["toy"]["rows"]["square root"]["cumulative_iou"]["mean"] == 0.375
    r = run_cli("table", "9", "--budget", "quick", "--jobs", "1", "--out", tmp_path / "t")
    assert r.code == 0, r.err
    assert "| square root | 0.375 ± 0.177 | 0.50 |" in r.out
    r = run_cli("table", "10", "--jobs", "1", "--out", tmp_path / "never")
    assert r.code == 2 and "'10' is not one of '2', '3', '4', '4-settings', '4-reconstruction', '9'" in r.err


def test_a_toy_artefact_in_one_line_is_in_the_kept_report_and_the_results_page(with_toy,
                                                                               tmp_path,
                                                                               monkeypatch):
    from rfdan.experiments.kept_report import kept_report
    from rfdan.grid.kept import keep_cell
    keep, root = tmp_path / "keep", tmp_path / "toy"
    (root / "cells").mkdir(parents=True)
    (root / "cells" / "toy-seed0.json").write_text('{"cumulative_iou": 0.25}')
    (root / "cells" / "toy-seed0.outputs.json").write_text("[]")
    cell = toy_artefact.grid_cells((0,))[0]
    keep_cell(root, keep, cell.name, cell.function, cell.kwargs)
    report = kept_report(keep, "quick")
    assert "## Table 9: the toy\n\n0.250 (1 of 2 seeds) (paper 0.50)" in report
    assert report.startswith("# Tables 2, 3, 9 and Figures 7-8, quick budget")
    spec = importlib.util.spec_from_file_location("make_results", DOCS / "make_results.py")
    make_results = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, "make_results", make_results)  # its dataclass needs it
    spec.loader.exec_module(make_results)
    (DOCS / "toy-results.json").write_text(json.dumps(
        {"paper": {"square root": 0.5}, "rows": {"square root": {"cumulative_iou": {
            "mean": 0.375, "std": 0.1, "n": 2, "values": [0.25, 0.5]}}}}))
    try:
        block = make_results.Block("toy", "toy-results.json", None, "rfdan table 9")
        assert block.text().endswith("| square root | 0.375 ± 0.100 | 0.50 |\n")
    finally:
        (DOCS / "toy-results.json").unlink()
