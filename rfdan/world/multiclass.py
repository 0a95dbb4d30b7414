"""The multi-class wide-spectrum world: signal classes, a simulated classifier, its metrics.

Paper section 4.2 ("Multi-class wide spectrum environment ... multiple signal classes with
different behaviours, aperiodic, random activity and more bands (100 vs. 20). Observation
and internal state includes objectness and signal class score"). A spec with a ``classes``
block (``rfdan/world/spec.py``) holds three classes, with codes:

1. ``pair``: the periodic pairs of every other spec;
2. ``burst``: a bursty emitter on one band, on/off as a two-state Markov chain (``p_on`` =
   P(off -> on), ``p_off`` = P(on -> off) per step), started from its stationary law;
3. ``hopper``: a frequency hopper over ``span`` adjacent bands, one band at a time; every
   ``dwell`` steps it jumps to one of the other bands of its span, uniformly.

Every emitter owns its span (a pair its ``width``, a burst one band, a hopper its
``span``) and spans never overlap: they are placed together, uniformly over the disjoint
configurations, by the same placement kernel as the pairs (``rfdan/world/sim.py``). The state to
predict is the class code of each (step, band), 0 where there is no signal; its
*objectness* (code > 0) is ``EpisodeBatch.state``.

**Observation.** At a sampled band the receiver gets objectness (ideal detector) and, where
there is a signal, the classifier's report: a class drawn from row ``true class`` of the
spec's ``confusion`` matrix, pre-drawn per position like every other draw. The networks
and controllers see it as a score vector (:func:`score_table`): ``confidence`` on the
reported class and the rest shared by the others, like a softmax output.

**Metrics** live with the other metrics (``rfdan/world/metrics.py``,
:func:`~rfdan.world.metrics.class_intersection_union`): a predicted signal counts towards the
intersection only where its class is right; the objectness IoU and the IoU of each class
are kept beside it.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from rfdan.world.backend import check_backend
from rfdan.world.spec import Spec


@dataclass(frozen=True)
class EmitterParams:
    """Bursts and hoppers of a batch; entries beyond each count are -1."""

    burst_count: np.ndarray   # (n,)
    burst_band: np.ndarray    # (n, B)
    hopper_count: np.ndarray  # (n,)
    hopper_lo: np.ndarray     # (n, H) lowest band of the hop span
    hopper_span: np.ndarray   # (n, H)
    hopper_dwell: np.ndarray  # (n, H)


def score_table(spec: Spec) -> np.ndarray:
    """``(C + 1, C)`` float32: row ``r`` is the score vector of report ``r`` (row 0: none)."""
    c = spec.required_classes()
    k = c.count
    table = np.full((k + 1, k), (1 - c.confidence) / (k - 1), np.float32)
    table[0] = 0.0
    table[np.arange(1, k + 1), np.arange(k)] = c.confidence
    return table


def _draw(rng, r, size):
    return rng.integers(r.lo, r.hi + 1, size=size, dtype=np.int64)


def sample_emitters(spec: Spec, n: int, rng: np.random.Generator):
    """Counts, spans and dwell of the bursts and hoppers (placement comes later)."""
    c = spec.required_classes()
    burst_count = _draw(rng, c.burst_number, (n,))
    hopper_count = _draw(rng, c.hopper_number, (n,))
    hopper_span = _draw(rng, c.hopper_span, (n, c.hopper_number.hi))
    hopper_dwell = _draw(rng, c.hopper_dwell, (n, c.hopper_number.hi))
    return burst_count, hopper_count, hopper_span, hopper_dwell


def render_classes(pair_state: np.ndarray, spec: Spec, emitters: EmitterParams,
                   rng: np.random.Generator, backend: str = "numba") -> tuple[np.ndarray, np.ndarray]:
    """Class map ``(n, steps, bands)`` uint8 and the classifier's reports (same shape,
    0 where there is no signal); every random number comes from ``rng``."""
    n, steps, bands = pair_state.shape
    c = spec.required_classes()
    burst_u = rng.random((n, c.burst_number.hi, steps + 1))
    hopper_u = rng.random((n, c.hopper_number.hi, steps + 1))
    kernel = _render_emitters_numba if check_backend(backend) == "numba" else _render_emitters_python
    classes = pair_state  # pairs are class 1 (a fresh array: written in place)
    kernel(classes, emitters.burst_count, emitters.burst_band, burst_u, c.burst_p_on,
           c.burst_p_off, emitters.hopper_count, emitters.hopper_lo, emitters.hopper_span,
           emitters.hopper_dwell, hopper_u)
    # The classifier: report class j with probability confusion[true - 1, j - 1], one
    # uniform per signal position in C order.
    cum = np.cumsum(np.array(c.confusion), axis=1)
    cum[:, -1] = 1.0  # guard against rounding
    u = rng.random(int(np.count_nonzero(classes)))
    classify = _classify_numba if backend == "numba" else _classify_numpy
    return classes, classify(classes, u, cum)


@njit(cache=True)
def _classify_numba(classes, u, cum):
    n, steps, bands = classes.shape
    reports = np.zeros_like(classes)
    last = cum.shape[1] - 1
    i = 0
    for e in range(n):
        for t in range(steps):
            for b in range(bands):
                c = classes[e, t, b]
                if c > 0:
                    j = 0
                    while j < last and u[i] >= cum[c - 1, j]:
                        j += 1
                    reports[e, t, b] = j + 1
                    i += 1
    return reports


def _classify_numpy(classes, u, cum):
    """Numpy twin of ``_classify_numba``."""
    on = np.nonzero(classes)
    reports = np.zeros_like(classes)
    reports[on] = (1 + (u[:, None] >= cum[classes[on] - 1]).sum(axis=1)).astype(np.uint8)
    return reports


@njit(cache=True)
def _render_emitters_numba(classes, burst_count, burst_band, burst_u, p_on, p_off,
                           hopper_count, hopper_lo, hopper_span, hopper_dwell, hopper_u):
    n, steps, bands = classes.shape
    stationary_on = p_on / (p_on + p_off)
    for e in range(n):
        for b in range(burst_count[e]):
            on = burst_u[e, b, 0] < stationary_on
            for t in range(steps):
                if t > 0:
                    u = burst_u[e, b, t]
                    on = (u >= p_off) if on else (u < p_on)
                if on:
                    classes[e, t, burst_band[e, b]] = 2
        for h in range(hopper_count[e]):
            span = hopper_span[e, h]
            offset = int(hopper_u[e, h, 0] * span)
            for t in range(steps):
                if t > 0 and t % hopper_dwell[e, h] == 0:
                    offset = (offset + 1 + int(hopper_u[e, h, t] * (span - 1))) % span
                classes[e, t, hopper_lo[e, h] + offset] = 3


def _render_emitters_python(classes, burst_count, burst_band, burst_u, p_on, p_off,
                            hopper_count, hopper_lo, hopper_span, hopper_dwell, hopper_u):
    """Numpy twin of ``_render_emitters_numba``: bursts vectorised over episodes per step."""
    n, steps, bands = classes.shape
    rows = np.arange(n)
    for b in range(burst_band.shape[1]):
        live = b < burst_count
        on = burst_u[:, b, 0] < p_on / (p_on + p_off)
        for t in range(steps):
            if t > 0:
                u = burst_u[:, b, t]
                on = np.where(on, u >= p_off, u < p_on)
            hit = live & on
            classes[rows[hit], t, burst_band[hit, b]] = 2
    for h in range(hopper_lo.shape[1]):
        live = h < hopper_count
        span = np.where(live, hopper_span[:, h], 2)
        offset = (hopper_u[:, h, 0] * span).astype(np.int64)
        for t in range(steps):
            if t > 0:
                hop = t % np.where(live, hopper_dwell[:, h], 1) == 0
                moved = (offset + 1 + (hopper_u[:, h, t] * (span - 1)).astype(np.int64)) % span
                offset = np.where(hop, moved, offset)
            classes[rows[live], t, (hopper_lo[:, h] + offset)[live]] = 3
