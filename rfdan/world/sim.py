"""The RF environment simulator: draws episodes from a spec and renders their full state.

Paper section 3.1 ("RF Environment", "Environment Spec Details"). Sampling is split in two
so that every random number comes from one seeded numpy ``Generator`` and the jitted
kernels stay deterministic:

1. :func:`sample_params` draws every pair's parameters (and the integers that place
   the pairs) with the generator;
2. :func:`render_state` turns them into full-state episodes ``y[n, steps, bands]`` in one
   batch call of a numba kernel (``_render_state_numba``; its twin ``_render_state_numpy``
   is held byte-identical by the tests).

**Description.** Each episode holds ``number`` signal pairs. A pair of width ``w`` whose
lowest band is ``f`` has members at bands ``f`` and ``f + w - 1``. From its start step on,
the lower member transmits for ``duty_cycle`` steps of every ``period`` and the upper
member for the rest, so exactly one member is on at every step once the pair has
started; before that both are off. ``phase`` shifts where in its cycle a pair starts:
at step ``t >= start`` the lower member is on iff ``(t - start + phase) % period <
duty_cycle``. Pairs never share a band (their spans ``f..f+w-1`` are disjoint); with
``freq: rand`` the placement is uniform over all such configurations.

**Action Space.** ``Discrete(bands - receiver_bands + 1)``: the lowest band of the
receiver's window of ``receiver_bands`` adjacent bands.

**Observation Space.** For each step, the detector's report at the sampled bands:
``sampled`` (``(n, bands)`` bool) and ``observed`` (``(n, bands)`` uint8, 0 where not
sampled). With ``p_miss``/``p_false_alarm`` set, each (episode, step, band) has one
pre-drawn detector outcome (``EpisodeBatch.detections``), so an episode reads the same
whichever controller looks at it.

**Rewards.** None here: the environment does not depend on the actions, so rewards
are computed from predictions and the full state (``rfdan/world/metrics.py``).

**Episode End.** After ``spec.steps`` steps; there is no early termination.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from rfdan.limits import check_fits
from rfdan.world.backend import check_backend
from rfdan.world.multiclass import EmitterParams, render_classes, sample_emitters
from rfdan.world.nonstationary import render_changing, sample_changes
from rfdan.world.spec import Spec
from rfdan.world.window import window_bands


@dataclass(frozen=True)
class PairParams:
    """The drawn parameters of every pair in a batch: the ground truth.

    Arrays are ``(n, P)`` int64 with ``P = spec.number.hi``; entries of pairs beyond
    ``count[e]`` are -1.
    """

    count: np.ndarray       # (n,) pairs in each episode
    freq: np.ndarray        # (n, P) lowest band
    width: np.ndarray       # (n, P)
    period: np.ndarray      # (n, P)
    duty_cycle: np.ndarray  # (n, P)
    phase: np.ndarray       # (n, P)
    start: np.ndarray       # (n, P)

    def episode(self, e: int) -> list[dict[str, int]]:
        """The pairs of episode ``e`` as readable dictionaries."""
        keys = ("freq", "width", "period", "duty_cycle", "phase", "start")
        return [{k: int(getattr(self, k)[e, p]) for k in keys} for p in range(self.count[e])]


@dataclass(frozen=True)
class EpisodeBatch:
    """``n`` episodes drawn from one spec, rendered up front."""

    spec: Spec
    state: np.ndarray       # (n, steps, bands) uint8: the full state y
    detections: np.ndarray  # (n, steps, bands) uint8: the detector's report where it looks
    params: PairParams
    origin: np.ndarray | None = None  # (n,) which spec of a pool each episode came from
    classes: np.ndarray | None = None  # (n, steps, bands) uint8 class codes, multi-class world
    reports: np.ndarray | None = None  # (n, steps, bands) uint8 the classifier's reports
    emitters: object | None = None   # bursts and hoppers (rfdan/world/multiclass.py)

    @property
    def n(self) -> int:
        return self.state.shape[0]

    def observe(self, t: int, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """What the receiver sees at step ``t`` when episode ``e`` takes ``actions[e]``.

        Returns ``sampled`` (n, bands) bool and ``observed`` (n, bands) uint8.
        """
        n, _, bands = self.state.shape
        actions = np.asarray(actions, dtype=np.int64)
        if actions.shape != (n,):
            raise ValueError(f"actions must have shape ({n},), got {actions.shape}")
        if actions.min(initial=0) < 0 or actions.max(initial=0) >= self.spec.n_actions:
            raise ValueError(f"actions must lie in 0..{self.spec.n_actions - 1}")
        rows = np.arange(n)[:, None]
        window = window_bands(actions, self.spec.receiver_bands)  # (n, k)
        sampled = np.zeros((n, bands), dtype=bool)
        sampled[rows, window] = True
        observed = np.zeros((n, bands), dtype=np.uint8)
        observed[rows, window] = self.detections[rows, t, window]
        return sampled, observed

    def observe_reports(self, t: int, sampled: np.ndarray) -> np.ndarray:
        """Multi-class world: the classifier's reports (n, bands) uint8 where sampled, else 0."""
        assert self.reports is not None, "a binary world has no classifier"
        return np.where(sampled, self.reports[:, t], 0).astype(np.uint8)


def _draw(rng: np.random.Generator, lo: int, hi: int, size: tuple[int, ...]) -> np.ndarray:
    return rng.integers(lo, hi + 1, size=size, dtype=np.int64)


def sample_params(spec: Spec, n: int, rng: np.random.Generator,
                  backend: str = "numba", extra_spans: np.ndarray | None = None):
    """Draw the parameters of ``n`` episodes' pairs (all draws from ``rng``).

    ``extra_spans`` (n, X), widths of other emitters (-1: none) to place together with the
    pairs (the multi-class world); their lowest bands are returned as a second value.
    """
    pairs = spec.number.hi
    size = (n, pairs)
    count = _draw(rng, spec.number.lo, spec.number.hi, (n,))
    active = np.arange(pairs) < count[:, None]  # (n, P)
    width = _draw(rng, spec.width.lo, spec.width.hi, size)
    period = _draw(rng, spec.period.lo, spec.period.hi, size)
    duty = _draw(rng, spec.duty_cycle.lo, spec.duty_cycle.hi, size)
    start = _draw(rng, spec.start.lo, spec.start.hi, size)
    if spec.phase is None:
        phase = rng.integers(0, period, dtype=np.int64)
    else:
        phase = _draw(rng, spec.phase.lo, spec.phase.hi, size)
    extra_lo = None
    if extra_spans is not None:
        # Place pairs and other emitters together: active spans first in each row.
        spans = np.concatenate([np.where(active, width, -1), extra_spans], axis=1)
        order = np.argsort(spans < 0, axis=1, kind="stable")
        sorted_spans = np.take_along_axis(spans, order, axis=1)
        lowest = np.empty_like(spans)
        np.put_along_axis(lowest, order, place_spans((spans >= 0).sum(axis=1),
                                                     sorted_spans, spec.bands, rng, backend), 1)
        freq, extra_lo = lowest[:, :pairs], np.where(extra_spans >= 0, lowest[:, pairs:], -1)
    elif spec.freq is None:
        freq = place_spans(count, width, spec.bands, rng, backend)
    else:
        freq = _draw(rng, spec.freq.lo, spec.freq.hi, size)
    arrays = [np.where(active, a, -1) for a in (freq, width, period, duty, phase, start)]
    params = PairParams(count, *arrays)
    return params if extra_spans is None else (params, extra_lo)


def place_spans(count: np.ndarray, width: np.ndarray, bands: int, rng: np.random.Generator,
                backend: str = "numba") -> np.ndarray:
    """Lowest band of each of the first ``count[e]`` spans of row ``e``, uniform over the
    placements in which no two spans share a band: a random order of the spans, then a
    uniform choice of ``count`` gap positions among ``free + count`` slots (stars and bars).
    Each configuration arises from exactly one (order, slots) draw."""
    check_backend(backend)
    n, pairs = width.shape
    active = np.arange(pairs) < count[:, None]
    free = bands - np.where(active, width, 0).sum(axis=1)  # (n,)
    index = np.arange(pairs)
    order_draws = rng.integers(0, index + 1, size=(n, pairs), dtype=np.int64)
    slots_left = np.maximum(free[:, None] + count[:, None] - index, 1)
    slot_draws = index + rng.integers(0, slots_left, dtype=np.int64)
    place = _place_pairs_numba if backend == "numba" else _place_pairs_python
    return place(count, width, order_draws, slot_draws, free)


@njit(cache=True)
def _place_pairs_numba(count, width, order_draws, slot_draws, free):
    n, pairs = width.shape
    freq = np.full((n, pairs), -1, dtype=np.int64)
    order = np.empty(pairs, dtype=np.int64)
    pool = np.empty(free.max() + pairs + 1 if n > 0 else 1, dtype=np.int64)
    for e in range(n):
        k = count[e]
        # Fisher-Yates shuffle of the pairs' left-to-right order.
        for i in range(k):
            order[i] = i
        for i in range(k - 1, 0, -1):
            j = order_draws[e, i]
            order[i], order[j] = order[j], order[i]
        # Partial Fisher-Yates: k distinct slots out of free + k.
        m = free[e] + k
        for i in range(m):
            pool[i] = i
        for i in range(k):
            j = slot_draws[e, i]
            pool[i], pool[j] = pool[j], pool[i]
        slots = np.sort(pool[:k])
        offset = 0
        for r in range(k):
            p = order[r]
            freq[e, p] = slots[r] - r + offset
            offset += width[e, p]
    return freq


def _place_pairs_python(count, width, order_draws, slot_draws, free):
    """Plain-Python twin of ``_place_pairs_numba``."""
    n, pairs = width.shape
    freq = np.full((n, pairs), -1, dtype=np.int64)
    for e in range(n):
        k = int(count[e])
        order = list(range(k))
        for i in range(k - 1, 0, -1):
            j = int(order_draws[e, i])
            order[i], order[j] = order[j], order[i]
        pool = list(range(int(free[e]) + k))
        for i in range(k):
            j = int(slot_draws[e, i])
            pool[i], pool[j] = pool[j], pool[i]
        offset = 0
        for r, slot in enumerate(sorted(pool[:k])):
            freq[e, order[r]] = slot - r + offset
            offset += int(width[e, order[r]])
    return freq


def render_state(params: PairParams, bands: int, steps: int,
                 backend: str = "numba") -> np.ndarray:
    """Full state ``y[n, steps, bands]`` (uint8) of the episodes ``params`` describes."""
    args = (params.count, params.freq, params.width, params.period,
            params.duty_cycle, params.phase, params.start)
    if check_backend(backend) == "numba":
        return _render_state_numba(*args, bands, steps)
    return _render_state_numpy(*args, bands, steps)


@njit(cache=True)
def _render_state_numba(count, freq, width, period, duty, phase, start, bands, steps):
    n = count.shape[0]
    y = np.zeros((n, steps, bands), dtype=np.uint8)
    for e in range(n):
        for p in range(count[e]):
            lower = freq[e, p]
            upper = lower + width[e, p] - 1
            cycle = phase[e, p]  # position in the cycle at the start step
            for t in range(start[e, p], steps):
                y[e, t, lower if cycle < duty[e, p] else upper] = 1
                cycle += 1
                if cycle == period[e, p]:
                    cycle = 0
    return y


def _render_state_numpy(count, freq, width, period, duty, phase, start, bands, steps):
    """Vectorised numpy twin of ``_render_state_numba``."""
    n, pairs = freq.shape
    y = np.zeros((n, steps, bands), dtype=np.uint8)
    t = np.arange(steps)[None, :, None]                               # (1, T, 1)
    started = (t >= start[:, None, :]) & (np.arange(pairs) < count[:, None])[:, None, :]
    cycle = (t - start[:, None, :] + phase[:, None, :]) % np.maximum(period[:, None, :], 1)
    band = np.where(cycle < duty[:, None, :], freq[:, None, :],
                    freq[:, None, :] + width[:, None, :] - 1)           # (n, T, P)
    e, step, p = np.nonzero(started)
    y[e, step, band[e, step, p]] = 1
    return y


def sample_episodes(spec: Spec, n: int, rng: np.random.Generator,
                    backend: str = "numba") -> EpisodeBatch:
    """Draw and render ``n`` episodes of ``spec``; every draw comes from ``rng``.

    A spec with ``changes`` renders through ``rfdan/world/nonstationary.py``; one with ``classes``
    adds bursts, hoppers and the classifier's reports (``rfdan/world/multiclass.py``).
    """
    check_backend(backend)
    # The state and the detections, a byte a cell each (a class grid more when multi-class).
    check_fits(3.0 * n * spec.steps * spec.bands,
               f"{n:,} episodes of {spec.name} ({spec.steps:,} steps x {spec.bands:,} bands)")
    if spec.classes is not None:
        return _sample_multiclass(spec, n, rng, backend)
    params = sample_params(spec, n, rng, backend=backend)
    if spec.changes is not None:
        draws = sample_changes(spec, spec.number.hi, n, rng)
        state = render_changing(spec, params, draws, backend=backend)
    else:
        state = render_state(params, spec.bands, spec.steps, backend=backend)
    detections = detect(state, spec, rng)
    state.setflags(write=False)
    detections.setflags(write=False)
    return EpisodeBatch(spec, state, detections, params)


def detect(state: np.ndarray, spec: Spec, rng: np.random.Generator) -> np.ndarray:
    """The detector's reports of a state ``(..., F)`` uint8: each cell missed with
    ``p_miss`` where a signal is, a false alarm with ``p_false_alarm`` where none is, one
    uniform draw per cell from ``rng``; an ideal detector (neither) reports the truth and
    draws nothing."""
    if not spec.noisy:
        return state
    u = rng.random(state.shape, dtype=np.float32)
    flip = np.where(state == 1, u < spec.p_miss, u < spec.p_false_alarm)
    return state ^ flip.astype(np.uint8)


def _sample_multiclass(spec: Spec, n: int, rng: np.random.Generator, backend: str) -> EpisodeBatch:
    bursts, hoppers, span, dwell = sample_emitters(spec, n, rng)
    block = spec.required_classes()
    B, H = block.burst_number.hi, block.hopper_number.hi
    extra = np.concatenate([np.where(np.arange(B) < bursts[:, None], 1, -1),
                            np.where(np.arange(H) < hoppers[:, None], span, -1)], axis=1)
    params, lowest = sample_params(spec, n, rng, backend=backend, extra_spans=extra)
    emitters = EmitterParams(bursts, lowest[:, :B], hoppers, lowest[:, B:],
                             np.where(lowest[:, B:] >= 0, span, -1),
                             np.where(lowest[:, B:] >= 0, dwell, -1))
    pairs = render_state(params, spec.bands, spec.steps, backend=backend)
    classes, reports = render_classes(pairs, spec, emitters, rng, backend=backend)
    state = (classes > 0).astype(np.uint8)
    for a in (state, classes, reports):
        a.setflags(write=False)
    return EpisodeBatch(spec, state, state, params, classes=classes, reports=reports,
                        emitters=emitters)
