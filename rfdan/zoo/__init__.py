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
``load_policy(name, report=True)`` plays ``report="agent"``: each action is the look and the
agent's own report (M's) of the step just seen, so the environment's reward is the IoU of
the report the agent makes, the metric ``rfdan eval`` scores it by.
"""
from __future__ import annotations

from rfdan.dan.policy import DANPolicy, load_dan_policy
from rfdan.dan.zoo import PREFIX, entry, zoo_path


def load_policy(name: str, report: bool = False) -> DANPolicy:
    """The zoo agent ``name`` (``A-predictive`` or ``zoo:A-predictive``) as a policy, on the
    CPU; ``report``: it returns ``report="agent"``'s flat action (look and its report)."""
    return load_dan_policy(zoo_path(name), name=PREFIX + entry(name).name, report=report)


__all__ = ["DANPolicy", "load_policy"]
