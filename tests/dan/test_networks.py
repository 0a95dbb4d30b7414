"""The DAN networks, losses and rewards."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from rfdan.world import metrics

from rfdan.dan import rewards
from rfdan.dan.convlstm import ConvLSTM, ConvLSTMCell
from rfdan.dan.counterfactual import action_inputs, every_action
from rfdan.dan.networks import KINDS, NetConfig, build_network, dueling, parameter_count, unroll
from rfdan.world.observation import AGE_CAP, StepEncoder
from rfdan.dan.inputs import episode_inputs


@pytest.mark.parametrize("kind", ["convlstm", "dense-shared", "dense-separate"])
@pytest.mark.parametrize("predictive", [False, True])
def test_shapes(kind, predictive):
    net = build_network(NetConfig(kind=kind, bands=12, receiver_bands=2, channels=8,
                                  predictive=predictive))
    out, _ = unroll(net, torch.zeros(3, 7, 4, 12))
    assert out.m.shape == (3, 7, 12) and out.q.shape == (3, 7, 11)
    assert (out.p is not None) == predictive and (out.p is None or out.p.shape == (3, 7, 12))


def test_convlstm_step_by_step_equals_sequence():
    torch.manual_seed(0)
    layer = ConvLSTM(2, 6, layers=2, kernel_size=3)
    x = torch.randn(4, 9, 2, 10)
    seq, final = layer(x)
    state = layer.initial_state(4, 10)
    for t in range(9):
        h, state = layer.step(x[:, t], state)
        torch.testing.assert_close(h, seq[:, t])
    torch.testing.assert_close(state[-1][1], final[-1][1])
    # The state carries between calls: two halves equal the whole.
    first, mid = layer(x[:, :4])
    second, _ = layer(x[:, 4:], mid)
    torch.testing.assert_close(torch.cat([first, second], 1), seq)


def test_forget_gate_bias_and_same_padding():
    cell = ConvLSTMCell(2, 5, kernel_size=5)
    assert torch.all(cell.gates.bias[5:10] == 1.0)
    h, c = cell(torch.zeros(1, 2, 7), cell.initial_state(1, 7))
    assert h.shape == (1, 5, 7)
    with pytest.raises(ValueError):
        ConvLSTMCell(2, 5, kernel_size=4)


def test_convlstm_parameters_do_not_grow_with_bands():
    small = build_network(NetConfig(bands=20))
    large = build_network(NetConfig(bands=100))
    dense = [parameter_count(build_network(NetConfig(kind="dense-shared", bands=b))) for b in (20, 100)]
    assert parameter_count(small) == parameter_count(large)
    assert dense[1] > dense[0]
    # ... and the network runs on the wider spectrum.
    out, _ = unroll(large, torch.zeros(1, 2, 4, 100))
    assert out.q.shape == (1, 2, 100)


def test_dueling_combination():
    value = torch.tensor([[2.0]])
    advantage = torch.tensor([[1.0, 3.0, -1.0]])
    q = dueling(value, advantage)
    assert q.tolist() == [[2.0, 4.0, 0.0]]  # V + A - mean(A), mean(A) = 1


def test_wbce_weighting():
    logits = torch.zeros(1, 4)  # p = 0.5 everywhere: the loss of each position is log 2
    truth = torch.tensor([[1, 0, 0, 0]])
    expected = np.log(2) * (1 + 3 * 0.1) / 4
    assert rewards.wbce(logits, truth, 0.1).item() == pytest.approx(expected)
    assert rewards.wbce(logits, truth, 1.0).item() == pytest.approx(np.log(2))


def test_information_gain_by_hand():
    p_before = torch.tensor([[0.5, 0.2, 0.0, 1.0]])
    m_after = torch.tensor([[1.0, 0.2, 0.0, 0.0]])
    assert rewards.information_gain(p_before, m_after).item() == pytest.approx((0.5 + 1.0) / 4)


def test_torch_rewards_equal_numpy_metrics():
    rng = np.random.default_rng(0)
    truth = (rng.random((5, 30, 8)) < 0.2).astype(np.uint8)
    prob = rng.random((5, 30, 8)).astype(np.float32)
    t, p = torch.from_numpy(truth), torch.from_numpy(prob)
    for soft in (False, True):
        np.testing.assert_allclose(rewards.instantaneous_iou(t, p, soft).numpy(),
                                   metrics.instantaneous_iou(truth, prob, soft), rtol=1e-5)
        np.testing.assert_allclose(rewards.differential_block_iou(t, p, 5, soft).numpy(),
                                   metrics.differential_block_iou(truth, prob, 5, soft),
                                   rtol=1e-5, atol=1e-6)


def test_episode_inputs_encode_actions_detections_and_history():
    det = torch.tensor([[[0, 1, 1, 0], [1, 0, 0, 1], [0, 0, 0, 0]]], dtype=torch.uint8)
    x = episode_inputs(det, torch.tensor([[1, 2, 0]]), k=2)          # (1, 4, 4, 4)
    assert x.shape == (1, 4, 4, 4)
    assert not x[0, 0, :3].any() and (x[0, 0, 3] == 1).all()          # the blank step
    assert x[0, 1, 0].tolist() == [0, 1, 1, 0] and x[0, 1, 1].tolist() == [0, 1, 1, 0]
    assert x[0, 2, 0].tolist() == [0, 0, 1, 1] and x[0, 2, 1].tolist() == [0, 0, 0, 1]
    assert x[0, 2, 2].tolist() == [0, 1, 0, 1]                       # last detections
    assert x[0, 3, 2].tolist() == [0, 0, 0, 1]
    assert (x[0, 3, 3] * AGE_CAP).tolist() == [0, 0, 1, 1]           # ages at step 2


def test_step_encoder_equals_episode_inputs():
    rng = np.random.default_rng(0)
    det = (rng.random((3, 50, 9)) < 0.3).astype(np.uint8)
    actions = rng.integers(0, 8, size=(3, 50))
    whole = episode_inputs(torch.from_numpy(det), torch.from_numpy(actions), k=2)
    enc = StepEncoder(3, 9)
    torch.testing.assert_close(torch.from_numpy(enc.blank_features()), whole[:, 0])
    band = np.arange(9)
    for t in range(50):
        sampled = (band >= actions[:, t, None]) & (band < actions[:, t, None] + 2)
        torch.testing.assert_close(torch.from_numpy(enc.features(sampled, det[:, t] * sampled)),
                                   whole[:, t + 1])


def test_counterfactual_step_matches_taken_action():
    """Row (b, a) of the all-action step is the network's real step with action a."""
    torch.manual_seed(1)
    net = build_network(NetConfig(bands=6, channels=4, predictive=True))
    rng = np.random.default_rng(2)
    det = torch.from_numpy((rng.random((2, 5, 6)) < 0.4).astype(np.uint8))
    history = torch.from_numpy(rng.integers(0, 6, size=(2, 5)))
    for a in range(6):
        actions = history.clone()
        actions[:, 4] = a
        x = episode_inputs(det, actions, 1)                            # (2, 6, 4, 6)
        out, state = unroll(net, x[:, :5])                             # up to step 3
        m_after, q_after, _, _, _ = every_action(net, state, det[:, 4], x[:, 4], k=1)
        real, _ = net.step(x[:, 5], state)
        torch.testing.assert_close(action_inputs(det[:, 4], x[:, 4], 1).reshape(2, 6, 4, 6)[:, a], x[:, 5])
        torch.testing.assert_close(m_after[:, a], torch.sigmoid(real.m))
        torch.testing.assert_close(q_after[:, a], real.q)


def test_on_off_ages_count_steps_since_each_band_was_seen_on_and_off():
    # One band (F = 1), looked at steps 0, 1, 2, 4: on, on, off, on; not looked at step 3.
    det = torch.tensor([[[1], [1], [0], [1], [1]]], dtype=torch.uint8)
    actions = torch.tensor([[0, 0, 0, 1, 0]])                          # action 1: off the band
    x = episode_inputs(det, actions, k=1, on_off=True)[0, :, :, 0]      # (T+1, 6)
    assert x.shape == (6, 6)
    assert x[0, 4:].tolist() == [1.0, 1.0]                              # blank: never seen
    on_age, off_age = (x[1:, 4] * AGE_CAP).tolist(), (x[1:, 5] * AGE_CAP).tolist()
    assert on_age == [0, 0, 1, 2, 0]
    assert off_age[2:] == [0, 1, 2] and x[1:3, 5].tolist() == [1.0, 1.0]  # off never before step 2
    torch.testing.assert_close(x[:, :4], episode_inputs(det, actions, k=1)[0, :, :, 0])


def test_on_off_step_encoder_and_counterfactual_inputs_equal_episode_inputs():
    rng = np.random.default_rng(3)
    det = (rng.random((3, 40, 9)) < 0.3).astype(np.uint8)
    actions = rng.integers(0, 8, size=(3, 40))
    whole = episode_inputs(torch.from_numpy(det), torch.from_numpy(actions), k=2, on_off=True)
    assert whole.shape == (3, 41, 6, 9)
    enc = StepEncoder(3, 9, on_off=True)
    torch.testing.assert_close(torch.from_numpy(enc.blank_features()), whole[:, 0])
    band = np.arange(9)
    rows = torch.arange(3)
    for t in range(40):
        sampled = (band >= actions[:, t, None]) & (band < actions[:, t, None] + 2)
        torch.testing.assert_close(torch.from_numpy(enc.features(sampled, det[:, t] * sampled)),
                                   whole[:, t + 1])
        every = action_inputs(torch.from_numpy(det[:, t]), whole[:, t], 2, on_off=True)
        taken = every.reshape(3, 8, 6, 9)[rows, torch.from_numpy(actions[:, t])]
        torch.testing.assert_close(taken, whole[:, t + 1])


def test_on_off_networks_take_six_channels_and_their_counterfactual_step_matches():
    torch.manual_seed(0)
    for kind in KINDS:
        net = build_network(NetConfig(kind=kind, bands=6, channels=4, on_off_ages=True))
        rng = np.random.default_rng(1)
        det = torch.from_numpy((rng.random((2, 5, 6)) < 0.4).astype(np.uint8))
        actions = torch.from_numpy(rng.integers(0, 6, size=(2, 5)))
        x = episode_inputs(det, actions, 1, on_off=True)
        out, state = unroll(net, x[:, :5])
        m_after, _, _, _, _ = every_action(net, state, det[:, 4], x[:, 4], k=1)
        real, _ = net.step(x[:, 5], state)
        torch.testing.assert_close(m_after[torch.arange(2), actions[:, 4]], torch.sigmoid(real.m))
