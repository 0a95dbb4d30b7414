"""Counterfactual Q targets for every action: InfoMax-DAN, and all-action TD for the RL DANs.

Paper section 3.2.1 ("InfoMax-DAN": "compute the information gained for all actions
instead of just the action taken ... train Q-net in a fully supervised manner"). The
environment does not depend on the actions and the replay holds each episode's full
detections, so what *any* action would have observed at any step is known. At every step
of a replayed episode the target network is stepped once more for all actions at once
(the batch repeated once per action), giving, for each action ``a``:

- ``M'_a``, M's belief after observing ``a``'s window, and so the action's reward: its IoU
  reward (``in_iou``/``db_iou`` of ``M'_a``), plus, for Predictive-DAN, the information
  gain ``infogain_weight * mean|P_t - M'_a|``; for InfoMax-DAN the gain alone;
- ``Q'_a``, the values of the next action after ``a``: the bootstrap.

Q is regressed on ``r(a) + gamma * max Q'_a`` for every action (InfoMax-DAN: ``gamma = 0``,
no RL). rfdan uses these all-action targets for the RL agents too (``q_targets: all``, the
default), since one replayed episode then teaches Q about every action at every step
instead of one; ``q_targets: taken`` is the paper's one-step DQN on the taken action
(``rfdan/train.py``).

Shapes: ``B`` episodes, ``T`` steps, ``F`` bands, ``A`` actions.
"""
from __future__ import annotations

import torch
import torch.nn.functional as F_

from rfdan import rewards
from rfdan.encoding import AGE_CAP, CHANNELS, window_mask


def _repeat_state(state, times: int):
    """Repeat every tensor of a (nested) recurrent state ``times`` along the batch axis."""
    if isinstance(state, torch.Tensor):
        return state.repeat_interleave(times, dim=0)
    return type(state)(_repeat_state(s, times) for s in state)


def action_inputs(detections_t: torch.Tensor, previous: torch.Tensor, k: int) -> torch.Tensor:
    """Inputs of every action at one step (``rfdan/encoding.py``'s channels): detections of
    the step (B, F) and the previous step's input (B, 4, F) -> (B*A, 4, F)."""
    batch, bands = detections_t.shape
    actions = bands - k + 1
    sampled = window_mask(torch.arange(actions), bands, k).expand(batch, actions, bands)
    observed = sampled * detections_t[:, None].float()                     # (B, A, F)
    last = torch.where(sampled > 0, observed, previous[:, None, 2])
    older = ((previous[:, None, 3] * AGE_CAP + 1).clamp_max(AGE_CAP) / AGE_CAP).expand_as(sampled)
    age = torch.where(sampled > 0, torch.zeros(()), older)
    x = torch.stack([sampled, observed, last, age], dim=2)                # (B, A, 4, F)
    return x.reshape(batch * actions, CHANNELS, bands)


def _select(state, index: torch.Tensor):
    """Rows ``index`` of every tensor of a (nested) recurrent state."""
    if isinstance(state, torch.Tensor):
        return state[index]
    return type(state)(_select(s, index) for s in state)


def every_action(net, state, detections_t: torch.Tensor, previous: torch.Tensor, k: int):
    """One step of ``net`` from ``state`` for every action.

    Returns M'_a probabilities (B, A, F), Q'_a (B, A, A), P'_a probabilities (B, A, F) or
    None, and the new states with batch B*A (row ``b * A + a``).
    """
    batch, bands = detections_t.shape
    actions = bands - k + 1
    out, states = net.step(action_inputs(detections_t, previous, k), _repeat_state(state, actions))
    p = torch.sigmoid(out.p).reshape(batch, actions, bands) if out.p is not None else None
    return (torch.sigmoid(out.m).reshape(batch, actions, bands),
            out.q.reshape(batch, actions, actions), p, states)


def counterfactual_losses(online, target, inputs: torch.Tensor, truth: torch.Tensor,
                          detections: torch.Tensor, actions: torch.Tensor, config,
                          k: int, offset: int = 0) -> dict[str, torch.Tensor]:
    """M's (and P's) WBCE, and Q's regression on every action's counterfactual target.

    ``inputs`` (B, T+1, 2, F) as built by ``rfdan.train.episode_inputs``: position ``t``'s Q
    values the action of step ``t``; position ``t+1`` holds what step ``t`` observed. The
    target network's own trajectory is the taken action's row of each counterfactual step,
    so it costs no extra step. To save CPU, only every ``config.counterfactual_stride``-th
    step (from ``offset``) gets all-action targets; the target network takes plain steps
    in between.
    """
    batch, steps = truth.shape[:2]
    infomax = config.agent == "infomax"
    gamma = 0.0 if infomax else config.gamma
    rows = torch.arange(batch)
    on_state = online.initial_state(batch)
    with torch.no_grad():
        tg_out, tg_state = target.step(inputs[:, 0], target.initial_state(batch))
        tg_p = torch.sigmoid(tg_out.p) if tg_out.p is not None else None  # (B, F): P of step 0
    m_logits, p_logits, q_values, q_targets = [], [], [], []
    history: list[tuple[torch.Tensor, torch.Tensor]] = []  # target M's (I, U) of past steps
    for t in range(steps + 1):
        out, on_state = online.step(inputs[:, t], on_state)
        if t > 0:
            m_logits.append(out.m)
        if t == steps:
            break
        if out.p is not None:
            p_logits.append(out.p)
        with torch.no_grad():
            if (t - offset) % config.counterfactual_stride != 0:
                tg_out, tg_state = target.step(inputs[:, t + 1], tg_state)  # the taken action
                history.append(rewards.intersection_union(truth[:, t], torch.sigmoid(tg_out.m),
                                                          config.soft_reward))
                tg_p = torch.sigmoid(tg_out.p) if tg_out.p is not None else None
                continue
        q_values.append(out.q)
        with torch.no_grad():
            m_after, q_after, p_after, states = every_action(target, tg_state, detections[:, t],
                                                             inputs[:, t], k)
            n_actions = m_after.shape[1]
            if infomax:
                reward = rewards.information_gain(tg_p[:, None], m_after)
            else:
                inter, union = rewards.intersection_union(truth[:, t, None], m_after,
                                                          config.soft_reward)  # (B, A)
                if config.reward == "db_iou":
                    past = history[-config.block:]
                    pi = sum((i for i, _ in past), torch.zeros(batch))[:, None]
                    pu = sum((u for _, u in past), torch.zeros(batch))[:, None]
                    before = rewards.iou_ratio(pi, pu) if past else torch.zeros_like(pi)
                    reward = rewards.iou_ratio(pi + inter, pu + union) - before
                else:
                    reward = rewards.iou_ratio(inter, union)
                if tg_p is not None:
                    reward = reward + config.infogain_weight * rewards.information_gain(
                        tg_p[:, None], m_after)
            if t < steps - 1 and gamma > 0:
                reward = reward + gamma * q_after.max(dim=2).values
            q_targets.append(reward)
            taken = actions[:, t]
            tg_state = _select(states, rows * n_actions + taken)
            tg_p = p_after[rows, taken] if p_after is not None else None
            history.append(rewards.intersection_union(truth[:, t], m_after[rows, taken],
                                                      config.soft_reward))
    losses = {"loss_m": rewards.wbce(torch.stack(m_logits, 1), truth, config.empty_weight)}
    if p_logits:
        losses["loss_p"] = rewards.wbce(torch.stack(p_logits, 1), truth, config.empty_weight)
    q, target_q = torch.stack(q_values, 1), torch.stack(q_targets, 1)        # (B, T, A)
    losses["loss_q"] = F_.mse_loss(q, target_q) if infomax else F_.smooth_l1_loss(q, target_q)
    return losses
