"""Losses and rewards of the DAN agents, on torch tensors.

Paper section 3.2.1 (M's weighted binary cross-entropy; Predictive-DAN's information gain)
and section 3.2.2 (IoU rewards). The IoU rewards are the metrics of ``rfdan/world/metrics.py``
computed on M's prediction; the tests hold the two implementations equal.

Shapes: ``B`` episodes, ``T`` steps, ``F`` bands.
"""
from __future__ import annotations

import torch
import torch.nn.functional as F_

from rfdan.world.observation import AGE

THRESHOLD = 0.5


def wbce(logits: torch.Tensor, truth: torch.Tensor, empty_weight: float = 0.1,
         mask: torch.Tensor | None = None) -> torch.Tensor:
    """Weighted BCE: positions with no signal weigh ``empty_weight`` (the expected signal
    density), positions with a signal weigh 1, tilting BCE towards IoU. Mean over positions
    (over the positions where ``mask`` is 1, when given: the bands looked at)."""
    truth = truth.float()
    weight = truth + (1 - truth) * empty_weight
    if mask is None:
        return F_.binary_cross_entropy_with_logits(logits, truth, weight=weight)
    each = F_.binary_cross_entropy_with_logits(logits, truth, weight=weight * mask,
                                               reduction="none")
    return each.sum() / mask.sum().clamp_min(1.0)


def intersection_union(truth: torch.Tensor, prob: torch.Tensor, soft: bool = False,
                       correct: torch.Tensor | None = None):
    """Intersection and union over the band axis; ``truth`` broadcasts against ``prob``
    (e.g. (B, 1, F) against every action's (B, A, F)). ``correct`` (multi-class world,
    from :func:`class_correct`) weighs each hit by whether its class is right."""
    y = truth.float()
    p = prob if soft else (prob >= THRESHOLD).float()
    inter = (y * p * (1.0 if correct is None else correct)).sum(-1)
    return inter, y.sum(-1) + p.sum(-1) - inter                     # (B, T) each


def iou_ratio(inter: torch.Tensor, union: torch.Tensor) -> torch.Tensor:
    """``inter / union``, 1 where the union is empty."""
    return torch.where(union > 0, inter / union.clamp_min(1e-12), torch.ones_like(union))


def _window_sum(x: torch.Tensor, block: int) -> torch.Tensor:
    c = x.cumsum(-1)
    out = c.clone()
    out[..., block:] -= c[..., :-block]
    return out


def class_correct(class_logits: torch.Tensor, classes: torch.Tensor, soft: bool) -> torch.Tensor:
    """How right each position's class is: P(true class) (soft) or argmax == true (binary).
    ``class_logits`` (..., F, C) and ``classes`` (..., F) codes 1..C (0: no signal)."""
    index = (classes.long() - 1).clamp_min(0)[..., None]
    if soft:
        return torch.softmax(class_logits, -1).gather(-1, index.expand(
            *class_logits.shape[:-1], 1))[..., 0]
    return (class_logits.argmax(-1) == index[..., 0]).float()


def class_loss(class_logits: torch.Tensor, classes: torch.Tensor) -> torch.Tensor:
    """Cross-entropy of the class where a signal is present (multi-class world), 0 where
    none is. Masked, not indexed, so that no step depends on the data (no device sync)."""
    present = (classes > 0).flatten().float()
    each = F_.cross_entropy(class_logits.flatten(0, -2), (classes.long() - 1).clamp_min(0).flatten(),
                            reduction="none")
    return (each * present).sum() / present.sum().clamp_min(1.0)


def instantaneous_iou(truth: torch.Tensor, prob: torch.Tensor, soft: bool = False,
                      correct: torch.Tensor | None = None) -> torch.Tensor:
    """The ``in_iou`` reward: IoU of each step, (B, T, F) -> (B, T)."""
    return iou_ratio(*intersection_union(truth, prob, soft, correct))


def differential_block_iou(truth: torch.Tensor, prob: torch.Tensor, block: int,
                           soft: bool = False, correct: torch.Tensor | None = None) -> torch.Tensor:
    """The ``db_iou`` reward: ``BIoU(t-block..t) - BIoU(t-block..t-1)``, (B, T, F) -> (B, T)."""
    inter, union = intersection_union(truth, prob, soft, correct)
    with_t = iou_ratio(_window_sum(inter, block + 1), _window_sum(union, block + 1))
    before = iou_ratio(_window_sum(inter, block), _window_sum(union, block))[..., :-1]
    return with_t - torch.cat([torch.zeros_like(with_t[..., :1]), before], dim=-1)


def information_gain(p_before: torch.Tensor, m_after: torch.Tensor,
                     unseen: torch.Tensor | None = None) -> torch.Tensor:
    """``mean(|P_t - M_{t+1}|)`` over bands: how much an observation changed the belief
    about the state it observed. Probabilities (..., F) -> (...).

    ``unseen`` (broadcasting against them; rfdan's ``infogain_bands: unseen``, not the
    paper's) counts the change only where it is 1, still divided by every band:
    ``sum(unseen * |P_t - M_{t+1}|) / F``, so a look at a band long unseen pays and one at a
    band just tracked does not (docs/notebook/converged-dans.md)."""
    change = (p_before - m_after).abs()
    return change.mean(-1) if unseen is None else (change * unseen).sum(-1) / change.shape[-1]


def unseen_bands(inputs_before: torch.Tensor) -> torch.Tensor:
    """1 where a band's age channel is full (never looked at, or not for ``AGE_CAP`` steps):
    the inputs of the position before a step's look, (..., X, F) -> (..., F) float."""
    return (inputs_before[..., AGE, :] >= 1.0).float()


def step_reward(kind: str, truth: torch.Tensor, prob: torch.Tensor, block: int,
                soft: bool = False, correct: torch.Tensor | None = None) -> torch.Tensor:
    """The IoU reward of each step, ``in_iou`` or ``db_iou``: (B, T)."""
    if kind == "in_iou":
        return instantaneous_iou(truth, prob, soft, correct)
    if kind == "db_iou":
        return differential_block_iou(truth, prob, block, soft, correct)
    raise ValueError(f"reward must be in_iou or db_iou, got {kind!r}")
