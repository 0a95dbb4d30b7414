"""--tensorboard on the grid commands (rfdan/grid/cells.py's tensorboard_wanted): every
training run of a cell writes TensorBoard files, in the process and in pool workers, and
the flag is not part of a cell's identity, so kept cells stay valid."""
from __future__ import annotations

import pytest

import grid_cells
from rfdan.grid import Grid
from rfdan.grid.cells import Cell

pytest.importorskip("tensorboard")  # the tb extra; the dev extra installs it


def cells(seeds):
    return [Cell(f"tiny-{s}", grid_cells.trains_a_tiny_run, {"seed": s}) for s in seeds]


@pytest.mark.parametrize("jobs", [1, 2])
def test_every_training_run_writes_tensorboard_files(tmp_path, jobs):
    root = tmp_path / "grid"
    with Grid(jobs=jobs, tensorboard=True) as grid:
        grid.run(root, cells([0, 1]))
    for s in (0, 1):
        assert list((root / "runs" / f"tiny-seed{s}" / "tensorboard").glob("events.*")), s


def test_without_the_flag_no_files_and_kept_cells_restore_either_way(tmp_path):
    keep = tmp_path / "keep"
    with Grid(jobs=1, keep=keep, tensorboard=True) as grid:
        grid.run(tmp_path / "a" / "grid", cells([0]))
    fresh = tmp_path / "b" / "grid"
    with Grid(jobs=1, keep=keep) as grid:   # no --tensorboard: the kept cell is the same cell
        result = grid.run(fresh, cells([0]))
    assert result["tiny-0"]["model"].endswith("tiny-seed0/best.pt")
    assert not (fresh / "runs" / "tiny-seed0" / "checkpoint.pt").exists()   # restored, not run
    assert not (fresh / "runs" / "tiny-seed0" / "tensorboard").exists()     # never kept
    with Grid(jobs=1) as grid:
        grid.run(tmp_path / "c" / "grid", cells([1]))
    assert not (tmp_path / "c" / "grid" / "runs" / "tiny-seed1" / "tensorboard").exists()


def test_a_grid_command_without_the_extra_is_one_line(run_cli, tmp_path, monkeypatch):
    monkeypatch.setitem(__import__("sys").modules, "tensorboard", None)
    r = run_cli("table", "4", "--budget", "quick", "--tensorboard", "--out", tmp_path / "t")
    assert r.code == 2 and "--tensorboard: needs the tb extra" in r.err
    assert len(r.err.strip().splitlines()) == 1 and not (tmp_path / "t").exists()
