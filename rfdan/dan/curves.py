"""Learning curves of training runs: read them from run directories, draw them.

Not a paper concept: what lets a user see a run. A run directory (``rfdan/dan/rundir.py``)
logs its validation IoU in ``metrics.csv`` and the wall-clock time of each iteration in
``timing.csv``; :func:`read_curve` joins the two at the validated iterations, and
:func:`plot_runs` draws one or more runs in two panels, validation cumulative IoU against
episodes and against training wall time, with an optional reference: a horizontal line
(a baseline's score) or another curve against episodes (a shipped agent's ``metrics.csv``).
``rfdan plot`` calls it (:func:`draw_runs`), and every ``rfdan train`` run draws its own ``curve.png`` when it
ends, where matplotlib is installed (the ``[plot]`` extra).
"""
from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

from rfdan.atomic import save_png
from rfdan.errors import RfdanError


@dataclass(frozen=True)
class Reference:
    """What a plot is compared with: a level (``level``) or a curve against episodes."""
    label: str
    level: float | None = None
    episodes: tuple[int, ...] = ()
    iou: tuple[float, ...] = ()


def have_matplotlib() -> bool:
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        return False
    return True


def read_curve(run: Path) -> list[dict[str, float]]:
    """A run's learning curve: validation IoU against episodes and wall-clock seconds,
    one row per validated iteration (``timing.csv`` may be missing: wall time is then 0)."""
    run = Path(run)
    if not (run / "metrics.csv").is_file():
        raise RfdanError(f"{run}: not a training run (no metrics.csv)")
    rows: dict[int, dict[str, str]] = {}
    try:
        for name in ("metrics.csv", "timing.csv"):
            if not (run / name).is_file():
                continue
            with (run / name).open() as f:
                for row in csv.DictReader(f):
                    if row.get("eval_cumulative_iou"):
                        rows.setdefault(int(row["iteration"]), {}).update(row)
        return [{"episodes": int(r["episodes"]), "wall_s": float(r.get("wall_s") or 0.0),
                 "eval_cumulative_iou": float(r["eval_cumulative_iou"]),
                 "eval_block_iou_late": float(r["eval_block_iou_late"])}
                for _, r in sorted(rows.items())]
    except (KeyError, ValueError, TypeError, csv.Error, UnicodeDecodeError) as exc:
        raise RfdanError(f"{run}: its metrics.csv / timing.csv is not an rfdan run's "
                         f"({type(exc).__name__}: {str(exc)[:80]})") from None


def metrics_reference(path: Path, label: str) -> Reference:
    """A reference curve from a ``metrics.csv`` alone (a shipped agent's: no timing)."""
    with Path(path).open() as f:
        rows = [r for r in csv.DictReader(f) if r.get("eval_cumulative_iou")]
    return Reference(label, episodes=tuple(int(r["episodes"]) for r in rows),
                     iou=tuple(float(r["eval_cumulative_iou"]) for r in rows))


def resolve_reference(ref: str, run: Path) -> Reference | None:
    """``--reference``: ``none``; ``scan`` (its cumulative IoU on ``run``'s spec, 100
    episodes of ``rfdan eval``'s seed 0, which no training or validation draws); or
    ``zoo:NAME`` (a shipped agent's validation curve against episodes)."""
    if ref == "none":
        return None
    if ref == "scan":
        import yaml

        from rfdan.control.controllers import ScanController
        from rfdan.control.evaluate import evaluate
        from rfdan.world.sources import source_from_dict
        spec_file = Path(run) / "spec.yaml"
        if not spec_file.is_file():
            raise RfdanError(f"--reference: {run}: no spec.yaml to score scan on")
        source = source_from_dict(yaml.safe_load(spec_file.read_text()), str(spec_file))
        score = evaluate(ScanController(), source, episodes=100, seed=0).cumulative_iou
        return Reference(f"scan on {getattr(source, 'name', 'the spec')}: {score:.3f} "
                         f"(rfdan eval, seed 0)", level=score)
    if ref.startswith("zoo:"):
        from rfdan.dan.zoo import entry
        try:
            shipped = entry(ref)
        except RfdanError:
            raise RfdanError(f"--reference: no agent {ref!r} in rfdan's zoo (rfdan zoo lists "
                             f"them)") from None
        return metrics_reference(shipped.metrics_path, f"{ref}, its validation curve")
    raise RfdanError(f"--reference: {ref!r}: choose scan, none or zoo:NAME")


def draw_runs(runs: list[Path], out: Path, reference: str = "scan") -> Path:
    """``rfdan plot``: every run checked first, then the reference (:func:`resolve_reference`
    names it), then the picture."""
    if not have_matplotlib():
        raise RfdanError("rfdan plot: needs matplotlib (pip install 'rfdan[plot]')")
    for run in runs:
        if not read_curve(run):  # an empty or foreign metrics.csv would draw an empty chart
            raise RfdanError(f"{run}: its metrics.csv holds no validation yet (no "
                             "eval_cumulative_iou row): nothing to draw")
    return plot_runs(runs, out, resolve_reference(reference, runs[0]))


def plot_runs(runs: list[Path], out: Path, reference: Reference | None = None,
              title: str | None = None) -> Path:
    """Draw the validation curves of ``runs`` to the PNG ``out`` (written atomically)."""
    curves = {str(run): read_curve(run) for run in runs}
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    # Fixed margins, not a layout pass: every training run draws this at its end.
    fig, (by_episode, by_time) = plt.subplots(1, 2, figsize=(10, 4), sharey=True,
                                              gridspec_kw=dict(left=0.07, right=0.98,
                                                               bottom=0.12, top=0.89,
                                                               wspace=0.06))
    for name, curve in curves.items():
        label = Path(name).name or name
        by_episode.plot([r["episodes"] for r in curve],
                        [r["eval_cumulative_iou"] for r in curve], marker=".", label=label)
        by_time.plot([r["wall_s"] for r in curve],
                     [r["eval_cumulative_iou"] for r in curve], marker=".", label=label)
    if reference is not None and reference.level is not None:
        for ax in (by_episode, by_time):
            ax.axhline(reference.level, color="grey", linestyle="--", label=reference.label)
    elif reference is not None:
        by_episode.plot(reference.episodes, reference.iou, color="grey", linestyle="--",
                        label=reference.label)
    by_episode.set_xlabel("training episodes")
    by_time.set_xlabel("wall time of the run, s (validation and checkpoints included)")
    by_episode.set_ylabel("validation cumulative IoU")
    by_episode.set_ylim(0, 1)
    by_episode.legend(fontsize=7)
    by_time.legend(fontsize=7)
    fig.suptitle(title or "learning curves")
    save_png(fig, Path(out), tight=False)
    return Path(out)
