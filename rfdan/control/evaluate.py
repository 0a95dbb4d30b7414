"""The evaluation harness: run any controller over episodes of a spec and score it.

Paper section 3.1 (the per-step order: act, observe, predict, score) and section 3.2.2
(the IoU metrics). Episodes are drawn in chunks, each chunk is run through the
act-observe-predict loop (``rfdan/control/rollout.py``) and scored here.

Seeding: the run seed gives two independent generators, one for the environment and one
for the controller, so every controller evaluated with the same seed sees the same
episodes.
"""
from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rfdan.control.controllers import Controller
from rfdan.control.rollout import Rollout, rollout
from rfdan.control.search import first_detections, search_summary
from rfdan.errors import RfdanError
from rfdan.limits import check_fits
from rfdan.world import metrics
from rfdan.world.ceiling import ceiling_iou
from rfdan.world.episode_set import EpisodeSet
from rfdan.world.sim import EpisodeBatch
from rfdan.world.sources import Source, cover_of, sample_source
from rfdan.world.spec import CLASS_NAMES
from rfdan.world.streams import generators

CHUNK = 1024  # episodes rendered and run together; bounds memory on long evaluations


@dataclass
class EvalResult:
    """Scores of one evaluation, averaged over episodes."""

    controller: str
    spec: str
    episodes: int
    seed: int
    block: int
    late_from: int
    per_step_iou: np.ndarray          # (steps,) mean instantaneous IoU
    block_iou: np.ndarray             # (steps,) mean block IoU
    cumulative_curve: np.ndarray      # (steps,) mean cumulative IoU up to each step
    episode_cumulative: np.ndarray    # (episodes,) each episode's cumulative IoU
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def cumulative_iou(self) -> float:
        return float(self.episode_cumulative.mean())

    @property
    def cumulative_iou_sem(self) -> float:
        n = len(self.episode_cumulative)
        return float(self.episode_cumulative.std(ddof=1) / np.sqrt(n)) if n > 1 else 0.0

    @property
    def block_iou_late(self) -> float:
        return float(self.block_iou[self.late_from:].mean())

    def to_json(self) -> dict[str, Any]:
        return {
            "controller": self.controller, "spec": self.spec, "episodes": self.episodes,
            "seed": self.seed, "block": self.block,
            "per_step_iou": [float(x) for x in self.per_step_iou],
            "block_iou": [float(x) for x in self.block_iou],
            "cumulative_iou": self.cumulative_iou,
            "cumulative_iou_sem": self.cumulative_iou_sem,
            "cumulative_iou_per_step": [float(x) for x in self.cumulative_curve],
            "late_from": self.late_from, "block_iou_late": self.block_iou_late,
            **self.extra,
        }

    def table(self, every: int = 10) -> str:
        steps = len(self.block_iou)
        rows = sorted(set(range(0, steps, every)) | {steps - 1})
        assumes = f" assuming spec {self.extra['assume_spec']}" if "assume_spec" in self.extra else ""
        lines = [f"controller {self.controller}{assumes} on spec {self.spec} "
                 f"({self.episodes} episodes, seed {self.seed}, block {self.block})",
                 f"{'step':>5}  {'instant IoU':>11}  {'block IoU':>9}  {'cumulative IoU':>14}"]
        for t in rows:
            lines.append(f"{t:>5}  {self.per_step_iou[t]:>11.3f}  {self.block_iou[t]:>9.3f}  "
                         f"{self.cumulative_curve[t]:>14.3f}")
        lines.append(f"cumulative IoU over the episode: {self.cumulative_iou:.3f} "
                     f"+- {self.cumulative_iou_sem:.3f} (mean +- s.e. over {self.episodes} episodes)")
        lines.append(f"block IoU over steps {self.late_from}..{steps - 1}: {self.block_iou_late:.3f}")
        if "last_block_iou" in self.extra:
            lines.append(f"IoU pooled over the last {self.extra['last_block_steps']} steps: "
                         f"{self.extra['last_block_iou']:.3f}")
        if "band_coverage" in self.extra:
            lines.append(f"bands looked at, at least once per episode: "
                         f"{self.extra['band_coverage']:.0%}")
        search = self.extra.get("search")
        if search and search["signals_found"] is not None:
            split = ", ".join(f"{k}: {v['cumulative_iou']:.3f} ({v['episodes']})"
                              for k, v in search["by_signals"].items())
            mean = search["first_detection_mean"]
            when = f"first seen at step {mean:.1f} on average" if mean is not None else "none"
            lines.append(f"signals found: {search['signals_found']:.0%} of "
                         f"{search['signals_present']}, {when}; cumulative IoU by signals "
                         f"in the episode (episodes): {split}")
        if "class_cumulative_iou" in self.extra:
            lines.insert(1, "(multi-class: a predicted signal counts only with its class right)")
            per = ", ".join(f"{k} {v:.3f}" for k, v in self.extra["class_cumulative_iou"].items())
            lines.append(f"objectness IoU {self.extra['objectness_cumulative_iou']:.3f}; "
                         f"IoU per class: {per}")
        return "\n".join(lines)


def score(batch: EpisodeBatch, result: Rollout, block: int,
          last_block: int = 0) -> dict[str, np.ndarray]:
    """Per-episode IoU curves of a rollout: each ``(n, steps)`` (coverage: ``(n,)``).
    ``last_block`` > 0 adds ``"last_block"`` ``(n,)``: one IoU per episode over its last
    ``last_block`` steps, every position pooled (section 3.2.2's block IoU, "cumulative
    IoU over the last N steps"), which is not the mean of the ``block``-step curve there."""
    truth, pred = batch.state, result.predictions
    if batch.classes is not None:  # a hit needs the right class (rfdan/world/multiclass.py)
        assert result.class_predictions is not None  # a multi-class rollout predicts classes
        inter, union = metrics.class_intersection_union(batch.classes, pred,
                                                        result.class_predictions)
        curves = metrics.iou_curves(inter, union, block)
        curves["objectness"] = metrics.cumulative_iou(truth, pred)[:, -1]
        curves["per_class"] = metrics.per_class_cumulative_iou(batch.classes, pred,
                                                       result.class_predictions)
    else:
        curves = {"instant": metrics.instantaneous_iou(truth, pred),
                  "block": metrics.block_iou(truth, pred, block),
                  "cumulative": metrics.cumulative_iou(truth, pred)}
        if last_block:
            inter, union = metrics.intersection_union(truth, pred)
    if last_block:
        curves["last_block"] = metrics.iou_ratio(inter[:, -last_block:].sum(-1),
                                                 union[:, -last_block:].sum(-1))
    curves["coverage"] = metrics.band_coverage(result.actions, batch.spec.bands,
                                               batch.spec.receiver_bands)
    return curves


def _chunks(source: Source, fixed: EpisodeSet | None, episodes: int,
            env_rng: np.random.Generator, backend: str) -> Iterator[EpisodeBatch]:
    """The episodes an evaluation scores, ``CHUNK`` at a time, every draw from ``env_rng``."""
    for lo in range(0, episodes, CHUNK):
        hi = min(lo + CHUNK, episodes)
        yield (fixed.take(lo, hi, env_rng) if fixed is not None else
               sample_source(source, hi - lo, env_rng, backend=backend))


def ceiling_score(source: Source, episodes: int = 100, seed: int = 0) -> float:
    """The world's ceiling (``rfdan/world/ceiling.py``) on the very episodes
    :func:`evaluate` scores with this ``seed``: the mean cumulative IoU of an oracle that
    has seen every band before and looks at the best window now."""
    fixed = source if isinstance(source, EpisodeSet) else None
    spec = cover_of(source)
    scores = [ceiling_iou(batch.classes if batch.classes is not None else batch.state,
                          spec.receiver_bands)
              for batch in _chunks(source, fixed, episodes, generators(seed, 2)[0], "numba")]
    return float(np.concatenate(scores).mean())


def evaluate(controller: Controller, source: Source, episodes: int = 100, seed: int = 0,
             block: int = 5, late_from: int | None = None, label: str | None = None,
             progress: Callable[[int], None] | None = None,
             backend: str = "numba", last_block: int = 0) -> EvalResult:
    """Evaluate ``controller`` on ``episodes`` fresh episodes of a spec or a pool, or on
    the first ``episodes`` of an episode set, each once (``rfdan/world/episode_set.py``).

    ``late_from`` (default 40% of the episode) is the first step of the "late" block-IoU
    average that the figures in the docs quote. ``progress`` is called with the number
    of episodes finished in each chunk. ``backend`` picks the simulator's kernels or
    their numpy twins (for benchmarks). ``last_block`` > 0 also reports the IoU pooled
    over each episode's last ``last_block`` steps (:func:`score`), averaged over episodes.
    """
    if episodes < 1:
        raise RfdanError(f"--episodes: must be at least 1, got {episodes}")
    if block < 1:
        raise RfdanError(f"--block: must be at least 1, got {block}")
    spec = cover_of(source)
    if not 0 <= last_block <= spec.steps:
        raise RfdanError(f"last_block: must lie in 0..{spec.steps}, got {last_block}")
    late_from = int(0.4 * spec.steps) if late_from is None else late_from
    if not 0 <= late_from < spec.steps:
        raise RfdanError(f"--late-from: must lie in 0..{spec.steps - 1}, got {late_from}")
    fixed = source if isinstance(source, EpisodeSet) else None  # each episode once, in order
    if fixed is not None and episodes > fixed.n:
        raise RfdanError(f"--episodes: {fixed.name} holds {fixed.n} episodes; "
                         f"cannot evaluate on {episodes}")
    # Refused before anything is allocated: a chunk's episodes (state and detections, a
    # byte a cell each, world/sim.py) and its predictions (float32, rollout.py), and each
    # episode's scores kept to the end.
    chunk, classes = min(CHUNK, episodes), spec.n_classes or 0
    check_fits(chunk * spec.steps * (3.0 * spec.bands + 4.0 * (spec.bands * (1 + classes) + 2))
               + 8.0 * 4 * episodes,
               f"--episodes: evaluating {episodes:,} episodes of {spec.steps:,} steps x "
               f"{spec.bands:,} bands")
    env_rng, ctrl_rng = generators(seed, 2)
    sums = {k: np.zeros(spec.steps) for k in ("instant", "block", "cumulative")}
    finals, objectness, per_class, coverage, last = [], [], [], [], []
    signals, firsts = [], []  # the search diagnostics (rfdan/control/search.py)
    for batch in _chunks(source, fixed, episodes, env_rng, backend):
        played = rollout(controller, batch, ctrl_rng)
        curves = score(batch, played, block, last_block)
        signals.append(batch.params.count)
        firsts.append(first_detections(batch, played.actions))
        if last_block:
            last.append(curves["last_block"])
        for key in sums:
            sums[key] += curves[key].sum(axis=0)
        finals.append(curves["cumulative"][:, -1])
        coverage.append(curves["coverage"])
        if "objectness" in curves:
            objectness.append(curves["objectness"])
            per_class.append(curves["per_class"])
        if progress is not None:
            progress(batch.n)
    extra: dict[str, Any] = {"band_coverage": float(np.concatenate(coverage).mean())}
    slots = max(f.shape[1] for f in firsts)  # a chunk's pair slots: its specs' most pairs
    extra["search"] = search_summary(
        np.concatenate(signals), np.concatenate([np.pad(f, ((0, 0), (0, slots - f.shape[1])),
                                                        constant_values=-1) for f in firsts]),
        np.concatenate(coverage), np.concatenate(finals))
    if last:
        extra["last_block_steps"] = last_block
        extra["last_block_iou"] = float(np.concatenate(last).mean())
    if objectness:
        extra["objectness_cumulative_iou"] = float(np.concatenate(objectness).mean())
        extra["class_cumulative_iou"] = dict(zip(
            CLASS_NAMES, (float(x) for x in np.concatenate(per_class).mean(axis=0))))
    assumed = getattr(controller, "assume_spec", None)  # the estimating controllers'
    if assumed is not None:
        extra["assume_spec"] = assumed.name
    return EvalResult(
        controller=label or controller.name, spec=spec.name, episodes=episodes, seed=seed,
        block=block, late_from=late_from, per_step_iou=sums["instant"] / episodes,
        block_iou=sums["block"] / episodes, cumulative_curve=sums["cumulative"] / episodes,
        episode_cumulative=np.concatenate(finals),
        extra=extra)
