"""Kept cells: a grid's finished cells in a folder small enough to commit, restored elsewhere.

Not a paper concept, but how a grid longer than a session (the long Tables 2-3 and
Figures 7-8) is finished over several sessions and machines: only what is committed
travels. With ``--keep DIR``, each cell that finishes is copied, as it finishes, to
``DIR/ROOT-NAME/`` (the grid root's folder name, e.g. ``table3`` under ``rfdan reproduce``).
What is copied:

- its result, ``cells/NAME.json``, and the list of what it made (``cells/NAME.outputs.json``:
  the runs, evaluations and estimates its workspace steps made or read, recorded by
  the experiments' workspace steps through
  ``cells.record_output``);
- of each run, the final and best weights, its config and spec, its curves, ``done.json``
  and ``curve.png``. Not ``checkpoint.pt``, which holds the replay buffer: 160 MB a cell.

A grid started on a fresh clone with the same ``--keep DIR`` restores every kept cell into
its root before it runs anything, so it reads them back and runs only what is missing. An
unfinished cell resumes from its checkpoint where the machine still has it, and starts over
where it does not. Cells that write outside workspace steps (Table 4's stores and
reconstructors) are not covered: ``--keep`` refuses them in one line.

When ``rfdan reproduce`` finishes a target, its tables (``table.md``, ``results.json`` and
the figures beside them) are copied too, beside the keep folder: ``DIR/../TARGET/``
(``DIR/../feedback/NAME/`` for Figures 7-8), where ``rfdan kept-report`` reads them.
"""
from __future__ import annotations

from pathlib import Path

from rfdan.atomic import atomic_write_bytes, atomic_write_json, read_json

RUN_FILES = ("model.pt", "best.pt", "config.yaml", "spec.yaml", "metrics.csv", "timing.csv",
             "done.json", "curve.png")


def kept_root(keep: str | Path, root: str | Path) -> Path:
    """Where a grid root's cells are kept: ``KEEP/ROOT-NAME``."""
    return Path(keep) / Path(root).name


def outputs_path(root: str | Path, name: str) -> Path:
    return Path(root) / "cells" / f"{name}.outputs.json"


def _copy(source: Path, target: Path) -> None:
    atomic_write_bytes(target, source.read_bytes())


def _files(root: Path, outputs: list[str]) -> list[str]:
    """The root-relative files that keep a cell's outputs: a run folder's kept files, or
    the file itself."""
    files = []
    for rel in outputs:
        path = root / rel
        if path.is_dir():
            files += [f"{rel}/{name}" for name in RUN_FILES if (path / name).is_file()]
        elif path.is_file():
            files.append(rel)
    return files


def _copy_cell(source: Path, target: Path, name: str) -> None:
    """A finished cell from one root to another: its outputs' kept files, its outputs list,
    and its result last, so that a cell copied halfway is not taken as done."""
    outputs = read_json(outputs_path(source, name), "a cell's list of outputs")
    for rel in _files(source, outputs):
        _copy(source / rel, target / rel)
    atomic_write_json(outputs_path(target, name), outputs)
    _copy(source / "cells" / f"{name}.json", target / "cells" / f"{name}.json")


def keep_cell(root: str | Path, keep: str | Path, name: str) -> None:
    """Copy a finished cell to the keep folder."""
    _copy_cell(Path(root), kept_root(keep, root), name)


def restore_cell(root: str | Path, keep: str | Path, name: str) -> bool:
    """A kept cell back into ``root``; False if it was not kept."""
    source = kept_root(keep, root)
    if not (source / "cells" / f"{name}.json").is_file():
        return False
    _copy_cell(source, Path(root), name)
    return True


TABLE_FILES = ("table.md", "results.json")  # and every .png beside them


def keep_tables(tables: list[Path], out: str | Path, keep: str | Path,
                replace: bool = True) -> list[Path]:
    """A finished target's tables from its ``out`` folder to beside the keep folder
    (``KEEP/../`` plus the table's folder under ``out``); returns the files written.
    ``replace=False`` (an invocation that ran none of the target's cells) leaves a table
    already kept: it says what the invocation that ran the cells cost, this one cannot."""
    written = []
    for table in tables:
        folder = Path(table).parent
        target = Path(keep).parent / folder.relative_to(out)
        if not replace and (target / Path(table).name).is_file():
            continue
        for path in sorted(folder.iterdir()):
            if path.is_file() and (path.name in TABLE_FILES or path.suffix == ".png"):
                _copy(path, target / path.name)
                written.append(target / path.name)
    return written
