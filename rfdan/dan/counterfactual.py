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
no RL). rfdan offers these all-action targets for the RL agents too (``q_targets: all``,
opt-in since 2026-12-18 and named by the presets whose figures were measured with it),
since one replayed episode then teaches Q about every action at every step instead of
one; ``q_targets: taken``, the default, is the paper's one-step DQN on the taken action
(``rfdan/dan/dqn.py``).

With ``counterfactual_actions: N`` (the 100-band world, where all actions cost too much
CPU), each counterfactual step regresses only ``N`` actions drawn at random (from the
trainer's replay generator); the target network then takes the taken action's step
separately.

In the multi-class world the counterfactual inputs carry the class score channels too,
and a hit counts towards the IoU reward only as far as M's class is right.

Two implementations, held equal by ``tests/dan/test_sequence_engine.py``:
:func:`counterfactual_targets` (``engine: sequence``, the default) runs the taken
trajectory once and all counterfactual steps in a few batched calls;
:func:`counterfactual_targets_stepwise` (``engine: step``) walks step by step.

Shapes: ``B`` episodes, ``T`` steps, ``F`` bands, ``A`` actions, ``C`` classes.
"""
from __future__ import annotations

from typing import overload

import torch
import torch.nn.functional as F_

from rfdan.dan import rewards
from rfdan.dan.agents import agent_of
from rfdan.dan.inputs import window_mask
from rfdan.dan.networks import unroll
from rfdan.world import window
from rfdan.world.observation import AGE_CAP, CHANNELS


def _repeat_state(state, times: int):
    """Repeat every tensor of a (nested) recurrent state ``times`` along the batch axis."""
    if isinstance(state, torch.Tensor):
        return state.repeat_interleave(times, dim=0)
    return type(state)(_repeat_state(s, times) for s in state)


def action_inputs(detections_t: torch.Tensor, previous: torch.Tensor, k: int,
                  scores_t: torch.Tensor | None = None,
                  subset: torch.Tensor | None = None, on_off: bool = False) -> torch.Tensor:
    """Inputs of every action (or of the actions in ``subset``) at one step
    (``rfdan/world/observation.py``'s channels): detections of the step (B, F), the previous step's
    input (B, 4 [+ C] [+ 2], F) and, multi-class, the step's score vectors (B, F, C)
    -> (B*A, 4 [+ C] [+ 2], F); ``on_off``: the input carries the on and off ages.
    ``subset`` is (A',) for every row or (B, A'), a subset per row."""
    batch, bands = detections_t.shape
    chosen = torch.arange(bands - k + 1, device=detections_t.device) if subset is None else subset
    actions = chosen.shape[-1]   # subset (A',) for every row, or (B, A') one per row
    sampled = window_mask(chosen, bands, k).expand(batch, actions, bands)
    observed = sampled * detections_t[:, None].float()                     # (B, A, F)
    last = torch.where(sampled > 0, observed, previous[:, None, 2])
    age = _renewed(previous[:, None, 3], sampled)
    x = torch.stack([sampled, observed, last, age], dim=2)                # (B, A, 4, F)
    if scores_t is not None:
        now = scores_t.transpose(1, 2)[:, None]                           # (B, 1, C, F)
        classes = scores_t.shape[2]
        kept = torch.where(sampled[:, :, None] > 0, now,
                           previous[:, None, CHANNELS:CHANNELS + classes])
        x = torch.cat([x, kept], dim=2)                                   # (B, A, 4 + C, F)
    if on_off:
        on_age = _renewed(previous[:, None, -2], observed)
        off_age = _renewed(previous[:, None, -1], sampled * (1 - observed))
        x = torch.cat([x, on_age[:, :, None], off_age[:, :, None]], dim=2)  # (B, A, .. + 2, F)
    return x.reshape(batch * actions, x.shape[2], bands)


def _renewed(previous_age: torch.Tensor, now: torch.Tensor) -> torch.Tensor:
    """An age channel one step on: 0 where ``now`` (B, A, F) holds, else one step older
    (capped): previous (B, 1, F) -> (B, A, F)."""
    older = ((previous_age * AGE_CAP + 1).clamp_max(AGE_CAP) / AGE_CAP).expand_as(now)
    return torch.where(now > 0, torch.zeros(()), older)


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
    x = action_inputs(detections_t, previous, k, scores_t, subset, net.config.on_off_ages)
    out, states = net.step(x, _repeat_state(state, actions))
    p = torch.sigmoid(out.p).reshape(batch, actions, bands) if out.p is not None else None
    c = out.c.reshape(batch, actions, bands, -1) if out.c is not None else None
    return (torch.sigmoid(out.m).reshape(batch, actions, bands),
            out.q.reshape(batch, actions, -1), p, c, states)


def target_steps(steps: int, stride: int, offset: int) -> list[int]:
    """The steps that get all-action targets: every ``stride``-th from ``offset``."""
    return [t for t in range(steps) if (t - offset) % stride == 0]


def _correct(config, class_logits, classes_t):
    """How right M's classes are at one step (multi-class world), else None."""
    if class_logits is None:
        return None
    truth = classes_t.unsqueeze(-2) if class_logits.dim() == 4 else classes_t
    return rewards.class_correct(class_logits, truth, config.soft_reward)


def action_rewards(config, truth_t: torch.Tensor, m_after: torch.Tensor, p_before,
                   past: tuple[torch.Tensor, torch.Tensor, torch.Tensor] | None,
                   correct: torch.Tensor | None = None,
                   inputs_t: torch.Tensor | None = None) -> torch.Tensor:
    """The reward of each action at one step: truth (B, F), M'_a (B, A', F) -> (B, A').

    ``in_iou``: the IoU of M'_a. ``db_iou``: ``BIoU(t-N..t) - BIoU(t-N..t-1)``, with
    ``past`` = (I, U, BIoU(t-N..t-1)), each (B,), of the taken trajectory's last N steps
    (:func:`past_block`). Predictive-DAN adds ``infogain_weight * mean|P_t - M'_a|``;
    InfoMax-DAN's reward is the gain alone. ``inputs_t`` (B, X, F), the inputs before the
    step's look, say which bands are unseen for ``infogain_bands: unseen``.
    """
    unseen = None
    if config.infogain_bands == "unseen":
        assert inputs_t is not None  # the caller passes them where the gain needs them
        unseen = rewards.unseen_bands(inputs_t)[:, None]                     # (B, 1, F)
    if agent_of(config.agent).supervised:  # InfoMax-DAN
        return rewards.information_gain(p_before[:, None], m_after, unseen)
    inter, union = rewards.intersection_union(truth_t[:, None], m_after, config.soft_reward,
                                              correct)                       # (B, A')
    if config.reward == "db_iou":
        assert past is not None  # db_iou's block so far
        pi, pu, before = (x[:, None] for x in past)
        reward = rewards.iou_ratio(pi + inter, pu + union) - before
    else:
        reward = rewards.iou_ratio(inter, union)
    if p_before is not None:
        reward = reward + config.infogain_weight * rewards.information_gain(p_before[:, None],
                                                                            m_after, unseen)
    return reward


def past_block(history: list[tuple[torch.Tensor, torch.Tensor]], block: int, batch: int,
               device) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The (I, U) sums of the last ``block`` steps of ``history`` and their block IoU
    (0 before the first step), each (B,): ``db_iou``'s past."""
    past = history[-block:]
    zero = torch.zeros(batch, device=device)
    pi = sum((i for i, _ in past), zero)
    pu = sum((u for _, u in past), zero)
    return pi, pu, rewards.iou_ratio(pi, pu) if past else torch.zeros_like(pi)


@torch.no_grad()
def counterfactual_targets_stepwise(target, inputs: torch.Tensor, truth: torch.Tensor,
                           detections: torch.Tensor, actions: torch.Tensor, config, k: int,
                           steps: list[int], classes: torch.Tensor | None = None,
                           scores: torch.Tensor | None = None, rng=None
                           ) -> tuple[torch.Tensor, list[torch.Tensor | None]]:
    """The step-by-step twin of :func:`counterfactual_targets` (``engine: step``): the
    target network walks the taken trajectory one step at a time; at each of ``steps`` it
    also steps every action (or a random subset of ``counterfactual_actions``), giving the
    targets ``r(a) + gamma * max Q'_a`` (``gamma = 0`` for InfoMax-DAN, and at the last step).

    Returns the targets (B, S, A') and each step's subset (None: every action)."""
    batch, n_steps, bands = truth.shape
    gamma = 0.0 if agent_of(config.agent).supervised else config.gamma  # InfoMax: no RL
    n_actions = window.n_actions(bands, k)
    sampling = 0 < config.counterfactual_actions < n_actions
    chosen = set(steps)
    rows = torch.arange(batch, device=truth.device)
    out, state = target.step(inputs[:, 0], target.initial_state(batch))
    p_now = torch.sigmoid(out.p) if out.p is not None else None  # (B, F): P of step 0
    history: list[tuple[torch.Tensor, torch.Tensor]] = []  # the taken M's (I, U) per step
    targets, subsets = [], []
    for t in range(n_steps):
        classes_t = classes[:, t] if classes is not None else None
        if t not in chosen:  # a plain step of the taken action
            out, state = target.step(inputs[:, t + 1], state)
            m_taken, c_taken = torch.sigmoid(out.m), out.c
        else:
            subset = None
            if sampling:
                subset = torch.from_numpy(rng.choice(n_actions, config.counterfactual_actions,
                                                     replace=False)).sort().values.to(truth.device)
            scores_t = scores[:, t] if scores is not None else None
            m_after, q_after, p_after, c_after, states = every_action(
                target, state, detections[:, t], inputs[:, t], k, scores_t, subset)
            past = (past_block(history, config.block, batch, truth.device)
                    if config.reward == "db_iou" else None)
            reward = action_rewards(config, truth[:, t], m_after, p_now, past,
                                    _correct(config, c_after, classes_t), inputs[:, t])
            if t < n_steps - 1 and gamma > 0:
                reward = reward + gamma * q_after.max(dim=2).values
            targets.append(reward)
            subsets.append(subset)
            taken = actions[:, t]
            if subset is None:  # the taken action's row is the real step: no extra step
                state = _select(states, rows * n_actions + taken)
                m_taken = m_after[rows, taken]
                c_taken = c_after[rows, taken] if c_after is not None else None
                p_now = p_after[rows, taken] if p_after is not None else None
                history.append(rewards.intersection_union(truth[:, t], m_taken,
                                                          config.soft_reward,
                                                          _correct(config, c_taken, classes_t)))
                continue
            out, state = target.step(inputs[:, t + 1], state)  # the taken action, on its own
            m_taken, c_taken = torch.sigmoid(out.m), out.c
        p_now = torch.sigmoid(out.p) if out.p is not None else None
        history.append(rewards.intersection_union(truth[:, t], m_taken, config.soft_reward,
                                                  _correct(config, c_taken, classes_t)))
    return torch.stack(targets, 1), subsets


# Band-rows (steps x episodes x actions x bands) per call when the target network steps
# the counterfactual actions: a few calls of this size run faster per row on a CPU than
# one call over every step (cache), and they bound the memory of the 100-band world.
# 25,600 is 1,280 rows of 20 bands; counted with the bands, as INPUT_CHUNK_BAND_ROWS
# (rfdan/dan/convlstm.py) is, for the 100-band world's sake.
BRANCH_BAND_ROWS = 25_600


def _states_at(kept, steps: torch.Tensor):
    """Every position's states (time-major (T+1, B, ...), nested) at ``steps`` (S,) ->
    rows (S*B, ...), row ``s * B + b``."""
    if isinstance(kept, torch.Tensor):
        return kept[steps].flatten(0, 1)
    return type(kept)(_states_at(s, steps) for s in kept)


@overload
def _rows(x: torch.Tensor, steps: torch.Tensor) -> torch.Tensor: ...
@overload
def _rows(x: None, steps: torch.Tensor) -> None: ...
@overload
def _rows(x: torch.Tensor | None, steps: torch.Tensor) -> torch.Tensor | None: ...
def _rows(x: torch.Tensor | None, steps: torch.Tensor) -> torch.Tensor | None:
    """``x`` (B, T, ...) at ``steps`` (S,) -> rows (S*B, ...), row ``s * B + b``."""
    return None if x is None else x[:, steps].transpose(0, 1).flatten(0, 1)


def _past_blocks(inter: torch.Tensor, union: torch.Tensor, block: int, steps: torch.Tensor):
    """``db_iou``'s past at every step of ``steps``: the (I, U) sums over the taken
    trajectory's ``block`` steps before each, and their block IoU (0 at step 0):
    inter, union (B, T) -> each (B, S). Summed in the step-wise walk's order."""
    pi, pu = (F_.pad(x, (block, 0)) for x in (inter, union))   # position t + block = step t
    zero = torch.zeros(inter.shape[0], len(steps), device=inter.device)
    pi_sum = sum((pi[:, steps + j] for j in range(block)), zero)
    pu_sum = sum((pu[:, steps + j] for j in range(block)), zero)
    before = torch.where(steps > 0, rewards.iou_ratio(pi_sum, pu_sum), torch.zeros(()))
    return pi_sum, pu_sum, before


@torch.no_grad()
def counterfactual_targets(target, inputs: torch.Tensor, truth: torch.Tensor,
                           detections: torch.Tensor, actions: torch.Tensor, config, k: int,
                           steps: list[int], classes: torch.Tensor | None = None,
                           scores: torch.Tensor | None = None, rng=None
                           ) -> tuple[torch.Tensor, list[torch.Tensor | None]]:
    """Every action's target ``r(a) + gamma * max Q'_a`` at each of ``steps`` (``gamma =
    0`` for InfoMax-DAN, and at the last step), for every action or, with
    ``counterfactual_actions``, a random subset per step (drawn in step order from ``rng``).

    The target network runs the taken trajectory once as a sequence, keeping every step's
    state; the counterfactual steps depend only on those states, so they all run in a few
    batched :meth:`step_branches` calls, each state's hidden half of the gates computed once
    for all its actions. ``engine: step`` runs :func:`counterfactual_targets_stepwise`,
    the step-by-step twin that the tests hold equal to this.

    Returns the targets (B, S, A') and each step's subset (None: every action)."""
    batch, n_steps, bands = truth.shape
    gamma = 0.0 if agent_of(config.agent).supervised else config.gamma  # InfoMax: no RL
    n_actions = window.n_actions(bands, k)
    subsets: list[torch.Tensor | None] = [None] * len(steps)
    if 0 < config.counterfactual_actions < n_actions:
        subsets = [torch.from_numpy(rng.choice(n_actions, config.counterfactual_actions,
                                               replace=False)).sort().values.to(truth.device)
                   for _ in steps]
    out, _, kept = target.sequence(inputs, keep_states=True)    # positions 0..T
    at = torch.tensor(steps, device=truth.device)               # (S,)
    m_taken = torch.sigmoid(out.m[:, 1:])                       # (B, T, F): after step t
    p_before = torch.sigmoid(out.p[:, :-1]) if out.p is not None else None  # P of step t
    past = None
    if config.reward == "db_iou" and not agent_of(config.agent).supervised:
        taken_correct = None
        if out.c is not None:
            assert classes is not None  # the multi-class world's codes come with its logits
            taken_correct = rewards.class_correct(out.c[:, 1:], classes, config.soft_reward)
        inter, union = rewards.intersection_union(truth, m_taken, config.soft_reward,
                                                  taken_correct)  # (B, T) each
        past = _past_blocks(inter, union, config.block, at)      # (B, S) each
    per_call = max(1, BRANCH_BAND_ROWS // (batch * bands * (
        n_actions if subsets[0] is None else len(subsets[0]))))      # steps per call
    targets = []
    for first in range(0, len(steps), per_call):
        chunk = at[first:first + per_call]                        # (S',) steps
        rows = len(chunk) * batch                                 # row s * B + b
        subset = None if subsets[0] is None else torch.stack(
            [s for s in subsets[first:first + per_call] if s is not None]
        ).repeat_interleave(batch, 0)                                     # (S'*B, A')
        x = action_inputs(_rows(detections, chunk), _rows(inputs, chunk), k,
                          _rows(scores, chunk), subset, config.net.on_off_ages)
        branches = n_actions if subset is None else subset.shape[1]
        x = x.view(rows, branches, *x.shape[1:])                  # (S'*B, A', X, F)
        o = target.step_branches(x, _states_at(kept, chunk))      # StepOut of (S'*B*A', ...)
        m_after = torch.sigmoid(o.m).view(rows, branches, bands)
        correct = None
        if o.c is not None:
            c_after = o.c.view(rows, branches, bands, -1)
            correct = _correct(config, c_after, _rows(classes, chunk))
        past_rows = None if past is None else tuple(
            each[:, first:first + per_call].transpose(0, 1).flatten() for each in past)
        reward = action_rewards(config, _rows(truth, chunk), m_after,
                                _rows(p_before, chunk), past_rows, correct,
                                _rows(inputs, chunk))                        # (S'*B, A')
        if gamma > 0:
            last = (chunk == n_steps - 1).repeat_interleave(batch)[:, None]  # no bootstrap
            q_next = o.q.view(rows, branches, -1).max(dim=2).values
            reward = torch.where(last, reward, reward + gamma * q_next)
        targets.append(reward.view(len(chunk), batch, branches).transpose(0, 1))
    return torch.cat(targets, 1), subsets


def counterfactual_losses(online, target, inputs: torch.Tensor, truth: torch.Tensor,
                          detections: torch.Tensor, actions: torch.Tensor, config,
                          k: int, offset: int = 0, classes: torch.Tensor | None = None,
                          scores: torch.Tensor | None = None,
                          rng=None) -> dict[str, torch.Tensor]:
    """M's (and P's) WBCE, and Q's regression on every action's counterfactual target.

    ``inputs`` (B, T+1, C, F) as built by ``rfdan.dan.inputs.episode_inputs``: position
    ``t``'s Q values the action of step ``t``; position ``t+1`` holds what step ``t``
    observed. To save CPU only every ``config.counterfactual_stride``-th step (from
    ``offset``) gets targets (:func:`target_steps`)."""
    out, _ = unroll(online, inputs, engine=config.engine)        # (B, T+1, ...)
    steps = target_steps(truth.shape[1], config.counterfactual_stride, offset)
    walk = counterfactual_targets if config.engine == "sequence" else \
        counterfactual_targets_stepwise
    targets, subsets = walk(target, inputs, truth, detections, actions, config, k, steps,
                            classes, scores, rng)
    q = torch.stack([out.q[:, t] if subset is None else out.q[:, t, subset]
                     for t, subset in zip(steps, subsets)], 1)   # (B, S, A')
    losses = {"loss_m": rewards.wbce(out.m[:, 1:], truth, config.empty_weight)}
    if out.c is not None:
        assert classes is not None
        losses["loss_c"] = rewards.class_loss(out.c[:, 1:], classes)
    if out.p is not None:
        losses["loss_p"] = rewards.wbce(out.p[:, :-1], truth, config.empty_weight)
    infomax = agent_of(config.agent).supervised
    losses["loss_q"] = F_.mse_loss(q, targets) if infomax else F_.smooth_l1_loss(q, targets)
    return losses
