"""A keep folder is handed over by a clone: nothing in it is trusted (rfdan/grid/kept.py).

Each crafted folder is refused in one line before anything is written: paths that leave
the folder, symbolic links, another budget's cells, a missing or altered file, damaged
manifests, a keep folder of the old layout."""
from __future__ import annotations

import json
import os
from pathlib import Path

import grid_cells
import pytest

from rfdan.errors import RfdanError
from rfdan.grid import Grid
from rfdan.grid.cells import Cell


def cells(budget: int = 1) -> list[Cell]:
    return [Cell(f"file-{x}", grid_cells.makes_a_file, {"x": x, "budget": {"episodes": budget}})
            for x in range(2)]


def kept_once(tmp_path: Path) -> Path:
    """A keep folder made by a grid that ran both cells: ``KEEP/cells/first/...``."""
    keep = tmp_path / "keep"
    Grid(jobs=1, keep=keep, log=lambda line: None).run(tmp_path / "first", cells())
    return keep


def restore(tmp_path: Path, keep: Path, budget: int = 1) -> dict:
    """A second clone's grid over the same cells, restoring from ``keep``."""
    lines: list[str] = []
    root = tmp_path / "second" / "first"  # the same root name: its cells are kept there
    done = Grid(jobs=1, keep=keep, log=lines.append).run(root, cells(budget))
    return {"done": done, "lines": lines, "root": root}


def manifest(keep: Path, name: str = "file-0") -> Path:
    return keep / "cells" / "first" / "cells" / f"{name}.kept.json"


def rewrite(path: Path, change) -> None:
    data = json.loads(path.read_text())
    change(data)
    path.write_text(json.dumps(data))


def refused(tmp_path: Path, keep: Path, budget: int = 1) -> str:
    with pytest.raises(RfdanError) as caught:
        restore(tmp_path, keep, budget)
    message = str(caught.value)
    assert "\n" not in message
    # Nothing restored: neither cell's result nor file in the second clone.
    assert not list((tmp_path / "second").rglob("*.txt"))
    assert not list((tmp_path / "second").rglob("file-*.json"))
    return message


def test_a_kept_folder_restores_its_cells_without_running_them(tmp_path):
    keep = kept_once(tmp_path)
    assert sorted(p.name for p in (keep / "cells" / "first" / "cells").iterdir()) == [
        "file-0.json", "file-0.kept.json", "file-1.json", "file-1.kept.json"]
    data = json.loads(manifest(keep).read_text())
    assert data["cell"]["arguments"] == {"budget": {"episodes": 1}, "x": 0}
    assert set(data["files"]) == {"made/0.txt", "cells/file-0.json"}
    r = restore(tmp_path, keep)
    assert r["done"]["file-1"]["x"] == 1 and not any("cells to run" in x for x in r["lines"])
    assert (r["root"] / "made" / "1.txt").read_text() == "1"


@pytest.mark.parametrize("entry", ["../../../outside.txt", "/tmp/rfdan-outside.txt",
                                   "made/../../outside.txt", "made//0.txt"])
def test_a_listed_path_that_leaves_the_folder_is_refused(tmp_path, entry):
    keep = kept_once(tmp_path)
    rewrite(manifest(keep), lambda d: d["files"].update({entry: "0" * 64}))
    assert "is not a relative path inside the folder" in refused(tmp_path, keep)
    assert not (tmp_path / "outside.txt").exists()


def test_an_output_that_leaves_the_folder_is_refused(tmp_path):
    keep = kept_once(tmp_path)
    rewrite(manifest(keep), lambda d: d["outputs"].append("../../x"))
    assert "is not a relative path inside the folder" in refused(tmp_path, keep)


def test_a_symbolic_link_in_the_keep_folder_is_never_followed(tmp_path):
    keep = kept_once(tmp_path)
    victim = tmp_path / "bashrc"
    victim.write_text("the user's\n")
    kept_file = keep / "cells" / "first" / "made" / "0.txt"
    kept_file.unlink()
    kept_file.symlink_to(victim)
    assert "is a symbolic link" in refused(tmp_path, keep)
    # Nor on the way out: a link in the keep folder where a cell is kept.
    (keep / "cells" / "first" / "made").rename(tmp_path / "moved")
    (keep / "cells" / "first" / "made").symlink_to(tmp_path)
    with pytest.raises(RfdanError, match="is a symbolic link"):
        Grid(jobs=1, keep=keep, log=lambda line: None).run(tmp_path / "third" / "first",
                                                          [cells()[0]])
    assert victim.read_text() == "the user's\n"


def test_a_symbolic_link_in_the_root_is_never_written_through(tmp_path):
    keep = kept_once(tmp_path)
    victim = tmp_path / "bashrc"
    victim.write_text("the user's\n")
    root = tmp_path / "second" / "first"
    (root / "made").mkdir(parents=True)
    (root / "made" / "0.txt").symlink_to(victim)
    with pytest.raises(RfdanError, match="is a symbolic link"):
        restore(tmp_path, keep)
    assert victim.read_text() == "the user's\n"


def test_another_budgets_cells_are_refused_naming_the_key(tmp_path):
    keep = kept_once(tmp_path)
    message = refused(tmp_path, keep, budget=2)
    assert "arguments.budget.episodes = 1, this one asks for 2" in message


def test_a_missing_or_altered_file_is_refused(tmp_path):
    keep = kept_once(tmp_path)
    kept_file = keep / "cells" / "first" / "made" / "1.txt"
    kept_file.write_text("tampered")
    assert "its SHA-256 differs" in refused(tmp_path, keep)
    kept_file.unlink()
    assert "lists made/1.txt, which is not in" in refused(tmp_path, keep)


@pytest.mark.parametrize("content", ["42", "{}", '{"format": 1, "cell": {}, "outputs": [], '
                                     '"files": {}}', "", "\xff\xfe"])
def test_a_damaged_manifest_is_one_line(tmp_path, content):
    keep = kept_once(tmp_path)
    manifest(keep).write_bytes(content.encode("latin-1"))
    assert str(manifest(keep)) in refused(tmp_path, keep)


def test_a_result_kept_without_its_manifest_is_one_line(tmp_path):
    keep = kept_once(tmp_path)
    manifest(keep, "file-1").unlink()
    assert "kept without its manifest" in refused(tmp_path, keep)


def test_a_keep_folder_of_the_old_layout_is_refused(tmp_path):
    keep = kept_once(tmp_path)
    old = keep / "cells"  # what --keep named before: the grid roots in it directly
    with pytest.raises(RfdanError, match="--keep now names the folder above them"):
        Grid(jobs=1, keep=old, log=lambda line: None).run(tmp_path / "x" / "first", cells())


def test_a_keep_folder_holding_someone_elses_files_is_refused(tmp_path):
    keep = tmp_path / "home"
    keep.mkdir()
    (keep / ".bashrc").write_text("the user's\n")
    with pytest.raises(RfdanError, match="holds files rfdan did not write"):
        Grid(jobs=1, keep=keep, log=lambda line: None).run(tmp_path / "r" / "first", cells())
    assert sorted(os.listdir(keep)) == [".bashrc"]
