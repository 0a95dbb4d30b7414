"""Kept cells: a grid's finished cells in a folder small enough to commit, restored elsewhere.

Not a paper concept, but how a grid longer than a session (the long Tables 2-3 and
Figures 7-8) is finished over several sessions and machines: only what is committed
travels. With ``--keep DIR``, each cell that finishes is copied, as it finishes, to
``DIR/cells/ROOT-NAME/`` (the grid root's folder name, e.g. ``table3`` under ``rfdan
reproduce``). What is copied:

- its result, ``cells/NAME.json``;
- of each run, workspace file or evaluation it made or read (recorded by the experiments'
  workspace steps through ``cells.record_output``): the final and best weights, its config
  and spec, its curves, ``done.json`` and ``curve.png``. Not ``checkpoint.pt``, which
  holds the replay buffer: 160 MB a cell;
- last, its manifest, ``cells/NAME.kept.json``: what the cell was (its function and its
  arguments, the budget's numbers, agent, Q rule, spec and seed among them; not its
  threads), what it made, and the SHA-256 of every file kept. A cell without a manifest
  was not kept (or was copied halfway).

A grid started on a fresh clone with the same ``--keep DIR`` restores every kept cell into
its root before it runs anything, so it reads them back and runs only what is missing. An
unfinished cell resumes from its checkpoint where the machine still has it, and starts over
where it does not. A cell that writes files outside workspace steps records them itself
(``record_output``: Table 4's stores, reconstructors, generators and example episode), so
they are kept with it.

A keep folder is meant to be committed and shared, so a clone is all it takes to hand one
to someone: nothing in it is trusted. Before a kept cell is restored, every path its
manifest lists must be a plain relative path inside both folders, with no symbolic link on
the way (none is followed, in the keep folder or in the root); the cell it describes must
be the cell the grid asks for (another budget's, agent's or rule's cells are refused, with
the key that differs); and every file must be there with its digest. Anything else is one
line, and nothing is written.

When ``rfdan reproduce`` finishes a target, its tables (``table.md``, ``results.json`` and
the figures beside them) are kept too, in ``DIR/TARGET/`` (``DIR/feedback/NAME/`` for
Figures 7-8), where ``rfdan kept-report DIR`` reads them.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

from rfdan.atomic import (
    atomic_write_bytes,
    atomic_write_json,
    claim_folder,
    mark_folder,
    read_json,
)
from rfdan.errors import RfdanError, brief

RUN_FILES = ("model.pt", "best.pt", "config.yaml", "spec.yaml", "metrics.csv", "timing.csv",
             "done.json", "curve.png")
RUNTIME_ARGUMENTS = frozenset({"threads"})  # how a cell runs, not what it computes
FORMAT = 1  # of the manifest


def kept_root(keep: str | Path, root: str | Path) -> Path:
    """Where a grid root's cells are kept: ``KEEP/cells/ROOT-NAME``."""
    return Path(keep) / "cells" / Path(root).name


def find_kept_root(keep: str | Path, name: str, function: Callable[..., Any]) -> str | None:
    """The one grid root under ``KEEP/cells`` that keeps a cell ``name`` made by
    ``function`` (Table 4's ``data`` cell names its run's folder, whatever ``--out`` was),
    None where no root does; two are refused in one line."""
    wanted = f"{function.__module__}.{function.__qualname__}"
    found = []
    for folder in sorted(Path(keep, "cells").glob("*/")):
        manifest = read_manifest(folder, name)  # its form checked, as a restore checks it
        if manifest is not None and manifest["cell"].get("function") == wanted:
            found.append(folder.name)
    if len(found) > 1:
        raise RfdanError(f"{keep}: keeps {len(found)} runs of {wanted.rsplit('.', 1)[0]} "
                         f"({', '.join(found)}); keep each in its own folder")
    return found[0] if found else None


def outputs_path(root: str | Path, name: str) -> Path:
    return Path(root) / "cells" / f"{name}.outputs.json"


def manifest_path(folder: str | Path, name: str) -> Path:
    return Path(folder) / "cells" / f"{name}.kept.json"


def _plain(value: Any) -> Any:
    """A cell argument as JSON holds it: a budget (a dataclass) as its numbers."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, Path):
        return value.as_posix()
    return value


def cell_identity(name: str, function: Callable[..., Any],
                  kwargs: dict[str, Any]) -> dict[str, Any]:
    """What a cell computes: its name, its function and its arguments but its threads."""
    arguments = {k: v for k, v in sorted(kwargs.items()) if k not in RUNTIME_ARGUMENTS}
    return json.loads(json.dumps({"name": name,
                                  "function": f"{function.__module__}.{function.__qualname__}",
                                  "arguments": _plain(arguments)}))


def _difference(kept: Any, ours: Any, key: str = "") -> tuple[str, Any, Any] | None:
    """The first key at which two identities differ, with both values."""
    if isinstance(kept, dict) and isinstance(ours, dict):
        for k in sorted(set(kept) | set(ours)):
            found = _difference(kept.get(k), ours.get(k), f"{key}.{k}" if key else k)
            if found:
                return found
        return None
    return None if kept == ours else (key, kept, ours)


def inside(base: Path, rel: Any, where: str) -> Path:
    """``base/rel`` where ``rel`` is a plain relative path (no ``..``, not absolute) and
    no folder or file on the way below ``base`` is a symbolic link; otherwise one line."""
    if not isinstance(rel, str) or not rel or "\\" in rel or "\0" in rel or rel.startswith("/"):
        raise RfdanError(f"{where}: {brief(rel)} is not a relative path inside the folder")
    path = base
    for part in rel.split("/"):
        if part in ("", ".", ".."):
            raise RfdanError(f"{where}: {brief(rel)} is not a relative path inside the folder")
        path = path / part
        if path.is_symlink():
            raise RfdanError(f"{where}: {path} is a symbolic link; kept cells never follow one")
    return path


def _digest(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _files(root: Path, outputs: list[str], where: str) -> list[str]:
    """The root-relative files that keep a cell's outputs: a run folder's kept files, or
    the file itself."""
    files = []
    for rel in outputs:
        path = inside(root, rel, where)
        if path.is_dir():
            files += [f"{rel}/{name}" for name in RUN_FILES
                      if inside(root, f"{rel}/{name}", where).is_file()]
        elif path.is_file():
            files.append(rel)
    return files


def check_layout(keep: str | Path) -> Path:
    """A keep folder laid out as this rfdan lays it (``cells/`` inside); one line if it
    is laid out as before (the grid roots in it directly, the tables beside it)."""
    keep = Path(keep)
    if keep.is_dir() and not (keep / "cells").is_dir() and \
            any((child / "cells").is_dir() for child in keep.iterdir()):
        raise RfdanError(f"--keep: {keep} holds kept grid roots itself (as --keep did before "
                         f"the tables moved inside it); --keep now names the folder above "
                         f"them: pass {keep.parent}, or move them into {keep}/cells")
    inside(keep, "cells", "--keep")
    return keep


def check_keep_folder(keep: str | Path) -> Path:
    """A keep folder rfdan may write into: laid out as this rfdan lays it, and new, empty
    or rfdan's (``claim_folder``)."""
    return claim_folder(check_layout(keep), "--keep")


def keep_cell(root: str | Path, keep: str | Path, name: str, function: Callable[..., Any],
              kwargs: dict[str, Any]) -> None:
    """Copy a finished cell to the keep folder: its files, then its manifest."""
    root, target = Path(root), kept_root(keep, root)
    where = f"--keep: cell {name}"
    inside(Path(keep), f"cells/{Path(root).name}", where)
    outputs = read_json(outputs_path(root, name), "a cell's list of outputs")
    files = {}
    for rel in [*_files(root, outputs, where), f"cells/{name}.json"]:
        data = (root / rel).read_bytes()
        atomic_write_bytes(inside(target, rel, where), data)
        files[rel] = _digest(data)
    atomic_write_json(inside(target, f"cells/{name}.kept.json", where),
                      {"format": FORMAT, "cell": cell_identity(name, function, kwargs),
                       "outputs": outputs, "files": files})


def read_manifest(folder: Path, name: str) -> dict[str, Any] | None:
    """A kept cell's manifest, its form checked; None where the cell was not kept."""
    path = inside(folder, f"cells/{name}.kept.json", "--keep")
    if not path.exists():
        if inside(folder, f"cells/{name}.json", "--keep").exists():
            raise RfdanError(f"{folder / 'cells' / name}.json: kept without its manifest "
                             f"({path.name}): copied halfway, or kept by an rfdan before "
                             f"manifests; delete it to run the cell again")
        return None
    manifest = read_json(path, "a kept cell's manifest")
    files = manifest.get("files") if isinstance(manifest, dict) else None
    if not isinstance(manifest, dict) or manifest.get("format") != FORMAT or \
            not isinstance(manifest.get("cell"), dict) or \
            not isinstance(manifest.get("outputs"), list) or not isinstance(files, dict) or \
            not all(isinstance(d, str) for d in files.values()) or \
            f"cells/{name}.json" not in files:
        raise RfdanError(f"{path}: not a kept cell's manifest of format {FORMAT} (format, "
                         "cell, outputs, files: the result's among them); delete the cell "
                         "to run it again")
    return manifest


def check_identity(manifest: dict[str, Any], path: Path, name: str,
                   function: Callable[..., Any], kwargs: dict[str, Any]) -> None:
    """Refuse a kept cell that is not the one asked for, naming the key that differs."""
    found = _difference(manifest["cell"], cell_identity(name, function, kwargs))
    if found:
        key, kept, ours = found
        raise RfdanError(f"{path}: kept from a cell with {key} = {brief(kept, 60)}, this one "
                         f"asks for {brief(ours, 60)} (a keep folder holds one budget's, "
                         "agent's and rule's cells: choose another --keep)")


def verified_files(folder: Path, manifest: dict[str, Any], path: Path) -> dict[str, bytes]:
    """Every file a manifest lists, read and checked against its digest."""
    contents = {}
    for rel, digest in manifest["files"].items():
        source = inside(folder, rel, str(path))
        if not source.is_file():
            raise RfdanError(f"{path}: lists {rel}, which is not in {folder}")
        data = source.read_bytes()
        if _digest(data) != digest:
            raise RfdanError(f"{path}: {rel} is not the file that was kept (its SHA-256 "
                             "differs); restore it from the commit, or delete the cell")
        contents[rel] = data
    for rel in manifest["outputs"]:
        inside(folder, rel, str(path))
    return contents


@dataclasses.dataclass(frozen=True)
class Restore:
    """A kept cell checked and read, ready to be written into its root."""
    files: dict[Path, bytes]  # the result's last: the mark that the cell is done
    outputs: tuple[Path, list[str]]
    folders: tuple[Path, ...]  # the run folders restored: rfdan's, so marked (claim_folder)

    def write(self) -> None:
        *others, result = self.files.items()
        for target, data in others:
            atomic_write_bytes(target, data)
        for folder in self.folders:
            mark_folder(folder)
        atomic_write_json(*self.outputs)
        atomic_write_bytes(*result)


def checked_restore(root: str | Path, keep: str | Path, name: str,
                    function: Callable[..., Any], kwargs: dict[str, Any]) -> Restore | None:
    """A kept cell, every check passed and nothing written yet (a grid checks all its
    cells before it restores one); None if it was not kept."""
    root, source = Path(root), kept_root(keep, root)
    inside(Path(keep), f"cells/{root.name}", "--keep")
    manifest = read_manifest(source, name)
    if manifest is None:
        return None
    path = manifest_path(source, name)
    check_identity(manifest, path, name, function, kwargs)
    contents = verified_files(source, manifest, path)
    result = f"cells/{name}.json"
    order = [rel for rel in contents if rel != result] + [result]
    where = f"{path}: restoring into {root}"
    folders = tuple(inside(root, rel, where) for rel in manifest["outputs"]
                    if any(f.startswith(f"{rel}/") for f in contents))
    return Restore({inside(root, rel, where): contents[rel] for rel in order},
                   (inside(root, f"cells/{name}.outputs.json", where), manifest["outputs"]),
                   folders)


TABLE_FILES = ("table.md", "results.json")  # and every .png beside them


def keep_tables(tables: list[Path], out: str | Path, keep: str | Path,
                replace: bool = True) -> list[Path]:
    """A finished target's tables from its ``out`` folder into the keep folder
    (``KEEP/`` plus the table's folder under ``out``); returns the files written.
    ``replace=False`` (an invocation that ran none of the target's cells) leaves a table
    already kept: it says what the invocation that ran the cells cost, this one cannot."""
    written = []
    for table in tables:
        folder = Path(table).parent
        rel = folder.relative_to(out).as_posix()
        target = inside(Path(keep), rel, "--keep")
        if not replace and (target / Path(table).name).is_file():
            continue
        for path in sorted(folder.iterdir()):
            if path.is_file() and (path.name in TABLE_FILES or path.suffix == ".png"):
                written.append(atomic_write_bytes(inside(Path(keep), f"{rel}/{path.name}",
                                                         "--keep"), path.read_bytes()))
    return written
