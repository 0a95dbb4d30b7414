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


def _masked_losses_by_hand(lr: DANLearner, index: np.ndarray) -> dict[str, float]:
    """``supervision: looked``'s M loss and Q loss recomputed in numpy from the networks'
    outputs: WBCE over the looked positions only, and a soft IoU reward of M's prediction
    scored on the looked bands only (outside them a band is neither on nor off)."""
    from rfdan.dan.inputs import episode_inputs
    from rfdan.dan.networks import unroll
    c, k, bands = lr.config, lr.spec.receiver_bands, lr.spec.bands
    detections = torch.from_numpy(lr.replay.detections[index])
    actions = torch.from_numpy(lr.replay.actions[index])
    inputs = episode_inputs(detections, actions, k, on_off=c.net.on_off_ages)
    with torch.no_grad():
        out, target = unroll(lr.net, inputs)[0], unroll(lr.target, inputs)[0]
    a = actions.numpy()
    looked = (np.arange(bands)[None, None] >= a[..., None]) & \
        (np.arange(bands)[None, None] < a[..., None] + k)                    # (B, T, F)
    y = detections.numpy().astype(float) * looked                          # what was seen
    m = out.m[:, 1:].double().numpy()                                      # M's logits
    prob = 1 / (1 + np.exp(-m))
    bce = -(y * np.log(prob) + (1 - y) * np.log(1 - prob))
    weight = y + (1 - y) * c.empty_weight
    loss_m = (bce * weight * looked).sum() / looked.sum()
    p = prob * looked
    inter = (y * p).sum(-1)
    union = y.sum(-1) + p.sum(-1) - inter
    reward = np.where(union > 0, inter / np.maximum(union, 1e-12), 1.0)    # (B, T)
    target_q = reward.copy()
    target_q[:, :-1] += c.gamma * target.q[:, 1:-1].double().numpy().max(-1)
    q_taken = np.take_along_axis(out.q[:, :-1].double().numpy(), a[..., None], 2)[..., 0]
    d = np.abs(q_taken - target_q)
    loss_q = np.where(d < 1, 0.5 * d ** 2, d - 0.5).mean()                 # Huber, beta 1
    return {"loss_m": loss_m, "loss_q": loss_q}


def test_looked_supervision_masks_m_and_the_reward_through_the_training_loss():
    """The losses the trainer calls, against the hand computation: they fail if M's WBCE
    counts the unlooked bands as "off", or if the reward scores every band."""
    lr = taken_learner(supervision="looked", soft_reward=True, reward="in_iou")
    lr.iterate()
    lr.net.eval()  # no dropout anywhere, but say so: the same forward both times
    index = np.arange(8)
    got = {k: v.item() for k, v in lr.losses(index).items()}
    want = _masked_losses_by_hand(lr, index)
    assert set(got) == {"loss_m", "loss_q"}
    assert got["loss_m"] == pytest.approx(want["loss_m"], rel=1e-5)
    assert got["loss_q"] == pytest.approx(want["loss_q"], rel=1e-5)
