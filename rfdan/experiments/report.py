"""Reports: what every table and figure runner writes beside its numbers.

Not a paper concept. The spread over seeds (:func:`summarise`: mean and sample standard
deviation), markdown tables, the ``mean ± sd`` cell format, and curves drawn to PNG files
written atomically (matplotlib is an optional extra: without it no picture is drawn and
the caller says so).
"""
from __future__ import annotations

import io
from pathlib import Path
from typing import Any

import numpy as np

from rfdan.atomic import atomic_write_bytes


def summarise(values: list[float]) -> dict[str, float]:
    """Mean and spread (sample standard deviation; 0 for one value) over seeds."""
    a = np.asarray(values, dtype=float)
    return {"mean": float(a.mean()), "std": float(a.std(ddof=1)) if len(a) > 1 else 0.0,
            "n": len(a), "values": [float(v) for v in a]}


def mean_curve(results: list[dict[str, Any]], key: str = "block_iou") -> list[float]:
    return [float(x) for x in np.mean([r[key] for r in results], axis=0)]


def markdown_table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def fmt(summary: dict[str, float]) -> str:
    return f"{summary['mean']:.3f} ± {summary['std']:.3f}"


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


def save_png(fig: Any, path: Path) -> None:
    """A matplotlib figure to a PNG, written atomically, and closed."""
    import matplotlib.pyplot as plt  # the [plot] extra: only where a picture is drawn
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=100)
    plt.close(fig)
    atomic_write_bytes(path, buffer.getvalue())
