"""Fine-tuning on partial observations (supervision: looked; Table 4 row 6)."""
from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from rfdan.dan.config import TrainConfig
from rfdan.errors import ConfigError
from rfdan.dan.inputs import window_mask
from rfdan.dan.learner import DANLearner
from rfdan.dan.rewards import wbce
from rfdan.world.spec_file import spec_from_dict
from tiny import learner


def taken_learner(**changes) -> DANLearner:
    """The paper's Q rule, which partial supervision needs."""
    return learner(**{"q_targets": "taken", **changes})


def test_masked_wbce_by_hand():
    logits, truth = torch.zeros(2), torch.tensor([1.0, 0.0])
    # BCE at logit 0 is ln 2 for either label; the empty position weighs 0.3.
    assert wbce(logits, truth, 0.3, torch.tensor([1.0, 0.0])).item() == pytest.approx(math.log(2))
    assert wbce(logits, truth, 0.3, torch.tensor([1.0, 1.0])).item() == pytest.approx(
        1.3 * math.log(2) / 2)


def test_window_mask_by_hand():
    mask = window_mask(torch.tensor([[0, 2]]), 4, 2)
    assert mask.tolist() == [[[1, 1, 0, 0], [0, 0, 1, 1]]]


@pytest.mark.parametrize("agent", ["convlstm", "predictive"])
def test_looked_supervision_never_reads_the_state(agent):
    looked, full = taken_learner(agent=agent, supervision="looked"), taken_learner(agent=agent)
    for lr in (looked, full):
        lr.iterate()
        index = np.arange(8)
        before = {k: v.item() for k, v in lr.losses(index).items()}
        lr.replay.state[:] = np.random.default_rng(0).integers(0, 2, lr.replay.state.shape)
        after = {k: v.item() for k, v in lr.losses(index).items()}
        lr.result = (before, after)
    assert looked.result[0] == looked.result[1]   # the truth was never read
    assert full.result[0] != full.result[1]       # (while full supervision reads it)


def test_looked_supervision_is_refused_where_it_cannot_work():
    with pytest.raises(ConfigError, match="supervision: looked needs q_targets: taken"):
        TrainConfig().replace(supervision="looked", q_targets="all")
    with pytest.raises(ConfigError, match="supervision: looked needs"):
        TrainConfig().replace(supervision="looked", q_targets="taken", agent="infomax")
    with pytest.raises(ConfigError, match="supervision: must be one of full, looked"):
        TrainConfig().replace(supervision="nowhere")
