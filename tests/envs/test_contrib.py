"""sb3-contrib's models in rfdan eval (rfdan/envs/external.py): a recurrent policy carries its
state through each episode, as in training; QR-DQN and TRPO are read from their files."""
import numpy as np
import pytest

pytest.importorskip("sb3_contrib")  # the dev and sb3 extras install it; CI always has it

from sb3_contrib import QRDQN, TRPO, RecurrentPPO  # noqa: E402

from rfdan.control.rollout import rollout  # noqa: E402
from rfdan.envs.external import PolicyController, PredictPolicy, sb3_algorithm  # noqa: E402
from rfdan.envs.spectrum_monitor import SpectrumMonitor, SpectrumMonitorEnv  # noqa: E402
from rfdan.world.sim import sample_episodes  # noqa: E402
from rfdan.world.spec_file import load_spec  # noqa: E402

TINY = {
    "RecurrentPPO": (RecurrentPPO, "MlpLstmPolicy", {"n_steps": 32, "batch_size": 32, "n_epochs": 1,
                                                     "policy_kwargs": {"lstm_hidden_size": 8,
                                                                       "net_arch": [8]}}),
    "QRDQN": (QRDQN, "MlpPolicy", {"learning_starts": 50, "buffer_size": 500,
                                   "policy_kwargs": {"net_arch": [8]}}),
    "TRPO": (TRPO, "MlpPolicy", {"n_steps": 64, "batch_size": 32, "policy_kwargs": {"net_arch": [8]}}),
}


def tiny_model(algorithm, path):
    cls, policy, settings = TINY[algorithm]
    model = cls(policy, SpectrumMonitorEnv("A"), seed=0, device="cpu", **settings)
    model.learn(64)
    model.save(path)
    return cls.load(path, device="cpu")


@pytest.mark.parametrize("algorithm", sorted(TINY))
def test_contrib_models_round_trip_through_rfdan_eval(algorithm, tmp_path, run_cli):
    tiny_model(algorithm, tmp_path / "m.zip")
    assert sb3_algorithm(tmp_path / "m.zip") == ("sb3_contrib", algorithm)
    result = run_cli("eval", "--controller", tmp_path / "m.zip", "--spec", "A", "--episodes", "4")
    assert result.code == 0, result.err
    assert "cumulative IoU" in result.out


def test_a_recurrent_policy_carries_its_state_through_the_episode(tmp_path):
    model = tiny_model("RecurrentPPO", tmp_path / "m.zip")
    spec = load_spec("A")
    batch = sample_episodes(spec, 5, np.random.default_rng(2))
    looks = rollout(PolicyController(PredictPolicy(model)), batch, np.random.default_rng(0)).actions

    def by_hand(carry):  # the env's loop, as SB3's evaluate_policy plays a recurrent model
        engine = SpectrumMonitor(spec)
        obs = engine.start(batch.state, batch.detections)
        state, start, out = None, np.ones(5, bool), []
        for _ in range(spec.steps):
            look, new = model.predict(obs, state=state, episode_start=start, deterministic=True)
            state = new if carry else None
            obs, *_ = engine.step(look)
            out.append(look)
            start = np.zeros(5, bool) if carry else np.ones(5, bool)
        return np.stack(out, 1)

    np.testing.assert_array_equal(looks, by_hand(carry=True))


class Counter:
    """A recurrent policy in SB3's API whose state is a step count: it looks at band t at
    step t, so its looks show whether the state was carried and restarted."""

    def predict(self, obs, state=None, episode_start=None, deterministic=False):
        count = np.where(episode_start, 0, 0 if state is None else state).astype(np.int64)
        return count % 19, count + 1


def test_the_state_is_carried_within_and_restarted_between_episodes():
    spec = load_spec("A")
    controller = PolicyController(PredictPolicy(Counter()))
    for seed in (0, 1):  # two evaluations with one controller: the second starts afresh
        batch = sample_episodes(spec, 3, np.random.default_rng(seed))
        looks = rollout(controller, batch, np.random.default_rng(0)).actions
        np.testing.assert_array_equal(looks, np.tile(np.arange(100) % 19, (3, 1)))
