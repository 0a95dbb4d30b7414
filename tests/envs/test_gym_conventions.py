"""Gymnasium's conventions on rfdan's environments (rfdan/envs/spectrum_monitor.py): the episode
length in the spec, the module-prefixed id, and Gymnasium's own standard wrappers running
whole episodes on the single and the vector environment."""
import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")  # the dev extra installs it; CI always has it

from gymnasium import wrappers  # noqa: E402
from gymnasium.wrappers import vector as vector_wrappers  # noqa: E402

from rfdan.envs.spectrum_monitor import ENV_ID, SpectrumMonitorEnv  # noqa: E402
from rfdan.world.spec_file import spec_from_dict  # noqa: E402


def short_spec(steps=7):
    return spec_from_dict({"number": 2, "width": 2, "period": 4, "duty_cycle": 2, "freq": "rand",
                           "start": 0, "bands": 12, "steps": steps})


@pytest.mark.parametrize("report,calls", [("persistent", 7), ("agent", 8)])
def test_max_episode_steps_is_the_episode_length_and_nothing_truncates(report, calls):
    env = gym.make(ENV_ID, spec=short_spec(), report=report)
    assert env.spec.max_episode_steps == calls
    assert "TimeLimit" not in str(env)  # the env ends its episodes itself, one call late with agent
    assert SpectrumMonitorEnv(short_spec(), report=report).spec.max_episode_steps == calls
    envs = gym.make_vec(ENV_ID, num_envs=2, spec=short_spec(), report=report)
    assert envs.spec.max_episode_steps == calls
    env.reset(seed=0)
    action = env.action_space.sample()
    for k in range(calls):
        _, _, terminated, truncated, _ = env.step(action)
        assert not truncated and terminated == (k == calls - 1)


def test_an_explicit_time_limit_still_wins():
    env = gym.make(ENV_ID, spec=short_spec(), max_episode_steps=3)
    assert env.spec.max_episode_steps == 3
    env.reset(seed=0)
    for _ in range(3):
        *_, truncated, _ = env.step(0)
    assert truncated


def test_the_module_prefixed_id_imports_rfdan_itself():
    # what rl-zoo and CleanRL scripts pass: gymnasium imports rfdan.envs, which registers the id
    env = gym.make("rfdan.envs:rfdan/SpectrumMonitor-v0", spec="A")
    assert isinstance(env.unwrapped, SpectrumMonitorEnv)


# Gymnasium's standard wrappers that apply to a Box observation and a Discrete action.
SINGLE_WRAPPERS = {
    "RecordEpisodeStatistics": wrappers.RecordEpisodeStatistics,
    "TimeAwareObservation": wrappers.TimeAwareObservation,
    "FlattenObservation": wrappers.FlattenObservation,
    "NormalizeObservation": wrappers.NormalizeObservation,
    "FrameStackObservation": lambda env: wrappers.FrameStackObservation(env, 3),
    "DelayObservation": lambda env: wrappers.DelayObservation(env, 2),
    "MaxAndSkipObservation": lambda env: wrappers.MaxAndSkipObservation(env, 2),
    "DtypeObservation": lambda env: wrappers.DtypeObservation(env, np.float64),
    "RescaleObservation": lambda env: wrappers.RescaleObservation(env, np.float32(-1), np.float32(1)),
    "ReshapeObservation": lambda env: wrappers.ReshapeObservation(env, (env.observation_space.shape[0] * 12,)),
    "TransformObservation": lambda env: wrappers.TransformObservation(
        env, lambda obs: obs[3:4], gym.spaces.Box(0, 1, (1, 12), np.float32)),
    "ClipReward": lambda env: wrappers.ClipReward(env, 0.0, 0.5),
    "NormalizeReward": wrappers.NormalizeReward,
    "TransformReward": lambda env: wrappers.TransformReward(env, lambda r: 2 * r),
    "StickyAction": lambda env: wrappers.StickyAction(env, 0.25),
}


@pytest.mark.parametrize("name", sorted(SINGLE_WRAPPERS))
def test_standard_wrapper_runs_an_episode(name):
    env = SINGLE_WRAPPERS[name](gym.make(ENV_ID, spec=short_spec()))
    obs, _ = env.reset(seed=1)
    env.action_space.seed(1)
    assert env.observation_space.contains(obs.astype(env.observation_space.dtype))
    calls, done = 0, False
    while not done:
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert np.isfinite(reward) and np.isfinite(obs).all()
        calls, done = calls + 1, terminated or truncated
    assert calls == (4 if name == "MaxAndSkipObservation" else 7)  # 7 steps, or 4 skips of 2
    if name == "RecordEpisodeStatistics":
        assert info["episode"]["l"] == 7
    if name == "TimeAwareObservation":
        assert obs[-1] == 7  # the time appended: the length the wrapper was told is the true one


VECTOR_WRAPPERS = {
    "RecordEpisodeStatistics": vector_wrappers.RecordEpisodeStatistics,
    "FlattenObservation": vector_wrappers.FlattenObservation,
    "NormalizeObservation": vector_wrappers.NormalizeObservation,
    "DtypeObservation": lambda envs: vector_wrappers.DtypeObservation(envs, np.float64),
    "RescaleObservation": lambda envs: vector_wrappers.RescaleObservation(
        envs, np.float32(-1), np.float32(1)),
    "ReshapeObservation": lambda envs: vector_wrappers.ReshapeObservation(
        envs, (envs.single_observation_space.shape[0] * 12,)),
    "ClipReward": lambda envs: vector_wrappers.ClipReward(envs, 0.0, 0.5),
    "NormalizeReward": vector_wrappers.NormalizeReward,
    "DictInfoToList": vector_wrappers.DictInfoToList,
}


@pytest.mark.parametrize("name", sorted(VECTOR_WRAPPERS))
def test_standard_vector_wrapper_runs_two_episodes(name):
    envs = VECTOR_WRAPPERS[name](gym.make_vec(ENV_ID, num_envs=3, spec=short_spec()))
    envs.reset(seed=2)
    envs.action_space.seed(2)
    ends = 0
    for _ in range(2 * 7 + 1):  # two episodes and the NEXT_STEP autoreset between them
        obs, reward, terminated, truncated, info = envs.step(envs.action_space.sample())
        assert obs.shape[0] == 3 and np.isfinite(reward).all() and not truncated.any()
        ends += int(terminated.all())
        if name == "RecordEpisodeStatistics" and terminated.all():
            np.testing.assert_array_equal(info["episode"]["l"], [7, 7, 7])
    assert ends == 2


def test_a_spec_mapping_is_a_spec_as_in_a_json_record_of_the_env():
    # Minari stores env_spec as JSON; a spec travels there as its mapping
    from rfdan.world.spec_file import load_spec
    by_name = SpectrumMonitorEnv("B1")
    by_mapping = gym.make(ENV_ID, spec=load_spec("B1").to_dict())
    a, _ = by_name.reset(seed=3)
    b, _ = by_mapping.reset(seed=3)
    for look in range(5):
        a, ra, *_ = by_name.step(look)
        b, rb, *_ = by_mapping.step(look)
        np.testing.assert_array_equal(a, b)
        assert ra == rb
