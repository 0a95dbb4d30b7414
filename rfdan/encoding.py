"""The networks' input: what the receiver did and saw, per band and step.

Paper section 3.2 (the history ``h_t = (a_0, z_1, ..., a_{t-1}, z_t)`` that Q and M read).
Each step gives every band four channels, ``(B, 4, F)``:

0. ``sampled``: 1 where the receiver looked at this step;
1. ``observed``: the detection there (0 elsewhere);
2. ``last``: the last detection ever made at the band (0 if never looked at);
3. ``age``: steps since the band was last looked at, ``min(age, AGE_CAP) / AGE_CAP``
   (1 if never).

In the multi-class world (``rfdan/multiclass.py``) ``C`` more channels follow, ``4..4+C-1``:
the last class score vector the classifier reported at the band (0 if none yet), the
class counterpart of ``last``; the input is then ``(B, 4 + C, F)``.

With ``on_off`` (the ``on_off_ages`` config key) two more channels close the input,
``(B, 4 [+ C] + 2, F)``:

- ``on_age``: steps since the band was last *detected* on, capped and scaled like ``age``
  (1 if never);
- ``off_age``: steps since the band was last looked at and found *off* (1 if never).

One of them is always ``age``; the other says how long the band had been in its current
state when it was last looked at, which bounds the phase of its last change: what M needs
to say when a duty cycle will switch. A recurrent network can count that itself, but slowly
(``docs/dan.md``, "the plateau").

Channels 0 and 1 are the paper's action and observation. Channels 2 and 3 are functions of
the history that a recurrent network could learn to keep itself; handing them over lets M
start from the persistent-state predictor instead of from nothing, which is where most of
the CPU minutes went otherwise (``docs/dan.md``). A sequence starts with a blank step
(nothing seen, every age 1), whose Q chooses the first action.

The same encoding is built two ways: for whole replayed episodes at once
(:func:`episode_inputs`) and one step at a time while acting (:class:`StepEncoder`); the
tests hold them equal.
"""
from __future__ import annotations

import numpy as np
import torch

CHANNELS = 4
ON_OFF_CHANNELS = 2
AGE_CAP = 32


def window_mask(actions: torch.Tensor, bands: int, k: int) -> torch.Tensor:
    """Bands each action's window covers: actions (...,) -> (..., F) float."""
    band = torch.arange(bands, device=actions.device)
    return ((band >= actions[..., None]) & (band < actions[..., None] + k)).float()


def channels(classes: int = 0, on_off: bool = False) -> int:
    """Input channels per band: 4, plus one per class in the multi-class world, plus 2
    with the on/off ages."""
    return CHANNELS + classes + (ON_OFF_CHANNELS if on_off else 0)


def _ages(last_step: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
    """``min(t - last_step, AGE_CAP) / AGE_CAP`` where a step is known (>= 0), else 1."""
    return torch.where(last_step >= 0, (t - last_step).clamp_max(AGE_CAP) / AGE_CAP,
                       torch.ones(())).float()


def _last_step(where: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
    """The latest step ``<= t`` at which ``where`` (B, T, F) held, -1 if none: (B, T, F)."""
    return torch.where(where > 0, t, torch.full_like(t, -1)).cummax(dim=1).values


def episode_inputs(detections: torch.Tensor, actions: torch.Tensor, k: int,
                   scores: torch.Tensor | None = None, on_off: bool = False) -> torch.Tensor:
    """Inputs of whole episodes: detections (B, T, F) uint8 and actions (B, T)
    -> (B, T+1, 4, F); position 0 is the blank step, position t+1 is step t.
    ``scores`` (B, T, F, C), the score vector of every position's report (multi-class
    world), adds the C last-score channels: (B, T+1, 4 + C, F); ``on_off`` adds the on
    and off ages: (B, T+1, 4 [+ C] + 2, F)."""
    batch, steps, bands = detections.shape
    sampled = window_mask(actions, bands, k)                                # (B, T, F)
    observed = sampled * detections.float()
    t = torch.arange(steps, device=detections.device).view(1, steps, 1)
    last_step = _last_step(sampled, t)
    seen = last_step >= 0
    last = torch.where(seen, observed.gather(1, last_step.clamp_min(0)), torch.zeros(()))
    x = torch.stack([sampled, observed, last, _ages(last_step, t)], dim=2)  # (B, T, 4, F)
    if scores is not None:
        index = last_step.clamp_min(0)[..., None].expand(-1, -1, -1, scores.shape[3])
        last_scores = torch.where(seen[..., None], scores.gather(1, index), torch.zeros(()))
        x = torch.cat([x, last_scores.permute(0, 1, 3, 2)], dim=2)        # (B, T, 4 + C, F)
    if on_off:
        on_age = _ages(_last_step(observed, t), t)
        off_age = _ages(_last_step(sampled * (1 - observed), t), t)
        x = torch.cat([x, on_age[:, :, None], off_age[:, :, None]], dim=2)  # (B, T, .. + 2, F)
    blank = torch.zeros(batch, 1, x.shape[2], bands, device=x.device)
    blank[:, :, 3] = 1.0
    if on_off:
        blank[:, :, -ON_OFF_CHANNELS:] = 1.0
    return torch.cat([blank, x], dim=1)


class StepEncoder:
    """The same encoding, built one step at a time for ``n`` episodes."""

    def __init__(self, n: int, bands: int, classes: int = 0, on_off: bool = False):
        self.t = 0
        self.on_off = on_off
        self.last = np.zeros((n, bands), np.float32)
        self.last_step = np.full((n, bands), -1, np.int64)
        self.last_on_step = np.full((n, bands), -1, np.int64)
        self.last_off_step = np.full((n, bands), -1, np.int64)
        self.last_scores = np.zeros((n, bands, classes), np.float32)

    def _channels(self) -> int:
        return channels(self.last_scores.shape[2], self.on_off)

    def _ages(self, last_step: np.ndarray) -> np.ndarray:
        return np.where(last_step >= 0, np.minimum(self.t - last_step, AGE_CAP) / AGE_CAP, 1.0)

    def blank(self) -> torch.Tensor:
        return torch.from_numpy(self.blank_features())

    def step(self, sampled: np.ndarray, observed: np.ndarray,
             scores: np.ndarray | None = None) -> torch.Tensor:
        """(n, F) bool and (n, F) detections of step ``t`` (and, multi-class, the score
        vectors (n, F, C)) -> (n, 4 [+ C], F)."""
        return torch.from_numpy(self.features(sampled, observed, scores))

    # The numpy halves, for the Gymnasium environment's observations (rfdan/envs.py).
    def blank_features(self) -> np.ndarray:
        """The blank step's input, (n, 4 [+ C], F) float32."""
        n, bands = self.last.shape
        x = np.zeros((n, self._channels(), bands), np.float32)
        x[:, 3] = 1.0
        if self.on_off:
            x[:, -ON_OFF_CHANNELS:] = 1.0
        return x

    def features(self, sampled: np.ndarray, observed: np.ndarray,
                 scores: np.ndarray | None = None) -> np.ndarray:
        """:meth:`step` as a numpy array, (n, 4 [+ C], F) float32."""
        self.last[sampled] = observed[sampled]
        self.last_step[sampled] = self.t
        if self.on_off:  # kept only when asked for: this runs at every collected step
            on = sampled & (observed > 0)
            self.last_on_step[on] = self.t
            self.last_off_step[sampled & ~on] = self.t
        n, bands = self.last.shape
        x = np.empty((n, self._channels(), bands), np.float32)
        x[:, 0], x[:, 1], x[:, 2] = sampled, observed * sampled, self.last
        x[:, 3] = self._ages(self.last_step)
        classes = self.last_scores.shape[2]
        if classes:
            np.copyto(self.last_scores, scores, where=sampled[..., None])
            x[:, CHANNELS:CHANNELS + classes] = self.last_scores.transpose(0, 2, 1)
        if self.on_off:
            x[:, -2], x[:, -1] = self._ages(self.last_on_step), self._ages(self.last_off_step)
        self.t += 1
        return x
