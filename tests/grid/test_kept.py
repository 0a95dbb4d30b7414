"""Kept cells (rfdan/grid/kept.py): a grid finished on a second clone from the
committed cells of a first, interrupted one."""
from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest


@pytest.mark.slow
def test_a_grid_finishes_on_a_second_clone_from_the_cells_the_first_kept(run_cli, tmp_path):
    first, second = tmp_path / "clone1", tmp_path / "clone2"
    keep = tmp_path / "committed"  # what the first clone commits
    args = ("table", "2", "--budget", "quick", "--jobs", "1", "--keep")
    whole = run_cli("table", "2", "--budget", "quick", "--jobs", "1", "--out",
                    tmp_path / "whole" / "table2")
    assert whole.code == 0, whole.err
    r = run_cli(*args, keep, "--out", first / "table2")
    assert r.code == 0, r.err
    kept = keep / "cells" / "table2"
    names = sorted(p.name[:-len(".kept.json")] for p in (kept / "cells").glob("*.kept.json"))
    assert len(names) == 3
    # Small enough to commit: results, weights and curves, never a checkpoint.
    assert not list(kept.rglob("checkpoint.pt")) and list(kept.rglob("best.pt"))
    assert sum(p.stat().st_size for p in kept.rglob("*") if p.is_file()) < 5_000_000
    # The first clone was interrupted after two cells: the third was never kept.
    lost = names[0]
    manifest = kept / "cells" / f"{lost}.kept.json"
    for run in json.loads(manifest.read_text())["outputs"]:
        shutil.rmtree(kept / run, ignore_errors=True)
        (kept / run).unlink(missing_ok=True)
    manifest.unlink()
    (kept / "cells" / f"{lost}.json").unlink()
    # A fresh clone: nothing but the committed folder. Two cells restored, one run.
    r = run_cli(*args, keep, "--out", second / "table2")
    assert r.code == 0, r.err
    assert "1 cells to run (2 read back, 2 restored from" in r.err
    assert (kept / "cells" / f"{lost}.json").is_file()  # kept now, as it finished
    # The same results as one uninterrupted run (wall-clock times aside).
    def untimed(value):
        if isinstance(value, dict):
            return {k: untimed(v) for k, v in value.items() if "wall" not in k and k != "seconds"}
        return [untimed(v) for v in value] if isinstance(value, list) else value
    results = [untimed(json.loads((root / "table2" / "results.json").read_text()))
               for root in (second, tmp_path / "whole")]
    assert results[0] == results[1]
    # A third run reads everything back and runs nothing.
    r = run_cli(*args, keep, "--out", tmp_path / "clone3" / "table2")
    assert r.code == 0 and "cells to run" not in r.err


def test_a_finished_targets_tables_are_kept_in_the_keep_folder(tmp_path):
    from rfdan.grid.kept import keep_tables
    out, keep = tmp_path / "results", tmp_path / "docs"
    folder = out / "feedback" / "estimate"
    folder.mkdir(parents=True)
    for name, data in [("table.md", b"# Figure 7a\n"), ("results.json", b"{}"),
                       ("curves.png", b"\x89PNG"), ("notes.txt", b"not a table")]:
        (folder / name).write_bytes(data)
    written = keep_tables([folder / "table.md"], out, keep)
    copied = tmp_path / "docs" / "feedback" / "estimate"
    assert sorted(p.name for p in written) == ["curves.png", "results.json", "table.md"]
    assert (copied / "table.md").read_bytes() == b"# Figure 7a\n"
    assert (copied / "curves.png").read_bytes() == b"\x89PNG"
    assert not (copied / "notes.txt").exists()


def test_a_kept_table_is_left_when_the_invocation_ran_none_of_its_cells(tmp_path):
    from rfdan.grid.kept import keep_tables
    out, keep = tmp_path / "results", tmp_path / "docs"
    folder = out / "table2"
    folder.mkdir(parents=True)
    (folder / "table.md").write_text("This invocation took 0 s and ran 0 cells.\n")
    kept = tmp_path / "docs" / "table2" / "table.md"
    kept.parent.mkdir(parents=True)
    kept.write_text("This invocation took 2298 s and ran 9 cells.\n")
    assert keep_tables([folder / "table.md"], out, keep, replace=False) == []
    assert kept.read_text() == "This invocation took 2298 s and ran 9 cells.\n"
    kept.unlink()  # nothing kept yet: the table is written, whatever it ran
    assert keep_tables([folder / "table.md"], out, keep, replace=False) == [kept]
    keep_tables([folder / "table.md"], out, keep)  # an invocation that ran cells replaces
    assert kept.read_text().startswith("This invocation took 0 s")


@pytest.mark.slow
def test_reproduce_run_again_on_finished_kept_cells_leaves_their_kept_table(run_cli, tmp_path):
    keep = tmp_path / "docs"
    args = ("reproduce", "table2", "--budget", "quick", "--jobs", "1", "--keep", keep, "--out")
    r = run_cli(*args, tmp_path / "first")
    assert r.code == 0, r.err
    kept = tmp_path / "docs" / "table2" / "table.md"
    made = kept.read_bytes()
    assert b"and ran 3 cells" in made
    r = run_cli(*args, tmp_path / "second")  # a fresh clone: every cell read back
    assert r.code == 0, r.err
    assert "table2: the kept tables are left as they were" in r.err
    assert b"ran 0 cells" in (tmp_path / "second" / "table2" / "table.md").read_bytes()
    assert kept.read_bytes() == made


DOCS = Path(__file__).parents[2] / "docs"


@pytest.mark.parametrize("folder", sorted({p.parent.parent for p in DOCS.glob("**/cells/*.kept.json")}),
                         ids=lambda p: str(p.relative_to(DOCS)))
def test_every_kept_cell_in_the_repository_holds_every_file_it_lists(folder):
    """A fresh clone resumes a long grid from its committed keep folder: each kept cell's
    files are in the repository, as they were kept (a .gitignore that dropped the runs'
    weights would make the same command refuse the cell in the next session)."""
    from rfdan.grid.kept import verified_files
    for manifest_file in sorted((folder / "cells").glob("*.kept.json")):
        manifest = json.loads(manifest_file.read_text())
        assert verified_files(folder, manifest, manifest_file), manifest_file
