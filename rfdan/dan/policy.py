"""A trained DAN as a policy on the Gymnasium environment, in stable-baselines3's API.

Paper section 3.2 ("after training, only Q is used for autonomous control"), seen from
outside rfdan: :class:`DANPolicy` has SB3's ``predict(obs, state, episode_start,
deterministic)``, so a zoo agent or any ``model.pt`` plays ``rfdan/SpectrumMonitor-v0`` (and
its vector and SB3 vector forms) where an SB3 model would, SB3's ``evaluate_policy``
included. The environment's observation is the DAN's own input (``rfdan/world/observation.py``),
so Q reads it as it is; the network is recurrent (a ConvLSTM or an LSTM), and its state
travels in ``state`` as SB3's recurrent policies' does: returned by one call, passed to the
next, reset where ``episode_start`` is true.

By default the policy returns looks, for the environment's persistent report: it scores
on the environment what ``rfdan eval`` scores for the same looks with the persistent
report, and its looks are the looks ``rfdan eval --controller`` makes. With ``report=True``
it returns the flat action of ``report="agent"``, the next look and M's report of the step
just seen, so the environment's reward is the IoU of the DAN's own report: what ``rfdan
eval`` scores the agent by (tests ``tests/dan/test_policy.py``).
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from rfdan.dan.checkpoint import load_network
from rfdan.dan.networks import DANNetwork
from rfdan.errors import RfdanError
from rfdan.world import metrics
from rfdan.world.observation import CHANNELS, StepEncoder


def _where(start: torch.Tensor, fresh: Any, old: Any) -> Any:
    """The nested (h, c) state with the copies where ``start`` is true replaced by
    ``fresh``'s: the recurrent state of a new episode."""
    if isinstance(old, torch.Tensor):
        mask = start.view(-1, *([1] * (old.dim() - 1)))                 # (B, 1, ...)
        return torch.where(mask, fresh, old)
    return type(old)(_where(start, f, o) for f, o in zip(fresh, old))


class DANPolicy:
    """Q's greedy look from the environment's observations ``(n, 4 [+ C], F)`` (or one
    ``(4 [+ C], F)``), one network step per call, the recurrent state carried in ``state``;
    with ``report``, the flat action ``[look, report of each band]`` (M's, as codes)."""

    def __init__(self, net: DANNetwork, name: str = "dan", report: bool = False):
        self.net, self.name, self.report = net.eval(), name, report
        self.config = net.config
        self.device = next(net.parameters()).device
        self.encoder: StepEncoder | None = None  # only for agents that read on/off ages

    def _inputs(self, obs: np.ndarray, start: np.ndarray) -> np.ndarray:
        """The network's input for ``obs`` (n, C, F): the observation itself, or, for an
        agent that reads the on/off ages (channels the environment does not give),
        the same rebuilt by its own encoder from what was looked at and seen."""
        c = self.config
        if not c.on_off_ages:
            return obs
        n = len(obs)
        if start.all():  # the blank step: a fresh encoder for these episodes
            self.encoder = StepEncoder(n, c.bands, c.classes, on_off=True)
            return self.encoder.blank_features()
        if start.any() or self.encoder is None:
            raise RfdanError(f"{self.name}: this agent reads on/off ages, which it keeps "
                             "itself; its copies must start their episodes together")
        sampled = obs[:, 0] > 0
        scores = obs[:, CHANNELS:CHANNELS + c.classes].transpose(0, 2, 1) if c.classes else None
        return self.encoder.features(sampled, obs[:, 1], scores)

    def predict(self, observation: np.ndarray, state: Any = None,
                episode_start: np.ndarray | None = None, deterministic: bool = True
                ) -> tuple[np.ndarray, Any]:
        """SB3's ``predict``: looks ``(n,)`` (a scalar for one observation) and the state to
        pass back. ``episode_start`` (n,) bool: which copies begin an episode with this
        observation (all, when ``state`` is None). Q is greedy, ``deterministic`` or not."""
        obs = np.asarray(observation, np.float32)
        single = obs.ndim == 2
        obs = obs[None] if single else obs                               # (n, C, F)
        c = self.config
        if obs.ndim != 3 or obs.shape[2] != c.bands or \
                obs.shape[1] != CHANNELS + c.classes:
            raise RfdanError(f"{self.name}: observations must be (n, {CHANNELS + c.classes}, "
                             f"{c.bands}) for this agent, got {obs.shape}")
        n = len(obs)
        start = (np.ones(n, bool) if state is None or episode_start is None
                 else np.asarray(episode_start, bool).reshape(n))
        with torch.inference_mode():
            fresh = self.net.initial_state(n)
            state = fresh if state is None else _where(
                torch.from_numpy(start).to(self.device), fresh, state)
            x = torch.from_numpy(self._inputs(obs, start)).to(self.device)
            out, state = self.net.step(x, state)
        looks = out.q.argmax(1).cpu().numpy().astype(np.int64)          # (n,)
        if self.report:  # M's report of the step just seen, as rfdan eval thresholds it
            p_on = torch.sigmoid(out.m).cpu().numpy()                     # (n, F)
            codes = (metrics.predicted_codes(p_on, out.c.cpu().numpy()) if out.c is not None
                     else (p_on >= metrics.THRESHOLD))
            flat = np.concatenate([looks[:, None], codes.astype(np.int64)], axis=1)
            return (flat[0] if single else flat), state                   # (n, 1 + F)
        return (looks[0] if single else looks), state


def load_dan_policy(path: str | Path, name: str | None = None,
                    report: bool = False) -> DANPolicy:
    """A ``model.pt`` (``rfdan train``'s) as a policy, on the CPU (``report``: it returns
    ``report="agent"``'s flat action, M's report with each look)."""
    net, data = load_network(path)
    return DANPolicy(net, name=name or f"{data['train_config'].get('agent', 'dan')} ({path})",
                     report=report)
