"""Relabelled looks (``relabel_looks``): replayed episodes looked at anew, at random."""
from __future__ import annotations

import numpy as np
import pytest
from rfdan.dan.config import TrainConfig
from rfdan.errors import ConfigError
from rfdan.dan.learner import DANLearner
from rfdan.world.spec_file import spec_from_dict
from test_train import QUICK, TINY


def learner(**changes) -> DANLearner:
    return DANLearner(spec_from_dict(TINY), TrainConfig().replace(**{**QUICK, **changes}))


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
