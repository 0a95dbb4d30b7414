"""The act-observe-predict loop: one controller over a batch of episodes.

Paper section 3.1 (the per-step order of the POMDP: the agent takes an action ``a_t``, the
receiver observes ``z`` in the chosen window, the agent reports ``y_hat_t``). The
environment does not depend on the actions, so the batch is rendered up front
(``rfdan/world/sim.py``) and the loop only reads from it through the chosen windows.

The controller is told the batch's :class:`~rfdan.world.spec.Geometry` (bands, steps, window,
classes) and nothing else: what it learns of the signals it learns by looking. Scoring is
the caller's (``rfdan/control/evaluate.py``; the trainer scores with its rewards).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rfdan.control.controllers import Controller
from rfdan.limits import check_fits
from rfdan.world.multiclass import score_table
from rfdan.world.sim import EpisodeBatch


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
    classes = batch.spec.n_classes if batch.classes is not None else 0
    check_fits(4.0 * n * steps * (bands * (1 + classes) + 2),
               f"predictions of {n:,} episodes ({steps:,} steps x {bands:,} bands)")
    controller.reset(batch.spec.geometry, n, rng)
    actions = np.empty((n, steps), dtype=np.int64)
    predictions = np.empty((n, steps, bands), dtype=np.float32)
    values = None
    classes = batch.spec.n_classes if batch.classes is not None else 0
    if classes:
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
