"""The networks' input for whole replayed episodes, in torch: the encoding of
``rfdan/world/observation.py`` built for ``(B, T)`` episodes at once.

Paper section 3.2 (the history ``h_t = (a_0, z_1, ..., a_{t-1}, z_t)`` that Q and M read).
The channels are described in ``rfdan/world/observation.py``, whose :class:`StepEncoder`
builds the same input one step at a time while acting (numpy, no torch, so the Gymnasium
environment uses it too); the tests hold the two equal.
"""
from __future__ import annotations

import torch

from rfdan.world.observation import AGE_CAP, ON_OFF_CHANNELS


def window_mask(actions: torch.Tensor, bands: int, k: int) -> torch.Tensor:
    """Bands each action's window covers: actions (...,) -> (..., F) float."""
    band = torch.arange(bands, device=actions.device)
    return ((band >= actions[..., None]) & (band < actions[..., None] + k)).float()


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
