"""report="agent" for outside agents (rfdan/envs/spectrum_monitor.py): one flat MultiDiscrete
action, the look then each band's report, that SB3's PPO and A2C and sb3-contrib's
RecurrentPPO train on unmodified; their models are scored by ``rfdan eval`` on the report
they make (rfdan/envs/external.py), the metric the env pays them."""
import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")
sb3 = pytest.importorskip("stable_baselines3")

import rfdan.envs  # noqa: E402, F401  (registers the env)
from rfdan.control.evaluate import evaluate  # noqa: E402
from rfdan.envs.external import PolicyController, load_sb3  # noqa: E402
from rfdan.errors import RfdanError  # noqa: E402
from rfdan.world.spec_file import load_spec  # noqa: E402

ENV_ID = "rfdan/SpectrumMonitor-v0"


def test_the_flat_action_is_the_look_then_each_bands_report():
    env = gym.make(ENV_ID, spec="A", report="agent")
    bands, looks = 20, load_spec("A").n_actions
    assert env.action_space == gym.spaces.MultiDiscrete([looks] + [2] * bands)
    multi = gym.make(ENV_ID, spec="multiclass", report="agent")
    classes = load_spec("multiclass").n_classes
    assert multi.action_space.nvec.tolist()[1:] == [classes + 1] * load_spec("multiclass").bands
    # The Dict form is the same action: same seed and actions, same episode.
    flat = gym.make(ENV_ID, spec="B1", report="agent")
    as_dict = gym.make(ENV_ID, spec="B1", report="agent", report_action="dict")
    flat.reset(seed=3), as_dict.reset(seed=3)
    for _ in range(flat.unwrapped.engine.calls):
        action = flat.action_space.sample()
        got = flat.step(action)
        want = as_dict.step({"look": action[0], "report": action[1:]})
        np.testing.assert_array_equal(got[0], want[0])
        assert got[1:3] == want[1:3]
    # A vector env takes a batch of them.
    vec = gym.make_vec(ENV_ID, num_envs=3, spec="A", report="agent")
    vec.reset(seed=0)
    out = vec.step(np.stack([vec.single_action_space.sample() for _ in range(3)]))
    assert out[0].shape == (3, 4, 20)


@pytest.mark.parametrize("algorithm", ["PPO", "A2C", "RecurrentPPO"])
def test_sb3_trains_on_it_unmodified_and_rfdan_eval_scores_its_report(tmp_path, algorithm,
                                                                       run_cli):
    if algorithm == "RecurrentPPO":
        library = pytest.importorskip("sb3_contrib")
        policy, settings = "MlpLstmPolicy", {"n_steps": 32, "batch_size": 32, "n_epochs": 1,
                                             "policy_kwargs": {"lstm_hidden_size": 8,
                                                               "net_arch": [8]}}
    else:
        library, policy = sb3, "MlpPolicy"
        settings = {"n_steps": 32, "policy_kwargs": {"net_arch": [8]}}
        if algorithm == "PPO":
            settings.update(batch_size=32, n_epochs=1)
    env = gym.make(ENV_ID, spec="A", report="agent")  # no wrapper
    model = getattr(library, algorithm)(policy, env, seed=0, device="cpu", **settings)
    model.learn(64)
    model.save(tmp_path / "agent.zip")
    controller = load_sb3(tmp_path / "agent.zip")
    result = evaluate(controller, load_spec("A"), episodes=4, seed=0)
    assert controller.reports  # it reported: scored on its own report, not the persistent one
    assert 0 <= result.cumulative_iou <= 1
    r = run_cli("eval", "--controller", tmp_path / "agent.zip", "--episodes", "4")
    assert r.code == 0, r.err
    assert f"{result.cumulative_iou:.3f}" in r.out


def test_a_reporting_callable_is_scored_on_its_report_and_checked():
    spec = load_spec("A")
    truthful = PolicyController(lambda obs: np.concatenate(   # look at 0, report all off
        [np.zeros((len(obs), 1), np.int64), np.zeros((len(obs), 20), np.int64)], axis=1))
    assert evaluate(truthful, spec, episodes=4, seed=0).cumulative_iou == 0.0
    everything = PolicyController(lambda obs: np.concatenate(  # report every band on
        [np.zeros((len(obs), 1), np.int64), np.ones((len(obs), 20), np.int64)], axis=1))
    assert 0 < evaluate(everything, spec, episodes=4, seed=0).cumulative_iou < 0.5
    scalar = PolicyController(lambda obs: 3)  # one number for 2 episodes: one line, no traceback
    with pytest.raises(RfdanError, match="must return 2 integer looks"):
        evaluate(scalar, spec, episodes=2, seed=0)
    bad = PolicyController(lambda obs: np.full((len(obs), 21), 2))  # 2 is no binary report
    with pytest.raises(RfdanError, match=r"flat actions of 21 \(a look, then each band's "
                                         r"report in 0..1\)"):
        evaluate(bad, spec, episodes=2, seed=0)
