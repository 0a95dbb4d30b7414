"""Episode sets (rfdan/world/episode_set.py): stored episodes played wherever a spec is."""
from __future__ import annotations

import numpy as np
import pytest
import yaml

from rfdan.world.episode_set import EpisodeSet, store_spec_episodes
from rfdan.control.evaluate import evaluate, score
from rfdan.world.sources import load_source
from rfdan.registry import make_controller
from rfdan.control.rollout import rollout
from rfdan.world.sim import sample_episodes
from rfdan.world.streams import generators
from rfdan.world.spec_file import load_spec, spec_from_dict
from rfdan.dan.config import TrainConfig
from rfdan.dan.train import train
from tiny import QUICK, TINY, assert_same_run


def write_set(path, store, collections, spec):
    path.write_text(yaml.safe_dump({"name": path.stem, "episodes": {
        "store": store, "collections": collections, "spec": spec}}))
    return path


def test_a_set_plays_back_the_stored_episodes_exactly(tmp_path):
    spec = load_spec("A")
    store_spec_episodes(tmp_path / "s.sqlite", "lab-A", spec, 40, seed=3)
    source = load_source(write_set(tmp_path / "set.yaml", "s.sqlite", ["lab-A"], "A"))
    assert isinstance(source, EpisodeSet) and source.n == 40 and source.cover == spec
    same = sample_episodes(spec, 40, generators(3, 1)[0])  # the episodes that were stored
    assert np.array_equal(source.state, same.state)
    result = evaluate(make_controller("scan"), source, episodes=40, seed=0)
    by_hand = score(same, rollout(make_controller("scan"), same, generators(0, 2)[1]), 5)
    np.testing.assert_allclose(result.per_step_iou, by_hand["instant"].mean(axis=0))
    first = evaluate(make_controller("scan"), source, episodes=10, seed=7)
    np.testing.assert_allclose(first.per_step_iou, by_hand["instant"][:10].mean(axis=0))


def test_training_draws_stored_episodes_with_replacement(tmp_path):
    spec = load_spec("A")
    store_spec_episodes(tmp_path / "s.sqlite", "a", spec, 5, seed=0)
    store_spec_episodes(tmp_path / "s.sqlite", "b", spec, 7, seed=1)
    source = load_source(write_set(tmp_path / "set.yaml", "s.sqlite", ["a", "b"], "A"))
    assert source.n == 12  # the union of the two collections
    from rfdan.world.sources import source_from_dict
    firsts = source_from_dict({"episodes": {"store": str(tmp_path / "s.sqlite"),
                                            "collections": ["a", "b"], "spec": "A", "first": 4}})
    assert firsts.n == 8 and np.array_equal(firsts.state[:4], source.state[:4])
    assert np.array_equal(firsts.state[4:], source.state[5:9])  # the first 4 of each
    assert source_from_dict(firsts.to_dict()).n == 8
    batch = source.sample(64, np.random.default_rng(0))
    stored = {row.tobytes() for row in source.state}
    assert {row.tobytes() for row in batch.state} <= stored
    assert len({row.tobytes() for row in batch.state}) > 6  # both collections drawn
    again = source.sample(64, np.random.default_rng(0))
    assert np.array_equal(batch.state, again.state) and np.array_equal(batch.origin, again.origin)


def test_a_noisy_detector_flips_stored_states_as_the_simulator_does(tmp_path):
    noisy = {**TINY, "p_miss": 0.5, "p_false_alarm": 0.25}
    spec = spec_from_dict(noisy)
    store_spec_episodes(tmp_path / "s.sqlite", "c", spec, 3, seed=0)
    source = load_source(write_set(tmp_path / "set.yaml", "s.sqlite", "c", noisy))
    batch = source.take(0, 3, np.random.default_rng(9))
    u = np.random.default_rng(9).random(source.state.shape, dtype=np.float32)
    by_hand = np.where(source.state == 1, (u >= 0.5), (u < 0.25)).astype(np.uint8)
    assert np.array_equal(batch.detections, by_hand) and np.array_equal(batch.state, source.state)


def test_train_on_a_set_repeats_and_resumes(tmp_path, run_cli):
    spec = spec_from_dict(TINY)
    store_spec_episodes(tmp_path / "s.sqlite", "tiny", spec, 20, seed=0)
    source = load_source(write_set(tmp_path / "set.yaml", "s.sqlite", ["tiny"], TINY))
    config = TrainConfig().replace(**QUICK)
    train(source, config, tmp_path / "a")
    train(source, config, tmp_path / "b")
    assert (tmp_path / "a" / "metrics.csv").read_bytes() == (tmp_path / "b" / "metrics.csv").read_bytes()

    def interrupt(done, row):
        if row["iteration"] == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        train(source, config, tmp_path / "cut", progress=interrupt)
    train(None, config, tmp_path / "cut", resume=True)  # the set is read back from the run
    assert_same_run(tmp_path / "a", tmp_path / "cut")
    r = run_cli("eval", "--controller", tmp_path / "a" / "model.pt", "--spec",
                tmp_path / "set.yaml", "--episodes", "20")
    assert r.code == 0, r.err


def test_bad_sets_are_one_line(run_cli, tmp_path):
    store_spec_episodes(tmp_path / "s.sqlite", "lab-A", load_spec("A"), 5, seed=0)
    cases = [(write_set(tmp_path / "missing.yaml", "nope.sqlite", ["lab-A"], "A"),
              "episodes.store: ", "no such episode store"),
             (write_set(tmp_path / "shape.yaml", "s.sqlite", ["lab-A"], TINY),
              "the stored episodes are 100 steps x 20 bands; spec ", "has 24 x 8"),
             (write_set(tmp_path / "multi.yaml", "s.sqlite", ["lab-A"], "multiclass"),
              "episode sets hold binary states", ""),
             (write_set(tmp_path / "none.yaml", "s.sqlite", ["nope"], "A"),
              "no full-state episodes in collection 'nope'", "")]
    (tmp_path / "key.yaml").write_text("episodes: {store: s.sqlite, collections: [lab-A], spec: A}\n"
                                      "weight: 3\n")
    cases.append((tmp_path / "key.yaml", "weight: unknown key in an episode set file", ""))
    for path, message, more in cases:
        r = run_cli("eval", "--spec", path)
        assert r.code == 2 and message in r.err and more in r.err, (path, r.err)
        assert len(r.err.strip().splitlines()) == 1
    r = run_cli("eval", "--spec", write_set(tmp_path / "ok.yaml", "s.sqlite", ["lab-A"], "A"),
                "--episodes", "6")
    assert r.code == 2 and "ok holds 5 episodes; cannot evaluate on 6" in r.err
