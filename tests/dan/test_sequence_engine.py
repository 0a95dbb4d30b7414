"""The sequence engine against its step-by-step twin (``engine: sequence`` / ``step``).

``rfdan/dan/networks.py``'s :meth:`sequence` runs the input encoder, the input half of
each gate convolution and the heads once over a whole sequence, and
``rfdan/dan/counterfactual.py``'s batched targets step every counterfactual action of
every chosen step in a few calls; the step-wise paths stay as reference twins. These
tests hold outputs, gradients and targets equal: float64 to 1e-10, float32 to 1e-5.
"""
from __future__ import annotations

import numpy as np
import pytest
import torch

from rfdan.dan import convlstm, counterfactual as cf
from rfdan.dan.config import NetSize, TrainConfig
from rfdan.dan.inputs import episode_inputs
from rfdan.dan.networks import NetConfig, build_network, unroll, unroll_steps
from rfdan.world.observation import channels

TOLERANCE = {torch.float64: 1e-10, torch.float32: 1e-5}

NETS = [  # (kind, predictive, receiver bands, classes, on/off ages)
    ("convlstm", False, 1, 0, False),
    ("convlstm", True, 2, 0, True),
    ("convlstm", False, 1, 3, False),
    ("convlstm", True, 3, 2, False),
    ("dense-shared", False, 1, 0, False),
    ("dense-shared", True, 2, 0, True),
    ("dense-separate", False, 3, 0, False),
    ("dense-separate", True, 1, 0, False),
]


def _net(kind, predictive, k, classes, on_off, dtype, bands=9):
    torch.manual_seed(7)
    config = NetConfig(kind=kind, bands=bands, receiver_bands=k, channels=6, layers=2,
                       predictive=predictive, classes=classes, on_off_ages=on_off)
    return build_network(config).to(dtype)


def _close(a, b, dtype):
    tol = TOLERANCE[dtype]
    torch.testing.assert_close(a, b, rtol=tol, atol=tol)


def _loss(out):
    """A scalar that reads every output, weighted so no gradient cancels."""
    total = (out.m * 1.3).sum() + (out.q ** 2).sum()
    if out.p is not None:
        total = total + (out.p * 0.7).sum()
    if out.c is not None:
        total = total + (out.c.tanh()).sum()
    return total


def test_steps_per_chunk_counts_band_rows():
    """512 rows of 20 bands a call (the size measured fastest), fewer rows of more bands."""
    assert convlstm.steps_per_chunk(32, 20) == 16      # 10,240 // 640
    assert convlstm.steps_per_chunk(8, 100) == 12      # 10,240 // 800
    assert convlstm.steps_per_chunk(1000, 100) == 1    # never zero


# band_rows 60: chunks of 2 steps for 3 episodes of 9 bands, so every chunked call
# (encoder, input half of the gates, heads) is split and joined.
@pytest.mark.parametrize("band_rows", [convlstm.INPUT_CHUNK_BAND_ROWS, 60])
@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
@pytest.mark.parametrize("kind, predictive, k, classes, on_off", NETS)
def test_sequence_outputs_and_gradients_equal_the_step_twin(monkeypatch, kind, predictive, k,
                                                            classes, on_off, dtype, band_rows):
    monkeypatch.setattr(convlstm, "INPUT_CHUNK_BAND_ROWS", band_rows)
    net = _net(kind, predictive, k, classes, on_off, dtype)
    x = torch.randn(3, 11, channels(classes, on_off), 9, dtype=dtype)
    grads = []
    outs = []
    for engine in ("step", "sequence"):
        net.zero_grad()
        out, state = unroll(net, x, engine=engine)
        _loss(out).backward()
        outs.append((out, state))
        grads.append([p.grad.clone() for p in net.parameters()])
    (a, state_a), (b, state_b) = outs
    for u, v in zip(a, b):
        assert (u is None) == (v is None)
        if u is not None:
            assert u.shape == v.shape
            _close(u, v, dtype)
    for u, v in zip(torch.utils._pytree.tree_leaves(state_a),
                    torch.utils._pytree.tree_leaves(state_b)):
        _close(u, v, dtype)
    for g_step, g_seq in zip(*grads):
        _close(g_step, g_seq, dtype)


@pytest.mark.parametrize("kind, predictive, k, classes, on_off", NETS[:6:2])
def test_sequence_carries_a_state_and_keeps_every_step(kind, predictive, k, classes, on_off):
    """Two halves from the carried state equal the whole; the kept states at position t
    are the state after t + 1 steps of the twin."""
    net = _net(kind, predictive, k, classes, on_off, torch.float64)
    x = torch.randn(2, 8, channels(classes, on_off), 9, dtype=torch.float64)
    whole, _, kept = net.sequence(x, keep_states=True)
    first, mid, _ = net.sequence(x[:, :3])
    second, _, _ = net.sequence(x[:, 3:], mid)
    _close(torch.cat([first.m, second.m], 1), whole.m, torch.float64)
    _, after_five = unroll_steps(net, x[:, :5])
    leaves = torch.utils._pytree.tree_leaves(kept)
    for step_leaf, kept_leaf in zip(torch.utils._pytree.tree_leaves(after_five), leaves):
        _close(step_leaf, kept_leaf[4], torch.float64)


@pytest.mark.parametrize("kind, predictive, k, classes, on_off", NETS)
def test_branches_equal_steps_from_a_repeated_state(kind, predictive, k, classes, on_off):
    net = _net(kind, predictive, k, classes, on_off, torch.float64)
    x = torch.randn(2, 6, channels(classes, on_off), 9, dtype=torch.float64)
    _, state = unroll_steps(net, x[:, :4])
    branches = torch.randn(2, 5, channels(classes, on_off), 9, dtype=torch.float64)
    out = net.step_branches(branches, state)
    reference, _ = net.step(branches.flatten(0, 1), cf._repeat_state(state, 5))
    for u, v in zip(reference, out):
        if u is not None:
            _close(u, v, torch.float64)


def _episodes(k, bands=8, batch=3, steps=9, classes=0, seed=5):
    rng = np.random.default_rng(seed)
    truth = torch.from_numpy((rng.random((batch, steps, bands)) < 0.3).astype(np.uint8))
    actions = torch.from_numpy(rng.integers(0, bands - k + 1, size=(batch, steps)))
    if not classes:
        return truth, actions, None, None
    codes = torch.from_numpy(rng.integers(1, classes + 1, size=truth.shape)) * truth
    scores = torch.from_numpy(rng.random((batch, steps, bands, classes)))
    return truth, actions, codes, scores


TARGET_CASES = [  # (agent, reward, kind, k, counterfactual_actions, on/off, stride, classes)
    ("convlstm", "in_iou", "convlstm", 1, 0, False, 1, 0),
    ("convlstm", "db_iou", "convlstm", 2, 0, True, 3, 0),
    ("predictive", "db_iou", "convlstm", 1, 4, False, 2, 0),
    ("predictive", "in_iou", "convlstm", 2, 0, False, 1, 0),
    ("infomax", "in_iou", "convlstm", 1, 0, False, 4, 0),
    ("infomax", "in_iou", "convlstm", 1, 3, False, 1, 0),
    ("convlstm", "db_iou", "convlstm", 1, 0, False, 2, 3),
    ("predictive", "in_iou", "convlstm", 1, 5, False, 1, 2),
    ("predictive", "in_iou", "dense-shared", 2, 0, False, 2, 0),
    ("convlstm", "db_iou", "dense-separate", 1, 3, False, 1, 0),
]


@pytest.mark.parametrize("branch_band_rows", [cf.BRANCH_BAND_ROWS, 240])
@pytest.mark.parametrize("agent, reward, kind, k, sampled, on_off, stride, classes",
                         TARGET_CASES)
def test_batched_targets_equal_the_stepwise_walk(monkeypatch, agent, reward, kind, k, sampled,
                                                 on_off, stride, classes, branch_band_rows):
    """Every action's target, and the random subsets drawn, equal the step-wise walk's
    (``branch_band_rows`` 240 splits the counterfactual steps over several calls)."""
    monkeypatch.setattr(cf, "BRANCH_BAND_ROWS", branch_band_rows)
    config = TrainConfig(agent=agent, reward=reward, counterfactual_stride=stride, block=2,
                         counterfactual_actions=sampled, net=NetSize(on_off_ages=on_off),
                         soft_reward=True)
    net = _net(kind, agent != "convlstm", k, classes, on_off, torch.float64, bands=8)
    truth, actions, codes, scores = _episodes(k, classes=classes)
    inputs = episode_inputs(truth, actions, k, scores, on_off).double()
    steps = cf.target_steps(9, stride, 1)
    results = [walk(net, inputs, truth, truth, actions, config, k, steps, codes, scores,
                    np.random.default_rng(2))
               for walk in (cf.counterfactual_targets_stepwise, cf.counterfactual_targets)]
    (a, subsets_a), (b, subsets_b) = results
    assert a.shape == b.shape == (3, len(steps), sampled or 8 - k + 1)
    _close(a, b, torch.float64)
    for x, y in zip(subsets_a, subsets_b):
        assert (x is None and y is None) or torch.equal(x, y)


@pytest.mark.parametrize("agent, q_targets", [("convlstm", "all"), ("predictive", "taken"),
                                              ("infomax", "all")])
def test_the_losses_and_their_gradients_agree_across_engines(agent, q_targets):
    """What a gradient step sees: every loss term and its gradients, float32."""
    truth, actions, _, _ = _episodes(1, bands=8)
    grads, losses = [], []
    for engine in ("step", "sequence"):
        config = TrainConfig(agent=agent, q_targets=q_targets, engine=engine,
                             counterfactual_stride=2)
        net = _net("convlstm", agent != "convlstm", 1, 0, False, torch.float32, bands=8)
        inputs = episode_inputs(truth, actions, 1)
        if q_targets == "all":
            terms = cf.counterfactual_losses(net, net, inputs, truth, truth, actions, config, 1)
        else:
            from rfdan.dan.dqn import dqn_losses
            terms = dqn_losses(net, net, inputs, truth, actions, config)
        sum(terms.values()).backward()
        losses.append({key: v.detach() for key, v in terms.items()})
        grads.append([p.grad for p in net.parameters()])
    assert losses[0].keys() == losses[1].keys()
    for key in losses[0]:
        _close(losses[0][key], losses[1][key], torch.float32)
    for u, v in zip(*grads):
        _close(u, v, torch.float32)


def test_the_config_names_the_engine():
    from rfdan.errors import ConfigError
    from rfdan.dan.config import config_from_dict
    assert TrainConfig().engine == "sequence"
    with pytest.raises(ConfigError, match="engine: must be one of sequence, step"):
        config_from_dict({"engine": "fast"}, "x.yaml")
    with pytest.raises(ValueError, match="engine"):
        unroll(_net("convlstm", False, 1, 0, False, torch.float32), torch.zeros(1, 2, 4, 9),
               engine="fast")


@pytest.mark.parametrize("agent, sampled", [("predictive", 0), ("predictive", 4), ("infomax", 0)])
def test_the_unseen_gain_agrees_across_engines_and_changes_the_targets(agent, sampled):
    """``infogain_bands: unseen`` (rfdan's, not the paper's): the batched targets equal the
    step-wise walk's, and differ from the paper's gain over every band."""
    net = _net("convlstm", True, 1, 0, False, torch.float64, bands=8)
    truth, actions, codes, scores = _episodes(1)
    inputs = episode_inputs(truth, actions, 1).double()
    steps = cf.target_steps(9, 1, 1)
    found = {}
    for bands in ("unseen", "all"):
        config = TrainConfig(agent=agent, counterfactual_stride=1, counterfactual_actions=sampled,
                             infogain_bands=bands)
        a, b = (walk(net, inputs, truth, truth, actions, config, 1, steps, None, None,
                     np.random.default_rng(2))[0]
                for walk in (cf.counterfactual_targets_stepwise, cf.counterfactual_targets))
        _close(a, b, torch.float64)
        found[bands] = b
    assert not torch.allclose(found["unseen"], found["all"])
