"""A target's kept cells, read back: results, training runs, flattening and cost.

Not a paper concept. What ``rfdan kept-report`` reads of one grid root kept under
``--keep DIR`` (``rfdan/grid/kept.py``), checked as a restore checks it: each finished cell's result, its training runs'
``done.json`` and curves, whether each run had flattened (``flattening.py``), and
:func:`score`, a row's ``mean ± sd`` with the seeds finished and the runs not yet flat.
Each artefact's section of the kept report (``table2.kept_section``, ...) builds on these.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

from rfdan.atomic import read_json
from rfdan.dan.curves import read_curve
from rfdan.errors import RfdanError, brief
from rfdan.experiments.flattening import flattening, is_flat
from rfdan.experiments.report import summarise
from rfdan.grid.cells import Cell
from rfdan.grid.kept import (
    check_identity,
    inside,
    kept_root,
    manifest_path,
    read_manifest,
    verified_files,
)


class KeptTarget:
    """One grid root's kept cells (``KEEP/cells/ROOT``): results, runs, flattening and cost.

    Each cell's manifest is checked as a restore checks it (``rfdan/grid/kept.py``): the
    cell it records must be ``cells``' (another budget's or agent's is refused in one
    line), every file must match its digest, no path may leave the folder."""

    def __init__(self, keep: Path, root: str, cells: list[Cell]):
        self.folder, self.names = kept_root(keep, root), [c.name for c in cells]
        self.results: dict[str, dict[str, Any]] = {}
        self.runs: dict[str, list[dict[str, Any]]] = {}  # cell -> its training runs
        listed: dict[str, list[str]] = {}
        owner: dict[str, str] = {}  # run -> the one cell it is counted in
        for cell in cells:
            name = cell.name
            manifest = read_manifest(self.folder, name) if self.folder.is_dir() else None
            if manifest is None:
                continue
            path = manifest_path(self.folder, name)
            check_identity(manifest, path, name, cell.function, cell.kwargs)
            verified_files(self.folder, manifest, path)
            result = read_json(self.folder / "cells" / f"{name}.json", "a kept cell's result")
            if not isinstance(result, dict):
                raise RfdanError(f"{self.folder / 'cells' / name}.json: a kept cell's result "
                                 f"is a JSON object, not {brief(result, 40)}")
            self.results[name] = result
            listed[name] = [rel for rel in manifest["outputs"] if rel.startswith("runs/")]
            for rel in listed[name]:
                # A later cell also lists the runs it started from (Figure 8's lab
                # model): a run counts once, in its own cell where there is one.
                if rel not in owner or rel == f"runs/{name}":
                    owner[rel] = name
        for name, rels in listed.items():
            self.runs[name] = [self._run(rel) for rel in rels if owner[rel] == name]

    def _run(self, rel: str) -> dict[str, Any]:
        folder = inside(self.folder, rel, str(self.folder))
        done = read_json(folder / "done.json", "a kept run's summary")
        try:
            episodes, wall = int(done["episodes"]), float(done["wall_s"])
            cpu = None if done.get("cpu_s") is None else float(done["cpu_s"])
        except (KeyError, TypeError, ValueError, AttributeError):
            raise RfdanError(f"{folder / 'done.json'}: a kept run's summary holds numbers "
                             "episodes and wall_s (and cpu_s where recorded)") from None
        curve = read_curve(folder)
        change = flattening(curve, episodes)
        return {"name": folder.name, "episodes": episodes, "wall_s": wall, "cpu_s": cpu,
                "change": change, "curve": curve}

    @property
    def finished(self) -> int:
        return len(self.results)

    def values(self, names: list[str], key: str = "cumulative_iou") -> list[float]:
        """The figure ``key`` (cumulative IoU unless said) of each of these cells that is
        finished."""
        values = []
        for name in (n for n in names if n in self.results):
            value = self.results[name].get(key)
            if not isinstance(value, int | float) or isinstance(value, bool):
                raise RfdanError(f"{self.folder / 'cells' / name}.json: a kept cell's result "
                                 f"has no number {key} (got {brief(value, 40)})")
            values.append(float(value))
        return values

    def not_flat(self, names: list[str]) -> list[str]:
        """``seed N +0.031`` for each run of these cells that had not flattened."""
        marks = []
        for name in names:
            for run in self.runs.get(name, []):
                if not is_flat(run["change"]):
                    seed = name.rsplit("seed", 1)[-1]
                    how = "too few validations" if run["change"] is None else \
                        f"{run['change']:+.3f}"
                    marks.append(f"seed {seed} {how}")
        return marks


def score(target: KeptTarget, names: list[str], paper: float | None = None) -> str:
    """``mean ± sd`` of the finished cells, with how many where not all, the paper's
    figure, and the runs that had not flattened."""
    values = target.values(names)
    spread = summarise(values) if values else None
    text = "–" if spread is None else f"{spread['mean']:.3f}" + (
        f" ± {spread['std']:.3f}" if len(values) > 1 else "")
    if values and len(values) < len(names):
        text += f" ({len(values)} of {len(names)} seeds)"
    if paper is not None:
        text += f" (paper {paper:.2f})"
    marks = target.not_flat(names)
    return text + (f"; not flat: {', '.join(marks)}" if marks else "")


def progress_note(target: KeptTarget, names: list[str]) -> str:
    """What a row of these cells lacks so far: ``2 of 3 seeds; not flat: seed 1 +0.100``
    (empty when every seed is finished and flat)."""
    parts = []
    done = len(target.values(names))
    if done < len(names):
        parts.append(f"{done} of {len(names)} seeds")
    marks = target.not_flat(names)
    if marks:
        parts.append("not flat: " + ", ".join(marks))
    return "; ".join(parts)
