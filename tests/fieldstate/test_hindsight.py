"""The hindsight reconstructor (rfdan/fieldstate/hindsight.py): hand-worked cases on a tiny
spec, its two backends, and what it gains over the causal estimator on a real world."""
from __future__ import annotations

import numpy as np
import pytest

from rfdan.fieldstate.hindsight import hindsight_state
from rfdan.fieldstate.reconstructor import look_grid
from rfdan.fieldstate.train_reconstructor import (
    elimination_state,
    looked_episodes,
    persistent_state,
    score_reconstruction,
)
from rfdan.registry import make_controllers
from rfdan.world.spec import IntRange, Spec
from rfdan.world.spec_file import load_spec
from rfdan.world.streams import generators

# 4 bands, one pair at most, width 2, period 2, duty 1, start 0, any phase and band:
# six hypotheses (band f in 0..2, phase 0..1), pair (f, ph) lights f when (t + ph) is
# even and f + 1 when it is odd.
TINY = Spec(name="tiny", number=IntRange(0, 1), width=IntRange(2, 2), period=IntRange(2, 2),
            duty_cycle=IntRange(1, 1), freq=None, start=IntRange(0, 0), bands=4, steps=4)


def test_a_later_look_settles_an_earlier_step_by_hand():
    # t0 band 1 on: the track holds (0, 1) and (1, 0). t1 band 3 off, t2 band 0 off say
    # nothing of the track; t3 band 0 off rules (0, 1) out (it lights 0 at t3). Only
    # (1, 0) is left: band 1 at even steps, band 2 at odd ones, t1 included.
    actions = np.array([[1, 3, 0, 0]])
    observed = np.array([[[1], [0], [0], [0]]], np.uint8)
    p = hindsight_state(actions, observed, TINY, assumed=TINY)
    assert p[0].tolist() == [[0, 1, 0, 0], [0, 0, 1, 0], [0, 1, 0, 0], [0, 0, 1, 0]]
    # The causal estimator at t1 still holds both: band 0 or band 2, a half each.
    causal = elimination_state(actions, observed, TINY, assumed=TINY)
    assert causal[0, 1].tolist() == [0.5, 0, 0.5, 0]
    assert causal[0, 3].tolist() == p[0, 3].tolist()   # the last step: the same sets


def test_the_undiscovered_pairs_share_by_hand():
    # No detection. t0 band 0 off rules out (0, 0); t1 band 3 off rules out (2, 0).
    # Left: (0, 1), (1, 0), (1, 1), (2, 1), weight 1/2 each, one pair possibly missing.
    actions = np.array([[0, 3]])
    observed = np.zeros((1, 2, 1), np.uint8)
    tiny = Spec(**{**TINY.__dict__, "steps": 2})
    assert hindsight_state(actions, observed, tiny, assumed=tiny).sum() == 0
    p = hindsight_state(actions, observed, tiny, undiscovered=True, assumed=tiny)
    # t0 lights 1, 1, 2, 3; t1 lights 0, 2, 1, 2.
    np.testing.assert_allclose(p[0], [[0, 0.5, 0.25, 0.25], [0.25, 0.25, 0.5, 0]], atol=1e-6)


@pytest.fixture(scope="module")
def random_looks_on_c2():
    c2 = load_spec("C2")
    (looks,) = make_controllers(("random",), c2, "looks")
    env_rng, look_rng = generators(5, 2)
    return c2, *looked_episodes(looks, c2, 6, env_rng, look_rng)


def test_the_numba_and_numpy_backends_agree():
    # A small world (the numpy twin is slow on the search space): up to two pairs, every
    # width, period, duty cycle and start of its ranges, random looks.
    small = Spec(name="small", number=IntRange(1, 2), width=IntRange(2, 3),
                 period=IntRange(3, 5), duty_cycle=IntRange(1, 2), freq=None,
                 start=IntRange(0, 3), bands=8, steps=20)
    (looks,) = make_controllers(("random",), small, "looks")
    env_rng, look_rng = generators(6, 2)
    actions, observed, _ = looked_episodes(looks, small, 4, env_rng, look_rng)
    assumed = Spec(**{**small.__dict__, "number": IntRange(0, 2)})
    for undiscovered in (False, True):
        fast = hindsight_state(actions, observed, small, undiscovered=undiscovered,
                               assumed=assumed)
        slow = hindsight_state(actions, observed, small, undiscovered=undiscovered,
                               backend="numpy", assumed=assumed)
        assert 0 < fast.sum() and ((fast > 0) & (fast < 1)).any()  # not a trivial case
        np.testing.assert_allclose(fast, slow, atol=1e-6)


def test_hindsight_knows_more_than_the_causal_estimator_and_the_last_look(random_looks_on_c2):
    c2, actions, observed, truth = random_looks_on_c2
    looked = look_grid(actions, observed, c2.bands)[:, 0]
    p = hindsight_state(actions, observed, c2)
    causal = elimination_state(actions, observed, c2)
    np.testing.assert_allclose(p[:, -1], causal[:, -1], atol=1e-6)  # the same final sets
    score = {name: score_reconstruction(q, truth, looked)["iou_unobserved"]
             for name, q in (("hindsight", p), ("causal", causal),
                             ("persistent", persistent_state(actions, observed, c2.bands)))}
    assert score["hindsight"] > score["causal"] + 0.05
    assert score["hindsight"] > score["persistent"] + 0.05
