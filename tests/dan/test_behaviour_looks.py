"""Whose looks the learner collects and replays (rfdan/dan/learner.py; opt-in, not the
paper's): expert looks (``expert_looks``: a share of each collected batch looked at by the
expert) and relabelled looks (``relabel_looks``: replayed episodes looked at anew, at random)."""
from __future__ import annotations

import numpy as np
import pytest

from rfdan.control.expert import ExpertController
from rfdan.control.rollout import rollout
from rfdan.dan.config import TrainConfig
from rfdan.dan.learner import DANLearner, training_generators
from rfdan.errors import ConfigError, RfdanError
from rfdan.world.sources import sample_source
from rfdan.world.spec_file import load_spec, spec_from_dict
from tiny import QUICK, learner


# -- Expert looks (``expert_looks``): a share of each collected batch looked at by the expert.

def test_the_first_share_of_a_batch_is_the_experts_episodes_and_the_rest_the_agents():
    lr = learner(expert_looks=0.25)                   # 16 episodes a batch: 4 the expert's
    lr.iterate()
    env_rng, act_rng, _ = training_generators(lr.config)
    episodes = sample_source(lr.spec, 16, env_rng)    # the draws the learner made, in its order
    looks = rollout(ExpertController(lr.spec), episodes, act_rng)
    assert lr.replay.size == 16 and lr.episodes == 16
    assert (lr.replay.state[:16] == episodes.state).all()
    same = (lr.replay.actions[:16] == looks.actions).all(axis=1)   # (16,) episode by episode
    assert same[:4].all()                             # the expert looked at the first four
    assert not same[4:].any()                         # the agent (epsilon 1: at random) the rest


def test_the_share_is_rounded_and_the_agent_keeps_one_episode():
    lr = learner(expert_looks=0.9)
    lr.iterate(1)                                     # round(0.9) = 1, but the agent keeps it
    assert lr.replay.size == 1
    lr.iterate(10)                                    # 9 shown, 1 the agent's
    assert lr.replay.size == 11 and lr.episodes == 11


def test_same_seed_twice_gives_the_same_replay_and_losses():
    a, b = learner(expert_looks=0.5), learner(expert_looks=0.5)
    for lr in (a, b):
        lr.iterate()
        lr.iterate()
    assert (a.replay.actions == b.replay.actions).all()
    la = {k: v.item() for k, v in a.losses(np.arange(8)).items()}
    lb = {k: v.item() for k, v in b.losses(np.arange(8)).items()}
    assert la == lb


def test_no_share_draws_nothing_more():
    plain, zero = learner(), learner(expert_looks=0.0)
    for lr in (plain, zero):
        lr.iterate()
    assert (plain.replay.state == zero.replay.state).all()
    assert (plain.replay.actions == zero.replay.actions).all()


def test_bad_shares_and_the_multiclass_world_are_refused():
    with pytest.raises(ConfigError, match=r"expert_looks: must be in \[0, 1\), got 1.0"):
        TrainConfig().replace(expert_looks=1.0)
    with pytest.raises(ConfigError, match="expert_looks: must be in"):
        TrainConfig().replace(expert_looks=-0.1)
    with pytest.raises(RfdanError, match="expert_looks: the expert is for the binary world"):
        DANLearner(load_spec("multiclass"), TrainConfig().replace(**{**QUICK, "expert_looks": 0.5}))


# -- Relabelled looks (``relabel_looks``): replayed episodes looked at anew, at random.

def test_relabelled_episodes_are_whole_and_the_rest_untouched():
    lr = learner(relabel_looks=0.5)
    taken = np.zeros((400, 24), dtype=np.int64) + 3
    out = lr.relabelled(taken)
    changed = (out != taken).any(axis=1)
    assert 150 < changed.sum() < 250                      # about half the episodes
    assert (out[~changed] == 3).all()                     # the others keep their looks
    assert out.min() >= 0 and out.max() == 8 - 1          # every action of 8 bands, k = 1
    assert (out[changed] != 3).mean() > 0.8               # random looks, not shifted ones
    assert out.dtype == taken.dtype


def test_relabelling_is_seeded_and_reaches_the_losses():
    a, b, plain = learner(relabel_looks=1.0), learner(relabel_looks=1.0), learner()
    for lr in (a, b, plain):
        lr.iterate()
    index = np.arange(8)
    la = {k: v.item() for k, v in a.losses(index).items()}
    lb = {k: v.item() for k, v in b.losses(index).items()}
    lp = {k: v.item() for k, v in plain.losses(index).items()}
    assert la == lb                     # same seed, same draws, same losses
    assert la["loss_m"] != lp["loss_m"]           # M is trained on other looks than the taken ones


def test_config_refuses_bad_relabel_looks():
    with pytest.raises(ConfigError, match="relabel_looks: must be in"):
        TrainConfig().replace(relabel_looks=1.5)
    with pytest.raises(ConfigError, match="relabel_looks: needs supervision: full"):
        TrainConfig().replace(relabel_looks=0.5, supervision="looked", q_targets="taken")
