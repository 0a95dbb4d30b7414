"""precision: bf16 (rfdan's, opt-in): the gradient step's forward and backward under
bfloat16 autocast, float32 weights and losses, held close to float32 on the same episodes;
float32 is the default and stays the exact path it was."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from rfdan.dan.config import ConfigError, TrainConfig, config_from_dict
from rfdan.dan.learner import DANLearner
from rfdan.world.spec_file import load_spec, spec_from_dict
from tiny import QUICK, TINY


def _step(config: TrainConfig, spec) -> tuple[dict[str, float], list[torch.Tensor], DANLearner]:
    """One learn step on replayed episodes, from the same weights and draws each time."""
    torch.manual_seed(0)
    learner = DANLearner(spec, config)
    learner.iterate()                        # collect (and one step) with these settings
    learner.net.load_state_dict(learner.target.state_dict())  # a known start for the step
    state = {k: v.clone() for k, v in learner.net.state_dict().items()}
    rng_state = learner.replay_rng.bit_generator.state
    losses = learner.learn()
    grads = [p.grad.detach().clone() for p in learner.net.parameters() if p.grad is not None]
    learner.net.load_state_dict(state)
    learner.replay_rng.bit_generator.state = rng_state
    return losses, grads, learner


@pytest.mark.parametrize("changes, spec", [
    ({"agent": "predictive"}, None),                      # the paper's DQN, P's loss, the gain
    ({"agent": "convlstm", "q_targets": "all"}, None),    # the all-action targets
    ({"agent": "infomax"}, None),
    ({"q_targets": "all", "counterfactual_actions": 3}, "multiclass"),  # classes
])
def test_bf16_losses_and_gradients_are_close_to_float32(changes, spec):
    source = spec_from_dict(TINY) if spec is None else load_spec(spec)
    base = TrainConfig().replace(**{**QUICK, "batch_episodes": 4, "learn_batch": 4,
                                    "device": "cpu", **changes})
    exact, exact_grads, _ = _step(base, source)
    half, half_grads, _ = _step(base.replace(precision="bf16"), source)
    assert exact.keys() == half.keys()
    for key in exact:  # bfloat16 keeps 8 bits of mantissa (measured: within 0.3%)
        assert half[key] == pytest.approx(exact[key], rel=0.02, abs=1e-4), key
    # The gradient's direction and size: relative norm of the difference, over all weights.
    difference = torch.sqrt(sum(((a - b) ** 2).sum() for a, b in zip(exact_grads, half_grads)))
    size = torch.sqrt(sum((a ** 2).sum() for a in exact_grads))
    assert float(difference / size) < 0.03  # measured 0.003-0.007
    assert any(not torch.equal(a, b) for a, b in zip(exact_grads, half_grads))  # it did change


def test_float32_is_the_default_and_bf16_keeps_float32_weights():
    assert TrainConfig().precision == "float32"
    _, _, learner = _step(TrainConfig().replace(**{**QUICK, "batch_episodes": 4,
                                                   "learn_batch": 4, "precision": "bf16"}),
                          spec_from_dict(TINY))
    assert {p.dtype for p in learner.net.parameters()} == {torch.float32}
    with pytest.raises(ConfigError, match="precision: must be one of float32, bf16"):
        config_from_dict({"precision": "fp16"}, "x.yaml")


def test_the_same_seed_twice_in_bf16_gives_the_same_losses():
    config = TrainConfig().replace(**{**QUICK, "batch_episodes": 4, "learn_batch": 4,
                                      "precision": "bf16"})
    first, _, _ = _step(config, spec_from_dict(TINY))
    second, _, _ = _step(config, spec_from_dict(TINY))
    assert first == second
    assert np.isfinite(list(first.values())).all()
