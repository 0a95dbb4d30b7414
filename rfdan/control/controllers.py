"""The batched controller interface, the persistent-state predictor, the Random and
Scan baselines, and the epsilon-greedy wrapper that explores around any controller.

Paper section 3.1 (the per-step loop) and section 4.1 (Random, Scan). A controller drives
``n`` episodes side by side. At every step ``t`` the harness (``rfdan/control/evaluate.py``) calls,
in the order of section 3.1:

1. ``act(t)`` -> ``(n,)`` actions, each the lowest band of the receiver's window;
2. the environment reports what the receiver sees there (``sampled``, ``observed``);
3. ``observe(t, actions, sampled, observed)`` -> ``(n, bands)`` float32: the
   controller's prediction, the probability that each band is on at step ``t``;
4. the harness scores the prediction against the full state.

Hand-coded controllers here and trained networks later share this interface, so one
harness, one JSON format and one ``rfdan show`` serve them all. ``reset`` tells a
controller the :class:`~rfdan.world.spec.Geometry` (bands, steps, window, classes) and nothing
of the signals; the hierarchy is one level deep, and shared behaviour (the persistent
state) is a part a controller holds, not a parent class.
"""
from __future__ import annotations

import numpy as np

from rfdan.world.spec import Geometry


class Controller:
    """Base class: the interface every controller implements (one level deep)."""

    name = "controller"

    def reset(self, geometry: Geometry, n: int, rng: np.random.Generator) -> None:
        """Start ``n`` fresh episodes; ``rng`` is the controller's own stream."""
        self.geometry, self.n, self.rng = geometry, n, rng

    def act(self, t: int) -> np.ndarray:
        """Actions for step ``t``: ``(n,)`` int64 in ``0..geometry.n_actions-1``."""
        raise NotImplementedError

    def observe(self, t: int, actions: np.ndarray, sampled: np.ndarray,
                observed: np.ndarray) -> np.ndarray:
        """Take step ``t``'s observation; return the prediction ``(n, bands)`` float32."""
        raise NotImplementedError

    def action_values(self) -> np.ndarray | None:
        """The values behind the last ``act`` call, ``(n, actions)``, if the controller has any."""
        return None

    def observe_reports(self, t: int, sampled: np.ndarray, scores: np.ndarray) -> None:
        """Multi-class world only, just before ``observe``: the classifier's score vectors
        ``(n, bands, C)`` at the sampled bands (0 elsewhere, and where nothing is there)."""

    def class_probabilities(self) -> np.ndarray | None:
        """Multi-class world: P(class | a signal is there), ``(n, bands, C)``; None = no idea."""
        return None

    def describe(self, e: int) -> str:
        """What the controller believes about episode ``e`` now (for ``rfdan show``)."""
        return ""


class PersistentState:
    """Section 4.1's predictor: each band keeps its last observed value; unseen bands are
    off. In the multi-class world it keeps each band's last score vector the same way."""

    def __init__(self, n: int, bands: int, classes: int = 0):
        self.memory = np.zeros((n, bands), dtype=np.float32)           # (n, bands)
        self.last_scores = np.zeros((n, bands, classes), np.float32)   # (n, bands, C)

    def update(self, sampled: np.ndarray, observed: np.ndarray) -> np.ndarray:
        self.memory[sampled] = observed[sampled]
        return self.memory.copy()

    def update_scores(self, sampled: np.ndarray, scores: np.ndarray) -> None:
        np.copyto(self.last_scores, scores, where=sampled[..., None])

    def class_probabilities(self) -> np.ndarray:
        total = self.last_scores.sum(axis=2, keepdims=True)
        uniform = np.float32(1.0 / max(1, self.last_scores.shape[2]))
        return np.where(total > 0, self.last_scores / np.maximum(total, 1e-12), uniform)


class RandomController(Controller):
    """Random: a uniformly random window every step, persistent-state prediction."""

    name = "random"

    def reset(self, geometry: Geometry, n: int, rng: np.random.Generator) -> None:
        super().reset(geometry, n, rng)
        self.persistent = PersistentState(n, geometry.bands, geometry.n_classes)

    def act(self, t: int) -> np.ndarray:
        return self.rng.integers(0, self.geometry.n_actions, size=self.n, dtype=np.int64)

    def observe(self, t: int, actions: np.ndarray, sampled: np.ndarray,
                observed: np.ndarray) -> np.ndarray:
        return self.persistent.update(sampled, observed)

    def observe_reports(self, t: int, sampled: np.ndarray, scores: np.ndarray) -> None:
        self.persistent.update_scores(sampled, scores)

    def class_probabilities(self) -> np.ndarray:
        return self.persistent.class_probabilities()


def scan_windows(bands: int, receiver_bands: int) -> np.ndarray:
    """The windows a sequential scan visits in turn: 0, k, 2k, ... (the last one clipped)."""
    starts = np.arange(0, bands, receiver_bands)
    return np.minimum(starts, bands - receiver_bands).astype(np.int64)


class ScanController(Controller):
    """Scan: sweeps the spectrum in order from band 0, persistent-state prediction."""

    name = "scan"

    def reset(self, geometry: Geometry, n: int, rng: np.random.Generator) -> None:
        super().reset(geometry, n, rng)
        self.persistent = PersistentState(n, geometry.bands, geometry.n_classes)
        self.windows = scan_windows(geometry.bands, geometry.receiver_bands)

    def act(self, t: int) -> np.ndarray:
        return np.full(self.n, self.windows[t % len(self.windows)], dtype=np.int64)

    def observe(self, t: int, actions: np.ndarray, sampled: np.ndarray,
                observed: np.ndarray) -> np.ndarray:
        return self.persistent.update(sampled, observed)

    def observe_reports(self, t: int, sampled: np.ndarray, scores: np.ndarray) -> None:
        self.persistent.update_scores(sampled, scores)

    def class_probabilities(self) -> np.ndarray:
        return self.persistent.class_probabilities()


class BorrowedLooks(Controller):
    """Looks where ``looker`` looks and predicts what ``predictor`` predicts from those looks.

    A diagnostic that splits a DAN's score into its two halves: ``--looks scan`` with a
    trained model keeps its M (the prediction) and replaces its Q (the choice of looks) by
    scan's. If the model scores better with its own looks, its Q adds to what M can do.
    Both controllers see every observation; only ``looker`` is asked to act.
    """

    def __init__(self, looker: Controller, predictor: Controller):
        self.looker, self.predictor = looker, predictor
        self.name = f"{predictor.name} with the looks of {looker.name}"

    def reset(self, geometry: Geometry, n: int, rng: np.random.Generator) -> None:
        super().reset(geometry, n, rng)
        # The looker draws from the run's stream, as it would alone; the predictor gets
        # its own child stream.
        self.looker.reset(geometry, n, rng)
        self.predictor.reset(geometry, n, rng.spawn(1)[0])

    def act(self, t: int) -> np.ndarray:
        return self.looker.act(t)

    def observe(self, t: int, actions: np.ndarray, sampled: np.ndarray,
                observed: np.ndarray) -> np.ndarray:
        self.looker.observe(t, actions, sampled, observed)
        return self.predictor.observe(t, actions, sampled, observed)

    def observe_reports(self, t: int, sampled: np.ndarray, scores: np.ndarray) -> None:
        self.looker.observe_reports(t, sampled, scores)
        self.predictor.observe_reports(t, sampled, scores)

    def class_probabilities(self) -> np.ndarray | None:
        return self.predictor.class_probabilities()


class EpsilonGreedy(Controller):
    """Wraps a controller: with probability ``epsilon`` a uniformly random action instead."""

    def __init__(self, inner: Controller, epsilon: float):
        self.inner, self.epsilon, self.name = inner, epsilon, inner.name

    def reset(self, geometry: Geometry, n: int, rng: np.random.Generator) -> None:
        super().reset(geometry, n, rng)
        self.inner.reset(geometry, n, rng)

    def act(self, t: int) -> np.ndarray:
        actions = self.inner.act(t)
        explore = self.rng.random(self.n) < self.epsilon
        random_actions = self.rng.integers(0, self.geometry.n_actions, size=self.n)
        return np.where(explore, random_actions, actions).astype(np.int64)

    def observe(self, t, actions, sampled, observed):
        return self.inner.observe(t, actions, sampled, observed)

    def observe_reports(self, t, sampled, scores):
        self.inner.observe_reports(t, sampled, scores)

    def class_probabilities(self):
        return self.inner.class_probabilities()
