"""How a controller searches: the signals it found, when it first saw each, its coverage.

Not a paper metric; a diagnostic of section 4.2's question, whether an agent keeps looking
for signals it has not found once it tracks one (the paper's information-gain reward is
meant to help it explore). Per episode, from the episodes' ground truth and the looks:

- **signals present**: the spec's pairs (in the multi-class world its pairs only: bursts
  and hoppers have no fixed bands to find; an episode set of stored states has no
  parameters, so it counts none);
- **found**: a pair is found at the first step at which the window looked at covers one of
  its bands while the pair is on there and the detector reports it (a false alarm is not a
  find, and a miss is not one either);
- **time to first detection**: that step, or -1 for a pair never found;
- **band coverage**: the share of bands looked at at least once (``metrics.band_coverage``).

:func:`search_summary` averages them over episodes, and splits the cumulative IoU, the
share found and the coverage by the number of signals an episode held, so "it scores
0.76 with one pair and 0.45 with three" is one line of ``rfdan eval --json``.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from rfdan.world.sim import EpisodeBatch


def first_detections(batch: EpisodeBatch, actions: np.ndarray) -> np.ndarray:
    """``(n, P)`` int64: the step each pair was first detected at, -1 if never (and for
    the pair slots beyond an episode's count). ``actions`` ``(n, steps)``: the looks'
    lowest bands."""
    n, steps, bands = batch.state.shape
    k = batch.spec.receiver_bands
    p = batch.params
    slots = p.freq.shape[1]
    band = np.arange(bands)
    looked = (band >= actions[:, :, None]) & (band < actions[:, :, None] + k)  # (n, T, F)
    hit = looked & (batch.detections == 1) & (batch.state == 1)               # (n, T, F)
    present = np.arange(slots)[None, :] < p.count[:, None]                    # (n, P)
    in_pair = ((band >= p.freq[:, :, None]) & (band < (p.freq + p.width)[:, :, None])
               & present[:, :, None])                                        # (n, P, F)
    seen = np.einsum("ntf,npf->npt", hit.astype(np.int32), in_pair.astype(np.int32)) > 0
    first = np.where(seen.any(axis=2), seen.argmax(axis=2), -1)              # (n, P)
    return np.where(present, first, -1).astype(np.int64)


def search_summary(signals: np.ndarray, first: np.ndarray, coverage: np.ndarray,
                   cumulative: np.ndarray) -> dict[str, Any]:
    """The JSON of the search diagnostics: means over episodes, the split by the number of
    signals, and each episode's figures. ``signals`` ``(n,)``, ``first`` ``(n, P)`` (-1:
    not found or no pair), ``coverage`` and ``cumulative`` ``(n,)``."""
    found = (first >= 0).sum(axis=1)                                          # (n,)
    total = int(signals.sum())
    steps = first[first >= 0]

    def share(f: np.ndarray, s: np.ndarray) -> float | None:
        return float(f.sum() / s.sum()) if s.sum() else None

    split = {}
    for count in sorted(set(signals.tolist())):
        rows = signals == count
        split[str(count)] = {"episodes": int(rows.sum()),
                             "cumulative_iou": float(cumulative[rows].mean()),
                             "signals_found": share(found[rows], signals[rows]),
                             "band_coverage": float(coverage[rows].mean())}
    return {
        "signals_found": share(found, signals),
        "first_detection_mean": float(steps.mean()) if len(steps) else None,
        "first_detection_median": float(np.median(steps)) if len(steps) else None,
        "signals_present": total,
        "by_signals": split,
        "per_episode": {"signals": signals.tolist(), "found": found.tolist(),
                        "first_detection": [[int(s) for s in row[:int(c)]]  # -1: never
                                            for row, c in zip(first, signals)],
                        "band_coverage": [round(float(c), 6) for c in coverage],
                        "cumulative_iou": [round(float(c), 6) for c in cumulative]},
    }
