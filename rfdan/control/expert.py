"""Scan-and-Dwell and Expert: hand-coded controllers that estimate the spec's parameters.

Paper section 4.1 and Figure 6 (hand-coded controllers against ConvLSTM-DAN). Both are
built with an *assumed* spec (the CLI's ``--assume-spec``, by default ``--spec``: the
paper gives them "relatively small ranges ... around their ground-truth values"); they
are never handed the spec they are evaluated on, and keep the pair hypotheses still consistent with what they have seen
(``rfdan/control/elimination.py``). They predict each band from the surviving hypotheses and fall
back to the persistent state where no open track covers a band, which is what happens
when the truth lies outside the assumed spec (hypothesis sets empty, tracks close).

- **Scan-and-Dwell** scans the spectrum in order. While an open track is uncertain about
  the current step (its hypotheses disagree on a band it covers), it dwells: it samples
  that track's most uncertain band (the detected band or a possible partner). Otherwise
  it goes on scanning, skipping bands whose state its tracks already know.
- **Expert** samples, at every step, the window whose predicted state is most uncertain.
  Uncertainty is the binary entropy of the probability that a band is on at this step,
  where that probability combines the open tracks' hypotheses and the chance of finding
  an undiscovered pair (``p_find``). For an ideal detector this entropy is exactly the
  expected information the look brings. Ties go to the band looked at longest ago.
"""
from __future__ import annotations

import numpy as np

from rfdan.control.controllers import Controller, PersistentState, scan_windows
from rfdan.control.elimination import EliminationEstimator
from rfdan.errors import RfdanError
from rfdan.world.spec import Geometry, Spec

CERTAIN = 1e-9  # entropies below this count as known


def binary_entropy(p: np.ndarray) -> np.ndarray:
    """Entropy in bits of a Bernoulli(p), elementwise; 0 at p = 0 and p = 1."""
    q = np.clip(p, 1e-12, 1 - 1e-12)
    h = -(q * np.log2(q) + (1 - q) * np.log2(1 - q))
    return np.where((p <= 1e-12) | (p >= 1 - 1e-12), 0.0, h)


def window_sums(x: np.ndarray, k: int) -> np.ndarray:
    """Sum over each receiver window: ``(n, bands)`` -> ``(n, bands - k + 1)``."""
    c = np.concatenate([np.zeros_like(x[:, :1]), np.cumsum(x, axis=1)], axis=1)
    return c[:, k:] - c[:, :-k]


class EliminationBelief:
    """What both controllers hold: the estimator under the assumed spec, the persistent
    state it falls back to, and when each band was last seen."""

    def __init__(self, assumed: Spec, geometry: Geometry, n: int, backend: str):
        for key in ("bands", "receiver_bands"):
            if getattr(assumed, key) != getattr(geometry, key):
                raise RfdanError(f"--assume-spec: {assumed.source}: {key} is "
                                 f"{getattr(assumed, key)}, but the evaluated spectrum has "
                                 f"{getattr(geometry, key)}")
        self.geometry = geometry
        self.estimator = EliminationEstimator(assumed, backend)
        self.estimator.reset(n)
        self.persistent = PersistentState(n, geometry.bands)
        self.last_seen = np.full((n, geometry.bands), -1, dtype=np.int64)

    def observe(self, t: int, actions: np.ndarray, sampled: np.ndarray,
                observed: np.ndarray) -> np.ndarray:
        """Eliminate with the observation; predict from the tracks, else persistent state."""
        persistent = self.persistent.update(sampled, observed)
        self.estimator.update(t, actions, observed)
        self.last_seen[sampled] = t
        p_track, covered, _ = self.estimator.probabilities(t)
        return np.where(covered, p_track, persistent).astype(np.float32)

    def best_window(self, t: int, score: np.ndarray) -> np.ndarray:
        """Argmax window of a per-band score; ties go to the least recently seen."""
        k = self.geometry.receiver_bands
        stale = (t - self.last_seen).astype(np.float64) / (self.geometry.steps + 1)
        return np.argmax(window_sums(score + 1e-6 * stale, k), axis=1).astype(np.int64)

    def describe(self, e: int) -> str:
        hyp = self.estimator.hyp
        names = ("band", "width", "period", "duty", "phase", "start")
        lines = []
        for i, alive in enumerate(self.estimator.tracks(e), start=1):
            ranges = []
            for name, values in zip(names, hyp.arrays):
                lo, hi = values[alive].min(), values[alive].max()
                ranges.append(f"{name} {lo}" if lo == hi else f"{name} {lo}..{hi}")
            left = f"{len(alive)} hypothesis" if len(alive) == 1 else f"{len(alive)} hypotheses"
            lines.append(f"  track {i}: {left} left: " + ", ".join(ranges))
        background = int(self.estimator.alive[e, 0].sum())
        lines.append(f"  undiscovered pairs: {background} of {len(hyp)} hypotheses left")
        return "\n".join(lines)


class ExpertController(Controller):
    """Expert: look where the predicted state is most uncertain."""

    name = "expert"

    def __init__(self, assume_spec: Spec, backend: str = "numba"):
        self.assume_spec, self.backend = assume_spec, backend

    def reset(self, geometry: Geometry, n: int, rng: np.random.Generator) -> None:
        super().reset(geometry, n, rng)
        self.belief = EliminationBelief(self.assume_spec, geometry, n, self.backend)

    def act(self, t: int) -> np.ndarray:
        p_track, _, p_find = self.belief.estimator.probabilities(t)
        p_on = 1 - (1 - p_track) * (1 - p_find)
        return self.belief.best_window(t, binary_entropy(p_on))

    def observe(self, t: int, actions: np.ndarray, sampled: np.ndarray,
                observed: np.ndarray) -> np.ndarray:
        return self.belief.observe(t, actions, sampled, observed)

    def describe(self, e: int) -> str:
        return self.belief.describe(e)


class ScanAndDwellController(Controller):
    """Scan-and-Dwell: scan in order; dwell on a detected pair until it is pinned down."""

    name = "scan-and-dwell"

    def __init__(self, assume_spec: Spec, backend: str = "numba"):
        self.assume_spec, self.backend = assume_spec, backend

    def reset(self, geometry: Geometry, n: int, rng: np.random.Generator) -> None:
        super().reset(geometry, n, rng)
        self.belief = EliminationBelief(self.assume_spec, geometry, n, self.backend)
        self.windows = scan_windows(geometry.bands, geometry.receiver_bands)
        self.pointer = np.zeros(n, dtype=np.int64)

    def act(self, t: int) -> np.ndarray:
        p_track, covered, _ = self.belief.estimator.probabilities(t)
        uncertainty = np.where(covered, binary_entropy(p_track), 0.0)
        dwell = uncertainty.max(axis=1) > CERTAIN
        actions = self.belief.best_window(t, uncertainty)
        # Scan: the next window in order that holds a band no track knows.
        known = covered & (uncertainty <= CERTAIN)
        k = self.geometry.receiver_bands
        unknown_in_window = window_sums((~known).astype(np.int64), k)[:, self.windows] > 0
        scanning = np.nonzero(~dwell)[0]
        for _ in range(len(self.windows)):
            index = self.pointer[scanning] % len(self.windows)
            found = unknown_in_window[scanning, index]
            self.pointer[scanning[~found]] += 1
            if found.all():
                break
        index = self.pointer[scanning] % len(self.windows)
        actions[scanning] = self.windows[index]
        self.pointer[scanning] += 1
        return actions

    def observe(self, t: int, actions: np.ndarray, sampled: np.ndarray,
                observed: np.ndarray) -> np.ndarray:
        return self.belief.observe(t, actions, sampled, observed)

    def describe(self, e: int) -> str:
        return self.belief.describe(e)
