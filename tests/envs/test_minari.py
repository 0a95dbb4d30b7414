"""Minari datasets (rfdan/envs/minari_datasets.py): recorded and exported episodes load back
with Minari's own API and replay on the environment, observation for observation."""
import numpy as np
import pytest

minari = pytest.importorskip("minari")  # the dev extra installs it; CI always has it

from rfdan.envs.minari_datasets import export_dataset, record_dataset  # noqa: E402
from rfdan.errors import RfdanError  # noqa: E402
from rfdan.registry import make_controller  # noqa: E402
from rfdan.world.sources import load_source  # noqa: E402
from rfdan.world.store import EpisodeStore  # noqa: E402


@pytest.fixture
def root(tmp_path, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "datasets"))
    return tmp_path / "datasets"


def replay(dataset, episode, seed):
    """The episode's looks on the env remade from the dataset: its observations, rewards
    and infos."""
    env = dataset.recover_environment()
    obs, _ = env.reset(seed=seed)
    observations, rewards, infos = [obs], [], {"truth": [], "report": []}
    for look in episode.actions:
        obs, reward, terminated, truncated, info = env.step(int(look))
        observations.append(obs), rewards.append(reward)
        for key in infos:
            infos[key].append(info[key])
    assert terminated and not truncated
    return np.stack(observations), np.array(rewards), {k: np.stack(v) for k, v in infos.items()}


@pytest.mark.parametrize("name,spec", [("expert", "A"), ("scan", "multiclass"),
                                       ("zoo:A-predictive", "A")])
def test_a_recorded_dataset_loads_with_minari_and_replays_on_the_env(root, name, spec):
    source = load_source(spec)
    path = record_dataset(make_controller(name, source), source, spec, "rfdan/test-v0",
                          episodes=3, seed=7)
    assert path == root / "rfdan" / "test-v0"
    dataset = minari.load_dataset("rfdan/test-v0")
    assert dataset.total_episodes == 3 and dataset.total_steps == 3 * source.steps
    meta = dataset.storage.metadata
    assert meta["rfdan_spec"] == spec and meta["rfdan_controller"] == make_controller(name, source).name
    assert "in_iou" in meta["rfdan_rewards"]
    seeds = [m["seed"] for m in dataset.storage.get_episode_metadata(range(3))]
    assert seeds == [7, 8, 9]
    for episode, seed in zip(dataset.iterate_episodes(), seeds):
        observations, rewards, infos = replay(dataset, episode, seed)
        np.testing.assert_array_equal(episode.observations, observations)
        # the infos kept: one row per observation, the reset's (nothing reported) first
        assert episode.infos["step"].tolist() == [-1, *range(source.steps)]
        for key in ("truth", "report"):
            np.testing.assert_array_equal(episode.infos[key][1:], infos[key])
            assert not episode.infos[key][0].any()
        np.testing.assert_allclose(episode.rewards, rewards, rtol=0, atol=1e-12)
        assert episode.terminations[-1] and not episode.terminations[:-1].any()
        assert not episode.truncations.any()


def test_same_seed_same_dataset_and_an_existing_id_is_refused(root):
    source = load_source("A")
    for version in (0, 1):
        record_dataset(make_controller("random", source), source, "A", f"rfdan/r-v{version}",
                       episodes=2, seed=3)
    a, b = (list(minari.load_dataset(f"rfdan/r-v{v}").iterate_episodes()) for v in (0, 1))
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x.actions, y.actions)
        np.testing.assert_array_equal(x.observations, y.observations)
    with pytest.raises(RfdanError, match="exists; choose a new version"):
        record_dataset(make_controller("scan", source), source, "A", "rfdan/r-v0", episodes=1)
    with pytest.raises(RfdanError, match="not a Minari dataset id"):
        record_dataset(make_controller("scan", source), source, "A", "no version", episodes=1)
    # Reference scores: random's and the expert's mean return on the same episodes, so
    # Minari's normalised score is 0 for random's own episodes (recorded by random, seed 3).
    dataset = minari.load_dataset("rfdan/r-v0")
    returns = np.array([e.rewards.sum() for e in dataset.iterate_episodes()])
    np.testing.assert_allclose(minari.get_normalized_score(dataset, returns.mean()[None]), [0.0],
                               atol=1e-9)
    meta = dataset.storage.metadata
    assert meta["ref_max_score"] != meta["ref_min_score"]
    import rfdan
    assert meta["requirements"] == [f"rfdan=={rfdan.__version__}"]
    # nothing half-written left behind: the two datasets, and no staging folder
    assert sorted(p.name for p in (root / "rfdan").iterdir() if p.is_dir()) == ["r-v0", "r-v1"]
    assert not [p for p in root.iterdir() if p.name.startswith(".rfdan-minari-")]


def test_a_store_exports_full_states_played_and_field_episodes_without_rewards(root, tmp_path):
    source = load_source("A")
    rng = np.random.default_rng(0)
    from rfdan.world.sim import sample_episodes
    batch = sample_episodes(source, 3, rng)
    looks = rng.integers(0, source.n_actions, (3, source.steps))
    with EpisodeStore(tmp_path / "s.sqlite", create=True) as store:
        store.add_states("lab", "full", batch.state, {"from": "test"})
        windows = np.stack([batch.state[e, np.arange(source.steps)[:, None],
                                        looks[e][:, None] + np.arange(1)] for e in range(3)])
        store.add_partial("field", looks, windows, source.bands, {"from": "test"})
        with pytest.raises(RfdanError, match="holds full states, not looks"):
            export_dataset(store, "lab", "rfdan/lab-v0")
        export_dataset(store, "lab", "rfdan/lab-v0", controller=make_controller("scan", source),
                       geometry=source, spec_ref="A")
        export_dataset(store, "field", "rfdan/field-v0")
    lab = minari.load_dataset("rfdan/lab-v0")
    assert lab.total_episodes == 3 and np.isfinite(next(lab.iterate_episodes()).rewards).all()
    field = minari.load_dataset("rfdan/field-v0")
    assert "no truth" in field.storage.metadata["rfdan_rewards"]
    for e, episode in enumerate(field.iterate_episodes()):
        assert np.isnan(episode.rewards).all()
        np.testing.assert_array_equal(episode.actions, looks[e])
        # the observations are the env's for those looks: replayed on the engine with the truth
        from rfdan.envs.spectrum_monitor import SpectrumMonitor
        engine = SpectrumMonitor(source)
        obs = [engine.start(batch.state[e:e + 1], batch.state[e:e + 1])[0].copy()]
        for look in looks[e]:
            obs.append(engine.step(np.array([look]))[0][0].copy())
        np.testing.assert_array_equal(episode.observations, np.stack(obs))


def test_the_cli_records_and_exports(root, tmp_path, run_cli):
    result = run_cli("record", "rfdan/cli-v0", "--controller", "scan", "--spec", "B1",
                     "--episodes", "2", "--seed", "4")
    assert result.code == 0, result.err
    dataset = minari.load_dataset("rfdan/cli-v0")
    assert dataset.total_episodes == 2 and dataset.storage.metadata["rfdan_spec"] == "B1"
    result = run_cli("store", "sample", tmp_path / "s.sqlite", "lab", "--episodes", "2")
    assert result.code == 0, result.err
    result = run_cli("store", "export", tmp_path / "s.sqlite", "rfdan/lab-v0", "--format",
                     "minari", "--collection", "lab")
    assert result.code == 2 and result.err.count("\n") == 1 and "--controller" in result.err
    result = run_cli("store", "export", tmp_path / "s.sqlite", "rfdan/lab-v0", "--format",
                     "minari", "--collection", "lab", "--controller", "expert", "--spec", "A")
    assert result.code == 0, result.err
    assert minari.load_dataset("rfdan/lab-v0").total_episodes == 2
    result = run_cli("record", "rfdan/cli-v0", "--episodes", "1")
    assert result.code == 2 and "exists" in result.err and result.err.count("\n") == 1


def test_without_minari_the_commands_say_which_extra(monkeypatch, run_cli):
    import builtins
    real_import = builtins.__import__

    def no_minari(name, *args, **kwargs):
        if name == "minari" or name.startswith("minari."):
            raise ImportError("No module named 'minari'")
        return real_import(name, *args, **kwargs)
    monkeypatch.setattr(builtins, "__import__", no_minari)
    result = run_cli("record", "rfdan/x-v0", "--episodes", "1")
    assert result.code == 2 and "pip install -c constraints.txt -e '.[minari]'" in result.err
    assert result.err.count("\n") == 1
