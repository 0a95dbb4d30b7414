"""The parameter estimator by elimination behind Scan-and-Dwell and Expert.

Paper section 4.1 (Scan-and-Dwell: "the true parameters ... are learned, via a process of
elimination"; Expert: the same estimator). The estimator is given an *assumed* spec,
which may differ from the one generating the episodes. From it, it enumerates every
*pair hypothesis* (lowest band, width, period, duty cycle, phase, start) and keeps, per
episode, the ones still consistent with every observation in their span.

Per episode there are slots of hypothesis sets, ``alive[e, m, h]``:

- slot 0, the *background*: pairs not yet discovered;
- slots 1.., *tracks*: one per discovered pair. A detection that no track explains opens a
  track holding the background hypotheses that explain it (and takes them out of the
  background, since pairs never share a band).

An observation ``(t, b, v)`` eliminates every hypothesis whose span holds ``b`` and that
predicts ``b``'s state at ``t`` other than ``v``. A track whose set empties (the truth is
outside the assumed spec) is closed; its bands fall back to the persistent state. Once all
of a track's hypotheses agree on the span, background hypotheses overlapping it go.

The probability that band ``b`` is on at ``t`` is, per track, the prior-weighted share of
its hypotheses that say so, combined over tracks as ``1 - prod(1 - p)``. For the background
the same share times the number of pairs that may still be undiscovered is the chance of
*finding* a signal there.

The hot loops are numba kernels (``_eliminate_numba``, ``_probabilities_numba``); their
numpy twins (``_eliminate_numpy``, ``_probabilities_numpy``) are held equal by the tests.
The estimator assumes an ideal detector: with ``p_miss``/``p_false_alarm`` set, true
hypotheses can be eliminated and the controllers fall back as they do out of distribution.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from rfdan.world.backend import check_backend
from rfdan.world.spec import Spec


@dataclass(frozen=True)
class Hypotheses:
    """Every pair hypothesis an assumed spec allows; arrays of length ``H``."""

    freq: np.ndarray
    width: np.ndarray
    period: np.ndarray
    duty_cycle: np.ndarray
    phase: np.ndarray
    start: np.ndarray
    weight: np.ndarray      # prior probability (up to a constant)
    cover_ptr: np.ndarray   # (bands + 1,) CSR index: hypotheses whose span holds band b
    cover_idx: np.ndarray   # are cover_idx[cover_ptr[b]:cover_ptr[b + 1]]

    def __len__(self) -> int:
        return len(self.freq)

    @property
    def arrays(self) -> tuple[np.ndarray, ...]:
        return (self.freq, self.width, self.period, self.duty_cycle, self.phase, self.start)


def enumerate_hypotheses(spec: Spec) -> Hypotheses:
    """All pair hypotheses of ``spec``, with prior weights (phase uniform given period)."""
    rows = []
    for w in spec.width.values():
        for T in spec.period.values():
            phases = range(T) if spec.phase is None else spec.phase.values()
            for d in spec.duty_cycle.values():
                if d >= T:
                    continue  # a covering spec (rfdan/world/pool.py) may pair a duty with a shorter period
                for s in spec.start.values():
                    for ph in phases:
                        freqs = range(spec.bands - w + 1) if spec.freq is None else spec.freq.values()
                        for f in freqs:
                            rows.append((f, w, T, d, ph, s, 1.0 / len(phases)))
    table = np.array(rows, dtype=np.float64).reshape(-1, 7)
    ints = table[:, :6].astype(np.int64)
    freq, width = ints[:, 0], ints[:, 1]
    spans = [np.nonzero((freq <= b) & (b < freq + width))[0] for b in range(spec.bands)]
    cover_ptr = np.concatenate([[0], np.cumsum([len(s) for s in spans])]).astype(np.int64)
    cover_idx = np.concatenate(spans).astype(np.int64) if spans else np.zeros(0, np.int64)
    freq, width, period, duty_cycle, phase, start = (ints[:, i].copy() for i in range(6))
    return Hypotheses(freq, width, period, duty_cycle, phase, start, table[:, 6].copy(),
                      cover_ptr, cover_idx)


@njit(cache=True)
def _lit_band(f, w, T, d, ph, s, t):
    """The band a pair lights at step t, or -1 before its start."""
    if t < s:
        return -1
    return f if (t - s + ph) % T < d else f + w - 1


@njit(cache=True)
def _eliminate_numba(alive, used, t, window_lo, k, observed, freq, width, period, duty,
                     phase, start, cover_ptr, cover_idx):
    n, slots, H = alive.shape
    for e in range(n):
        lo = window_lo[e]
        # 1. Eliminate the hypotheses each observed band contradicts.
        for b in range(lo, lo + k):
            on = observed[e, b] == 1
            for m in range(slots):
                if not used[e, m]:
                    continue
                for q in range(cover_ptr[b], cover_ptr[b + 1]):
                    h = cover_idx[q]
                    if alive[e, m, h]:
                        lit = _lit_band(freq[h], width[h], period[h], duty[h], phase[h], start[h], t)
                        if (lit == b) != on:
                            alive[e, m, h] = False
        # 2. Close the tracks that emptied (the truth is outside the assumed spec).
        for m in range(1, slots):
            if used[e, m]:
                empty = True
                for h in range(H):
                    if alive[e, m, h]:
                        empty = False
                        break
                if empty:
                    used[e, m] = False
        # 3. Open a track for each detection that no track explains.
        for b in range(lo, lo + k):
            if observed[e, b] != 1:
                continue
            explained = False
            for m in range(1, slots):
                if used[e, m]:
                    for q in range(cover_ptr[b], cover_ptr[b + 1]):
                        if alive[e, m, cover_idx[q]]:
                            explained = True
                            break
                if explained:
                    break
            if explained:
                continue
            slot = -1
            for m in range(1, slots):
                if not used[e, m]:
                    slot = m
                    break
            if slot < 0:
                continue
            for q in range(cover_ptr[b], cover_ptr[b + 1]):
                h = cover_idx[q]
                if alive[e, 0, h]:
                    alive[e, slot, h] = True
                    alive[e, 0, h] = False
                    used[e, slot] = True
        # 4. A track pinned to one span: no undiscovered pair overlaps it.
        for m in range(1, slots):
            if not used[e, m]:
                continue
            f0 = -1
            w0 = -1
            pinned = True
            for h in range(H):
                if alive[e, m, h]:
                    if f0 < 0:
                        f0 = freq[h]
                        w0 = width[h]
                    elif freq[h] != f0 or width[h] != w0:
                        pinned = False
                        break
            if pinned and f0 >= 0:
                for b in range(f0, f0 + w0):
                    for q in range(cover_ptr[b], cover_ptr[b + 1]):
                        alive[e, 0, cover_idx[q]] = False


def _eliminate_numpy(alive, used, t, window_lo, k, observed, freq, width, period, duty,
                     phase, start, cover_ptr, cover_idx):
    """Numpy twin of ``_eliminate_numba`` (vectorised over hypotheses)."""
    n, slots, H = alive.shape
    lit = np.where(t < start, -1, np.where((t - start + phase) % period < duty,
                                           freq, freq + width - 1))          # (H,)
    for e in range(n):
        lo = int(window_lo[e])
        for b in range(lo, lo + k):
            span = (freq <= b) & (b < freq + width)
            wrong = span & ((lit == b) != (observed[e, b] == 1))
            alive[e, used[e]] &= ~wrong
        for m in range(1, slots):
            if used[e, m] and not alive[e, m].any():
                used[e, m] = False
        for b in range(lo, lo + k):
            if observed[e, b] != 1:
                continue
            span = (freq <= b) & (b < freq + width)
            if (alive[e, 1:][used[e, 1:]] & span).any():
                continue
            free = np.nonzero(~used[e, 1:])[0]
            if len(free) == 0:
                continue
            slot = free[0] + 1
            moving = alive[e, 0] & span
            alive[e, slot] |= moving
            alive[e, 0] &= ~moving
            used[e, slot] = moving.any()
        for m in range(1, slots):
            if used[e, m]:
                spans = set(zip(freq[alive[e, m]], width[alive[e, m]]))
                if len(spans) == 1:
                    f0, w0 = spans.pop()
                    alive[e, 0] &= ~((freq < f0 + w0) & (f0 < freq + width))


@njit(cache=True)
def _probabilities_numba(alive, used, t, max_pairs, bands, freq, width, period, duty,
                         phase, start, weight):
    n, slots, H = alive.shape
    p_track = np.zeros((n, bands))
    covered = np.zeros((n, bands), dtype=np.bool_)
    p_find = np.zeros((n, bands))
    acc = np.empty(bands)
    stay_off = np.empty(bands)
    for e in range(n):
        stay_off[:] = 1.0
        tracks = 0
        for m in range(1, slots):
            if not used[e, m]:
                continue
            tracks += 1
            acc[:] = 0.0
            total = 0.0
            for h in range(H):
                if alive[e, m, h]:
                    total += weight[h]
                    lit = _lit_band(freq[h], width[h], period[h], duty[h], phase[h], start[h], t)
                    if lit >= 0:
                        acc[lit] += weight[h]
                    for b in range(freq[h], freq[h] + width[h]):
                        covered[e, b] = True
            for b in range(bands):
                stay_off[b] *= 1.0 - acc[b] / total
        for b in range(bands):
            p_track[e, b] = 1.0 - stay_off[b]
        undiscovered = max_pairs - tracks
        if undiscovered > 0:
            acc[:] = 0.0
            total = 0.0
            for h in range(H):
                if alive[e, 0, h]:
                    total += weight[h]
                    lit = _lit_band(freq[h], width[h], period[h], duty[h], phase[h], start[h], t)
                    if lit >= 0:
                        acc[lit] += weight[h]
            if total > 0:
                for b in range(bands):
                    p_find[e, b] = min(1.0, undiscovered * acc[b] / total)
    return p_track, covered, p_find


def _probabilities_numpy(alive, used, t, max_pairs, bands, freq, width, period, duty,
                         phase, start, weight):
    """Numpy twin of ``_probabilities_numba``."""
    n, slots, H = alive.shape
    lit = np.where(t < start, -1, np.where((t - start + phase) % period < duty,
                                           freq, freq + width - 1))
    band = np.arange(bands)
    lights = (lit[:, None] == band) * weight[:, None]                     # (H, bands)
    in_span = (freq[:, None] <= band) & (band < (freq + width)[:, None])  # (H, bands)
    p_track = np.zeros((n, bands))
    covered = np.zeros((n, bands), dtype=bool)
    p_find = np.zeros((n, bands))
    for e in range(n):
        stay_off = np.ones(bands)
        for m in np.nonzero(used[e, 1:])[0] + 1:
            a = alive[e, m]
            stay_off *= 1.0 - lights[a].sum(axis=0) / weight[a].sum()
            covered[e] |= in_span[a].any(axis=0)
        p_track[e] = 1.0 - stay_off
        undiscovered = max_pairs - used[e, 1:].sum()
        a = alive[e, 0]
        if undiscovered > 0 and weight[a].sum() > 0:
            p_find[e] = np.minimum(1.0, undiscovered * lights[a].sum(axis=0) / weight[a].sum())
    return p_track, covered, p_find


class EliminationEstimator:
    """Batched hypothesis sets for ``n`` episodes under an assumed spec."""

    def __init__(self, assumed: Spec, backend: str = "numba"):
        self.assumed = assumed
        self.hyp = enumerate_hypotheses(assumed)
        self.slots = 1 + assumed.number.hi  # the background + one track per assumed pair
        self.backend = check_backend(backend)

    def reset(self, n: int) -> None:
        self.alive = np.zeros((n, self.slots, len(self.hyp)), dtype=np.bool_)
        self.alive[:, 0] = True
        self.used = np.zeros((n, self.slots), dtype=np.bool_)
        self.used[:, 0] = True

    def update(self, t: int, actions: np.ndarray, observed: np.ndarray) -> None:
        """Eliminate with step ``t``'s observation of windows starting at ``actions``."""
        kernel = _eliminate_numba if self.backend == "numba" else _eliminate_numpy
        kernel(self.alive, self.used, t, np.asarray(actions, dtype=np.int64),
               self.assumed.receiver_bands, observed, *self.hyp.arrays,  # type: ignore[call-arg]
               self.hyp.cover_ptr, self.hyp.cover_idx)  # (the six pair arrays, unpacked)

    def probabilities(self, t: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(p_track, covered, p_find)``, each ``(n, bands)``, for step ``t``."""
        kernel = _probabilities_numba if self.backend == "numba" else _probabilities_numpy
        return kernel(self.alive, self.used, t, self.assumed.number.hi, self.assumed.bands,  # type: ignore[call-arg]
                      *self.hyp.arrays, self.hyp.weight)  # (the six pair arrays, unpacked)

    def tracks(self, e: int) -> list[np.ndarray]:
        """Indices of the surviving hypotheses of each open track of episode ``e``."""
        return [np.nonzero(self.alive[e, m])[0] for m in range(1, self.slots) if self.used[e, m]]
