"""The paper's Q rule: one-step DQN on the taken action (``q_targets: taken``).

Paper section 3.2 (DAN: "Q is a standard value function network trained using RL but here
it is rewarded when M's predictions are accurate"), 3.2.1 (dueling Q; no double DQN;
Predictive-DAN's reward ``IoU reward + infogain * 10``) and 3.2.2 (the IoU rewards). On a
replayed whole episode, for each step ``t``:

- M is trained on the full state with WBCE (and P, Predictive-DAN, on the next state);
- the reward ``r_t`` is the IoU reward of M's prediction after the step's observation
  (``rfdan/dan/rewards.py``), plus ``infogain_weight * mean|P_t - M_t|`` for Predictive-DAN;
- the TD target of the action taken at ``t`` is ``r_t + gamma * max_a Q_target(h_{t+1}, a)``
  (``r_t`` alone at the last step), and Q is regressed on it with the Huber loss.

This is the default rule (``q_targets: taken``); rfdan's other rule regresses every action
instead (``q_targets: all``, ``rfdan/dan/counterfactual.py``).
``large_margin_loss`` is not the paper's: rfdan's opt-in imitation of the expert in the M
warm-up (``demo_margin``, ``rfdan/dan/learner.py``).
Shapes: ``B`` episodes, ``T`` steps, ``F`` bands, ``A`` actions.
"""
from __future__ import annotations

import torch
import torch.nn.functional as F_

from rfdan.dan import rewards
from rfdan.dan.networks import unroll


def td_targets(reward: torch.Tensor, q_next: torch.Tensor, gamma: float) -> torch.Tensor:
    """``r_t + gamma * max_a Q'(h_{t+1}, a)``, and ``r_t`` at the last step.

    ``reward`` (B, T), ``q_next`` (B, T-1, A): the target network's values after steps
    0..T-2 -> (B, T)."""
    target = reward.clone()
    target[:, :-1] += gamma * q_next.max(dim=2).values  # the episode ends after step T-1
    return target


def dqn_losses(online, target, inputs: torch.Tensor, truth: torch.Tensor,
               actions: torch.Tensor, config, classes: torch.Tensor | None = None,
               looked: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
    """M's WBCE, Q's one-step TD loss (and P's WBCE for Predictive-DAN; the class loss in
    the multi-class world) on whole episodes.

    ``inputs`` (B, T+1, C, F) as built by ``rfdan.dan.inputs.episode_inputs``: position ``t``
    holds what was seen up to step ``t-1``, so its Q values the action of step ``t``.
    ``looked`` (B, T, F), for ``supervision: looked``: 1 at the bands looked at; M's and P's
    losses and the reward then cover those bands only (``truth`` is what was seen there)."""
    out, _ = unroll(online, inputs, engine=config.engine)  # m, q, p: (B, T+1, ...)
    m_logits = out.m[:, 1:]                             # (B, T, F): M after observing step t
    losses = {"loss_m": rewards.wbce(m_logits, truth, config.empty_weight, looked)}
    correct = None
    if out.c is not None:
        assert classes is not None  # the multi-class world's codes come with its logits
        losses["loss_c"] = rewards.class_loss(out.c[:, 1:], classes)
        correct = rewards.class_correct(out.c[:, 1:].detach(), classes, config.soft_reward)
    prob = torch.sigmoid(m_logits).detach()
    scored = prob if looked is None else prob * looked  # outside the looks: neither on nor off
    reward = rewards.step_reward(config.reward, truth if looked is None else truth * looked,
                                 scored, config.block, config.soft_reward, correct)
    if out.p is not None:
        p_logits = out.p[:, :-1]                        # (B, T, F): P of step t, before seeing it
        losses["loss_p"] = rewards.wbce(p_logits, truth, config.empty_weight, looked)
        unseen = rewards.unseen_bands(inputs[:, :-1]) if config.infogain_bands == "unseen" \
            else None                                   # (B, T, F): before step t's look
        reward = reward + config.infogain_weight * rewards.information_gain(
            torch.sigmoid(p_logits).detach(), prob, unseen)
    q_taken = out.q[:, :-1].gather(2, actions[..., None]).squeeze(2)   # (B, T)
    with torch.no_grad():
        q_next = unroll(target, inputs, engine=config.engine)[0].q[:, 1:-1]  # (B, T-1, A)
        target_q = td_targets(reward, q_next, config.gamma)
    losses["loss_q"] = F_.smooth_l1_loss(q_taken, target_q)
    return losses


def large_margin_loss(q: torch.Tensor, expert_actions: torch.Tensor,
                      margin: float) -> torch.Tensor:
    """DQfD's supervised loss (Hester et al. 2018, "Deep Q-learning from Demonstrations"),
    rfdan's ``demo_margin``: ``max_a [Q(h, a) + margin * (a != a_E)] - Q(h, a_E)``,
    averaged over steps. Zero once the expert's action ``a_E`` leads every other by
    ``margin``; it ranks Q's values, it does not set them (the TD loss does that after the
    M warm-up, whose expert-looked steps are the only ones it is used on).

    ``q`` (B, T, A) the values of each step's action, ``expert_actions`` (B, T) -> ()."""
    taken = expert_actions.long()[..., None]                                 # (B, T, 1)
    penalty = torch.full_like(q, margin).scatter(2, taken, 0.0)              # 0 at a_E
    return ((q + penalty).max(dim=2).values - q.gather(2, taken).squeeze(2)).mean()
