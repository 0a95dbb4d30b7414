"""How a DAN learns: collect episodes, keep them whole in a replay, take gradient steps.

Paper section 3.2 (DAN: M supervised on the full state, Q rewarded when M predicts well),
3.2.1 (ConvLSTM-, Predictive- and InfoMax-DAN) and 3.2.2 (rewards). One iteration:

1. draw ``batch_episodes`` episodes; the environment does not depend on the actions, so
   they are rendered up front (``rfdan/world/sim.py``);
2. run the online network over them side by side, epsilon-greedy on Q, through the
   act-observe-predict loop every controller uses (``rfdan/control/rollout.py``). rfdan's
   opt-in warm-ups (``rfdan/dan/curriculum.py``, not the paper's) let the expert look
   instead while they last, or at a share of every batch;
3. store the episodes (full state, detections, actions) in a replay of whole episodes;
4. for each of ``updates_per_iteration`` gradient steps, replay ``learn_batch`` episodes,
   unroll the network over each whole episode (back-propagation through time) and add
   M's weighted BCE, Predictive-DAN's P loss and Q's loss: the paper's one-step TD on the
   taken action (``q_targets: taken``, the default; ``rfdan/dan/dqn.py``) or rfdan's
   regression on every action's counterfactual target (``q_targets: all``, and InfoMax-DAN
   always; ``rfdan/dan/counterfactual.py``). The target network is copied every
   ``target_update`` gradient steps. Dueling yes, double DQN no, as the paper says.
   ``engine`` picks how the unrolls run: ``sequence`` (default) batches everything that
   is not recurrent over the whole episode, ``step`` is the step-by-step twin (the same
   values to float round-off, ``tests/dan/test_sequence_engine.py``).

Every random draw comes from three generators seeded from the config's ``seed`` (and
``stream``, so a fine-tuning run does not replay its parent's draws); :meth:`state_dict`
holds everything needed to continue to the same result. Files and evaluation are not
here: see ``rfdan/dan/rundir.py`` and ``rfdan/dan/train.py``.
"""
from __future__ import annotations

import json
import operator
from collections.abc import Callable
from functools import reduce
from typing import Any

import numpy as np
import torch

from rfdan.control.controllers import EpsilonGreedy
from rfdan.control.expert import ExpertController
from rfdan.control.rollout import rollout
from rfdan.dan import rewards
from rfdan.dan.agent import DANController
from rfdan.dan.agents import agent_of
from rfdan.dan.checkpoint import load_network
from rfdan.dan.config import TrainConfig
from rfdan.dan.counterfactual import counterfactual_losses
from rfdan.dan.curriculum import Curriculum, Phase
from rfdan.dan.dqn import dqn_losses, large_margin_loss
from rfdan.dan.inputs import episode_inputs, window_mask
from rfdan.dan.networks import NetConfig, build_network, unroll
from rfdan.dan.replay import Replay
from rfdan.errors import RfdanError
from rfdan.limits import check_fits, check_network_fits
from rfdan.world import metrics
from rfdan.world.multiclass import score_table
from rfdan.world.sources import Source, cover_of, sample_source
from rfdan.world.spec import Spec
from rfdan.world.streams import TRAIN_TAG, generators


class IterationAbandoned(Exception):
    """A stop request outlasted its grace in the middle of an iteration's gradient steps:
    the iteration is given up, unsaved (``train.py``); its number is the argument."""


def never() -> bool:
    return False


def resolve_device(name: str) -> torch.device:
    """``auto``: CUDA when this machine has it, else the CPU; ``cuda`` without it is refused."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise RfdanError("--device: cuda: this machine has no CUDA device torch can use "
                         "(choose auto or cpu)")
    return torch.device(name)


def net_config_for(config: TrainConfig, spec: Spec) -> NetConfig:
    """The network of a run: the agent's body and heads (``rfdan/dan/agents.py``), the
    config's size, the spec's shape."""
    agent = agent_of(config.agent)
    return NetConfig(kind=agent.network, bands=spec.bands, receiver_bands=spec.receiver_bands,
                     channels=config.net.channels, layers=config.net.layers,
                     kernel_size=config.net.kernel_size, predictive=agent.p_head,
                     classes=spec.n_classes, on_off_ages=config.net.on_off_ages)


def training_generators(config: TrainConfig) -> list[np.random.Generator]:
    """The environment, acting and replay streams of a run."""
    entropy = [TRAIN_TAG, config.seed] + ([config.stream] if config.stream else [])
    return generators(entropy, 3)


class DANLearner:
    """The networks, optimizer, replay and generators of one run; see the module docstring."""

    def __init__(self, source: Source, config: TrainConfig):
        self.source, self.config = source, config
        # Asked before each gradient step: True gives the iteration up (IterationAbandoned).
        self.abandon: Callable[[], bool] = never
        self.spec = spec = cover_of(source)  # the shape: bands, steps, receiver_bands
        self.device = resolve_device(config.device)
        if config.block > spec.steps:
            raise RfdanError(f"block: must be at most the episode's {spec.steps} steps, got "
                             f"{config.block}")
        if config.supervision == "looked" and spec.n_classes:
            raise RfdanError("supervision: looked is for the binary world; "
                             f"{spec.name} has signal classes")
        torch.manual_seed(config.seed)  # seeds CUDA too; CUDA kernels may still not be exact
        net_config = net_config_for(config, spec)
        # Refused before allocating when it cannot fit (one hidden state a cell of a batch).
        # The validation's scores, kept to its end (control/evaluate.py), before any work.
        check_fits(8.0 * 4 * config.eval_episodes,
                   f"eval_episodes: the scores of {config.eval_episodes:,} validation episodes")
        size = config.net
        check_network_fits(lambda: build_network(net_config), f"the {config.agent} network",
                           config.learn_batch * spec.steps * spec.bands * size.channels
                           * size.layers,
                           # each layer's gates: 4 x channels x channels x kernel^2 at least
                           least_parameters=float(size.layers) * 4 * size.channels ** 2
                           * size.kernel_size ** 2)
        self.net = build_network(net_config)
        if config.parent:  # fine-tuning: start from the parent run's weights
            parent, _ = load_network(config.parent)
            if parent.config != self.net.config:
                raise RfdanError(f"{config.parent}: the parent model's network "
                                 f"({parent.config.to_dict()}) differs from this run's "
                                 f"({self.net.config.to_dict()})")
            self.net.load_state_dict(parent.state_dict())
        self.net.to(self.device)
        self.target = build_network(self.net.config).to(self.device)
        self.target.load_state_dict(self.net.state_dict())
        self.optimizer = torch.optim.Adam(self.net.parameters(), lr=config.lr)
        self.env_rng, self.act_rng, self.replay_rng = training_generators(config)
        self.replay = Replay.empty(config.replay_episodes, spec.steps, spec.bands,
                                   multiclass=spec.n_classes > 0)
        self.score_table = None
        if spec.n_classes:
            self.score_table = torch.from_numpy(score_table(spec)).to(self.device)  # (C + 1, C)
        self.curriculum = Curriculum.of(config)
        self.expert = None
        if self.curriculum.uses_expert:
            if spec.n_classes:
                uses = [k for k in ("expert_looks", "m_warmup_episodes", "q_warmup_episodes")
                        if getattr(config, k) > 0]
                raise RfdanError(f"{uses[0]}: the expert is for the binary world; "
                                 f"{spec.name} has signal classes")
            self.expert = ExpertController(spec)  # assumes the training spec (its cover)
        self.iteration = self.episodes = self.updates = 0

    # -- the paper's loop (section 3.2): collect, store, learn --------------------------
    def iterate(self, episodes: int | None = None) -> dict[str, Any]:
        """One iteration: collect ``episodes`` (default ``batch_episodes``) with the
        epsilon-greedy Q, store them whole, take ``updates_per_iteration`` gradient steps
        on replayed ones. While a warm-up lasts, the expert looks instead."""
        c = self.config
        n = c.batch_episodes if episodes is None else episodes
        phase = self.curriculum.phase(self.episodes)
        if phase is not Phase.AGENT:
            return self.warm_up(self.next_batch(n), phase)
        epsilon = self.epsilon()
        shown = min(round(c.expert_looks * n), n - 1)  # the agent keeps one at least
        if shown:  # behaviour episodes: M learns to read informative looks, not only its Q's
            self.collect_expert(shown)
        batch = sample_source(self.source, n - shown, self.env_rng)             # 1. collect
        self.net.eval()
        result = rollout(EpsilonGreedy(DANController(self.net), epsilon), batch, self.act_rng)
        self.replay.add(batch, result.actions)                                  # 2. store
        train_iou = float(metrics.instantaneous_iou(batch.state, result.predictions).mean())
        return self._learn_and_count(n, epsilon, {"train_iou": round(train_iou, 6)})  # 3.

    def learn(self, m_only: bool = False) -> dict[str, float]:
        """One gradient step on ``learn_batch`` replayed episodes (``m_only``: M's and P's
        losses alone on an M warm-up step's episodes)."""
        c = self.config
        size = self.curriculum.warm_up_batch if m_only else c.learn_batch
        index = self.replay_rng.integers(0, self.replay.size, size=size)
        self.net.train()
        # bf16 (rfdan's, opt-in): the forward under autocast, weights and losses float32.
        with torch.autocast(self.device.type, dtype=torch.bfloat16,
                            enabled=c.precision == "bf16"):
            losses = self.m_losses(index) if m_only else self.losses(index)
        losses = {k: v.float() for k, v in losses.items()}
        self.optimizer.zero_grad()
        reduce(operator.add, losses.values()).backward()
        torch.nn.utils.clip_grad_norm_(self.net.parameters(), c.grad_clip)
        self.optimizer.step()
        self.updates += 1
        if self.updates % c.target_update == 0:
            self.target.load_state_dict(self.net.state_dict())
        return {k: float(v.detach()) for k, v in losses.items()}

    def losses(self, index: np.ndarray) -> dict[str, torch.Tensor]:
        """M's WBCE, P's, and Q's loss by the config's Q rule, on the replayed episodes
        ``index``."""
        c, k = self.config, self.spec.receiver_bands
        if c.supervision == "looked":  # the field: what was seen where it looked, nothing else
            b = self.replay.batch(index, self.device)
            looked = window_mask(b.actions, self.spec.bands, k).to(torch.uint8)
            inputs = episode_inputs(b.detections, b.actions, k, on_off=c.net.on_off_ages)
            return dqn_losses(self.net, self.target, inputs, b.detections * looked, b.actions,
                              c, looked=looked.float())
        relabelled = (self.relabelled(self.replay.actions[index]) if c.relabel_looks > 0
                      else None)
        b = self.replay.batch(index, self.device, relabelled)
        scores = None
        if self.score_table is not None:  # the multi-class world: its reports' scores
            assert b.reports is not None
            scores = self.score_table[b.reports.long()]
        inputs = episode_inputs(b.detections, b.actions, k, scores, c.net.on_off_ages)
        if agent_of(c.agent).supervised or c.q_targets == "all":
            offset = int(self.replay_rng.integers(0, c.counterfactual_stride))
            return counterfactual_losses(self.net, self.target, inputs, b.state, b.detections,
                                         b.actions, c, k, offset, b.classes, scores,
                                         self.replay_rng)
        return dqn_losses(self.net, self.target, inputs, b.state, b.actions, c, b.classes)

    # -- rfdan's additions: the schedule, the warm-ups, relabelled looks ------------------
    def epsilon(self) -> float:
        c = self.config
        after = max(0, self.episodes - self.curriculum.warm_up_end)  # starts after warm-up
        frac = min(1.0, after / c.epsilon_decay_episodes)
        return c.epsilon_start + frac * (c.epsilon_end - c.epsilon_start)

    def next_batch(self, limit: int) -> int:
        """How many episodes the next iteration collects, at most ``limit``
        (``rfdan/dan/curriculum.py``)."""
        return self.curriculum.next_batch(self.episodes, limit)

    def m_losses(self, index: np.ndarray) -> dict[str, torch.Tensor]:
        """M's (and P's) WBCE on the replayed episodes ``index``: an M warm-up step; with
        ``demo_margin``, Q's large-margin loss on the expert's looks too (as ``loss_q``)."""
        c, k = self.config, self.spec.receiver_bands
        b = self.replay.batch(index, self.device)
        inputs = episode_inputs(b.detections, b.actions, k, on_off=c.net.on_off_ages)
        out, _ = unroll(self.net, inputs, engine=c.engine)
        losses = {"loss_m": rewards.wbce(out.m[:, 1:], b.state, c.empty_weight)}  # (B, T, F)
        if out.p is not None:
            losses["loss_p"] = rewards.wbce(out.p[:, :-1], b.state, c.empty_weight)
        if c.demo_margin > 0:  # every look in the warm-up is the expert's
            losses["loss_q"] = large_margin_loss(out.q[:, :-1], b.actions, c.demo_margin)
        return losses

    def relabelled(self, actions: np.ndarray) -> np.ndarray:
        """``actions`` (B, T) with a ``relabel_looks`` fraction of the episodes given
        uniformly random looks. The environment does not depend on the actions and the
        replay holds every band's detections, so a replayed episode can be looked at
        anew: M then learns from looks anywhere, not only where an early, untrained Q
        keeps looking (a greedy Q that stares at one band starves M, and M's rewards then
        teach Q nothing). Both draws are made every time, so the stream does not depend on
        how many episodes were picked."""
        n_actions = self.spec.n_actions
        pick = self.replay_rng.random(len(actions)) < self.config.relabel_looks   # (B,)
        random = self.replay_rng.integers(0, n_actions, size=actions.shape)        # (B, T)
        return np.where(pick[:, None], random, actions).astype(actions.dtype)

    def collect_expert(self, n: int) -> None:
        """Draw ``n`` episodes, let the expert look at them, store them in the replay."""
        assert self.expert is not None  # built when the curriculum uses it
        batch = sample_source(self.source, n, self.env_rng)
        looks = rollout(self.expert, batch, self.act_rng)
        self.replay.add(batch, looks.actions)

    def warm_up(self, n: int, phase: Phase) -> dict[str, Any]:
        """A warm-up iteration: ``n`` episodes looked at by the expert; M-only steps in the
        M warm-up, full steps in the Q warm-up (both Q rules' targets are off-policy, so
        they hold on the expert's looks too)."""
        self.collect_expert(n)
        if phase is Phase.Q_WARMUP:
            return self._learn_and_count(n, self.epsilon(), {})
        row = self._learn_and_count(n, self.epsilon(), {}, m_only=True)
        if self.curriculum.phase(self.episodes) is not Phase.M_WARMUP:
            # Q's first targets and rewards come from the warmed M.
            self.target.load_state_dict(self.net.state_dict())
        return row

    def _learn_and_count(self, n: int, epsilon: float, extra: dict[str, float],
                         m_only: bool = False) -> dict[str, Any]:
        """An iteration's gradient steps and counters after collecting ``n`` episodes;
        its metrics row (losses averaged over the steps)."""
        losses: dict[str, list[float]] = {}
        for _ in range(self.config.updates_per_iteration):
            if self.abandon():  # a stop that cannot wait for the iteration's end (train.py)
                raise IterationAbandoned(self.iteration + 1)
            for k, v in self.learn(m_only).items():
                losses.setdefault(k, []).append(v)
        self.iteration += 1
        self.episodes += n
        row = {"iteration": self.iteration, "episodes": self.episodes,
               "epsilon": round(epsilon, 6), **extra}
        row.update({k: round(float(np.mean(v)), 6) for k, v in losses.items()})
        return row

    def state_dict(self) -> dict[str, Any]:
        return {"state_dict": self.net.state_dict(), "target": self.target.state_dict(),
                "optimizer": self.optimizer.state_dict(), "replay": self.replay.to_dict(),
                "rngs": [json.dumps(g.bit_generator.state) for g in
                         (self.env_rng, self.act_rng, self.replay_rng)],
                "counters": [self.iteration, self.episodes, self.updates]}

    def load_state_dict(self, data: dict[str, Any]) -> None:
        self.net.load_state_dict(data["state_dict"])
        self.target.load_state_dict(data["target"])
        self.optimizer.load_state_dict(data["optimizer"])
        self.replay = Replay.from_dict(data["replay"])
        for g, s in zip((self.env_rng, self.act_rng, self.replay_rng), data["rngs"]):
            g.bit_generator.state = json.loads(s)
        self.iteration, self.episodes, self.updates = data["counters"]
