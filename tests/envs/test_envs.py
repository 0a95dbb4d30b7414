"""The Gymnasium environments (rfdan/envs/spectrum_monitor.py) and outside policies as controllers
(rfdan/envs/external.py): the API checker, rewards by hand, vector == single, and the round trip
from the environment back to ``rfdan eval``."""
import warnings

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")  # the dev extra installs it; CI always has it

from gymnasium.utils.env_checker import check_env  # noqa: E402

from rfdan.world import metrics  # noqa: E402
from rfdan.control.controllers import ScanController  # noqa: E402
from rfdan.envs.spectrum_monitor import ENV_ID, SpectrumMonitor, SpectrumMonitorEnv  # noqa: E402
from rfdan.errors import RfdanError  # noqa: E402
from rfdan.control.evaluate import evaluate, score  # noqa: E402
from rfdan.envs.external import PolicyController, stalest_window  # noqa: E402
from rfdan.control.rollout import rollout  # noqa: E402
from rfdan.world.sim import sample_episodes  # noqa: E402
from rfdan.world.spec_file import load_spec, spec_from_dict  # noqa: E402

SPECS = ("A", "B1", "nonstationary", "multiclass")


@pytest.mark.parametrize("name", SPECS)
@pytest.mark.parametrize("report", ["persistent", "agent"])
def test_check_env_passes_without_warnings(name, report):
    for mode in ("ansi", "rgb_array"):
        env = gym.make(ENV_ID, spec=name, report=report, reward="db_iou", render_mode=mode)
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            check_env(env.unwrapped)


def test_renders():
    env = gym.make(ENV_ID, spec="multiclass", render_mode="ansi")
    env.reset(seed=0)
    env.step(0)
    assert env.render().startswith("step   0  truth ")
    env = gym.make(ENV_ID, spec="A", render_mode="rgb_array")
    env.reset(seed=0)
    blank = env.render()
    assert blank.shape == (256, 512, 3) and (blank[:, :160] == 0).all()  # nothing yet
    truths, looks = [], []
    for t in range(25):
        look = t % 17
        _, _, _, _, info = env.step(look)
        truths.append(info["truth"]), looks.append(look)
    image = env.render()
    assert image.shape == (256, 512, 3) and image.dtype == np.uint8  # 20 bands: 3 x 160 + 2 x 16
    # The bottom row is the last step, row 32 - k the k-th last: the last 25 steps are drawn
    # (at least the last 20, as promised), each under its own truth and look.
    for k in range(1, 26):
        row = image[256 - 8 * k + 4]                      # the middle of the k-th last row
        truth, look = truths[-k], looks[-k]
        np.testing.assert_array_equal(row[4:160:8, 0] == 255, truth > 0)
        seen = row[160 + 16 + 4: 320 + 16:8]              # the looks panel
        np.testing.assert_array_equal((seen != 0).any(axis=1), env.unwrapped.engine.windows[look])
    above = image[:256 - 8 * 25]                          # no steps yet above them
    assert (above[:, :160] == 0).all() and (above[:, 176:336] == 0).all() and \
        (above[:, 352:] == 0).all()


def tiny_spec(**extra):
    return spec_from_dict({"number": 1, "width": 2, "period": 2, "duty_cycle": 1, "freq": 0,
                           "start": 0, "bands": 4, "steps": 3, **extra})


# A hand-made episode of 4 bands and 3 steps, and the looks 0, 3, 0.
STATE = np.array([[[1, 0, 0, 1], [1, 0, 0, 1], [0, 1, 0, 1]]], np.uint8)
LOOKS = [0, 3, 0]


def run_engine(engine, reports=None):
    obs = [engine.start(STATE, STATE)]
    rewards, infos = [], []
    for k in range(engine.calls):
        look = np.array([LOOKS[min(k, 2)]])
        report = None if reports is None else np.array([reports[max(k - 1, 0)]])
        o, r, done, info = engine.step(look, report)
        obs.append(o.copy())
        rewards.append(float(r[0]))
        infos.append(info)
    assert done
    return obs, rewards, infos


def test_rewards_by_hand():
    # Persistent reports: [1,0,0,0] (I 1, U 2), [1,0,0,1] (I 2, U 2), [0,0,0,1] (I 1, U 2).
    _, rewards, infos = run_engine(SpectrumMonitor(tiny_spec(), "in_iou"))
    assert rewards == [0.5, 1.0, 0.5]
    assert infos[2]["report"].tolist() == [[0, 0, 0, 1]]
    assert infos[2]["truth"].tolist() == [[0, 1, 0, 1]]
    # db_iou, block 1: BIoU(0..0) - 0 = 1/2; BIoU(0..1) - BIoU(0..0) = 3/4 - 1/2;
    # BIoU(1..2) - BIoU(1..1) = 3/4 - 1.
    _, rewards, _ = run_engine(SpectrumMonitor(tiny_spec(), "db_iou", block=1))
    assert rewards == pytest.approx([0.5, 0.25, -0.25])
    # db_iou, block 2 at step 2: BIoU(0..2) - BIoU(0..1) = 4/6 - 3/4.
    _, rewards, _ = run_engine(SpectrumMonitor(tiny_spec(), "db_iou", block=2))
    assert rewards[2] == pytest.approx(4 / 6 - 3 / 4)


def test_observations_by_hand():
    obs, _, _ = run_engine(SpectrumMonitor(tiny_spec()))
    assert obs[0].tolist() == [[[0, 0, 0, 0], [0, 0, 0, 0], [0, 0, 0, 0], [1, 1, 1, 1]]]
    # After step 0 (looked at band 0, saw 1): sampled, observed, last, age.
    assert obs[1].tolist() == [[[1, 0, 0, 0], [1, 0, 0, 0], [1, 0, 0, 0], [0, 1, 1, 1]]]
    # After step 1 (band 3, saw 1): band 0 was seen one step ago.
    assert obs[2][0, 2].tolist() == [1, 0, 0, 1]
    assert obs[2][0, 3].tolist() == pytest.approx([1 / 32, 1, 1, 0])


def test_an_agents_report_is_scored_one_step_later():
    reports = [[1, 1, 0, 1], [0, 0, 0, 0], [0, 1, 0, 1]]
    engine = SpectrumMonitor(tiny_spec(), report="agent")
    assert engine.calls == 4
    _, rewards, infos = run_engine(engine, reports)
    # Call 0 has nothing to report; call k scores the report of step k-1.
    assert rewards == pytest.approx([0.0, 2 / 3, 0.0, 1.0])
    assert [int(i["step"][0]) for i in infos[1:]] == [0, 1, 2]
    with pytest.raises(RfdanError, match="report must be 4 integers in 0..1"):
        e = SpectrumMonitor(tiny_spec(), report="agent")
        e.start(STATE, STATE)
        e.step(np.array([0]))
        e.step(np.array([0]), np.array([[2, 0, 0, 0]]))


def test_the_environment_scores_what_rfdan_eval_scores():
    """The env's rewards and reports over a batch equal rfdan's own rollout and metrics
    for the same looks: the env is the paper's setup, not a second version of it."""
    for name in ("B1", "multiclass"):
        spec = load_spec(name)
        batch = sample_episodes(spec, 6, np.random.default_rng(3))
        result = rollout(PolicyController(stalest_window), batch, np.random.default_rng(0))
        engine = SpectrumMonitor(spec)
        engine.start(batch.state, batch.detections, batch.classes, batch.reports)
        rewards = np.stack([engine.step(result.actions[:, t])[1] for t in range(spec.steps)], 1)
        expected = score(batch, result, block=5)["instant"]
        np.testing.assert_allclose(rewards, expected, rtol=0, atol=1e-12)


def actions_for(space, n_calls, seed):
    space.seed(seed)
    return [space.sample() for _ in range(n_calls)]


@pytest.mark.parametrize("name,report", [("A", "persistent"), ("multiclass", "persistent"),
                                         ("B1", "agent")])
def test_the_vector_env_equals_single_envs(name, report):
    n = 5
    vec = gym.make_vec(ENV_ID, num_envs=n, spec=name, report=report, reward="db_iou")
    sync = gym.make_vec(ENV_ID, num_envs=n, spec=name, report=report, reward="db_iou",
                        vectorization_mode="sync")
    assert type(vec).__name__ == "SpectrumMonitorVectorEnv"
    assert vec.metadata["autoreset_mode"] == sync.metadata["autoreset_mode"]
    a, b = vec.reset(seed=11)[0], sync.reset(seed=11)[0]
    np.testing.assert_array_equal(a, b)
    calls = vec.unwrapped.engine.calls
    for action in actions_for(vec.action_space, 2 * calls + 5, seed=2):  # crosses two resets
        got, want = vec.step(action), sync.step(action)
        for x, y in zip(got[:4], want[:4]):
            np.testing.assert_array_equal(x, y)
        assert sorted(got[4]) == sorted(want[4])
        for key in want[4]:
            np.testing.assert_array_equal(got[4][key], want[4][key], err_msg=key)
    # Unseeded resets continue each copy's own generator, as single environments do.
    np.testing.assert_array_equal(vec.reset()[0], sync.reset()[0])


def test_same_seed_same_bytes_and_seeds_differ():
    def run(seed):
        env = SpectrumMonitorEnv("B1")
        out = [env.reset(seed=seed)[0].tobytes()]
        for action in actions_for(env.action_space, 150, seed=1):
            obs, reward, done, _, _ = env.step(action)
            out.append(obs.tobytes() + np.float64(reward).tobytes())
            if done:
                out.append(env.reset()[0].tobytes())
        return b"".join(out)
    assert run(4) == run(4)
    assert run(4) != run(5)


def test_bad_arguments_say_what_is_wrong():
    with pytest.raises(RfdanError, match="reward: must be one of in_iou, db_iou"):
        gym.make(ENV_ID, reward="iou")
    with pytest.raises(RfdanError, match="report: must be one of"):
        SpectrumMonitorEnv(report="mine")
    with pytest.raises(RfdanError, match="block: must be"):
        SpectrumMonitorEnv(block=0)
    env = SpectrumMonitorEnv("A")
    env.reset(seed=0)
    with pytest.raises(RfdanError, match="looks must be 1 integers in 0..19"):
        env.step(20)


@pytest.mark.parametrize("k", [1, 2])
def test_a_policy_on_observations_is_a_controller(k):
    """stalest_window, written against the env's observations only, looks where scan looks."""
    spec = spec_from_dict({**load_spec("A").to_dict(), "receiver_bands": k})
    batch = sample_episodes(spec, 3, np.random.default_rng(0))
    ours = rollout(PolicyController(stalest_window), batch, np.random.default_rng(0))
    scan = rollout(ScanController(), batch, np.random.default_rng(0))
    np.testing.assert_array_equal(ours.actions, scan.actions)
    np.testing.assert_array_equal(ours.predictions, scan.predictions)
    with pytest.raises(RfdanError, match="must return 4 integer looks"):
        evaluate(PolicyController(lambda obs: np.full(len(obs), 99)), spec, episodes=4)


@pytest.mark.parametrize("algorithm,settings", [
    ("DQN", {"learning_starts": 50, "buffer_size": 1000}),
    ("PPO", {"n_steps": 64, "batch_size": 32, "n_epochs": 1}),
    ("A2C", {"n_steps": 8}),
])
def test_sb3_models_round_trip_into_rfdan_eval(tmp_path, run_cli, algorithm, settings):
    sb3 = pytest.importorskip("stable_baselines3")
    from rfdan.envs.external import sb3_algorithm
    env = SpectrumMonitorEnv("A")
    model = getattr(sb3, algorithm)("MlpPolicy", env, seed=0, device="cpu",
                                    policy_kwargs={"net_arch": [16]}, **settings)
    model.learn(128)
    model.save(tmp_path / "dqn.zip")
    assert sb3_algorithm(tmp_path / "dqn.zip") == ("stable_baselines3", algorithm)
    result = run_cli("eval", "--controller", tmp_path / "dqn.zip", "--spec", "A",
                     "--episodes", "8")
    assert result.code == 0, result.err
    assert "controller " in result.out and "cumulative IoU" in result.out
    # A model trained on 20 bands is refused on another geometry, in one line.
    narrow = tmp_path / "narrow.yaml"
    narrow.write_text("number: 1\nwidth: 2\nperiod: 2\nduty_cycle: 1\nfreq: rand\nstart: 0\n"
                      "bands: 10\n")
    result = run_cli("eval", "--controller", tmp_path / "dqn.zip", "--spec", narrow,
                     "--episodes", "2")
    assert result.code == 2
    assert result.err.count("\n") == 1
    assert "was trained on observations of shape (4, 20), this spec gives (4, 10)" in result.err


def test_a_pool_file_is_an_environment_too(tmp_path):
    pool = tmp_path / "pool.yaml"
    pool.write_text("pool:\n  - {spec: A, weight: 0.7}\n  - {spec: B1, weight: 0.3}\n")
    env = gym.make(ENV_ID, spec=str(pool))
    obs, _ = env.reset(seed=0)
    assert obs.shape == (4, 20)
    with pytest.raises(RfdanError, match="no-such-spec"):
        gym.make(ENV_ID, spec="no-such-spec")


def test_the_sb3_example_runs(tmp_path):
    """examples/sb3_dqn.py end to end, at a tiny budget (the docs give the real one)."""
    pytest.importorskip("stable_baselines3")
    import subprocess
    import sys
    from pathlib import Path
    script = Path(__file__).parents[2] / "examples" / "sb3_dqn.py"
    out = subprocess.run([sys.executable, str(script), "--timesteps", "3000", "--episodes", "5",
                          "--eval-every", "2000", "--out", str(tmp_path / "m.zip")],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert "2,000 steps" in out.stdout and "saved" in out.stdout
    assert [line.split()[0] for line in out.stdout.splitlines()
            if "+-" in line and "(late" in line] == ["sb3", "scan", "random"]
    assert (tmp_path / "m.zip").is_file()
