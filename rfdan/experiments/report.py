"""Reports: what every table and figure runner writes beside its numbers.

Not a paper concept. The spread over seeds (:func:`summarise`: mean and sample standard
deviation), markdown tables, the ``mean ± sd`` cell format, and curves drawn to PNG files
written atomically (matplotlib is an optional extra: without it no picture is drawn and
the caller says so).
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rfdan.atomic import save_png


def invocation_text(seconds: float, ran: int, read_back: int) -> str:
    """What a report says of its own cost: the wall time of this invocation counts only
    the cells it ran, so it says how many it ran and how many it read back."""
    text = f"This invocation took {seconds:.0f} s and ran {ran} cell{'s' * (ran != 1)}"
    if read_back:
        text += (f"; {read_back} cell{'s' * (read_back != 1)} finished by an earlier "
                 f"invocation {'were' if read_back != 1 else 'was'} read back (their time "
                 f"is not in that figure)")
    return text + "."


class InvocationClock:
    """Wall time and cells of one runner's invocation on a grid (:func:`invocation_text`)."""

    def __init__(self, grid: Any):
        import time
        self.grid, self.start, self._time = grid, time.perf_counter(), time.perf_counter
        self.ran0, self.read0 = len(grid.ran), len(grid.read_back)

    def text(self) -> str:
        return invocation_text(self._time() - self.start, len(self.grid.ran) - self.ran0,
                               len(self.grid.read_back) - self.read0)


def summarise(values: list[float]) -> dict[str, Any]:
    """Mean and spread (sample standard deviation; 0 for one value) over seeds."""
    a = np.asarray(values, dtype=float)
    return {"mean": float(a.mean()), "std": float(a.std(ddof=1)) if len(a) > 1 else 0.0,
            "n": len(a), "values": [float(v) for v in a]}


def mean_curve(results: Sequence[Mapping[str, Any]], key: str = "block_iou") -> list[float]:
    return [float(x) for x in np.mean([r[key] for r in results], axis=0)]


def progress_marks(curves: list[list[dict[str, float]]]) -> str:
    """Validation cumulative IoU (mean over the runs' curves) a quarter, half, three
    quarters and all of the way into training: ``0.41 → 0.52 → 0.55 → 0.56``."""
    marks = []
    for q in (0.25, 0.5, 0.75, 1.0):
        points = [c[max(0, round(q * len(c)) - 1)]["eval_cumulative_iou"] for c in curves if c]
        marks.append(f"{sum(points) / len(points):.2f}" if points else "-")
    return " → ".join(marks)


def markdown_table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def fmt(summary: Mapping[str, Any] | float) -> str:
    """``mean ± sd`` over seeds (a bare number for a deterministic row)."""
    if isinstance(summary, (int, float)):
        return f"{summary:.3f}"
    return f"{summary['mean']:.3f} ± {summary['std']:.3f}"


def seed_values(summary: Mapping[str, Any]) -> str:
    """Each seed's value: ``0.512 / 0.498 / 0.530``."""
    return " / ".join(f"{v:.3f}" for v in summary["values"])


def plot_curves(path: Path, title: str, curves: dict[str, list[float]], ylabel: str) -> bool:
    """Curves over steps to a PNG; False (and nothing written) without matplotlib."""
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return False
    fig, ax = plt.subplots(figsize=(7, 4))
    for label, ys in curves.items():
        ax.plot(np.arange(len(ys)), ys, label=label)
    ax.set_xlabel("time step")
    ax.set_ylabel(ylabel)
    ax.set_ylim(0, 1)
    ax.set_title(title)
    ax.legend(fontsize=8)
    save_png(fig, path)
    return True


