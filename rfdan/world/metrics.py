"""IoU metrics and rewards over (time, band) positions.

Paper section 3.2.2 ("Rewards and Metrics"). *Intersection* counts the (time, band)
positions where a true signal and a predicted one coincide; *union* counts the positions
where either is present: ``U = sum(y) + sum(p) - I``. (The paper's wording, "true plus
predicted", leaves out the ``- I``; without it a perfect prediction would score 0.5,
while the paper reports scores up to 0.75, so the usual IoU is meant.)

Predictions may be probabilities. Binary metrics threshold them first (``p >= 0.5`` is
on, so a 50/50 split between two bands predicts both); with ``soft=True`` the
probabilities themselves enter: ``I = sum(y * p)``, ``U = sum(y) + sum(p) - I``.

Variants, all batched over episodes, for ``truth`` and ``pred`` of shape
``(n, steps, bands)`` and returning ``(n, steps)``:

- :func:`instantaneous_iou`: one step.
- :func:`cumulative_iou`: all steps up to ``t``, summing intersections and unions (not
  averaging per-step ratios).
- :func:`block_iou`: the last ``block`` steps up to ``t`` (fewer at the start).
- :func:`differential_block_iou`: the change in a block's IoU that step ``t`` brings,
  ``BIoU(t-N..t) - BIoU(t-N..t-1)``.

Multi-class world (section 4.2): :func:`class_intersection_union` is the IoU over
(step, band, class) triples: the truth holds ``(t, b, true class)`` where a signal is, the
prediction ``(t, b, predicted class)`` where it predicts one. A detection of the wrong
class is then one miss *and* one false alarm: it adds 0 to the intersection and 2 to the
union, exactly as if each class were its own map, and with one class it is the plain IoU.
(Counting it once would score a wrong class as better than not looking.) The objectness
IoU (class ignored) and the IoU of each class are reported beside it.

Convention: where the union is empty (no signal and none predicted), the IoU is 1, a
perfect report of an empty spectrum. A block of no steps (before step 0) scores 0, so
the differential reward at ``t = 0`` is the instantaneous IoU.
"""
from __future__ import annotations

import numpy as np

THRESHOLD = 0.5


def _positions(truth: np.ndarray, pred: np.ndarray, soft: bool) -> tuple[np.ndarray, np.ndarray]:
    """Per-step intersection and union, each ``(n, steps)`` float64, summed over bands."""
    if truth.shape != pred.shape:
        raise ValueError(f"truth {truth.shape} and pred {pred.shape} differ in shape")
    y = truth.astype(np.float64)
    p = pred.astype(np.float64) if soft else (pred >= THRESHOLD).astype(np.float64)
    inter = (y * p).sum(axis=-1)
    union = y.sum(axis=-1) + p.sum(axis=-1) - inter
    return inter, union


def iou_ratio(inter: np.ndarray, union: np.ndarray) -> np.ndarray:
    """``inter / union``, 1 where the union is empty (the convention above)."""
    safe = np.where(union > 0, union, 1.0)
    return np.where(union > 0, inter / safe, 1.0)


def _window_sum(x: np.ndarray, block: int) -> np.ndarray:
    """Sum of ``x[..., t-block+1 .. t]`` along the last axis, for every ``t``."""
    c = np.cumsum(x, axis=-1)
    out = c.copy()
    out[..., block:] -= c[..., :-block]
    return out


def intersection_union(truth: np.ndarray, pred: np.ndarray,
                       soft: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Intersection and union of each step, ``(n, steps)`` each."""
    return _positions(truth, pred, soft)


def instantaneous_iou(truth: np.ndarray, pred: np.ndarray, soft: bool = False) -> np.ndarray:
    """IoU of each step alone: ``(n, steps)``."""
    return iou_ratio(*_positions(truth, pred, soft))


def cumulative_iou(truth: np.ndarray, pred: np.ndarray, soft: bool = False) -> np.ndarray:
    """IoU over steps ``0..t`` for every ``t``: ``(n, steps)``; the last column scores the episode."""
    inter, union = _positions(truth, pred, soft)
    return iou_ratio(np.cumsum(inter, axis=-1), np.cumsum(union, axis=-1))


def block_iou(truth: np.ndarray, pred: np.ndarray, block: int, soft: bool = False) -> np.ndarray:
    """IoU over steps ``t-block+1..t`` (fewer at the start): ``(n, steps)``."""
    if block < 1:
        raise ValueError(f"block must be at least 1, got {block}")
    inter, union = _positions(truth, pred, soft)
    return iou_ratio(_window_sum(inter, block), _window_sum(union, block))


def differential_block_iou(truth: np.ndarray, pred: np.ndarray, block: int,
                           soft: bool = False) -> np.ndarray:
    """``BIoU(t-block..t) - BIoU(t-block..t-1)``: what step ``t`` adds to a block, ``(n, steps)``."""
    if block < 1:
        raise ValueError(f"block must be at least 1, got {block}")
    inter, union = _positions(truth, pred, soft)
    with_t = iou_ratio(_window_sum(inter, block + 1), _window_sum(union, block + 1))
    before_i = _window_sum(inter, block)[..., :-1]
    before_u = _window_sum(union, block)[..., :-1]
    before = np.concatenate([np.zeros_like(with_t[..., :1]), iou_ratio(before_i, before_u)],
                            axis=-1)
    return with_t - before


def iou_curves(inter: np.ndarray, union: np.ndarray, block: int) -> dict[str, np.ndarray]:
    """Instantaneous, block and cumulative IoU from per-step ``(n, steps)`` intersections
    and unions (for intersections other than the plain one, e.g. the multi-class world's)."""
    return {"instant": iou_ratio(inter, union),
            "block": iou_ratio(_window_sum(inter, block), _window_sum(union, block)),
            "cumulative": iou_ratio(np.cumsum(inter, axis=-1), np.cumsum(union, axis=-1))}


def band_coverage(actions: np.ndarray, bands: int, receiver_bands: int) -> np.ndarray:
    """Fraction of the bands each episode looked at at least once: actions (n, steps) -> (n,).

    Not a paper metric; a diagnostic of the policy. A controller can only report a band
    it has seen, so low coverage caps its IoU however well it predicts what it saw.
    """
    n = len(actions)
    seen = np.zeros((n, bands), dtype=bool)
    for offset in range(receiver_bands):
        seen[np.arange(n)[:, None], actions + offset] = True
    return seen.mean(axis=1)


def class_intersection_union(classes: np.ndarray, p_on: np.ndarray, p_class: np.ndarray,
                             soft: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Per-step intersection and union ``(n, steps)`` over (step, band, class) triples:
    a hit needs the right class, and a wrong class adds 2 to the union (module docstring).

    ``classes`` (n, T, F) codes 0..C, ``p_on`` (n, T, F) objectness, ``p_class``
    (n, T, F, C) class probabilities. Binary: predicted on where ``p_on >= 0.5``, with the
    class of highest probability. Soft: a true signal's hit is ``p_on * p_class[true]``.
    """
    if not soft:
        return code_intersection_union(classes, predicted_codes(p_on, p_class))
    truth = (classes > 0).astype(np.float64)
    index = np.clip(classes.astype(np.int64) - 1, 0, None)[..., None]
    pred = p_on.astype(np.float64)
    right = np.take_along_axis(p_class, index, axis=-1)[..., 0].astype(np.float64)
    inter = (truth * pred * right).sum(-1)
    union = truth.sum(-1) + pred.sum(-1) - inter
    return inter, union


def predicted_codes(p_on: np.ndarray, p_class: np.ndarray) -> np.ndarray:
    """The binary multi-class report: class code ``argmax + 1`` where ``p_on >= 0.5``, else 0."""
    return np.where(p_on >= THRESHOLD, np.argmax(p_class, axis=-1) + 1, 0)


def code_intersection_union(classes: np.ndarray, codes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`class_intersection_union` of a report given as class codes ``(..., F)``
    (0: none): a hit is a true signal reported with its class."""
    truth, pred = classes > 0, codes > 0
    inter = (truth & (codes == classes)).sum(-1).astype(np.float64)
    return inter, truth.sum(-1) + pred.sum(-1) - inter


def per_class_cumulative_iou(classes: np.ndarray, p_on: np.ndarray,
                             p_class: np.ndarray) -> np.ndarray:
    """Each episode's IoU of each class over the whole episode (binary): ``(n, C)``."""
    predicted = predicted_codes(p_on, p_class)
    out = []
    for c in range(1, p_class.shape[-1] + 1):
        t, p = classes == c, predicted == c
        inter = (t & p).sum(axis=(1, 2))
        union = (t | p).sum(axis=(1, 2))
        out.append(np.where(union > 0, inter / np.maximum(union, 1), 1.0))
    return np.stack(out, axis=1)
