"""The world's ceiling (rfdan/world/ceiling.py) on episodes worked by hand, and on the very
episodes an evaluation scores."""
from __future__ import annotations

import numpy as np
import pytest

from rfdan.world.ceiling import ceiling_iou


def _codes(*steps):
    return np.array([steps], dtype=np.uint8)  # one episode, (1, T, F)


def test_a_pair_is_lost_only_where_its_band_first_comes_on_outside_the_window():
    # A pair of width 2 on bands 0-1 at steps 1 and 3 (period 2), one band a look. Step 1:
    # both bands first on, the window fixes one; step 3: both known. Right 3 of 4 -> 0.75.
    codes = _codes([0, 0, 0], [1, 1, 0], [0, 0, 0], [1, 1, 0])
    assert ceiling_iou(codes, 1) == pytest.approx([0.75])
    assert ceiling_iou(codes, 2) == pytest.approx([1.0])  # a 2-band window sees both


def test_a_burst_is_kept_on_a_step_and_its_going_off_is_a_false_alarm():
    # A burst on band 0 at steps 1-2, a hopper on band 1 at steps 1-3 (stays), band 2 quiet.
    # Step 1: burst and hopper both first on (missed), the window (ties: lowest) fixes the
    # burst. Step 2: both stay on (right). Step 3: the burst went off, reported on (false),
    # the window there fixes it; the hopper stays. Hits: burst 2 + hopper 2 of its 3 = 4;
    # union: 5 active cells, no false alarm left -> 0.8.
    codes = _codes([0, 0, 0], [2, 3, 0], [2, 3, 0], [0, 3, 0])
    assert ceiling_iou(codes, 1) == pytest.approx([0.8])
    # With a pair first on at step 3 on band 2, the window there must choose: the false
    # alarm on band 0 or the pair's first cell (one wrong cell each; ties: lowest band).
    # Hits: 4 + 0 = 4; union: 6 active + 0 false (fixed) -> 4/6.
    codes = _codes([0, 0, 0], [2, 3, 0], [2, 3, 0], [0, 3, 1])
    assert ceiling_iou(codes, 1) == pytest.approx([4 / 6])


def test_an_empty_episode_scores_one_and_bad_shapes_are_refused():
    assert ceiling_iou(np.zeros((2, 4, 3), np.uint8), 1) == pytest.approx([1.0, 1.0])
    with pytest.raises(ValueError, match="receiver_bands"):
        ceiling_iou(np.zeros((1, 4, 3), np.uint8), 4)
    with pytest.raises(ValueError, match="shape"):
        ceiling_iou(np.zeros((4, 3), np.uint8), 1)


def test_the_ceiling_is_scored_on_the_episodes_an_evaluation_scores():
    from rfdan.control.evaluate import ceiling_score, evaluate
    from rfdan.registry import make_controller
    from rfdan.world.spec_file import load_spec
    spec = load_spec("stationary")
    # The same seed's episodes: the scan's score there is below the ceiling, and the
    # ceiling of another seed's episodes differs (so the seed is what picks them).
    scan = evaluate(make_controller("scan", spec), spec, episodes=20, seed=3).cumulative_iou
    assert ceiling_score(spec, 20, 3) > scan
    assert ceiling_score(spec, 20, 3) != ceiling_score(spec, 20, 4)
    from rfdan.world.sources import sample_source
    from rfdan.world.streams import generators
    batch = sample_source(spec, 20, generators(3, 2)[0])
    assert ceiling_score(spec, 20, 3) == pytest.approx(ceiling_iou(batch.state, 1).mean())
