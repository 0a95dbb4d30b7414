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

With ``counterfactual_actions: N`` (the 100-band world, where all actions cost too much
CPU), each counterfactual step regresses only ``N`` actions drawn at random (from the
trainer's replay generator); the target network then takes the taken action's step
separately.

In the multi-class world the counterfactual inputs carry the class score channels too,
and a hit counts towards the IoU reward only as far as M's class is right.

Shapes: ``B`` episodes, ``T`` steps, ``F`` bands, ``A`` actions, ``C`` classes.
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


def action_inputs(detections_t: torch.Tensor, previous: torch.Tensor, k: int,
                  scores_t: torch.Tensor | None = None,
                  subset: torch.Tensor | None = None) -> torch.Tensor:
    """Inputs of every action (or of the actions in ``subset``) at one step
    (``rfdan/encoding.py``'s channels): detections of the step (B, F), the previous step's
    input (B, 4 [+ C], F) and, multi-class, the step's score vectors (B, F, C)
    -> (B*A, 4 [+ C], F)."""
    batch, bands = detections_t.shape
    chosen = torch.arange(bands - k + 1) if subset is None else subset
    actions = len(chosen)
    sampled = window_mask(chosen, bands, k).expand(batch, actions, bands)
    observed = sampled * detections_t[:, None].float()                     # (B, A, F)
    last = torch.where(sampled > 0, observed, previous[:, None, 2])
    older = ((previous[:, None, 3] * AGE_CAP + 1).clamp_max(AGE_CAP) / AGE_CAP).expand_as(sampled)
    age = torch.where(sampled > 0, torch.zeros(()), older)
    x = torch.stack([sampled, observed, last, age], dim=2)                # (B, A, 4, F)
    if scores_t is not None:
        now = scores_t.transpose(1, 2)[:, None]                           # (B, 1, C, F)
        kept = torch.where(sampled[:, :, None] > 0, now, previous[:, None, CHANNELS:])
        x = torch.cat([x, kept], dim=2)                                   # (B, A, 4 + C, F)
    return x.reshape(batch * actions, x.shape[2], bands)


def _select(state, index: torch.Tensor):
    """Rows ``index`` of every tensor of a (nested) recurrent state."""
    if isinstance(state, torch.Tensor):
        return state[index]
    return type(state)(_select(s, index) for s in state)


def every_action(net, state, detections_t: torch.Tensor, previous: torch.Tensor, k: int,
                 scores_t: torch.Tensor | None = None, subset: torch.Tensor | None = None):
    """One step of ``net`` from ``state`` for every action (or those in ``subset``, A' of them).

    Returns M'_a probabilities (B, A', F), Q'_a (B, A', A), P'_a probabilities (B, A', F) or
    None, class logits (B, A', F, C) or None, and the new states with batch B*A' (row
    ``b * A' + a``).
    """
    batch, bands = detections_t.shape
    actions = bands - k + 1 if subset is None else len(subset)
    x = action_inputs(detections_t, previous, k, scores_t, subset)
    out, states = net.step(x, _repeat_state(state, actions))
    p = torch.sigmoid(out.p).reshape(batch, actions, bands) if out.p is not None else None
    c = out.c.reshape(batch, actions, bands, -1) if out.c is not None else None
    return (torch.sigmoid(out.m).reshape(batch, actions, bands),
            out.q.reshape(batch, actions, -1), p, c, states)


def counterfactual_losses(online, target, inputs: torch.Tensor, truth: torch.Tensor,
                          detections: torch.Tensor, actions: torch.Tensor, config,
                          k: int, offset: int = 0, classes: torch.Tensor | None = None,
                          scores: torch.Tensor | None = None,
                          rng=None) -> dict[str, torch.Tensor]:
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
    m_logits, p_logits, c_logits, q_values, q_targets = [], [], [], [], []
    n_actions = truth.shape[2] - k + 1
    sampling = 0 < config.counterfactual_actions < n_actions

    def correct(class_logits, t):  # how right M's classes are, multi-class world
        if class_logits is None:
            return None
        return rewards.class_correct(class_logits, classes[:, t].unsqueeze(-2)
                                     if class_logits.dim() == 4 else classes[:, t],
                                     config.soft_reward)
    history: list[tuple[torch.Tensor, torch.Tensor]] = []  # target M's (I, U) of past steps
    for t in range(steps + 1):
        out, on_state = online.step(inputs[:, t], on_state)
        if t > 0:
            m_logits.append(out.m)
            if out.c is not None:
                c_logits.append(out.c)
        if t == steps:
            break
        if out.p is not None:
            p_logits.append(out.p)
        with torch.no_grad():
            if (t - offset) % config.counterfactual_stride != 0:
                tg_out, tg_state = target.step(inputs[:, t + 1], tg_state)  # the taken action
                history.append(rewards.intersection_union(truth[:, t], torch.sigmoid(tg_out.m),
                                                          config.soft_reward,
                                                          correct(tg_out.c, t)))
                tg_p = torch.sigmoid(tg_out.p) if tg_out.p is not None else None
                continue
        subset = None
        if sampling:
            subset = torch.from_numpy(rng.choice(n_actions, config.counterfactual_actions,
                                                 replace=False)).sort().values
        q_values.append(out.q if subset is None else out.q[:, subset])
        with torch.no_grad():
            scores_t = scores[:, t] if scores is not None else None
            m_after, q_after, p_after, c_after, states = every_action(
                target, tg_state, detections[:, t], inputs[:, t], k, scores_t, subset)
            if infomax:
                reward = rewards.information_gain(tg_p[:, None], m_after)
            else:
                inter, union = rewards.intersection_union(truth[:, t, None], m_after,
                                                          config.soft_reward,
                                                          correct(c_after, t))  # (B, A')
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
            if subset is None:
                tg_state = _select(states, rows * n_actions + taken)
                tg_p = p_after[rows, taken] if p_after is not None else None
                m_taken = m_after[rows, taken]
                c_taken = c_after[rows, taken] if c_after is not None else None
            else:  # the taken action may lie outside the subset: step it on its own
                tg_out, tg_state = target.step(inputs[:, t + 1], tg_state)
                tg_p = torch.sigmoid(tg_out.p) if tg_out.p is not None else None
                m_taken, c_taken = torch.sigmoid(tg_out.m), tg_out.c
            history.append(rewards.intersection_union(truth[:, t], m_taken, config.soft_reward,
                                                      correct(c_taken, t)))
    losses = {"loss_m": rewards.wbce(torch.stack(m_logits, 1), truth, config.empty_weight)}
    if c_logits:
        losses["loss_c"] = rewards.class_loss(torch.stack(c_logits, 1), classes)
    if p_logits:
        losses["loss_p"] = rewards.wbce(torch.stack(p_logits, 1), truth, config.empty_weight)
    q, target_q = torch.stack(q_values, 1), torch.stack(q_targets, 1)        # (B, T, A)
    losses["loss_q"] = F_.mse_loss(q, target_q) if infomax else F_.smooth_l1_loss(q, target_q)
    return losses
