"""A world's ceiling: what an oracle that has seen every band before could report.

Not a paper concept: a reference row of Table 3 (issue 48, item 4), so that the agents and
the expert can be read against what the world allows, not only against each other. Paper
section 4.2 describes the three worlds; how much of each is predictable is rfdan's
measure of its own reading of them.

The oracle has seen *every* band at every earlier step (the receiver sees one window), and
at step ``t`` it also looks at one window of ``receiver_bands`` bands, the best one. From
the past alone it reports:

- a **pair** cell (class 1, or any signal of a world without classes) on where its band
  has been on before: once seen, a periodic pair is known exactly (optimistic: the pattern
  and a non-stationary pair's changes are taken as known, and no false alarm is charged);
- a **burst** (class 2, a Markov on/off band) on where it was on a step before: it stays on
  with probability ``1 - p_off`` (0.7 in ``specs/multiclass.yaml``), comes on with ``p_on``
  (0.2), so that is the likelier state; where it went off, that report is a false alarm;
- a **hopper** (class 3) on where it stays on its band: its dwell is fixed, so the past
  tells when it jumps (no false alarm), not where to.

The window it looks at holds the most cells this rule gets wrong (missed or falsely on),
which it then gets right. Classes are always right. Every controller knows less than this
oracle, so none should score above it; the fine print is the ratio (the rule maximises
right cells, not the IoU exactly). In a world of pairs alone the loss is only each band's
first appearance, so the ceiling is near 1: there the room between it and an agent is all
search. Computed with numpy only (no kernel, so no twin); ``tests/world/test_ceiling.py``
checks it on episodes worked by hand.
"""
from __future__ import annotations

import numpy as np

PAIR, BURST, HOPPER = 1, 2, 3  # class codes (rfdan/world/spec.py CLASS_NAMES order)


def ceiling_iou(codes: np.ndarray, receiver_bands: int) -> np.ndarray:
    """The oracle's cumulative IoU per episode ``(n,)`` (1 where nothing is on).

    ``codes`` ``(n, steps, bands)``: 0 where nothing is on, else the class code (a world
    without classes: its 0/1 state, every signal a pair)."""
    codes = np.asarray(codes)
    if codes.ndim != 3:
        raise ValueError(f"codes must be (n, steps, bands), got shape {codes.shape}")
    if not 1 <= receiver_bands <= codes.shape[2]:
        raise ValueError(f"receiver_bands must lie in 1..{codes.shape[2]}, got {receiver_bands}")
    pair, burst, hopper = codes == PAIR, codes == BURST, codes == HOPPER
    before = np.zeros_like(pair)                       # (n, T, F) a pair on earlier here
    before[:, 1:] = np.logical_or.accumulate(pair, axis=1)[:, :-1]
    was_burst, was_hopper = np.zeros_like(burst), np.zeros_like(hopper)
    was_burst[:, 1:], was_hopper[:, 1:] = burst[:, :-1], hopper[:, :-1]
    active = pair | burst | hopper
    right = (pair & before) | (burst & was_burst) | (hopper & was_hopper)  # without a look
    missed = active & ~right
    false = was_burst & ~burst                          # a burst that went off
    wrong = np.concatenate([np.zeros_like(missed[..., :1], dtype=np.int64),
                            (missed | false).cumsum(axis=2)], axis=2)       # (n, T, F + 1)
    k = receiver_bands
    window = (wrong[..., k:] - wrong[..., :-k]).argmax(axis=2)             # (n, T) lowest band
    bands = np.arange(codes.shape[2])
    looked = (bands >= window[..., None]) & (bands < window[..., None] + k)  # (n, T, F)
    hits = (right | (missed & looked)).sum(axis=(1, 2))
    union = active.sum(axis=(1, 2)) + (false & ~looked).sum(axis=(1, 2))
    return np.where(union > 0, hits / np.maximum(union, 1), 1.0)
