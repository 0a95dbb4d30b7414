"""Learning targets checked by value on tiny episodes computed by hand (paper 3.2).

The one-step TD target of the paper's DQN rule, the all-action (counterfactual) target
of the action taken, the in_iou / db_iou / information-gain rewards, the WBCE weighting,
and the paper's DQN learning a pair that never moves.
"""
from __future__ import annotations

import numpy as np
import pytest
import torch

from rfdan.dan import rewards
from rfdan.dan.config import TrainConfig
from rfdan.dan.counterfactual import counterfactual_targets, target_steps
from rfdan.dan.networks import NetConfig, StepOut, build_network, unroll
from rfdan.dan.dqn import dqn_losses, td_targets
from rfdan.dan.inputs import episode_inputs


class ScriptedNet:
    """A "network" whose outputs at input position t are fixed tables: M logits (T+1, F),
    Q values (T+1, A); the state counts the steps taken."""

    def __init__(self, m_logits, q):
        self.m_logits, self.q = torch.tensor(m_logits), torch.tensor(q)

    def initial_state(self, batch):
        return 0

    def step(self, x, t):
        return StepOut(self.m_logits[t][None], self.q[t][None], None), t + 1

    def sequence(self, x, t=None, keep_states=False):
        return StepOut(self.m_logits[None], self.q[None], None), len(self.q), None


def test_td_target_by_hand():
    reward = torch.tensor([[1.0, 0.5, 0.25]])
    q_next = torch.tensor([[[0.2, 0.7], [0.4, -1.0]]])  # after steps 0 and 1
    # r_t + 0.9 max Q'(h_{t+1}); the last step has no successor
    np.testing.assert_allclose(td_targets(reward, q_next, 0.9).numpy(),
                               [[1 + 0.9 * 0.7, 0.5 + 0.9 * 0.4, 0.25]], rtol=1e-6)


@pytest.mark.parametrize("engine", ["sequence", "step"])
def test_dqn_loss_by_hand(engine):
    """Two steps, two bands, thresholded in_iou. M predicts [1, 0] after step 0 (truth
    [1, 0]: IoU 1) and [1, 1] after step 1 (truth [0, 1]: IoU 1/2). Q at positions 0, 1, 2
    is [0.2, 0.4], [0.1, 0.7], [0.3, 0.0]; actions taken 0, 1. TD targets: 1 + 0.9 * 0.7
    and 0.5; Q taken: 0.2 and 0.7; Huber: (1.43 - 0.5) and 0.5 * 0.2^2, mean 0.475."""
    m = [[0.0, 0.0], [9.0, -9.0], [9.0, 9.0]]
    q = [[0.2, 0.4], [0.1, 0.7], [0.3, 0.0]]
    net = ScriptedNet(m, q)
    truth = torch.tensor([[[1, 0], [0, 1]]], dtype=torch.uint8)
    config = TrainConfig(reward="in_iou", soft_reward=False, gamma=0.9, q_targets="taken",
                         engine=engine)
    losses = dqn_losses(net, net, torch.zeros(1, 3, 4, 2), truth, torch.tensor([[0, 1]]), config)
    assert losses["loss_q"].item() == pytest.approx(((1.63 - 0.2) - 0.5 + 0.5 * 0.2 ** 2) / 2)


def test_rewards_by_hand():
    truth = torch.tensor([[[1, 0, 0], [0, 1, 0], [0, 1, 0]]])
    prob = torch.tensor([[[0.9, 0.6, 0.0], [0.0, 0.2, 0.0], [0.0, 0.8, 0.0]]])
    # thresholded: step 0 I 1 U 2; step 1 I 0 U 1; step 2 I 1 U 1
    np.testing.assert_allclose(rewards.instantaneous_iou(truth, prob).numpy(), [[0.5, 0.0, 1.0]])
    # soft: step 0 I 0.9, U 1 + 1.5 - 0.9 = 1.6
    assert rewards.instantaneous_iou(truth, prob, soft=True)[0, 0].item() == pytest.approx(0.9 / 1.6)
    # db_iou, block 1: BIoU(t-1..t) - BIoU(t-1..t-1); t=0: 1/2 - 0; t=1: 1/3 - 1/2; t=2: 1/2 - 0
    np.testing.assert_allclose(rewards.differential_block_iou(truth, prob, 1).numpy(),
                               [[0.5, 1 / 3 - 0.5, 0.5]], rtol=1e-6)
    p_before = torch.tensor([0.5, 0.0, 1.0])
    m_after = torch.tensor([1.0, 0.0, 0.25])
    assert rewards.information_gain(p_before, m_after).item() == pytest.approx((0.5 + 0.75) / 3)
    # rfdan's unseen gain: only bands 0 and 1 unseen, still over the 3 bands
    unseen = torch.tensor([1.0, 1.0, 0.0])
    assert rewards.information_gain(p_before, m_after, unseen).item() == pytest.approx(0.5 / 3)


def test_a_band_is_unseen_where_its_age_channel_is_full():
    # Bands 0-3, one band a look: band 2 at step 0, band 0 at step 1. Before step 2 (input
    # position 2) bands 1 and 3 were never looked at; band 2 was, two steps ago.
    detections = torch.zeros(1, 3, 4, dtype=torch.uint8)
    inputs = episode_inputs(detections, torch.tensor([[2, 0, 1]]), 1)       # (1, 4, 4, 4)
    assert rewards.unseen_bands(inputs[:, 2]).tolist() == [[0.0, 1.0, 0.0, 1.0]]
    assert rewards.unseen_bands(inputs[:, 0]).tolist() == [[1.0] * 4]       # the blank step


def test_class_loss_by_hand():
    # Two episodes of one step and two bands, three classes. Only two positions hold a
    # signal: band 0 of episode 0 (class 2) and band 1 of episode 1 (class 3).
    logits = torch.zeros(2, 1, 2, 3)
    logits[0, 0, 0] = torch.tensor([0.0, 1.0, 0.0])
    logits[1, 0, 1] = torch.tensor([2.0, 0.0, 0.0])
    logits[0, 0, 1] = torch.tensor([9.0, -9.0, 0.0])   # no signal here: ignored
    classes = torch.tensor([[[2, 0]], [[0, 3]]])
    e = np.e
    first = -np.log(e / (e + 2))                       # softmax(0, 1, 0)[1]
    second = -np.log(1 / (e ** 2 + 2))                 # softmax(2, 0, 0)[2]
    assert rewards.class_loss(logits, classes).item() == pytest.approx((first + second) / 2)
    assert rewards.class_loss(logits, torch.zeros_like(classes)).item() == 0.0


def test_wbce_weights_by_hand():
    logits = torch.tensor([[0.0, np.log(3.0)]])  # p = 0.5 and 0.75
    truth = torch.tensor([[1, 0]])
    # -(1 * log 0.5 + 0.1 * log(1 - 0.75)) / 2
    expected = -(np.log(0.5) + 0.1 * np.log(0.25)) / 2
    assert rewards.wbce(logits, truth, 0.1).item() == pytest.approx(expected)


@pytest.mark.parametrize("agent, reward, bands", [
    ("convlstm", "in_iou", "all"), ("convlstm", "db_iou", "all"), ("predictive", "in_iou", "all"),
    ("predictive", "in_iou", "unseen")])
def test_counterfactual_target_of_the_taken_action(agent, reward, bands, monkeypatch):
    """The all-action target of the taken action is the real step's reward plus the
    discounted max of the target network's next Q."""
    torch.manual_seed(3)
    config = TrainConfig(agent=agent, reward=reward, counterfactual_stride=1, block=2,
                         infogain_bands=bands)
    net = build_network(NetConfig(bands=6, channels=4, predictive=agent == "predictive"))
    rng = np.random.default_rng(5)
    truth = torch.from_numpy((rng.random((2, 7, 6)) < 0.3).astype(np.uint8))
    actions = torch.from_numpy(rng.integers(0, 6, size=(2, 7)))
    inputs = episode_inputs(truth, actions, 1)
    targets, _ = counterfactual_targets(net, inputs, truth, truth, actions, config, 1,
                                        target_steps(7, 1, 0))
    with torch.no_grad():
        out, _ = unroll(net, inputs)
    m = torch.sigmoid(out.m[:, 1:])
    expected = rewards.step_reward(reward, truth, m, config.block, soft=True)
    if agent == "predictive":
        unseen = rewards.unseen_bands(inputs[:, :-1]) if bands == "unseen" else None
        expected = expected + 10.0 * rewards.information_gain(torch.sigmoid(out.p[:, :-1]), m,
                                                              unseen)
    expected[:, :-1] += config.gamma * out.q[:, 1:-1].max(dim=2).values
    taken = targets.gather(2, actions[..., None])[..., 0]
    torch.testing.assert_close(taken, expected, rtol=1e-5, atol=1e-6)
    # The paper's DQN (q_targets: taken) bootstraps the same reward of the step it took.
    import rfdan.dan.dqn as dqn
    seen: list[torch.Tensor] = []
    def capture(reward, q_next, gamma):
        seen.append(reward)
        return td_targets(reward, q_next, gamma)
    monkeypatch.setattr(dqn, "td_targets", capture)
    dqn_losses(net, net, inputs, truth, actions, config.replace(q_targets="taken"))
    expected[:, :-1] -= config.gamma * out.q[:, 1:-1].max(dim=2).values
    torch.testing.assert_close(seen[0], expected, rtol=1e-5, atol=1e-6)


def test_the_papers_dqn_learns_a_pair_that_never_moves(tmp_path):
    """One pair at bands 3 and 4 with a random phase: M can report it only if Q looks there.
    The paper's rule (q_targets: taken) must learn both. Measured over seeds 0, 1, 2 with
    these settings: cumulative IoU 0.79 / 0.94 / 0.59 (scan 0.27), looks at the pair after
    step 1: 98% / 100% / 80%."""
    from rfdan.dan.agent import load_agent
    from rfdan.control.evaluate import evaluate
    from rfdan.registry import make_controller
    from rfdan.control.rollout import rollout
    from rfdan.world.sim import sample_episodes
    from rfdan.world.spec_file import spec_from_dict
    from rfdan.dan.train import train
    spec = spec_from_dict({"number": 1, "width": 2, "period": 4, "duty_cycle": 2, "freq": 3,
                           "start": 0, "phase": "rand", "bands": 8, "steps": 16})
    config = TrainConfig().replace(q_targets="taken", episodes=1600, batch_episodes=16,
                                   learn_batch=16, replay_episodes=512, channels=8, layers=1,
                                   eval_every=10, eval_episodes=32, epsilon_decay_episodes=800,
                                   lr=0.01, target_update=10, gamma=0.5, threads=1)
    train(spec, config, tmp_path / "run")
    agent = load_agent(tmp_path / "run" / "model.pt")
    learned = evaluate(agent, spec, episodes=200, seed=0).cumulative_iou
    scan = evaluate(make_controller("scan"), spec, episodes=200, seed=0).cumulative_iou
    looks = rollout(agent, sample_episodes(spec, 200, np.random.default_rng(0)),
                    np.random.default_rng(0)).actions[:, 2:]
    assert learned > 2 * scan
    assert np.isin(looks, [3, 4]).mean() > 0.7
