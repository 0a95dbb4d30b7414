"""The spectrum-monitoring task as a Gymnasium environment, for agents from outside rfdan.

Paper section 3.1 (the POMDP: act, observe, report) and section 3.2.2 (the ``in_iou`` and
``db_iou`` rewards). Importing ``rfdan.envs`` (extra ``[gym]``) registers
``rfdan/SpectrumMonitor-v0``::

    env = gymnasium.make("rfdan/SpectrumMonitor-v0", spec="B1")
    envs = gymnasium.make_vec("rfdan/SpectrumMonitor-v0", num_envs=256)  # batched, one process

## Description
A receiver watches ``receiver_bands`` adjacent bands of a spectrum of ``bands`` bands per
step, for ``steps`` steps; signals come and go in the bands as the spec says
(``rfdan/world/sim.py``). Every step the agent chooses where to look, and a report of every band
(on or off, and in the multi-class world which class) is scored against the full state.

## Action Space
``Discrete(bands - receiver_bands + 1)``: the lowest band of the window to look at. With
``report="agent"``, the look and the agent's report of *the step it has just seen*, one
flat ``MultiDiscrete([bands - receiver_bands + 1] + [2] * bands)`` (``[C + 1] * bands``,
class codes, in the multi-class world): ``action[0]`` the look, ``action[1:]`` each band's
report. SB3's PPO, A2C and sb3-contrib's RecurrentPPO train on it unmodified. With
``report_action="dict"`` the same action is a ``Dict`` of ``look`` and ``report``
(``MultiBinary(bands)``, or ``MultiDiscrete([C + 1] * bands)``).

## Observation Space
``Box(0, 1, (4 + C, bands), float32)``, the per-band input the DANs see
(``rfdan/world/observation.py``): where the receiver looked this step, what it saw there, the last
detection ever made at each band, and the steps since each band was looked at
(``min(age, 32) / 32``, 1 if never); in the multi-class world ``C`` more rows hold each
band's last class score vector. ``reset`` returns the blank step (nothing seen, every age 1).

## Rewards
The IoU of the report at the step it reports, binary, as in the paper: ``in_iou`` (default)
that step's IoU, or ``db_iou`` what that step adds to the IoU of a block of ``block``
steps (``rfdan/world/metrics.py``). By default the report is the persistent state (each band's
last detection, section 4.1), so an agent that only chooses where to look is rewarded for
looking well. The multi-class world counts a hit only with its class right.

## Starting State
An episode freshly drawn from the spec (or pool) with the environment's generator.

## Episode End
Terminated after ``steps`` steps. With ``report="agent"`` the episode takes one step more:
step ``k`` carries the report of step ``k - 1`` (a report is made after its observation,
as in section 3.1), so the last step only reports and its look is ignored; the first
step's report is ignored and its reward is 0. Nothing truncates.

## Arguments
``spec`` (a shipped name, a spec or pool file, or a ``Spec``/``SpecPool``), ``reward``
(``in_iou``, ``db_iou``), ``block`` (``db_iou``'s block, 5), ``report`` (``persistent``,
``agent``), ``report_action`` (``flat``, ``dict``: the agent's report as part of one
``MultiDiscrete`` or as a ``Dict``), ``render_mode`` (``ansi``, ``rgb_array``), ``backend`` (the simulator's ``numba`` kernels or
their ``numpy`` twins). ``info`` holds ``step`` (the step reported), ``truth`` and
``report`` (``(bands,)`` uint8; class codes in the multi-class world).

All randomness comes from ``reset(seed=...)``: the episodes are drawn with the
environment's ``np_random``. The vector environment keeps one such generator per
sub-environment, seeded as ``SyncVectorEnv`` seeds its copies (``seed + i``), so it gives
exactly what ``num_envs`` single environments give, but steps them as one batch.

## Version History
- v0 (rfdan 0.2.0, ``CHANGELOG.md``): the first version of a release. Before it (the
  untagged 0.1.0) ``report="agent"`` took only the ``Dict`` action, now
  ``report_action="dict"``; every other episode is as it was.

From 0.2.0 on, the ``-vN`` is bumped when the same seed and actions would give an agent different
observations, rewards, spaces or episode lengths; a new argument whose default keeps every
old episode as it was does not bump it.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.envs.registration import EnvSpec
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from rfdan.envs.engine import SpectrumMonitor
from rfdan.envs.render import EpisodeHistory, ansi_line, frame
from rfdan.errors import RfdanError, brief
from rfdan.world.backend import check_backend
from rfdan.world.episode_set import EpisodeSet
from rfdan.world.pool import SpecPool
from rfdan.world.sources import Source, load_source, sample_source
from rfdan.world.spec import Spec
from rfdan.world.spec_file import spec_from_dict

ENV_ID = "rfdan/SpectrumMonitor-v0"


def load_env_source(spec: str | Path | dict | Source) -> Source:
    """A spec or pool from a shipped name, a file, a spec mapping (a spec file's contents:
    what a JSON record of the environment, Minari's ``env_spec``, can hold), or the object."""
    if isinstance(spec, (str, Path)):
        return load_source(spec)
    if isinstance(spec, dict):
        return spec_from_dict(spec, "spec")
    if not isinstance(spec, (Spec, SpecPool, EpisodeSet)):
        raise RfdanError(f"spec: must be a shipped spec's name, a spec or pool file, a spec "
                         f"mapping, or a Spec / SpecPool / EpisodeSet, got {brief(spec)}")
    return spec


def with_episode_steps(spec: EnvSpec | None, calls: int) -> EnvSpec | None:
    """``spec`` with ``max_episode_steps`` filled in: the episode length is the spec's (and
    the report's), known only once the environment is built, so the registry cannot hold it.
    Filled in on the environment's own spec, ``gymnasium.make`` adds no ``TimeLimit`` (that
    would truncate one call early with ``report="agent"``) and the time-aware wrappers
    (``TimeAwareObservation``) read the true length."""
    if spec is None or spec.max_episode_steps is not None:
        return spec
    return dataclasses.replace(spec, max_episode_steps=calls)


def _spec_property() -> property:
    """Gymnasium's record of how an environment was made (``gymnasium.make`` sets it),
    stored with ``max_episode_steps`` filled in (:func:`with_episode_steps`)."""
    def get(env: Any) -> EnvSpec | None:
        return env._spec

    def set_(env: Any, value: EnvSpec | None) -> None:
        env._spec = with_episode_steps(value, env.engine.calls)
    return property(get, set_, doc=_spec_property.__doc__)


class SpectrumMonitorEnv(gym.Env):
    """One episode at a time (see the module docstring for the template)."""

    metadata = {"render_modes": ["ansi", "rgb_array"], "render_fps": 10}
    spec = _spec_property()

    def __init__(self, spec: str | Source = "A", reward: str = "in_iou", block: int = 5,
                 report: str = "persistent", render_mode: str | None = None,
                 backend: str = "numba", report_action: str = "flat"):
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise RfdanError(f"render_mode: must be ansi, rgb_array or None, got {brief(render_mode)}")
        self.source = load_env_source(spec)
        self.backend = check_backend(backend)
        self.engine = SpectrumMonitor(self.source, reward, block, report, report_action)
        self.observation_space, self.action_space = self.engine.spaces()
        self.render_mode = render_mode
        self._last: dict[str, np.ndarray] = {}
        self._history = history_for(self.render_mode, 1, self.engine)
        self.spec = EnvSpec(ENV_ID, entry_point="rfdan.envs.spectrum_monitor:SpectrumMonitorEnv",
                            kwargs=dict(spec=spec, reward=reward, block=block, report=report,
                                        render_mode=render_mode, backend=backend,
                                        report_action=report_action))

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        batch = sample_source(self.source, 1, self.np_random, backend=self.backend)
        obs = self.engine.start(batch.state, batch.detections, batch.classes, batch.reports)
        self._last = {}
        self._history = history_for(self.render_mode, 1, self.engine)
        return obs[0].copy(), {}

    def step(self, action):
        if self.engine.report == "agent":
            looks, reports = self.engine.split_actions(action, 1)
        else:
            looks, reports = np.array([action]), None
        obs, reward, done, info = self.engine.step(looks, reports)
        remember(self._history, self.engine, looks, info)
        self._last = {key: value[0] for key, value in info.items()}
        self._last["look"] = looks[0]
        return obs[0].copy(), float(reward[0]), done, False, dict(self._last)

    def render(self) -> str | np.ndarray | None:
        """``ansi``: a line of the step reported, truth and report per band (``#`` or the
        class code where on, ``.`` off) and the look. ``rgb_array``: the last 32 steps as
        three panels, truth, looks and report, time down (``rfdan/envs/render.py``)."""
        if self.render_mode == "rgb_array":
            assert self._history is not None  # kept in rgb_array mode
            return frame(self._history)
        if self.render_mode != "ansi":
            return None
        if "truth" not in self._last:
            return "step   -  nothing reported yet"
        return ansi_line(int(self._last["step"]), self._last["truth"], self._last["report"],
                         int(self._last["look"]), self.engine.classes)


class SpectrumMonitorVectorEnv(VectorEnv):
    """``num_envs`` environments stepped as one numpy batch, in one process.

    Equal, seed for seed, to a ``SyncVectorEnv`` of :class:`SpectrumMonitorEnv` in the
    ``NEXT_STEP`` autoreset mode: the call after an episode's last step starts the next
    episode (its action is ignored, its reward 0) (test ``tests/envs/test_envs.py``).
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": ["rgb_array"],
                "render_fps": 10}
    spec = _spec_property()

    def __init__(self, num_envs: int, spec: str | Source = "A", reward: str = "in_iou",
                 block: int = 5, report: str = "persistent", backend: str = "numba",
                 report_action: str = "flat", render_mode: str | None = None):
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise RfdanError(f"render_mode: must be rgb_array or None, got {brief(render_mode)}")
        if not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise RfdanError(f"num_envs: must be at least 1, got {brief(num_envs)}")
        self.num_envs = int(num_envs)
        self.source = load_env_source(spec)
        self.backend = check_backend(backend)
        self.engine = SpectrumMonitor(self.source, reward, block, report, report_action)
        self.single_observation_space, self.single_action_space = self.engine.spaces()
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._generators: list[np.random.Generator | None] = [None] * self.num_envs
        self._ended = False
        self.render_mode = render_mode
        self._history = history_for(self.render_mode, self.num_envs, self.engine)
        self.spec = EnvSpec(ENV_ID, vector_entry_point=(
            "rfdan.envs.spectrum_monitor:SpectrumMonitorVectorEnv"), kwargs=dict(
            num_envs=num_envs, spec=spec, reward=reward, block=block, report=report,
            backend=backend, report_action=report_action, render_mode=render_mode))


    def reset(self, *, seed: int | list[int | None] | None = None,
              options: dict[str, Any] | None = None):
        seeds = ([None] * self.num_envs if seed is None else
                 [seed + i for i in range(self.num_envs)] if isinstance(seed, int) else list(seed))
        if len(seeds) != self.num_envs:
            raise RfdanError(f"seed: {self.num_envs} seeds needed, got {len(seeds)}")
        for i, s in enumerate(seeds):  # as gymnasium.Env.reset seeds each copy
            if s is not None or self._generators[i] is None:
                self._generators[i] = seeding.np_random(s)[0]
        return self.start_episodes(), {}

    def start_episodes(self) -> np.ndarray:
        """One episode per copy, drawn with its own generator, begun: the blank observations."""
        parts = [sample_source(self.source, 1, rng, backend=self.backend)  # type: ignore[arg-type]
                 for rng in self._generators]  # reset() drew every one
        stack = {key: (None if getattr(parts[0], key) is None else
                       np.concatenate([getattr(p, key) for p in parts]))
                 for key in ("state", "detections", "classes", "reports")}
        self._ended = False
        self._history = history_for(self.render_mode, self.num_envs, self.engine)
        return self.engine.start(**stack).copy()  # type: ignore[arg-type]  # state, detections: never None

    def step(self, actions):
        n = self.num_envs
        if self._ended:  # NEXT_STEP autoreset: this call starts the next episodes
            obs = self.start_episodes()
            return obs, np.zeros(n), np.zeros(n, bool), np.zeros(n, bool), {}
        if self.engine.report == "agent":
            looks, reports = self.engine.split_actions(actions, n)
        else:
            looks, reports = actions, None
        obs, reward, done, info = self.engine.step(np.asarray(looks), reports)
        remember(self._history, self.engine, np.asarray(looks), info)
        self._ended = done
        infos: dict[str, np.ndarray] = {}
        for key, value in {**info, "look": np.asarray(looks, np.int64)}.items():
            infos[key], infos[f"_{key}"] = value, np.ones(n, bool)  # gymnasium's info layout
        return (obs.copy(), reward.astype(np.float64), np.full(n, done), np.zeros(n, bool),
                infos)


    def render(self) -> tuple[np.ndarray, ...] | None:
        """``rgb_array``: each copy's frame (``rfdan/envs/render.py``), as Gymnasium's
        vector envs render."""
        if self.render_mode != "rgb_array":
            return None
        assert self._history is not None  # kept in rgb_array mode
        return tuple(frame(self._history, i) for i in range(self.num_envs))


def history_for(render_mode: str | None, n: int, engine: SpectrumMonitor) -> EpisodeHistory | None:
    """What the ``rgb_array`` frames draw, kept only when they will be drawn (stepping
    without rendering pays nothing for it)."""
    if render_mode != "rgb_array":
        return None
    return EpisodeHistory(n, engine.spec.steps, engine.spec.bands)


def remember(history: EpisodeHistory | None, engine: SpectrumMonitor, looks: np.ndarray,
             info: dict[str, np.ndarray]) -> None:
    """Record a call in ``history``: the bands looked at in the step it observed (none
    for the last call of ``report="agent"``) and the step it reported, if any."""
    if history is None:
        return
    observed = engine.k - 1  # call k observes step k (looks already checked by the engine)
    if observed < engine.spec.steps:
        history.look(observed, engine.windows[looks.astype(np.int64)])
    if "step" in info:
        history.reported(int(info["step"][0]), info["truth"], info["report"])


def register() -> None:
    """Register ``rfdan/SpectrumMonitor-v0`` (``rfdan.envs`` does on import; again is harmless)."""
    if ENV_ID not in gym.registry:
        gym.register(ENV_ID, entry_point="rfdan.envs.spectrum_monitor:SpectrumMonitorEnv",
                     vector_entry_point="rfdan.envs.spectrum_monitor:SpectrumMonitorVectorEnv")

