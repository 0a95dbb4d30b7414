"""Policies from outside rfdan as controllers: any callable from observations to looks,
or a stable-baselines3 model file.

Paper section 3.1 (the act-observe-report loop) seen from the other side of
``rfdan/envs/spectrum_monitor.py``: an agent trained on the Gymnasium environment is scored by
``rfdan eval`` and the tables beside scan, expert and the DANs. The controller builds the
observation the environment gives (``rfdan/world/observation.py``'s per-band input, ``(n, 4 [+ C],
F)`` for ``n`` episodes at once), asks the policy where to look, and reports the
persistent state, as the environment does by default. So an agent scores here what it
scored in the environment with ``report="persistent"``.

``--controller`` takes ``MODEL.zip`` (a stable-baselines3 model; extra ``[sb3]``) or
``MODULE:NAME`` (a callable, imported), for example ``rfdan.envs.external:stalest_window``.
"""
from __future__ import annotations

import importlib
import json
import zipfile
from pathlib import Path
from typing import Callable

import numpy as np

from rfdan.control.controllers import Controller, PersistentState
from rfdan.errors import RfdanError, brief
from rfdan.world.observation import StepEncoder, channels
from rfdan.world.spec import Geometry

Policy = Callable[[np.ndarray], np.ndarray]  # observations (n, 4 [+ C], F) -> looks (n,)


class PolicyController(Controller):
    """Looks where ``policy`` says, from the environment's observations; reports the
    persistent state. ``policy`` is called once per step with every episode's observation."""

    def __init__(self, policy: Policy, name: str = "policy",
                 observation_shape: tuple[int, ...] | None = None):
        self.policy, self.name = policy, name
        self.observation_shape = observation_shape  # what the policy was trained on, if known

    def reset(self, geometry: Geometry, n: int, rng: np.random.Generator) -> None:
        super().reset(geometry, n, rng)
        shape = (channels(geometry.n_classes), geometry.bands)
        if self.observation_shape is not None and tuple(self.observation_shape) != shape:
            raise RfdanError(f"--controller: {self.name} was trained on observations of shape "
                             f"{tuple(self.observation_shape)}, this spec gives {shape}")
        self.encoder = StepEncoder(n, geometry.bands, geometry.n_classes)
        self.persistent = PersistentState(n, geometry.bands, geometry.n_classes)
        self.obs = self.encoder.blank_features()  # (n, 4 [+ C], F)
        self.scores = None

    def act(self, t: int) -> np.ndarray:
        looks = np.asarray(self.policy(self.obs)).reshape(-1)
        if looks.shape != (self.n,) or not np.issubdtype(looks.dtype, np.integer) or \
                looks.min() < 0 or looks.max() >= self.geometry.n_actions:
            raise RfdanError(f"--controller: {self.name} must return {self.n} integer looks in "
                             f"0..{self.geometry.n_actions - 1}, got {brief(looks[:8])}")
        return looks.astype(np.int64)

    def observe_reports(self, t: int, sampled: np.ndarray, scores: np.ndarray) -> None:
        self.scores = scores
        self.persistent.update_scores(sampled, scores)

    def observe(self, t: int, actions: np.ndarray, sampled: np.ndarray,
                observed: np.ndarray) -> np.ndarray:
        self.obs = self.encoder.features(sampled, observed, self.scores)
        return self.persistent.update(sampled, observed)

    def class_probabilities(self) -> np.ndarray | None:
        return self.persistent.class_probabilities() if self.geometry.n_classes else None


def stalest_window(obs: np.ndarray) -> np.ndarray:
    """A hand-written policy on the environment's observations, as an example: look at the
    window whose bands have gone longest unseen (ties: the lowest). ``(n, C, F) -> (n,)``.
    The window's width is what the last look covered; at the blank step every look is
    equally stale, so it looks at 0."""
    k = int((obs[0, 0] > 0).sum())                               # receiver bands
    if k == 0:
        return np.zeros(len(obs), np.int64)
    age = obs[:, 3].astype(np.float64)                           # (n, F)
    cum = np.concatenate([np.zeros((len(age), 1)), np.cumsum(age, axis=1)], axis=1)
    return (cum[:, k:] - cum[:, :-k]).argmax(axis=1)             # (n,) over the n_actions windows


def load_callable(reference: str, option: str = "--controller") -> PolicyController:
    """``MODULE:NAME`` -> a controller around the callable it names."""
    module_name, _, attr = reference.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as e:
        raise RfdanError(f"{option}: {reference}: cannot import {module_name} ({e})") from None
    policy = getattr(module, attr, None)
    if not callable(policy):
        raise RfdanError(f"{option}: {reference}: {module_name} has no callable {attr!r}")
    return PolicyController(policy, name=reference)


def sb3_algorithm(path: Path) -> str:
    """The algorithm class (``DQN``, ``PPO``, ``A2C``, ...) a stable-baselines3 model file was
    saved by. SB3 records the policy's class, not the algorithm's: DQN's policies live in
    ``stable_baselines3.dqn.policies``, but PPO and A2C share ``common.policies``, and are
    told apart by the settings saved beside it (only PPO has ``clip_range``)."""
    try:
        with zipfile.ZipFile(path) as archive:
            data = json.loads(archive.read("data"))
        module = data["policy_class"]["__module__"]              # stable_baselines3.dqn.policies
    except (zipfile.BadZipFile, KeyError, ValueError, TypeError):
        raise RfdanError(f"--controller: {path}: not a stable-baselines3 model file") from None
    parts = module.split(".")
    if len(parts) < 2 or parts[0] != "stable_baselines3":
        raise RfdanError(f"--controller: {path}: not a stable-baselines3 model ({module})")
    if parts[1] == "common":
        return "PPO" if "clip_range" in data else "A2C"
    return parts[1].upper()


def load_sb3(path: str | Path) -> PolicyController:
    """A stable-baselines3 model file as a controller (deterministic actions, CPU)."""
    path = Path(path)
    if not path.is_file():
        raise RfdanError(f"--controller: {path}: no such model file")
    algorithm = sb3_algorithm(path)
    try:
        import stable_baselines3
    except ImportError:
        raise RfdanError(f"--controller: {path} is a stable-baselines3 model; install the extra: "
                         "pip install -c constraints.txt -e '.[sb3]'") from None
    if not hasattr(stable_baselines3, algorithm):
        raise RfdanError(f"--controller: {path}: stable-baselines3 has no {algorithm}")
    model = getattr(stable_baselines3, algorithm).load(path, device="cpu")

    def policy(obs: np.ndarray) -> np.ndarray:
        return model.predict(obs, deterministic=True)[0]

    return PolicyController(policy, name=path.name,
                            observation_shape=model.observation_space.shape)
