"""The M warm-up (``m_warmup_episodes``): the expert looks and only M (and P) learn, then Q."""
from __future__ import annotations

import csv

import numpy as np
import pytest
import torch
import yaml
from rfdan.dan.config import TrainConfig
from rfdan.errors import ConfigError, RfdanError
from rfdan.control.expert import ExpertController
from rfdan.dan.learner import DANLearner, training_generators
from rfdan.world.sources import sample_source
from rfdan.control.rollout import rollout
from rfdan.world.spec_file import load_spec, spec_from_dict
from rfdan.dan.train import train
from test_train import QUICK, TINY, assert_same_run, quick

WARM = dict(m_warmup_episodes=20, learn_batch=8)  # 8 + 8 + 4 warm-up episodes, then 16 a batch
# 8 M-only episodes, then 16 + 8 expert-led full steps (QUICK collects 16 a batch), then Q's own
Q_WARM = dict(m_warmup_episodes=8, q_warmup_episodes=24, learn_batch=8)


def learner(**changes) -> DANLearner:
    return DANLearner(spec_from_dict(TINY), TrainConfig().replace(**{**QUICK, **changes}))


def q_head(lr: DANLearner) -> dict[str, torch.Tensor]:
    return {k: v.clone() for k, v in lr.net.q_head.state_dict().items()}


def test_warm_up_batches_are_the_experts_and_leave_q_alone():
    lr = learner(**WARM)
    before, m_before = q_head(lr), lr.net.m_head.weight.clone()
    rows = [lr.iterate() for _ in range(3)]
    assert [r["episodes"] for r in rows] == [8, 16, 20]        # learn_batch each, then the rest
    assert all("loss_q" not in r and r["loss_m"] > 0 for r in rows)
    env_rng, act_rng, _ = training_generators(lr.config)
    for start, n in ((0, 8), (8, 8), (16, 4)):                 # the draws the learner made
        episodes = sample_source(lr.spec, n, env_rng)
        looks = rollout(ExpertController(lr.spec), episodes, act_rng)
        assert (lr.replay.state[start:start + n] == episodes.state).all()
        assert (lr.replay.actions[start:start + n] == looks.actions).all()
    after = q_head(lr)
    assert all(torch.equal(before[k], after[k]) for k in before)   # Q has not learned yet
    assert not torch.equal(m_before, lr.net.m_head.weight)         # M has
    assert lr.updates == 3


def test_the_warm_up_batch_sets_the_warm_up_steps_not_the_dans():
    lr = learner(**WARM, m_warmup_batch=4)
    seen = []
    m_losses, losses = lr.m_losses, lr.losses
    lr.m_losses = lambda index: seen.append(("m", len(index))) or m_losses(index)
    lr.losses = lambda index: seen.append(("q", len(index))) or losses(index)
    rows = [lr.iterate() for _ in range(6)]
    assert [r["episodes"] for r in rows] == [4, 8, 12, 16, 20, 20 + QUICK["batch_episodes"]]
    assert seen == [("m", 4)] * 5 + [("q", 8)]               # then learn_batch again
    with pytest.raises(ConfigError, match="m_warmup_batch: must be in"):
        TrainConfig().replace(m_warmup_batch=TrainConfig().replay_episodes + 1)


def test_q_learns_after_the_warm_up_from_the_warmed_m_with_a_fresh_epsilon():
    lr = learner(**WARM)
    for _ in range(3):
        lr.iterate()
    target, online = lr.target.state_dict(), lr.net.state_dict()
    assert all(torch.equal(target[k], online[k]) for k in online)  # copied at the boundary
    assert lr.epsilon() == lr.config.epsilon_start                 # the schedule starts now
    before = q_head(lr)
    row = lr.iterate()
    assert row["episodes"] == 36 and row["loss_q"] > 0
    after = q_head(lr)
    assert not all(torch.equal(before[k], after[k]) for k in before)
    assert lr.epsilon() < lr.config.epsilon_start


def test_warm_up_losses_are_the_full_steps_m_and_p_terms():
    for agent in ("convlstm", "predictive"):
        lr = learner(agent=agent, **WARM)
        lr.iterate()
        index = np.arange(8)
        full, alone = lr.losses(index), lr.m_losses(index)
        assert sorted(alone) == sorted(k for k in full if k != "loss_q")
        for k in alone:
            assert torch.allclose(full[k], alone[k]), (agent, k)


@pytest.mark.parametrize("warm, stop", [(dict(m_warmup_episodes=24, learn_batch=8), 16),
                                        (Q_WARM, 24)], ids=["M warm-up", "Q warm-up"])
def test_same_seed_twice_and_a_resume_inside_a_warm_up_give_the_same_run(tmp_path, warm, stop):
    spec = spec_from_dict(TINY)
    config = quick(**warm)
    train(spec, config, tmp_path / "a")
    train(spec, config, tmp_path / "b")
    assert_same_run(tmp_path / "a", tmp_path / "b")
    train(spec, config.replace(episodes=stop), tmp_path / "resumed")   # stops inside it
    train(spec, config, tmp_path / "resumed", resume=True, extend_to=config.episodes)
    assert_same_run(tmp_path / "a", tmp_path / "resumed")


@pytest.mark.parametrize("warm, episodes", [(WARM, 36), (Q_WARM, 48)],
                         ids=["M warm-up", "Q warm-up"])
def test_rfdan_train_runs_a_warm_up(run_cli, tmp_path, warm, episodes):
    spec, cfg = tmp_path / "tiny.yaml", tmp_path / "warm.yaml"
    spec.write_text(yaml.safe_dump(TINY))
    cfg.write_text(yaml.safe_dump({**QUICK, **warm}))
    res = run_cli("train", "--spec", spec, "--config", cfg, "--episodes", str(episodes),
                  "--out", tmp_path / "run")
    assert res.code == 0, res.err        # the progress line of a warm-up iteration
    assert f"trained {episodes} episodes" in res.out


def test_bad_values_the_field_mode_and_the_multiclass_world_are_refused():
    with pytest.raises(ConfigError, match="m_warmup_episodes: must be at least 0, got -1"):
        TrainConfig().replace(m_warmup_episodes=-1)
    with pytest.raises(ConfigError, match="m_warmup_episodes: needs supervision: full"):
        TrainConfig().replace(m_warmup_episodes=8, supervision="looked", q_targets="taken")
    with pytest.raises(RfdanError, match="m_warmup_episodes: the expert is for the binary world"):
        DANLearner(load_spec("multiclass"), TrainConfig().replace(**{**QUICK, **WARM}))


def test_validation_comes_every_eval_every_full_iterations_worth_of_episodes(tmp_path):
    # warm-up iterations of 8 episodes (8, 16, 24), then 16 a batch (40, 56) and the rest (64);
    # eval_every 2 of 16-episode batches: a validation each time 32 more episodes have gone,
    # not every second (short) warm-up iteration
    config = quick(m_warmup_episodes=24, learn_batch=8)
    train(spec_from_dict(TINY), config, tmp_path / "run")
    with open(tmp_path / "run" / "metrics.csv") as f:
        rows = list(csv.DictReader(f))
    assert [int(r["episodes"]) for r in rows] == [8, 16, 24, 40, 56, 64]
    assert [int(r["episodes"]) for r in rows if r["eval_cumulative_iou"]] == [40, 64]
