"""The evaluation harness: run any controller over episodes of a spec and score it.

Paper section 3.1 (the per-step order: act, observe, predict, score) and section 3.2.2
(the IoU metrics). The environment does not depend on the actions, so each chunk of
episodes is rendered up front (``rfdan/sim.py``) and the controller then looks at it one
step at a time through its chosen actions.

Seeding: the run seed gives two independent generators, one for the environment and one
for the controller, so every controller evaluated with the same seed sees the same
episodes.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from rfdan import metrics
from rfdan.controllers import BorrowedLooks, Controller, RandomController, ScanController
from rfdan.expert import EliminationController, ExpertController, ScanAndDwellController
from rfdan.pool import Source, geometry_of, sample_source
from rfdan.sim import EpisodeBatch, generators
from rfdan.spec import RfdanError, Spec

CHUNK = 1024  # episodes rendered and run together; bounds memory on long evaluations

HAND_CODED = {"random": RandomController, "scan": ScanController}
ESTIMATING = {"scan-and-dwell": ScanAndDwellController, "expert": ExpertController}


def controller_names() -> list[str]:
    return [*HAND_CODED, *ESTIMATING]


def make_controller(name: str, assume_spec: Spec | None = None, looks: str | None = None,
                    option: str = "--controller") -> Controller:
    """A controller by name; unknown names raise :class:`RfdanError`.

    ``assume_spec`` is the spec the estimating controllers (Scan-and-Dwell, Expert) assume;
    by default they assume the spec they are evaluated on. A path to a ``model.pt`` loads a
    trained DAN agent. ``looks`` names a second controller whose looks replace the first
    one's (:class:`~rfdan.controllers.BorrowedLooks`, a diagnostic).
    """
    if looks is not None:
        return BorrowedLooks(make_controller(looks, assume_spec, option="--looks"),
                             make_controller(name, assume_spec, option=option))
    if name in HAND_CODED:
        return HAND_CODED[name]()
    if name in ESTIMATING:
        return ESTIMATING[name](assume_spec)
    if name.endswith(".pt") or Path(name).is_file():
        from rfdan.agent import load_agent  # torch loads only when a trained agent is asked for
        return load_agent(name)
    raise RfdanError(f"{option}: unknown controller {name!r} "
                     f"(choose from {', '.join(controller_names())}, or a trained model.pt)")


@dataclass
class Rollout:
    """What a controller did on a batch: its actions and its predictions."""

    actions: np.ndarray      # (n, steps) int64
    predictions: np.ndarray  # (n, steps, bands) float32, P(band on at step t)
    values: np.ndarray | None = None  # (n, steps, actions): Q of each action, trained agents
    class_predictions: np.ndarray | None = None  # (n, steps, bands, C): multi-class world


def rollout(controller: Controller, batch: EpisodeBatch, rng: np.random.Generator) -> Rollout:
    """Run ``controller`` over every episode of ``batch`` in the order of section 3.1."""
    n, steps, bands = batch.state.shape
    controller.reset(batch.spec, n, rng)
    actions = np.empty((n, steps), dtype=np.int64)
    predictions = np.empty((n, steps, bands), dtype=np.float32)
    values = None
    classes = batch.spec.n_classes if batch.classes is not None else 0
    if classes:
        from rfdan.multiclass import score_table
        table = score_table(batch.spec)
        class_predictions = np.empty((n, steps, bands, classes), np.float32)
    for t in range(steps):
        actions[:, t] = controller.act(t)                                   # 1. act
        q = controller.action_values()
        if q is not None:
            values = np.empty((n, steps, q.shape[1]), np.float32) if values is None else values
            values[:, t] = q
        sampled, observed = batch.observe(t, actions[:, t])                 # 2. observe
        if classes:
            controller.observe_reports(t, sampled, table[batch.observe_reports(t, sampled)])
        predictions[:, t] = controller.observe(t, actions[:, t], sampled, observed)  # 3. predict
        if classes:
            p = controller.class_probabilities()
            class_predictions[:, t] = 1.0 / classes if p is None else p
    return Rollout(actions, predictions, values,                            # 4. scored by caller
                   class_predictions if classes else None)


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
        if "band_coverage" in self.extra:
            lines.append(f"bands looked at, at least once per episode: "
                         f"{self.extra['band_coverage']:.0%}")
        if "class_cumulative_iou" in self.extra:
            lines.insert(1, "(multi-class: a predicted signal counts only with its class right)")
            per = ", ".join(f"{k} {v:.3f}" for k, v in self.extra["class_cumulative_iou"].items())
            lines.append(f"objectness IoU {self.extra['objectness_cumulative_iou']:.3f}; "
                         f"IoU per class: {per}")
        return "\n".join(lines)


def score(batch: EpisodeBatch, result: Rollout, block: int) -> dict[str, np.ndarray]:
    """Per-episode IoU curves of a rollout: each ``(n, steps)`` (coverage: ``(n,)``)."""
    truth, pred = batch.state, result.predictions
    if batch.classes is not None:  # a hit needs the right class (rfdan/multiclass.py)
        from rfdan.multiclass import class_intersection_union, per_class_cumulative_iou
        curves = metrics.iou_curves(*class_intersection_union(
            batch.classes, pred, result.class_predictions), block)
        curves["objectness"] = metrics.cumulative_iou(truth, pred)[:, -1]
        curves["per_class"] = per_class_cumulative_iou(batch.classes, pred,
                                                       result.class_predictions)
    else:
        curves = {"instant": metrics.instantaneous_iou(truth, pred),
                  "block": metrics.block_iou(truth, pred, block),
                  "cumulative": metrics.cumulative_iou(truth, pred)}
    curves["coverage"] = metrics.band_coverage(result.actions, batch.spec.bands,
                                               batch.spec.receiver_bands)
    return curves


def evaluate(controller: Controller, source: Source, episodes: int = 100, seed: int = 0,
             block: int = 5, late_from: int | None = None, label: str | None = None,
             progress: Callable[[int], None] | None = None,
             backend: str = "numba") -> EvalResult:
    """Evaluate ``controller`` on ``episodes`` fresh episodes of a spec or a pool.

    ``late_from`` (default 40% of the episode) is the first step of the "late" block-IoU
    average that the figures in the docs quote. ``progress`` is called with the number
    of episodes finished in each chunk. ``backend`` picks the simulator's kernels or
    their numpy twins (for benchmarks).
    """
    if episodes < 1:
        raise RfdanError(f"--episodes: must be at least 1, got {episodes}")
    if block < 1:
        raise RfdanError(f"--block: must be at least 1, got {block}")
    spec = geometry_of(source)
    late_from = int(0.4 * spec.steps) if late_from is None else late_from
    if not 0 <= late_from < spec.steps:
        raise RfdanError(f"--late-from: must lie in 0..{spec.steps - 1}, got {late_from}")
    env_rng, ctrl_rng = generators(seed, 2)
    sums = {k: np.zeros(spec.steps) for k in ("instant", "block", "cumulative")}
    finals, objectness, per_class, coverage = [], [], [], []
    for lo in range(0, episodes, CHUNK):
        batch = sample_source(source, min(CHUNK, episodes - lo), env_rng, backend=backend)
        curves = score(batch, rollout(controller, batch, ctrl_rng), block)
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
    if objectness:
        from rfdan.spec import CLASS_NAMES
        extra["objectness_cumulative_iou"] = float(np.concatenate(objectness).mean())
        extra["class_cumulative_iou"] = dict(zip(
            CLASS_NAMES, (float(x) for x in np.concatenate(per_class).mean(axis=0))))
    if isinstance(controller, EliminationController):
        extra["assume_spec"] = (controller.assume_spec or spec).name
    return EvalResult(
        controller=label or controller.name, spec=spec.name, episodes=episodes, seed=seed,
        block=block, late_from=late_from, per_step_iou=sums["instant"] / episodes,
        block_iou=sums["block"] / episodes, cumulative_curve=sums["cumulative"] / episodes,
        episode_cumulative=np.concatenate(finals),
        extra=extra)
