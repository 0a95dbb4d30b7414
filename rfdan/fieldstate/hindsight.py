"""The hindsight reconstructor: every step from every look (paper 3.3.2 step ii, section 4.4).

Field state estimation reconstructs a partial episode *after* it ended, so the estimate
of step ``t`` may use the looks of every step, later ones included. The elimination
estimator (``rfdan/control/elimination.py``) under the lab's broad search space
(``rfdan/feedback/estimate.py``'s :class:`SearchSpace`) holds, per discovered pair, the
pair hypotheses (band, width, period, duty cycle, phase, start) consistent with what was
seen. A deployed controller reads them causally: at step ``t``, from the looks of
``0..t``. Here the estimator first eats the whole episode; the hypotheses that survive
are consistent with *every* look, and each one says what its pair did at *every* step,
before its last look as well as after. So a pair whose period and phase two or three
looks pinned down is known at every step of the episode, which no "last thing seen"
(the persistent state) can give.

``P(band b on at t)`` is, per track, the prior-weighted share of its final hypotheses
that light ``b`` at ``t``, combined over tracks as ``1 - prod(1 - p)`` (the estimator's
own rule, :meth:`EliminationEstimator.probabilities`, applied to the final sets). Bands
no track covers keep the causal fallback of :class:`EliminationBelief`: the persistent
state (0 unless a signal the space cannot explain was seen there). With
``undiscovered=True`` the chance that an undiscovered pair lights the band (the
background's share times the pairs that may be missing) is added, ``1 - (1 - p)(1 - q)``.

No network and no training: the lab's prior knowledge is the search space, nothing of
the field. The kernels are the estimator's (numba, each with its numpy twin; ``backend``
picks). Shapes: ``n`` episodes, ``T`` steps, ``F`` bands, ``k`` receiver bands.
"""
from __future__ import annotations

import numpy as np

from rfdan.control.controllers import PersistentState
from rfdan.control.elimination import EliminationEstimator
from rfdan.feedback.estimate import SearchSpace
from rfdan.world.spec import Spec

CHUNK = 64  # episodes at a time: the hypothesis sets are ~1.3 MB an episode


def hindsight_state(actions: np.ndarray, observed: np.ndarray, geometry: Spec,
                    space: SearchSpace | None = None, undiscovered: bool = False,
                    backend: str = "numba", assumed: Spec | None = None) -> np.ndarray:
    """P(signal) ``(n, T, F)`` float32 from the records ``actions (n, T)`` (each window's
    lowest band) and ``observed (n, T, k)``, every step read from every look.

    ``assumed`` replaces the search space (a tiny spec, in tests); it needs the records'
    bands, steps and receiver bands."""
    tracked, find = hindsight_parts(actions, observed, geometry, space, backend, assumed)
    return with_undiscovered(tracked, find) if undiscovered else tracked


def with_undiscovered(tracked: np.ndarray, find: np.ndarray) -> np.ndarray:
    """The tracks' P with the undiscovered pairs' chance added: ``1 - (1 - p)(1 - q)``."""
    return 1.0 - (1.0 - tracked) * (1.0 - find)


def hindsight_parts(actions: np.ndarray, observed: np.ndarray, geometry: Spec,
                    space: SearchSpace | None = None, backend: str = "numba",
                    assumed: Spec | None = None) -> tuple[np.ndarray, np.ndarray]:
    """One pass of the estimator, both terms: the tracks' P (the persistent state where no
    track covers a band) and the undiscovered pairs' chance, each ``(n, T, F)`` float32."""
    if assumed is None:
        space = space or SearchSpace()
        assumed = space.as_spec(geometry.bands, geometry.steps, geometry.receiver_bands)
    n, steps = actions.shape
    tracked = np.zeros((n, steps, geometry.bands), np.float32)
    find = np.zeros_like(tracked)
    estimator = EliminationEstimator(assumed, backend)
    for lo in range(0, n, CHUNK):
        rows = slice(lo, min(n, lo + CHUNK))
        tracked[rows], find[rows] = _chunk(estimator, actions[rows], observed[rows],
                                           geometry.bands)
    return tracked, find


def _chunk(estimator: EliminationEstimator, actions: np.ndarray, observed: np.ndarray,
           bands: int) -> tuple[np.ndarray, np.ndarray]:
    n, steps, k = observed.shape
    estimator.reset(n)
    persistent = PersistentState(n, bands)              # the causal fallback, as the belief's
    fallback = np.zeros((n, steps, bands), np.float32)
    rows = np.arange(n)
    for t in range(steps):
        sampled = np.zeros((n, bands), bool)
        seen = np.zeros((n, bands), np.uint8)
        for j in range(k):
            sampled[rows, actions[:, t] + j] = True
            seen[rows, actions[:, t] + j] = observed[:, t, j]
        fallback[:, t] = persistent.update(sampled, seen)
        estimator.update(t, actions[:, t], seen)
    # The sets now hold what every look allows; read each step from them.
    tracked = np.zeros((n, steps, bands), np.float32)
    find = np.zeros_like(tracked)
    for t in range(steps):
        p_track, covered, p_find = estimator.probabilities(t)     # each (n, F)
        tracked[:, t] = np.where(covered, p_track, fallback[:, t])
        find[:, t] = p_find
    return tracked, find
