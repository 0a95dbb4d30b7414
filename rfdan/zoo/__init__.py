"""The model zoo's agents as policies on the Gymnasium environment.

Not a paper concept: section 3.2's trained agents (``rfdan/dan/zoo.py`` indexes them; their
weights are the ``.pt`` files of this folder) with stable-baselines3's ``predict``, so that
they play ``rfdan/SpectrumMonitor-v0`` where an SB3 model would::

    import gymnasium as gym, rfdan.envs
    from rfdan.zoo import load_policy
    policy = load_policy("A-predictive")
    env = gym.make("rfdan/SpectrumMonitor-v0", spec="A")
    obs, _ = env.reset(seed=0)
    state, start, done = None, True, False
    while not done:
        look, state = policy.predict(obs, state, episode_start=start)
        obs, reward, done, _, _ = env.step(look)
        start = False

The policy is :class:`rfdan.dan.policy.DANPolicy` (its recurrent state travels in ``state``).
"""
from __future__ import annotations

from rfdan.dan.policy import DANPolicy, load_dan_policy
from rfdan.dan.zoo import PREFIX, entry, zoo_path


def load_policy(name: str) -> DANPolicy:
    """The zoo agent ``name`` (``A-predictive`` or ``zoo:A-predictive``) as a policy, on the CPU."""
    return load_dan_policy(zoo_path(name), name=PREFIX + entry(name).name)


__all__ = ["DANPolicy", "load_policy"]
