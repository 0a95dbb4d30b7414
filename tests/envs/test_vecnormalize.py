"""An SB3 model trained on VecNormalize'd observations is scored on observations normalised
by its saved statistics (rfdan/envs/external.py), found beside it as SB3's docs and rl-zoo3
save them, or refused in one line when rl-zoo3's config says it normalised and none is found;
and SB3's progress bar, whose packages the [sb3] extra brings."""
import shutil
from collections import OrderedDict

import numpy as np
import pytest

sb3 = pytest.importorskip("stable_baselines3")

from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize  # noqa: E402

from rfdan.envs.external import find_vecnormalize, load_sb3  # noqa: E402
from rfdan.envs.spectrum_monitor import SpectrumMonitorEnv  # noqa: E402


@pytest.fixture(scope="module")
def normalised_run(tmp_path_factory):
    """A PPO model trained a few steps on normalised observations, as rl-zoo3 saves one:
    RUN/ENV.zip with RUN/ENV/vecnormalize.pkl and RUN/ENV/config.yml."""
    run = tmp_path_factory.mktemp("run")
    venv = VecNormalize(DummyVecEnv([lambda: SpectrumMonitorEnv("A")]))
    model = sb3.PPO("MlpPolicy", venv, n_steps=64, batch_size=32, n_epochs=1, seed=0,
                    device="cpu", policy_kwargs={"net_arch": [16]})
    model.learn(128)
    model.save(run / "A.zip")
    (run / "A").mkdir()
    venv.save(run / "A" / "vecnormalize.pkl")
    import yaml  # rl-zoo3 dumps its hyperparameters as an OrderedDict, Python tag and all
    (run / "A" / "config.yml").write_text(yaml.dump(OrderedDict([("n_timesteps", 128),
                                                                 ("normalize", True)])))
    return run, model, venv


def test_the_model_is_asked_on_observations_normalised_by_its_statistics(normalised_run):
    run, model, venv = normalised_run
    assert find_vecnormalize(run / "A.zip") == run / "A" / "vecnormalize.pkl"
    controller = load_sb3(run / "A.zip")
    obs = np.random.default_rng(0).random((16, 4, 20)).astype(np.float32)
    want, _ = model.predict(venv.normalize_obs(obs), deterministic=True)
    controller.policy.reset()
    np.testing.assert_array_equal(controller.policy(obs), want)
    # What the model is asked is the normalised observation (a few steps' training may
    # give the same looks either way, so the input itself is checked).
    asked = []
    inner = controller.policy.policy.model
    original = inner.predict
    inner.predict = lambda o, **kw: (asked.append(o), original(o, **kw))[1]
    controller.policy(obs)
    inner.predict = original
    np.testing.assert_allclose(asked[0], venv.normalize_obs(obs))
    assert not np.allclose(asked[0], obs)
    # The statistics are frozen: asking does not move them.
    np.testing.assert_array_equal(controller.policy.normalize.obs_rms.mean, venv.obs_rms.mean)
    assert not controller.policy.normalize.training


def test_statistics_beside_the_model_or_named_are_found(normalised_run, tmp_path):
    run, _, _ = normalised_run
    shutil.copy(run / "A.zip", tmp_path / "best_model.zip")
    (tmp_path / "A").mkdir()
    shutil.copy(run / "A" / "vecnormalize.pkl", tmp_path / "A" / "vecnormalize.pkl")
    # rl-zoo3's best_model.zip: the one folder beside it that holds statistics
    assert find_vecnormalize(tmp_path / "best_model.zip") == tmp_path / "A" / "vecnormalize.pkl"
    shutil.copy(run / "A" / "vecnormalize.pkl", tmp_path / "vecnormalize.pkl")
    assert find_vecnormalize(tmp_path / "best_model.zip") == tmp_path / "vecnormalize.pkl"
    named = tmp_path / "stats.pkl"
    shutil.copy(run / "A" / "vecnormalize.pkl", named)
    assert find_vecnormalize(tmp_path / "best_model.zip", named) == named


def test_eval_scores_it_and_refuses_it_without_its_statistics(normalised_run, tmp_path, run_cli):
    run, _, _ = normalised_run
    result = run_cli("eval", "--controller", run / "A.zip", "--episodes", "4")
    assert result.code == 0, result.err
    shutil.copy(run / "A.zip", tmp_path / "A.zip")
    (tmp_path / "A").mkdir()
    shutil.copy(run / "A" / "config.yml", tmp_path / "A" / "config.yml")
    result = run_cli("eval", "--controller", tmp_path / "A.zip", "--episodes", "4")
    assert result.code == 2 and result.err.count("\n") == 1
    assert "was trained on normalised observations" in result.err
    assert "name it with --vecnormalize" in result.err
    # Named, it is scored; a file that is no VecNormalize, or one for a scan, is one line.
    result = run_cli("eval", "--controller", tmp_path / "A.zip", "--episodes", "4",
                     "--vecnormalize", run / "A" / "vecnormalize.pkl")
    assert result.code == 0, result.err
    (tmp_path / "junk.pkl").write_bytes(b"not a pickle")
    for args, message in ((("--controller", tmp_path / "A.zip", "--vecnormalize",
                            tmp_path / "junk.pkl"), "not a VecNormalize file"),
                          (("--controller", "scan", "--vecnormalize", tmp_path / "junk.pkl"),
                           "is for a stable-baselines3 MODEL.zip"),
                          (("--controller", tmp_path / "A.zip", "--vecnormalize",
                            tmp_path / "none.pkl"), "no such file")):
        result = run_cli("eval", *args, "--episodes", "2")
        assert result.code == 2 and result.err.count("\n") == 1, result.err
        assert message in result.err, result.err


def test_a_model_trained_on_raw_observations_is_asked_on_them(normalised_run, tmp_path):
    run, model, _ = normalised_run
    shutil.copy(run / "A.zip", tmp_path / "raw.zip")
    assert find_vecnormalize(tmp_path / "raw.zip") is None
    controller = load_sb3(tmp_path / "raw.zip")
    obs = np.random.default_rng(1).random((8, 4, 20)).astype(np.float32)
    controller.policy.reset()
    np.testing.assert_array_equal(controller.policy(obs), model.predict(obs, deterministic=True)[0])


@pytest.mark.filterwarnings("ignore::tqdm.TqdmExperimentalWarning")  # SB3's rich bar says so
def test_sb3s_progress_bar_works_in_the_extra():
    # learn(progress_bar=True) needs tqdm and rich, which the [sb3] extra installs
    model = sb3.PPO("MlpPolicy", SpectrumMonitorEnv("A"), n_steps=32, batch_size=32,
                    n_epochs=1, seed=0, device="cpu", policy_kwargs={"net_arch": [8]})
    model.learn(32, progress_bar=True)
    assert model.num_timesteps == 32
