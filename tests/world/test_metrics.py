"""IoU metrics on hand-worked cases."""
from __future__ import annotations

import numpy as np
import pytest

from rfdan.world.metrics import (band_coverage, block_iou, cumulative_iou, differential_block_iou,
                           instantaneous_iou, intersection_union)

# One episode, 4 steps, 3 bands.
TRUTH = np.array([[[1, 0, 0],
                   [1, 1, 0],
                   [0, 0, 0],
                   [0, 1, 0]]], dtype=np.uint8)
PRED = np.array([[[0.9, 0.0, 0.0],     # hit:            I=1, U=1
                  [0.6, 0.2, 0.7],     # hit, miss, FA:  I=1, U=3
                  [0.0, 0.0, 0.0],     # empty, empty:   I=0, U=0 -> IoU 1
                  [0.0, 0.5, 0.5]]])   # 0.5 counts on:  I=1, U=2


def test_intersection_union_binary_and_soft():
    inter, union = intersection_union(TRUTH, PRED)
    assert inter.tolist() == [[1, 1, 0, 1]] and union.tolist() == [[1, 3, 0, 2]]
    inter, union = intersection_union(TRUTH, PRED, soft=True)
    np.testing.assert_allclose(inter, [[0.9, 0.8, 0.0, 0.5]])
    np.testing.assert_allclose(union, [[1.0, 2 + 1.5 - 0.8, 0.0, 1 + 1.0 - 0.5]])


def test_instantaneous_iou_and_empty_convention():
    np.testing.assert_allclose(instantaneous_iou(TRUTH, PRED), [[1, 1 / 3, 1, 1 / 2]])
    np.testing.assert_allclose(instantaneous_iou(TRUTH, PRED, soft=True),
                               [[0.9, 0.8 / 2.7, 1.0, 0.5 / 1.5]])


def test_cumulative_sums_intersections_and_unions():
    # I: 1, 2, 2, 3 ; U: 1, 4, 4, 6 -- not the mean of per-step ratios.
    np.testing.assert_allclose(cumulative_iou(TRUTH, PRED), [[1, 2 / 4, 2 / 4, 3 / 6]])


def test_block_iou_windows():
    # block 2: steps (0), (0,1), (1,2), (2,3)
    np.testing.assert_allclose(block_iou(TRUTH, PRED, 2), [[1, 2 / 4, 1 / 3, 1 / 2]])
    np.testing.assert_allclose(block_iou(TRUTH, PRED, 1), instantaneous_iou(TRUTH, PRED))
    np.testing.assert_allclose(block_iou(TRUTH, PRED, 10), cumulative_iou(TRUTH, PRED))


def test_differential_block_iou():
    # block 2: BIoU(t-2..t) - BIoU(t-2..t-1)
    # t=0: 1 - 0 ; t=1: 2/4 - 1 ; t=2: 2/4 - 2/4 ; t=3: (I 2, U 5) 2/5 - (I 1, U 3) 1/3
    np.testing.assert_allclose(differential_block_iou(TRUTH, PRED, 2),
                               [[1, -0.5, 0, 2 / 5 - 1 / 3]])


def test_batched_over_episodes_and_shapes_checked():
    truth = np.concatenate([TRUTH, 1 - TRUTH])
    pred = np.concatenate([PRED, 1 - PRED])
    out = block_iou(truth, pred, 3)
    assert out.shape == (2, 4)
    np.testing.assert_allclose(out[0], block_iou(TRUTH, PRED, 3)[0])
    with pytest.raises(ValueError):
        instantaneous_iou(TRUTH, PRED[:, :3])
    with pytest.raises(ValueError):
        block_iou(TRUTH, PRED, 0)


def test_band_coverage_counts_each_band_once():
    actions = np.array([[0, 0, 0, 0],      # the same window: 2 of 8 bands
                        [0, 2, 4, 6],      # a sweep: all 8
                        [0, 1, 2, 1]])     # overlapping windows: bands 0..3
    assert band_coverage(actions, bands=8, receiver_bands=2).tolist() == [0.25, 1.0, 0.5]
