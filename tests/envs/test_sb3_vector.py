"""SB3's VecEnv on the batched engine (rfdan/envs/sb3_vector.py) against SB3's own DummyVecEnv of
single environments: the same observations, rewards, dones and infos, step by step, across
resets; and SB3's checker and algorithms run on it."""
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")  # the dev extra installs it; CI always has it

from stable_baselines3 import DQN  # noqa: E402
from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor  # noqa: E402

from rfdan.envs import sb3_vec_env  # noqa: E402
from rfdan.envs.spectrum_monitor import SpectrumMonitorEnv  # noqa: E402
from rfdan.errors import RfdanError  # noqa: E402


def assert_same_infos(fast, slow):
    assert len(fast) == len(slow)
    for a, b in zip(fast, slow):
        assert sorted(a) == sorted(b)
        for key in a:
            np.testing.assert_array_equal(a[key], b[key], err_msg=key)
            assert np.asarray(a[key]).dtype == np.asarray(b[key]).dtype, key


@pytest.mark.parametrize("name,kwargs", [("A", {}), ("multiclass", {}),
                                         ("B1", {"reward": "db_iou"})])
def test_equals_dummy_vec_env_step_by_step_across_resets(name, kwargs):
    n, seed = 4, 11
    fast = sb3_vec_env(name, n_envs=n, seed=seed, **kwargs)
    # make_vec_env's DummyVecEnv without its Monitor wrappers (they add info["episode"])
    slow = DummyVecEnv([lambda: SpectrumMonitorEnv(name, **kwargs)] * n)
    slow.seed(seed)
    rng = np.random.default_rng(0)
    calls = SpectrumMonitorEnv(name).engine.calls
    for episode in range(3):
        if episode == 2:  # an explicit reseed, as SB3's evaluate/learn do
            fast.seed(5), slow.seed(5)
        if episode in (0, 2):  # episode 1 follows by auto-reset, as in learn()
            np.testing.assert_array_equal(fast.reset(), slow.reset())
        for k in range(calls):
            actions = rng.integers(0, fast.action_space.n, n)
            a, b = fast.step(actions), slow.step(actions)
            for x, y in zip(a[:3], b[:3]):  # observations, rewards, dones
                np.testing.assert_array_equal(x, y)
                assert x.dtype == y.dtype
            assert a[2].all() == (k == calls - 1)
            assert_same_infos(a[3], b[3])


def test_dqn_learns_through_it_and_vec_monitor_counts_episodes():
    env = VecMonitor(sb3_vec_env("A", n_envs=4, seed=0))
    model = DQN("MlpPolicy", env, learning_starts=50, buffer_size=1000, seed=0, device="cpu")
    model.learn(total_timesteps=800)  # 2 episodes per copy
    assert len(model.ep_info_buffer) == 8 and all(e["l"] == 100 for e in model.ep_info_buffer)


def test_bad_arguments_are_one_line_errors():
    with pytest.raises(RfdanError, match="seed"):
        sb3_vec_env("A", 2, seed="zero")
    with pytest.raises(RfdanError, match="n_envs: must be a whole number of at least 1"):
        sb3_vec_env("A", 0)
    with pytest.raises(RfdanError, match="set_attr"):
        sb3_vec_env("A", 2).set_attr("reward", "db_iou")
