"""The spectrum-monitoring task as a stable-baselines3 ``VecEnv``: SB3's algorithms on the
batched engine.

Paper section 3.1, as ``rfdan/envs/spectrum_monitor.py`` poses it for Gymnasium. SB3 steps its
environments through its own ``VecEnv`` API; ``make_vec_env`` gives a ``DummyVecEnv``, a
Python loop over ``n`` single environments. Every episode of a spec has the same length, so
all ``n`` copies end on the same call, and SB3's auto-reset (the step that ends an episode
returns the next episode's first observation, the last one in
``info["terminal_observation"]``) maps directly onto one batched engine: it resets all
copies at once, in the same step.

Each copy keeps its own generator, seeded as SB3 seeds a ``DummyVecEnv`` (``seed + i``), so
this gives exactly what ``DummyVecEnv([SpectrumMonitorEnv] * n)`` gives, observation for
observation (test ``tests/envs/test_sb3_vector.py``), only faster
(``benchmarks/sb3_vector.py``)::

    from rfdan.envs import sb3_vec_env
    from stable_baselines3 import DQN
    env = sb3_vec_env("A", n_envs=8, seed=0)
    DQN("MlpPolicy", env).learn(100_000)

Needs the ``[sb3]`` extra.
"""
from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvObs, VecEnvStepReturn

from rfdan.envs.spectrum_monitor import SpectrumMonitorVectorEnv
from rfdan.errors import RfdanError, brief
from rfdan.limits import check_fits
from rfdan.world.sources import Source, cover_of, load_source


class SpectrumMonitorSB3VecEnv(VecEnv):
    """``n_envs`` copies of :class:`~rfdan.envs.spectrum_monitor.SpectrumMonitorEnv` in SB3's
    ``VecEnv`` API, stepped as one numpy batch (the arguments are the environment's)."""

    def __init__(self, n_envs: int, spec: str | Source = "A", reward: str = "in_iou",
                 block: int = 5, report: str = "persistent", backend: str = "numba",
                 report_action: str = "flat", render_mode: str | None = None):
        # The Gymnasium vector env holds the engine and one generator per copy; this class
        # only changes the API around it (same-step autoreset, a list of info dicts).
        self.batch = SpectrumMonitorVectorEnv(n_envs, spec, reward, block, report, backend,
                                              report_action, render_mode)
        self.render_mode = render_mode  # rgb_array: SB3's render() tiles get_images()
        super().__init__(self.batch.num_envs, self.batch.single_observation_space,
                         self.batch.single_action_space)
        self.actions: Any = None

    def reset(self) -> VecEnvObs:
        # SB3 passes seeds only through seed(); a copy with seed None keeps its generator
        obs, _ = self.batch.reset(seed=list(self._seeds))
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self.actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        obs, reward, terminated, truncated, info = self.batch.step(self.actions)
        n = self.num_envs
        infos: list[dict[str, Any]] = [
            {key: value[i] for key, value in info.items() if not key.startswith("_")}
            for i in range(n)]
        for i in range(n):
            infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
        done = terminated | truncated
        if done.all():  # every copy ends on the same call (module docstring)
            for i in range(n):
                infos[i]["terminal_observation"] = obs[i]
            obs = self.batch.start_episodes()
        return obs, reward.astype(np.float32), done, infos

    def close(self) -> None:
        pass

    def _targets(self, indices: VecEnvIndices) -> list[int]:
        return list(self._get_indices(indices))

    # The copies share one object, so an attribute is the same for every copy.
    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        if attr_name == "render_mode":
            return [self.render_mode] * len(self._targets(indices))
        if not hasattr(self.batch, attr_name):
            raise AttributeError(f"{type(self).__name__}: the copies have no attribute {attr_name!r}")
        return [getattr(self.batch, attr_name)] * len(self._targets(indices))

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        raise RfdanError(f"set_attr: the {self.num_envs} copies step as one batch and share "
                         f"their settings; build a new env to change {attr_name}")

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None,
                   **method_kwargs) -> list[Any]:
        raise RfdanError(f"env_method: the copies are one batch, not separate environments; "
                         f"there is no per-copy {method_name}()")

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        return [False] * len(self._targets(indices))  # no Gymnasium wrapper: use VecMonitor

    def get_images(self) -> Sequence[np.ndarray | None]:
        frames = self.batch.render()  # rfdan/envs/render.py's frames, or None
        return list(frames) if frames is not None else [None] * self.num_envs


def sb3_vec_env(spec: str | Source = "A", n_envs: int = 8, seed: int | None = None,
                **env_kwargs: Any) -> SpectrumMonitorSB3VecEnv:
    """SB3's ``make_vec_env(SpectrumMonitorEnv, n_envs, seed)`` on the batched engine: the
    copies are seeded ``seed + i`` at the first ``reset``, as ``make_vec_env`` seeds them.
    ``env_kwargs``: the environment's ``reward``, ``block``, ``report``, ``backend``,
    ``report_action``, ``render_mode`` (``rgb_array``: SB3's ``VecVideoRecorder`` records it)."""
    if seed is not None and (not isinstance(seed, (int, np.integer)) or isinstance(seed, bool)):
        raise RfdanError(f"seed: must be a whole number or None, got {brief(seed)}")
    if not isinstance(n_envs, (int, np.integer)) or isinstance(n_envs, bool) or n_envs < 1:
        raise RfdanError(f"n_envs: must be a whole number of at least 1, got {brief(n_envs)}")
    # Each copy holds its episode (state and detections, a byte a cell, world/sim.py).
    shape = cover_of(load_source(spec) if isinstance(spec, str) else spec)
    check_fits(3.0 * int(n_envs) * shape.steps * shape.bands,
               f"n_envs: {int(n_envs):,} environments' episodes")
    env = SpectrumMonitorSB3VecEnv(int(n_envs), spec, **env_kwargs)
    if seed is not None:
        env.seed(int(seed))
    return env

