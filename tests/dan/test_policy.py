"""A DAN as a policy on the Gymnasium environment (rfdan/dan/policy.py, rfdan.zoo.load_policy): it
looks where rfdan eval's DAN controller looks, the env scores what rfdan's own rollout
scores for those looks, the recurrent state restarts with each episode, and SB3's
evaluate_policy plays it."""
import numpy as np
import pytest
import torch

pytest.importorskip("gymnasium")  # the dev extra installs it; CI always has it

from rfdan.control.controllers import BorrowedLooks  # noqa: E402
from rfdan.control.evaluate import score  # noqa: E402
from rfdan.control.rollout import rollout  # noqa: E402
from rfdan.dan.agent import DANController  # noqa: E402
from rfdan.dan.networks import NetConfig, build_network  # noqa: E402
from rfdan.dan.policy import DANPolicy  # noqa: E402
from rfdan.envs.external import PolicyController, PredictPolicy  # noqa: E402
from rfdan.envs.spectrum_monitor import SpectrumMonitor  # noqa: E402
from rfdan.errors import RfdanError  # noqa: E402
from rfdan.world.sim import sample_episodes  # noqa: E402
from rfdan.world.spec_file import load_spec  # noqa: E402
from rfdan.zoo import load_policy  # noqa: E402


def play(policy, spec, batch):
    """The policy on the env's engine over ``batch``: looks (n, T) and rewards (n, T)."""
    engine = SpectrumMonitor(spec)
    obs = engine.start(batch.state, batch.detections, batch.classes, batch.reports)
    state, start, looks, rewards = None, np.ones(len(obs), bool), [], []
    for _ in range(spec.steps):
        look, state = policy.predict(obs, state, episode_start=start)
        obs, reward, _, _ = engine.step(look)
        looks.append(look), rewards.append(reward)
        start = np.zeros(len(obs), bool)
    return np.stack(looks, 1), np.stack(rewards, 1)


def same_as_rfdan_eval(policy, net, spec, n=6, seed=4):
    batch = sample_episodes(spec, n, np.random.default_rng(seed))
    # rfdan eval's controller for the looks; the persistent report, as the env makes
    reference = rollout(BorrowedLooks(DANController(net), PolicyController(lambda o: None)),
                        batch, np.random.default_rng(0))
    looks, rewards = play(policy, spec, batch)
    np.testing.assert_array_equal(looks, reference.actions)
    np.testing.assert_allclose(rewards, score(batch, reference, block=5)["instant"],
                               rtol=0, atol=1e-12)


def play_reporting(policy, spec, batch):
    """The policy on the engine with report="agent" (flat actions): looks (n, T) and the
    rewards of steps 0..T-1 (n, T), each paid one call after its step."""
    engine = SpectrumMonitor(spec, report="agent")
    obs = engine.start(batch.state, batch.detections, batch.classes, batch.reports)
    state, start, looks, rewards = None, np.ones(len(obs), bool), [], []
    for k in range(spec.steps + 1):
        action, state = policy.predict(obs, state, episode_start=start)
        obs, reward, done, _ = engine.step(action[:, 0], action[:, 1:])
        looks.append(action[:, 0]), rewards.append(reward)
        start = np.zeros(len(obs), bool)
    assert done and not np.any(rewards[0])  # the blank step's report is not scored
    return np.stack(looks[:-1], 1), np.stack(rewards[1:], 1)


@pytest.mark.parametrize("spec_name", ["A", "multiclass"])
def test_a_reporting_policy_is_rewarded_by_the_metric_rfdan_eval_scores_its_agent_by(spec_name):
    # One metric: with report="agent" the env pays the IoU of the DAN's own report (M's),
    # step for step what rfdan eval scores the DAN controller by; and the same policy as
    # an outside controller is that controller, look for look and report for report.
    spec = load_spec(spec_name)
    if spec_name == "A":
        policy = load_policy("zoo:A-predictive", report=True)
        net = policy.net
    else:
        torch.manual_seed(0)
        net = build_network(NetConfig(bands=spec.bands, receiver_bands=spec.receiver_bands,
                                      channels=6, classes=spec.n_classes))
        policy = DANPolicy(net, report=True)
    batch = sample_episodes(spec, 6, np.random.default_rng(4))
    reference = rollout(DANController(net), batch, np.random.default_rng(0))
    looks, rewards = play_reporting(policy, spec, batch)
    np.testing.assert_array_equal(looks, reference.actions)
    np.testing.assert_allclose(rewards, score(batch, reference, block=5)["instant"],
                               rtol=0, atol=1e-6)
    outside = rollout(PolicyController(PredictPolicy(policy)), batch, np.random.default_rng(0))
    np.testing.assert_array_equal(outside.actions, reference.actions)
    np.testing.assert_allclose(score(batch, outside, block=5)["instant"],
                               score(batch, reference, block=5)["instant"], rtol=0, atol=1e-6)


def test_a_zoo_agent_looks_where_rfdan_eval_looks_and_scores_the_same():
    policy = load_policy("zoo:A-predictive")
    same_as_rfdan_eval(policy, policy.net, load_spec("A"))


@pytest.mark.parametrize("spec_name,on_off", [("multiclass", False), ("B1", True)])
def test_any_network_is_a_policy_class_channels_and_on_off_ages_too(spec_name, on_off):
    spec = load_spec(spec_name)
    torch.manual_seed(0)
    net = build_network(NetConfig(bands=spec.bands, receiver_bands=spec.receiver_bands,
                                  channels=6, classes=spec.n_classes, on_off_ages=on_off))
    same_as_rfdan_eval(DANPolicy(net), net, spec)


def test_episode_start_restarts_the_recurrent_state():
    policy = load_policy("A-convlstm")
    spec = load_spec("A")
    batch = sample_episodes(spec, 4, np.random.default_rng(1))
    engine = SpectrumMonitor(spec)
    blank = engine.start(batch.state, batch.detections)
    state = None
    for t in range(5):  # play 5 steps, carrying the state
        look, state = policy.predict(engine.obs if t else blank, state,
                                     episode_start=np.full(4, t == 0))
        engine.step(look)
    fresh, _ = policy.predict(blank, None)
    copies = np.array([True, False, True, False])
    mixed, _ = policy.predict(blank, state, episode_start=copies)
    carried, _ = policy.predict(blank, state, episode_start=np.zeros(4, bool))
    np.testing.assert_array_equal(mixed[copies], fresh[copies])
    np.testing.assert_array_equal(mixed[~copies], carried[~copies])
    single, _ = policy.predict(blank[0])  # one observation in, one look out, as SB3's predict
    assert np.ndim(single) == 0 and single == fresh[0]


def test_sb3_evaluate_policy_plays_a_zoo_agent():
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.evaluation import evaluate_policy
    from rfdan.envs import sb3_vec_env
    policy = load_policy("A-predictive")
    rewards, lengths = evaluate_policy(policy, sb3_vec_env("A", n_envs=4, seed=0),
                                       n_eval_episodes=4, return_episode_rewards=True,
                                       warn=False)
    assert lengths == [100] * 4
    # the same four episodes played by hand on the Gymnasium vector env (same seeds)
    from rfdan.envs.spectrum_monitor import SpectrumMonitorVectorEnv
    envs = SpectrumMonitorVectorEnv(4, "A")
    obs, _ = envs.reset(seed=0)
    state, start, total = None, np.ones(4, bool), np.zeros(4)
    for _ in range(100):
        look, state = policy.predict(obs, state, episode_start=start)
        obs, reward, *_ = envs.step(look)
        total, start = total + reward, np.zeros(4, bool)
    np.testing.assert_allclose(sorted(rewards), sorted(total), rtol=1e-5)
    # a trained agent looks better than a sweep, with the env's persistent report
    from rfdan.envs.external import stalest_window
    obs, _ = envs.reset(seed=0)
    sweep = np.zeros(4)
    for _ in range(100):
        obs, reward, *_ = envs.step(stalest_window(obs))
        sweep += reward
    assert np.mean(total) > np.mean(sweep) + 5  # 0.49 against 0.41 per step, measured


def test_wrong_observations_and_names_are_one_line_errors():
    policy = load_policy("A-infomax")
    with pytest.raises(RfdanError, match=r"observations must be \(n, 4, 20\)"):
        policy.predict(np.zeros((2, 4, 10), np.float32))
    with pytest.raises(RfdanError, match="no agent 'zoo:nope'"):
        load_policy("zoo:nope")
