"""Tiny worlds and configs the tests share: small enough that a training run takes seconds.

A helper module, not a test module (``pythonpath = ["tests"]`` in pyproject.toml puts it
on the path); fixtures live in ``conftest.py``.
"""
from __future__ import annotations

import torch

from rfdan.dan.config import TrainConfig
from rfdan.dan.learner import DANLearner
from rfdan.world.spec_file import spec_from_dict

# One pair, 8 bands, 24 steps: the smallest world a DAN can learn something in.
TINY = {"number": 1, "width": 2, "period": 4, "duty_cycle": 2, "freq": "rand", "start": 0,
        "phase": 0, "bands": 8, "steps": 24}
QUICK = dict(episodes=64, batch_episodes=16, learn_batch=8, replay_episodes=64,
             channels=8, layers=1, eval_every=2, eval_episodes=16, threads=1)
WARM = dict(m_warmup_episodes=20, learn_batch=8)  # 8 + 8 + 4 warm-up episodes, then 16 a batch
# 8 M-only episodes, then 16 + 8 expert-led full steps (QUICK collects 16 a batch), then Q's own
Q_WARM = dict(m_warmup_episodes=8, q_warmup_episodes=24, learn_batch=8)


def quick(**changes) -> TrainConfig:
    """QUICK's training config with ``changes``."""
    return TrainConfig().replace(**{**QUICK, **changes})


def learner(**changes) -> DANLearner:
    """A learner on TINY with QUICK's config and ``changes``."""
    return DANLearner(spec_from_dict(TINY), quick(**changes))


def q_head(lr: DANLearner) -> dict[str, torch.Tensor]:
    """A copy of the Q head's weights."""
    return {k: v.clone() for k, v in lr.net.q_head.state_dict().items()}


def assert_same_run(a, b):
    """Two run directories hold the same logs, config and weights."""
    for name in ("metrics.csv", "config.yaml"):
        assert (a / name).read_bytes() == (b / name).read_bytes()
    weights_a = torch.load(a / "model.pt", weights_only=True)["state_dict"]
    weights_b = torch.load(b / "model.pt", weights_only=True)["state_dict"]
    assert all(torch.equal(weights_a[k], weights_b[k]) for k in weights_a)
