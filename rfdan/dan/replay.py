"""The replay buffer: a ring of whole training episodes (paper section 3.2, experience replay).

A DAN learns from whole episodes replayed through its recurrent layers, so the buffer
holds episodes, not transitions: each one's full state, detections and looks (and, in the
multi-class world, its class codes and the classifier's reports). It goes into a run's
``checkpoint.pt`` so that an interrupted run resumes where it stopped. A gradient step
takes a :class:`ReplayBatch`: the replayed episodes as tensors on the learner's device.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from rfdan.limits import check_fits


@dataclass(frozen=True)
class ReplayBatch:
    """Replayed episodes for one gradient step, on the learner's device."""
    state: torch.Tensor              # (B, T, F) uint8: the full state, M's target
    detections: torch.Tensor         # (B, T, F) uint8: every band's detections
    actions: torch.Tensor            # (B, T) int64: the looks taken
    classes: torch.Tensor | None     # (B, T, F) uint8 class codes (multi-class; else None)
    reports: torch.Tensor | None     # (B, T, F) uint8 classifier reports (likewise)


@dataclass
class Replay:
    """A ring buffer of whole episodes."""

    state: np.ndarray       # (capacity, T, F) uint8
    detections: np.ndarray  # (capacity, T, F) uint8
    actions: np.ndarray     # (capacity, T) int64
    classes: np.ndarray     # (capacity, T, F) uint8 class codes (multi-class; else (0, T, F))
    reports: np.ndarray     # (capacity, T, F) uint8 classifier reports (likewise)
    size: int = 0
    cursor: int = 0

    KEYS = ("state", "detections", "actions", "classes", "reports")

    @classmethod
    def empty(cls, capacity: int, steps: int, bands: int, multiclass: bool = False) -> Replay:
        shape = (capacity if multiclass else 0, steps, bands)
        check_fits(capacity * steps * (8 + bands * (4 if multiclass else 2)),
                   f"a replay buffer of {capacity:,} episodes ({steps} steps x {bands} bands)")
        return cls(np.zeros((capacity, steps, bands), np.uint8),
                   np.zeros((capacity, steps, bands), np.uint8),
                   np.zeros((capacity, steps), np.int64),
                   np.zeros(shape, np.uint8), np.zeros(shape, np.uint8))

    def add(self, batch, actions: np.ndarray) -> None:
        capacity = len(self.actions)
        index = (self.cursor + np.arange(len(actions))) % capacity
        self.state[index], self.detections[index] = batch.state, batch.detections
        self.actions[index] = actions
        if len(self.classes):
            self.classes[index], self.reports[index] = batch.classes, batch.reports
        self.cursor = int((self.cursor + len(actions)) % capacity)
        self.size = min(capacity, self.size + len(actions))

    def batch(self, index: np.ndarray, device: torch.device,
              actions: np.ndarray | None = None) -> ReplayBatch:
        """The episodes ``index`` as tensors on ``device`` (with ``actions`` in place of
        the taken looks, where given: relabelled looks)."""
        def tensor(array: np.ndarray) -> torch.Tensor:
            return torch.from_numpy(array).to(device)
        multiclass = len(self.classes) > 0
        return ReplayBatch(tensor(self.state[index]), tensor(self.detections[index]),
                           tensor(self.actions[index] if actions is None else actions),
                           tensor(self.classes[index]) if multiclass else None,
                           tensor(self.reports[index]) if multiclass else None)

    def to_dict(self) -> dict[str, Any]:
        return {**{k: torch.from_numpy(getattr(self, k)) for k in self.KEYS},
                "size": self.size, "cursor": self.cursor}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Replay:
        steps, bands = d["state"].shape[1:]
        empty = torch.zeros((0, steps, bands), dtype=torch.uint8)  # checkpoints before classes
        state, detections, actions, classes, reports = (d.get(k, empty).numpy().copy()
                                                        for k in cls.KEYS)
        return cls(state, detections, actions, classes, reports, d["size"], d["cursor"])
