"""A target's kept cells, read back: results, training runs, flattening and cost.

Not a paper concept. What ``rfdan kept-report`` reads of one grid root kept under
``--keep DIR`` (``rfdan/grid/kept.py``): each finished cell's result, its training runs'
``done.json`` and curves, whether each run had flattened (``flattening.py``), and
:func:`score`, a row's ``mean ± sd`` with the seeds finished and the runs not yet flat.
Each artefact's section of the kept report (``table2.kept_section``, ...) builds on these.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

from rfdan.atomic import read_json
from rfdan.dan.curves import read_curve
from rfdan.experiments.flattening import flattening, is_flat
from rfdan.experiments.report import summarise


class KeptTarget:
    """One grid root's kept cells (``KEEP/ROOT``): results, runs, flattening and cost."""

    def __init__(self, keep: Path, root: str, names: list[str]):
        self.folder, self.names = keep / root, names
        self.results: dict[str, dict[str, Any]] = {}
        self.runs: dict[str, list[dict[str, Any]]] = {}  # cell -> its training runs
        listed: dict[str, list[str]] = {}
        owner: dict[str, str] = {}  # run -> the one cell it is counted in
        for name in names:
            path = self.folder / "cells" / f"{name}.json"
            if path.is_file():
                self.results[name] = read_json(path, "a kept cell's result")
                listed[name] = [rel for rel in self._outputs(name) if rel.startswith("runs/")]
                for rel in listed[name]:
                    # A later cell also lists the runs it started from (Figure 8's lab
                    # model): a run counts once, in its own cell where there is one.
                    if rel not in owner or rel == f"runs/{name}":
                        owner[rel] = name
        for name, rels in listed.items():
            self.runs[name] = [self._run(rel) for rel in rels if owner[rel] == name]

    def _outputs(self, name: str) -> list[str]:
        path = self.folder / "cells" / f"{name}.outputs.json"
        return read_json(path, "a kept cell's list of outputs") if path.is_file() else []

    def _run(self, rel: str) -> dict[str, Any]:
        folder = self.folder / rel
        done = read_json(folder / "done.json", "a kept run's summary")
        curve = read_curve(folder)
        change = flattening(curve, int(done["episodes"]))
        return {"name": folder.name, "episodes": int(done["episodes"]),
                "wall_s": float(done["wall_s"]), "cpu_s": done.get("cpu_s"), "change": change,
                "curve": curve}

    @property
    def finished(self) -> int:
        return len(self.results)

    def values(self, names: list[str]) -> list[float]:
        """The cumulative IoU of each of these cells that is finished."""
        return [self.results[n]["cumulative_iou"] for n in names if n in self.results]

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
