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
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.envs.registration import EnvSpec
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from rfdan.errors import RfdanError, brief
from rfdan.world import metrics
from rfdan.world.backend import check_backend
from rfdan.world.episode_set import EpisodeSet
from rfdan.world.multiclass import score_table
from rfdan.world.observation import StepEncoder, channels
from rfdan.world.pool import SpecPool
from rfdan.world.sources import Source, cover_of, load_source, sample_source
from rfdan.world.spec import Spec
from rfdan.world.spec_file import spec_from_dict
from rfdan.world.window import window_table

ENV_ID = "rfdan/SpectrumMonitor-v0"
REWARDS = ("in_iou", "db_iou")
REPORTS = ("persistent", "agent")
REPORT_ACTIONS = ("flat", "dict")  # report="agent": one MultiDiscrete, or a Dict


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


class SpectrumMonitor:
    """The task for ``n`` episodes in lockstep: the engine of both environments.

    Every episode of a spec has the same length, so ``n`` single environments and one
    vector environment both end their episodes together; one engine serves both, and the
    single environment is the engine with ``n = 1``.
    """

    def __init__(self, source: Source, reward: str = "in_iou", block: int = 5,
                 report: str = "persistent", report_action: str = "flat"):
        if reward not in REWARDS:
            raise RfdanError(f"reward: must be one of {', '.join(REWARDS)}, got {brief(reward)}")
        if report not in REPORTS:
            raise RfdanError(f"report: must be one of {', '.join(REPORTS)}, got {brief(report)}")
        if report_action not in REPORT_ACTIONS:
            raise RfdanError(f"report_action: must be one of {', '.join(REPORT_ACTIONS)}, got "
                             f"{brief(report_action)}")
        if not isinstance(block, (int, np.integer)) or isinstance(block, bool) or block < 1:
            raise RfdanError(f"block: must be a whole number of steps, at least 1, got {brief(block)}")
        self.spec = cover_of(source)
        self.state: np.ndarray | None = None  # set by start
        self.reward, self.block, self.report = reward, int(block), report
        self.report_action = report_action
        self.classes = self.spec.n_classes
        self.windows = window_table(self.spec.bands, self.spec.receiver_bands)
        if self.classes:
            self.table = score_table(self.spec)

    @property
    def calls(self) -> int:
        """Steps an episode takes: one more when the agent reports (module docstring)."""
        return self.spec.steps + (self.report == "agent")

    def spaces(self) -> tuple[spaces.Space, spaces.Space]:
        """The single environment's observation and action spaces."""
        bands = self.spec.bands
        observation = spaces.Box(0.0, 1.0, (channels(self.classes), bands), np.float32)
        look = spaces.Discrete(self.spec.n_actions)
        if self.report == "persistent":
            return observation, look
        if self.report_action == "flat":  # [look, report of band 0, ..., of band F-1]
            codes = self.classes + 1 if self.classes else 2
            return observation, spaces.MultiDiscrete([self.spec.n_actions] + [codes] * bands)
        report = (spaces.MultiDiscrete([self.classes + 1] * bands) if self.classes
                  else spaces.MultiBinary(bands))
        return observation, spaces.Dict({"look": look, "report": report})

    def split_actions(self, actions: Any, n: int) -> tuple[np.ndarray, np.ndarray]:
        """``n`` episodes' actions of ``report="agent"`` as looks ``(n,)`` and reports
        ``(n, bands)``: a flat action's first entry and the rest, or a Dict's two keys
        (their values are checked by :meth:`step`)."""
        bands = self.spec.bands
        if self.report_action == "dict":
            if not isinstance(actions, Mapping) or set(actions) != {"look", "report"}:
                raise RfdanError(f"action: with report='agent' and report_action='dict' an "
                                 f"action is a dict of look and report, got {brief(actions)}")
            looks, reports = np.asarray(actions["look"]), np.asarray(actions["report"])
            if looks.size != n or reports.size != n * bands:
                raise RfdanError(f"action: report must be {bands} integers per episode and "
                                 f"look one, got shapes {looks.shape} and {reports.shape}")
            return looks.reshape(n), reports.reshape(n, bands)
        flat = None if isinstance(actions, Mapping) else np.asarray(actions)
        if flat is None or flat.shape not in ((1 + bands,), (n, 1 + bands)) or \
                (flat.ndim == 1 and n != 1):
            raise RfdanError(f"action: with report='agent' an action is {1 + bands} whole "
                             f"numbers, the look then each band's report (or pass "
                             f"report_action='dict'), got {brief(actions)}")
        flat = flat.reshape(n, 1 + bands)
        return flat[:, 0], flat[:, 1:]

    def start(self, state: np.ndarray, detections: np.ndarray,
              classes: np.ndarray | None = None, reports: np.ndarray | None = None) -> np.ndarray:
        """Begin ``n`` episodes (arrays ``(n, steps, bands)``); returns the blank observations."""
        n = len(state)
        self.state, self.detections = state, detections
        if self.classes and (classes is None or reports is None):
            raise ValueError("a multi-class world's episodes come with classes and reports")
        # Empty where the world is binary: read only under ``if self.classes``.
        self.class_map = classes if classes is not None else np.zeros((0, 0, 0), np.uint8)
        self.class_reports = reports if reports is not None else np.zeros((0, 0, 0), np.uint8)
        self.k = 0  # calls made in these episodes
        self.encoder = StepEncoder(n, self.spec.bands, self.classes)
        self.inter = np.zeros((n, self.spec.steps))
        self.union = np.zeros((n, self.spec.steps))
        self.obs = self.encoder.blank_features()
        return self.obs

    def step(self, looks: np.ndarray, reports: np.ndarray | None = None
             ) -> tuple[np.ndarray, np.ndarray, bool, dict[str, np.ndarray]]:
        """One call for every episode: ``looks`` ``(n,)`` (and, ``report="agent"``, the
        reports ``(n, bands)`` of the last step seen) -> observations ``(n, 4 [+ C], F)``,
        rewards ``(n,)``, whether the episodes ended, and the info arrays."""
        if self.state is None:
            raise RfdanError("step: no episode has begun; call reset first")
        n, steps, _ = self.state.shape
        if self.k >= self.calls:
            raise RfdanError("step: the episode has ended; call reset")
        given = np.asarray(looks)
        if given.dtype.kind not in "iu":  # 2.5, True, "3", None: not a band
            raise RfdanError(f"action: looks must be whole numbers (a band index), got "
                             f"{brief(looks)} of type {given.dtype}")
        looks = given.astype(np.int64)
        if looks.shape != (n,) or looks.min() < 0 or looks.max() >= self.spec.n_actions:
            raise RfdanError(f"action: looks must be {n} integers in "
                             f"0..{self.spec.n_actions - 1}, got {brief(looks)}")
        info: dict[str, np.ndarray] = {}
        reward = np.zeros(n)
        if self.report == "agent":
            report = self._agent_report(reports)  # checked at every step, the first too
            if self.k > 0:  # score the report of the step seen last
                reward, info = self._score(self.k - 1, report)
            if self.k < steps:
                self._observe(self.k, looks)
        else:
            self._observe(self.k, looks)
            reward, info = self._score(self.k, self._persistent_report())
        self.k += 1
        return self.obs, reward, self.k == self.calls, info

    def _observe(self, t: int, looks: np.ndarray) -> None:
        sampled = self.windows[looks]                                    # (n, F)
        observed = self.detections[:, t] * sampled
        scores = None
        if self.classes:  # the classifier's score vectors where it looked (0 elsewhere)
            scores = self.table[self.class_reports[:, t] * sampled]      # (n, F, C)
        self.obs = self.encoder.features(sampled, observed, scores)

    def _agent_report(self, reports: np.ndarray | None) -> np.ndarray:
        assert self.state is not None  # after start
        n, _, bands = self.state.shape
        codes = np.asarray(reports)
        top = self.classes if self.classes else 1
        if codes.dtype.kind not in "iub":  # 0.7 is not a report: the env does not round
            raise RfdanError(f"action: report must be {bands} integers in 0..{top} per "
                             f"episode, got values of type {codes.dtype}")
        if codes.shape != (n, bands) or codes.min() < 0 or codes.max() > top:
            raise RfdanError(f"action: report must be {bands} integers in 0..{top} per "
                             f"episode, got shape {codes.shape}")
        return codes.astype(np.uint8)

    def _persistent_report(self) -> np.ndarray:
        """The persistent state as codes: 0/1, or the last reported class where on. The
        encoder already keeps each band's last detection and score vector (section 4.1's
        predictor is its ``last`` channels); an argmax needs no normalising."""
        last = self.encoder.last                                         # (n, F)
        if self.classes:
            return metrics.predicted_codes(last, self.encoder.last_scores).astype(np.uint8)
        return (last >= metrics.THRESHOLD).astype(np.uint8)

    def _score(self, t: int, codes: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Reward and info for the report ``codes`` (``(n, F)``) of step ``t``."""
        if self.classes:
            truth = self.class_map[:, t]
            inter, union = metrics.code_intersection_union(truth, codes)
        else:
            assert self.state is not None  # after start
            truth = self.state[:, t]
            inter, union = metrics.intersection_union(truth[:, None], codes[:, None])
            inter, union = inter[:, 0], union[:, 0]
        self.inter[:, t], self.union[:, t] = inter, union
        if self.reward == "in_iou":
            reward = metrics.iou_ratio(inter, union)
        else:  # what step t adds to its block: BIoU(t-block..t) - BIoU(t-block..t-1)
            lo = max(0, t - self.block)
            def block(a: int, b: int) -> np.ndarray:  # the IoU of steps a..b-1
                return metrics.iou_ratio(self.inter[:, a:b].sum(1), self.union[:, a:b].sum(1))
            reward = block(lo, t + 1) - (block(lo, t) if t > 0 else 0.0)
        n = len(codes)
        info = {"step": np.full(n, t), "truth": np.array(truth, np.uint8), "report": codes}
        return reward, info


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
        self.spec = EnvSpec(ENV_ID, entry_point="rfdan.envs.spectrum_monitor:SpectrumMonitorEnv",
                            kwargs=dict(spec=spec, reward=reward, block=block, report=report,
                                        render_mode=render_mode, backend=backend,
                                        report_action=report_action))

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        batch = sample_source(self.source, 1, self.np_random, backend=self.backend)
        obs = self.engine.start(batch.state, batch.detections, batch.classes, batch.reports)
        self._last = {}
        return obs[0].copy(), {}

    def step(self, action):
        if self.engine.report == "agent":
            looks, reports = self.engine.split_actions(action, 1)
        else:
            looks, reports = np.array([action]), None
        obs, reward, done, info = self.engine.step(looks, reports)
        self._last = {key: value[0] for key, value in info.items()}
        self._last["look"] = looks[0]
        return obs[0].copy(), float(reward[0]), done, False, dict(self._last)

    def render(self) -> str | np.ndarray | None:
        """``ansi``: a line of the step reported, truth and report per band (``#`` or the
        class code where on, ``.`` off) and the look. ``rgb_array``: the same as three
        rows of 8x8-pixel cells: truth (white), report (green), the window looked at (blue)."""
        if self.render_mode == "rgb_array":
            return self._image()
        if self.render_mode != "ansi":
            return None
        if "truth" not in self._last:
            return "step   -  nothing reported yet"

        def line(codes: np.ndarray) -> str:
            return "".join("." if c == 0 else "#" if not self.engine.classes else str(c)
                           for c in codes)
        return (f"step {int(self._last['step']):>3}  truth {line(self._last['truth'])}  "
                f"report {line(self._last['report'])}  look {int(self._last['look'])}")

    def _image(self) -> np.ndarray:
        spec = self.engine.spec
        rows = np.zeros((3, spec.bands, 3), np.uint8)
        if "truth" in self._last:
            rows[0][self._last["truth"] > 0] = 255
            rows[1][self._last["report"] > 0] = (0, 200, 0)
            rows[2][self.engine.windows[int(self._last["look"])]] = (60, 60, 255)
        return np.repeat(np.repeat(rows, 8, axis=0), 8, axis=1)       # (24, 8F, 3)


class SpectrumMonitorVectorEnv(VectorEnv):
    """``num_envs`` environments stepped as one numpy batch, in one process.

    Equal, seed for seed, to a ``SyncVectorEnv`` of :class:`SpectrumMonitorEnv` in the
    ``NEXT_STEP`` autoreset mode: the call after an episode's last step starts the next
    episode (its action is ignored, its reward 0) (test ``tests/envs/test_envs.py``).
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}
    spec = _spec_property()

    def __init__(self, num_envs: int, spec: str | Source = "A", reward: str = "in_iou",
                 block: int = 5, report: str = "persistent", backend: str = "numba",
                 report_action: str = "flat"):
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
        self.spec = EnvSpec(ENV_ID, vector_entry_point=(
            "rfdan.envs.spectrum_monitor:SpectrumMonitorVectorEnv"), kwargs=dict(
            num_envs=num_envs, spec=spec, reward=reward, block=block, report=report,
            backend=backend, report_action=report_action))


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
        self._ended = done
        infos: dict[str, np.ndarray] = {}
        for key, value in {**info, "look": np.asarray(looks, np.int64)}.items():
            infos[key], infos[f"_{key}"] = value, np.ones(n, bool)  # gymnasium's info layout
        return (obs.copy(), reward.astype(np.float64), np.full(n, done), np.zeros(n, bool),
                infos)


def register() -> None:
    """Register ``rfdan/SpectrumMonitor-v0`` (``rfdan.envs`` does on import; again is harmless)."""
    if ENV_ID not in gym.registry:
        gym.register(ENV_ID, entry_point="rfdan.envs.spectrum_monitor:SpectrumMonitorEnv",
                     vector_entry_point="rfdan.envs.spectrum_monitor:SpectrumMonitorVectorEnv")

