"""The Q warm-up (``q_warmup_episodes``): after the M warm-up the expert still looks, and
the whole DAN, Q too, learns from its looks before Q's own looks fill the replay."""
from __future__ import annotations

import pytest
import torch
from rfdan.dan.config import TrainConfig
from rfdan.errors import ConfigError, RfdanError
from rfdan.control.expert import ExpertController
from rfdan.dan.learner import DANLearner, training_generators
from rfdan.world.sources import sample_source
from rfdan.control.rollout import rollout
from rfdan.world.spec_file import load_spec, spec_from_dict
from test_m_warmup import Q_WARM
from test_train import QUICK, TINY

# Q_WARM's same-seed, resume and CLI tests, beside the M warm-up's: tests/test_m_warmup.py


def learner(**changes) -> DANLearner:
    return DANLearner(spec_from_dict(TINY), TrainConfig().replace(**{**QUICK, **changes}))


def test_the_expert_looks_through_both_warm_ups_and_q_learns_in_the_second():
    assert QUICK["batch_episodes"] == 16
    lr = learner(**Q_WARM)
    rows = [lr.iterate(lr.next_batch(10**6)) for _ in range(3)]
    assert [r["episodes"] for r in rows] == [8, 24, 32]   # the Q warm-up ends on its last
    assert "loss_q" not in rows[0]                         # the M warm-up: M alone
    assert all(r["loss_q"] > 0 and "train_iou" not in r for r in rows[1:])
    env_rng, act_rng, _ = training_generators(lr.config)
    for start, n in ((0, 8), (8, 16), (24, 8)):            # every look so far is the expert's
        episodes = sample_source(lr.spec, n, env_rng)
        looks = rollout(ExpertController(lr.spec), episodes, act_rng)
        assert (lr.replay.state[start:start + n] == episodes.state).all()
        assert (lr.replay.actions[start:start + n] == looks.actions).all()
    assert lr.epsilon() == lr.config.epsilon_start         # Q's own looks start now
    before = {k: v.clone() for k, v in lr.net.q_head.state_dict().items()}
    row = lr.iterate(lr.next_batch(10**6))
    assert row["episodes"] == 48 and "train_iou" in row    # the agent looked
    assert lr.epsilon() < lr.config.epsilon_start
    after = lr.net.q_head.state_dict()
    assert not all(torch.equal(before[k], after[k]) for k in before)


def test_a_q_warm_up_alone_starts_with_full_steps():
    lr = learner(q_warmup_episodes=16, learn_batch=8)
    row = lr.iterate(lr.next_batch(10**6))
    assert row["episodes"] == 16 and row["loss_q"] > 0 and "train_iou" not in row
    assert lr.epsilon() == lr.config.epsilon_start


def test_bad_values_the_field_mode_and_the_multiclass_world_are_refused():
    with pytest.raises(ConfigError, match="q_warmup_episodes: must be at least 0, got -1"):
        TrainConfig().replace(q_warmup_episodes=-1)
    with pytest.raises(ConfigError, match="q_warmup_episodes: needs supervision: full"):
        TrainConfig().replace(q_warmup_episodes=8, supervision="looked", q_targets="taken")
    with pytest.raises(RfdanError, match="q_warmup_episodes: the expert is for the binary world"):
        DANLearner(load_spec("multiclass"), TrainConfig().replace(**{**QUICK, **Q_WARM,
                                                                     "m_warmup_episodes": 0}))
