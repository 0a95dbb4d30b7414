"""Imitation in the M warm-up (``demo_margin``): Q learns to rank the expert's look first
with DQfD's large-margin loss, on the warm-up's expert-looked episodes."""
from __future__ import annotations

import pytest
import torch
from rfdan.dan.config import TrainConfig
from rfdan.dan.networks import unroll
from rfdan.dan.dqn import large_margin_loss
from rfdan.dan.inputs import episode_inputs
from rfdan.errors import ConfigError
from rfdan.feedback.retrain import retrain_config
from test_m_warmup import WARM, learner, q_head


def test_the_large_margin_loss_by_hand():
    q = torch.tensor([[[1.0, 2.0, 0.5],      # expert 0: max(1.0, 2.0 + .8, 0.5 + .8) - 1.0 = 1.8
                       [1.0, 2.0, 0.5]]])    # expert 1: max(1.0 + .8, 2.0, 0.5 + .8) - 2.0 = 0
    expert = torch.tensor([[0, 1]])
    assert large_margin_loss(q, expert, 0.8).item() == pytest.approx((1.8 + 0.0) / 2)
    # a lead smaller than the margin still costs: expert 1 ahead of 0 by 0.5 < 0.8
    q = torch.tensor([[[1.5, 2.0, 0.0]]])
    assert large_margin_loss(q, torch.tensor([[1]]), 0.8).item() == pytest.approx(0.3)
    assert large_margin_loss(q, torch.tensor([[1]]), 0.0).item() == 0.0


def test_q_learns_in_the_warm_up_and_comes_to_prefer_the_experts_looks():
    lr = learner(**WARM, demo_margin=0.5, lr=0.02)
    before = q_head(lr)
    rows = [lr.iterate() for _ in range(3)]                  # the whole warm-up, 20 episodes
    assert all(r["loss_q"] > 0 and r["loss_m"] > 0 for r in rows)
    after = q_head(lr)
    assert not all(torch.equal(before[k], after[k]) for k in before)   # Q learned, M-only did not
    index = torch.arange(lr.replay.size).numpy()
    first, agreed = lr.m_losses(index)["loss_q"].item(), greedy_agreement(lr)
    for _ in range(30):                                      # more imitation steps on the same looks
        lr.learn(m_only=True)
    assert lr.m_losses(index)["loss_q"].item() < 0.5 * first
    assert greedy_agreement(lr) > agreed + 0.2               # Q's greedy look is the expert's


def greedy_agreement(lr) -> float:
    """How often Q's greedy action is the expert's, over the replay's (expert) looks."""
    detections, actions = (torch.from_numpy(a[:lr.replay.size]) for a in
                           (lr.replay.detections, lr.replay.actions))
    with torch.no_grad():
        out, _ = unroll(lr.net, episode_inputs(detections, actions, lr.spec.receiver_bands))
    return float((out.q[:, :-1].argmax(2) == actions.long()).float().mean())


def test_without_a_warm_up_the_margin_is_refused_and_retraining_drops_it():
    with pytest.raises(ConfigError, match="demo_margin: needs m_warmup_episodes"):
        TrainConfig().replace(demo_margin=0.5)
    with pytest.raises(ConfigError, match="demo_margin: must be at least 0"):
        TrainConfig().replace(m_warmup_episodes=8, demo_margin=-1.0)
    parent = TrainConfig(m_warmup_episodes=96, demo_margin=0.5, episodes=400).__dict__
    assert retrain_config(parent, "parent.pt", 100, 0).demo_margin == 0.0
