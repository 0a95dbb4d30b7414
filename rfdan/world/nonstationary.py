"""Non-stationary episodes: pairs that change their pattern and location at random times.

Paper section 4.2 ("Non-stationary ... signal patterns and locations randomly change
*during* episode"). A spec's ``changes`` block (``rfdan/world/spec.py``) makes any spec
non-stationary::

    changes:
      every: [15, 30]                     # steps between a pair's changes, drawn per change
      redraw: [period, duty_cycle, freq]  # what a change redraws from the spec's ranges

Each pair's first change comes ``every`` steps after its start, the next ``every`` steps
after that, and so on. At a change the pair redraws the listed parameters from the spec's
ranges; a new period or duty cycle also redraws the phase (uniform on 0..period-1), while
a pattern left alone runs on without a jump. A new location (``freq``) is uniform over the
placements where the pair's span meets no other pair's span at that moment, so pairs still
never share a band. Width and the number of pairs never change. Changes at the same step
are applied in pair order.

All draws are made up front with the caller's generator (:func:`sample_changes`), enough
for the most changes an episode can hold; the kernel ``_render_changing_numba`` consumes
them in order, and its plain-Python twin ``_render_changing_python`` is held
byte-identical by the tests.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from rfdan.world.backend import check_backend
from rfdan.world.spec import Spec


@dataclass(frozen=True)
class ChangeDraws:
    """Pre-drawn values for every possible change ``j`` of every pair: ``(n, P, S)``."""

    every: np.ndarray      # int64: steps until the next change
    period: np.ndarray     # int64: new period
    duty_cycle: np.ndarray  # int64: new duty cycle
    phase_u: np.ndarray    # float64 in [0, 1): new phase = floor(u * period)
    freq_u: np.ndarray     # float64 in [0, 1): picks among the free placements


def sample_changes(spec: Spec, pairs: int, n: int, rng: np.random.Generator) -> ChangeDraws:
    """Draw every value the changes of ``n`` episodes may need (all from ``rng``)."""
    c = spec.required_changes()
    slots = spec.steps // c.every.lo + 1
    size = (n, pairs, slots)
    def draw(r):
        return rng.integers(r.lo, r.hi + 1, size=size, dtype=np.int64)
    return ChangeDraws(draw(c.every), draw(spec.period), draw(spec.duty_cycle),
                       rng.random(size), rng.random(size))


def render_changing(spec: Spec, params, draws: ChangeDraws, backend: str = "numba") -> np.ndarray:
    """Full state ``(n, steps, bands)`` uint8 of non-stationary episodes."""
    redraw = spec.required_changes().redraw
    args = (params.count, params.freq, params.width, params.period, params.duty_cycle,
            params.phase, params.start, draws.every, draws.period, draws.duty_cycle,
            draws.phase_u, draws.freq_u, "period" in redraw, "duty_cycle" in redraw,
            "freq" in redraw, spec.bands, spec.steps)
    if check_backend(backend) == "numba":
        return _render_changing_numba(*args)
    return _render_changing_python(*args)


@njit(cache=True)
def _clear(g, w, p, k, f, width):
    """Whether span g..g+w-1 for pair p meets no other pair's current span."""
    for q in range(k):
        if q != p and g < f[q] + width[q] and f[q] < g + w:
            return False
    return True


@njit(cache=True)
def _render_changing_numba(count, freq, width, period, duty, phase, start, every, new_period,
                           new_duty, phase_u, freq_u, redraw_period, redraw_duty, redraw_freq,
                           bands, steps):
    n, pairs = freq.shape
    slots = every.shape[2]
    y = np.zeros((n, steps, bands), dtype=np.uint8)
    f = np.empty(pairs, np.int64)
    T = np.empty(pairs, np.int64)
    d = np.empty(pairs, np.int64)
    cycle = np.empty(pairs, np.int64)
    next_change = np.empty(pairs, np.int64)
    used = np.empty(pairs, np.int64)
    for e in range(n):
        k = count[e]
        for p in range(k):
            f[p], T[p], d[p], cycle[p] = freq[e, p], period[e, p], duty[e, p], phase[e, p]
            next_change[p] = start[e, p] + every[e, p, 0]
            used[p] = 0
        for t in range(steps):
            for p in range(k):
                if t != next_change[p]:
                    continue
                j = used[p]
                if redraw_period:
                    T[p] = new_period[e, p, j]
                if redraw_duty:
                    d[p] = new_duty[e, p, j]
                if redraw_period or redraw_duty:
                    cycle[p] = int(phase_u[e, p, j] * T[p])
                if redraw_freq:
                    w = width[e, p]
                    free = 0
                    for g in range(bands - w + 1):  # count placements clear of the others
                        free += _clear(g, w, p, k, f, width[e])
                    pick = int(freq_u[e, p, j] * free)
                    for g in range(bands - w + 1):  # and take the pick-th of them
                        if _clear(g, w, p, k, f, width[e]):
                            if pick == 0:
                                f[p] = g
                                break
                            pick -= 1
                used[p] = j + 1
                next_change[p] = t + every[e, p, j + 1] if j + 1 < slots else steps
            for p in range(k):
                if t >= start[e, p]:
                    y[e, t, f[p] if cycle[p] < d[p] else f[p] + width[e, p] - 1] = 1
                    cycle[p] += 1
                    if cycle[p] >= T[p]:
                        cycle[p] = 0
    return y


def _render_changing_python(count, freq, width, period, duty, phase, start, every, new_period,
                            new_duty, phase_u, freq_u, redraw_period, redraw_duty, redraw_freq,
                            bands, steps):
    """Plain-Python twin of ``_render_changing_numba``: each pair as a dict, spans as sets."""
    n = freq.shape[0]
    y = np.zeros((n, steps, bands), dtype=np.uint8)
    for e in range(n):
        pairs = [{"f": int(freq[e, p]), "w": int(width[e, p]), "T": int(period[e, p]),
                  "d": int(duty[e, p]), "cycle": int(phase[e, p]), "start": int(start[e, p]),
                  "next": int(start[e, p] + every[e, p, 0]), "j": 0}
                 for p in range(int(count[e]))]
        for t in range(steps):
            for p, pair in enumerate(pairs):
                if t != pair["next"]:
                    continue
                j = pair["j"]
                if redraw_period:
                    pair["T"] = int(new_period[e, p, j])
                if redraw_duty:
                    pair["d"] = int(new_duty[e, p, j])
                if redraw_period or redraw_duty:
                    pair["cycle"] = int(phase_u[e, p, j] * pair["T"])
                if redraw_freq:
                    taken = {b for q, other in enumerate(pairs) if q != p
                             for b in range(other["f"], other["f"] + other["w"])}
                    free = [g for g in range(bands - pair["w"] + 1)
                            if not taken & set(range(g, g + pair["w"]))]
                    pair["f"] = free[int(freq_u[e, p, j] * len(free))]
                pair["j"] = j + 1
                pair["next"] = t + int(every[e, p, j + 1]) if j + 1 < every.shape[2] else steps
            for pair in pairs:
                if t >= pair["start"]:
                    lit = pair["f"] if pair["cycle"] < pair["d"] else pair["f"] + pair["w"] - 1
                    y[e, t, lit] = 1
                    pair["cycle"] = (pair["cycle"] + 1) % pair["T"]
    return y
