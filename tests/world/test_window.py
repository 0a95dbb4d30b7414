"""The look window (rfdan/world/window.py): action count and covered bands, by hand, and
the DANs' torch twin held equal to it."""
from __future__ import annotations

import numpy as np
import torch

from rfdan.dan.inputs import window_mask as torch_window_mask
from rfdan.world.spec_file import load_spec
from rfdan.world.window import n_actions, window_bands, window_mask, window_table


def test_a_window_by_hand():
    # 5 bands, a 2-band receiver: 4 windows; action 3 covers bands 3 and 4.
    assert n_actions(5, 2) == 4 and n_actions(20, 1) == 20
    assert window_bands(np.array([0, 3]), 2).tolist() == [[0, 1], [3, 4]]
    assert window_mask(np.array(3), 5, 2).tolist() == [False, False, False, True, True]
    assert window_table(5, 2).astype(int).tolist() == [[1, 1, 0, 0, 0], [0, 1, 1, 0, 0],
                                                        [0, 0, 1, 1, 0], [0, 0, 0, 1, 1]]


def test_the_spec_and_the_torch_twin_agree():
    spec = load_spec("multiclass")  # a receiver of more than one band
    assert spec.n_actions == n_actions(spec.bands, spec.receiver_bands)
    actions = np.random.default_rng(0).integers(0, spec.n_actions, size=(3, 7))
    ours = window_mask(actions, spec.bands, spec.receiver_bands)                # (3, 7, F)
    twin = torch_window_mask(torch.from_numpy(actions), spec.bands, spec.receiver_bands)
    assert np.array_equal(ours, twin.numpy().astype(bool))
    rows = np.take_along_axis(ours, window_bands(actions, spec.receiver_bands), axis=2)
    assert rows.all() and ours.sum(axis=2).min() == spec.receiver_bands
