"""Deployment: a controller in the field, and what a receiver keeps of it.

Paper section 3.3.1, step (i) ("deploy a controller in the field") and section 4.3. The
loop of experience feedback by field spec estimation is: (i) deploy (this file), (ii)
estimate the field's spec from the samples (``estimate.py``), (iii)-(iv) add the estimate
to a pool of training specs and train from it (``retrain.py``), (v) deploy the result.

:func:`deploy` runs any controller on field episodes and keeps only what a real receiver
has: its actions, the detector's reports in its window and its own predictions
(:class:`DeploymentRecords`). The field spec simulates the field and goes no further.
"""
from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rfdan.atomic import atomic_write_bytes
from rfdan.control.controllers import Controller
from rfdan.control.rollout import rollout
from rfdan.errors import RfdanError
from rfdan.world.sources import Source, cover_of, sample_source
from rfdan.world.streams import generators
from rfdan.world.window import window_bands

RECORD_KEYS = ("actions", "observed", "predictions")


@dataclass(frozen=True)
class DeploymentRecords:
    """What a fielded receiver keeps: no full state, no field parameters."""

    actions: np.ndarray      # (n, steps) int64: lowest band of the window looked at
    observed: np.ndarray     # (n, steps, receiver_bands) uint8: the detector's reports there
    predictions: np.ndarray  # (n, steps, bands) float32: the controller's own predictions
    bands: int
    controller: str = ""

    @property
    def n(self) -> int:
        return self.actions.shape[0]

    @property
    def steps(self) -> int:
        return self.actions.shape[1]

    @property
    def receiver_bands(self) -> int:
        return self.observed.shape[2]

    def observed_bands(self, t: int, rows: slice = slice(None)) -> np.ndarray:
        """``(n, bands)`` uint8: step ``t``'s reports at their bands, 0 elsewhere (for the
        episodes ``rows``)."""
        actions, observed = self.actions[rows, t], self.observed[rows, t]
        full = np.zeros((len(actions), self.bands), np.uint8)
        full[np.arange(len(actions))[:, None], window_bands(actions, self.receiver_bands)] = observed
        return full

    def save(self, path: str | Path) -> Path:
        buffer = io.BytesIO()
        np.savez_compressed(buffer, bands=self.bands, controller=self.controller,
                            **{k: getattr(self, k) for k in RECORD_KEYS})
        return atomic_write_bytes(path, buffer.getvalue())

    @classmethod
    def load(cls, path: str | Path) -> DeploymentRecords:
        try:
            with np.load(path) as data:
                return cls(*(data[k] for k in RECORD_KEYS), bands=int(data["bands"]),  # type: ignore[misc]
                           controller=str(data["controller"]))
        except (OSError, KeyError, ValueError) as exc:
            raise RfdanError(f"{path}: not readable deployment records ({exc})") from None


CHUNK = 64  # episodes deployed (and replayed through the estimator) at once: the
# estimator's hypothesis sets under the broad search space take about 1.3 MB an episode


def deploy(controller: Controller, field: Source, episodes: int, seed: int) -> DeploymentRecords:
    """Run ``controller`` on ``episodes`` field episodes, ``CHUNK`` at a time; keep what a
    receiver keeps."""
    if episodes < 1:
        raise RfdanError(f"--episodes: must be at least 1, got {episodes}")
    env_rng, ctrl_rng = generators(seed, 2)
    shape = cover_of(field)
    parts = []
    for lo in range(0, episodes, CHUNK):
        batch = sample_source(field, min(CHUNK, episodes - lo), env_rng)
        result = rollout(controller, batch, ctrl_rng)
        window = window_bands(result.actions, shape.receiver_bands)                # (n, T, k)
        observed = np.take_along_axis(batch.detections, window, axis=2)  # (n, T, k)
        parts.append((result.actions, observed.astype(np.uint8), result.predictions))
    actions, observed, predictions = (np.concatenate(a) for a in zip(*parts))
    return DeploymentRecords(actions, observed, predictions, bands=shape.bands,
                             controller=controller.name)


