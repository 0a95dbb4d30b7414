"""Table 4 (rfdan/experiments/table4.py): the whole field-state pipeline at the quick budget."""
from __future__ import annotations

import json

import pytest

import grid_cells
from rfdan.world.store import EpisodeStore


@pytest.mark.slow
def test_table4_quick_runs_stores_its_episodes_and_resumes(run_cli, tmp_path):
    out, keep = tmp_path / "t4", tmp_path / "keep"
    # Rows 1 and 6 alone first: only the stages they need, a table of those rows...
    r = run_cli("table", "4", "--budget", "quick", "--rows", "1,6", "--jobs", "1",
                "--keep", keep, "--out", out)
    assert r.code == 0, r.err
    assert "| 6 Fine-tuned" in r.out and "| 4 Lab" not in r.out and "reconstructor (hindsight)" not in r.out
    assert not (out / "reconstructor-seed0").exists() and not (out / "runs" / "est-25-seed0").exists()
    first = (out / "cells" / "partial-finetune-seed0.json").read_bytes()
    # ... then the whole table in the same folder reads them back (in this process: cells
    # on Dask workers, each writing its own store that the client merges, are tested below
    # on the grid and in tests/experiments/test_reproduce.py on whole tables).
    r = run_cli("table", "4", "--budget", "quick", "--jobs", "1", "--keep", keep, "--out", out)
    assert r.code == 0, r.err
    assert (out / "cells" / "partial-finetune-seed0.json").read_bytes() == first
    for row in ("| 1 Lab spec only |", "| 4 Lab + 100 estimated field |",
                "| 0.75 |", "| 6 Fine-tuned on partial field observations |", "taken-action DQN",
                "| G Lab + generated field |", "| persistent state |", "| reconstructor (hindsight) |",
                "| 1F Lab spec, fresh episodes |", "| 5F Field spec, fresh episodes |"):
        assert row in r.out, row
    with EpisodeStore(out / "episodes.sqlite") as store:
        counts = {(c["collection"], c["kind"]): c["episodes"] for c in store.collections()}
        assert counts == {("lab-C1", "full"): 16, ("field-C2", "full"): 16, ("test-C2", "full"): 8,
                          ("partial-C2-seed0", "partial"): 16,
                          ("recon-C2-seed0", "reconstructed"): 16,
                          ("gen-C2-seed0", "generated"): 16}
        recon = next(store.episodes("recon-C2-seed0"))
        assert recon.provenance["threshold"] == 0.5 and recon.probability is not None
        assert recon.provenance["reconstructor"] == "hindsight elimination (search space)"
        assert store.episode(recon.provenance["partial"]).kind == "partial"
        generated = next(store.episodes("gen-C2-seed0"))
        assert store.episode(generated.provenance["primed_with"]).kind == "partial"
    assert sorted(p.name for p in (out / "stores").iterdir()) == ["data.sqlite",
                                                                 "field-data-seed0.sqlite"]
    # The hindsight reconstructor needs no training: no reconstructor was trained.
    assert not (out / "reconstructor-seed0").exists()
    # Rows 1F and 5F train on fresh episodes of C1 and C2, not on the stored sets.
    for slug, spec in (("lab-fresh", "C1"), ("field-fresh", "C2")):
        assert f"name: {spec}" in (out / "runs" / f"{slug}-seed0" / "spec.yaml").read_text()
    # Row 6 fine-tuned with the field's looks only, and its last weights were tested.
    config = (out / "runs" / "partial-finetune-seed0" / "config.yaml").read_text()
    assert "supervision: looked" in config and "q_targets: taken" in config
    cell = json.loads((out / "cells" / "partial-finetune-seed0.json").read_text())
    assert cell["model"] == "runs/partial-finetune-seed0/model.pt"      # last, not best
    assert json.loads((out / "cells" / "est-100-seed0.json").read_text())["model"] == \
        "runs/est-100-seed0/best.pt"
    # ... and it took at least as many gradient steps as row 4's retraining.
    from rfdan.dan.checkpoint import read_checkpoint
    steps = {row: read_checkpoint(out / "runs" / f"{row}-seed0" / "checkpoint.pt")["counters"][2]
             for row in ("partial-finetune", "est-100")}
    assert steps["partial-finetune"] >= steps["est-100"] > 1, steps
    assert cell["gradient_steps"] == steps["partial-finetune"]
    assert "](episode.png)" in r.out and (out / "episode.png").stat().st_size > 1000
    results = json.loads((out / "results.json").read_text())
    assert results["rows"]["6 Fine-tuned on partial field observations"]["gradient_steps"] == \
        [steps["partial-finetune"]]
    assert "pooled IoU, last 33 steps" in r.out
    assert set(results["rows"]["reconstruction_seeds"]) == set(results["rows"]["reconstruction"])
    assert len(results["rows"]["reconstruction_seeds"]["persistent state"]["iou_unobserved"]) == 1
    assert set(results["rows"]["reconstruction"]) == {
        "reconstructor (hindsight)", "persistent state", "elimination (search space)"}
    r = run_cli("table", "4", "--budget", "quick", "--jobs", "1", "--out", out)
    assert r.code == 0 and "cells to run" not in r.err
    # Every cell recorded what it wrote outside workspace steps (stores, generator, the
    # example episode), so the keep folder alone gives a fresh folder the whole table.
    assert {p.name for p in (keep / "cells" / "t4" / "stores").iterdir()} == \
        {"data.sqlite", "field-data-seed0.sqlite"}
    fresh = tmp_path / "fresh" / "t4"
    r = run_cli("table", "4", "--budget", "quick", "--jobs", "1", "--keep", keep, "--out", fresh)
    assert r.code == 0, r.err
    assert (fresh / "runs" / "lab-C1-seed0" / "best.pt").is_file()
    assert not list(fresh.glob("runs/*/checkpoint.pt"))   # nothing trained again
    assert json.loads((fresh / "results.json").read_text())["rows"] == results["rows"]


def test_long_warmup_budget_is_long_plus_the_m_warm_up_only():
    import dataclasses
    from rfdan.dan.config import TrainConfig
    from rfdan.experiments.table4 import BUDGETS, config
    long, warm = BUDGETS["long"], BUDGETS["long-warmup"]
    assert dataclasses.replace(warm, config=()) == long  # the same experiment but the key
    assert dict(warm.config) == {"m_warmup_episodes": 9600}
    # Rows 1 and 5 train with it; it passes the trainer's checks (binary world, full truth).
    row = config(warm, seed=1, threads=1)
    assert (row.m_warmup_episodes, row.episodes, row.agent) == (9600, 40_000, "predictive")
    assert isinstance(row, TrainConfig) and config(long, 1, 1).m_warmup_episodes == 0


@pytest.mark.parametrize("budget", ["default", "long"])
def test_row6_takes_at_least_row4s_gradient_steps(budget):
    from rfdan.experiments.table4 import BUDGETS, config, finetune_config
    from rfdan.feedback.retrain import retrain_config
    b = BUDGETS[budget]
    parent = config(b, seed=0, threads=1).to_dict()
    row4 = retrain_config(parent, "lab.pt", b.retrain_episodes, 0, 1)
    row6 = finetune_config(parent, "lab.pt", b, 0, 1)
    assert (row6.supervision, row6.q_targets, row6.episodes) == ("looked", "taken",
                                                                 b.finetune_episodes)
    # default: 800 / 16 = 50 steps against 7 iterations of 8; long: 157 against 2 of 79.
    by_hand = {"default": (50, 56), "long": (157, 158)}[budget]
    assert (row4.gradient_steps(), row6.gradient_steps()) == by_hand
    assert row6.replace(updates_per_iteration=1).gradient_steps() < row6.gradient_steps()


def test_table4_reads_both_late_block_ious():
    """Its headline, the mean of the 5-step curve over the last 33 steps, and the pooled
    IoU the evaluation computed (tests/control/test_evaluate.py holds that one by hand)."""
    from rfdan.experiments.table4 import last_steps_readings
    curve = [0.0] * 7 + [0.5] * 32 + [0.9]  # 40 steps: the last 33 are 32 x 0.5 and 0.9
    assert last_steps_readings({"block_iou": curve, "last_block_iou": 0.25}) == pytest.approx(
        {"block_iou_last33": (32 * 0.5 + 0.9) / 33, "pooled_iou_last33": 0.25})


@pytest.mark.parametrize("args, message", [
    (("4", "--rows", "1,9"), "--rows: unknown row '9'"),
    (("4", "--rows", ","), "--rows: name at least one row"),
    (("2", "--rows", "1"), "--rows: only table 4 has rows to choose")])
def test_bad_rows_are_one_line(run_cli, tmp_path, args, message):
    r = run_cli("table", *args, "--budget", "quick", "--out", tmp_path / "t")
    assert r.code == 2 and message in r.err and "Traceback" not in r.err
    assert len(r.err.strip().splitlines()) <= 3    # click's usage line, hint and the error


def test_pick_rows_keeps_the_tables_order():
    from rfdan.experiments.table4 import EXTRA, FRESH, ROWS, pick_rows
    assert pick_rows(("G", "6", "1")) == [ROWS[0], ROWS[5], EXTRA]
    assert pick_rows(("5F", "5", "1F")) == [ROWS[4], *FRESH]
    assert pick_rows(None) == [*ROWS, EXTRA, *FRESH]


@pytest.mark.slow
def test_cells_on_several_dask_workers_write_their_own_stores_and_the_client_merges(tmp_path):
    """The store is never written by two processes: four cells on three Dask worker
    processes each write a store of their own; the client copies them into one, which
    holds what a serial run's does."""
    pytest.importorskip("distributed")
    from rfdan.grid.cells import Cell
    from rfdan.grid import Grid
    from rfdan.experiments.table4 import merge_stores
    cells = [Cell(f"cell-{i}", grid_cells.stores_episodes, {"name": f"cell-{i}", "seed": i})
             for i in range(4)]
    contents = {}
    for where, grid in (("serial", Grid(jobs=1, log=lambda line: None)),
                        ("dask", Grid(backend="dask", jobs=3, log=lambda line: None))):
        root = tmp_path / where
        results = grid.run(root, cells)
        merge_stores(root, [results[c.name] for c in cells])
        with EpisodeStore(root / "episodes.sqlite") as store:
            contents[where] = [(e.collection, e.provenance, e.state.tobytes())
                               for e in store.episodes()]
        assert sorted(p.name for p in (root / "stores").iterdir()) == [
            f"cell-{i}.sqlite" for i in range(4)]
        if where == "dask":
            import os
            pids = {results[c.name]["pid"] for c in cells}
            assert os.getpid() not in pids and len(pids) > 1  # several worker processes wrote
    assert len(contents["dask"]) == 80 and contents["dask"] == contents["serial"]
