"""Spec pools, deployment records, field spec estimation, retraining and the experiments."""
from __future__ import annotations

import inspect

import numpy as np
import pytest
import yaml

from rfdan.registry import make_controller
from rfdan.feedback.deploy import DeploymentRecords, deploy
from rfdan.feedback.estimate import (SearchSpace, compare_specs, estimate_spec, ml_range,
                                     range_overlap)
from rfdan.experiments.figure7_8 import run_feedback_experiments
from rfdan.world.pool import SpecPool, make_pool, parse_pool_args
from rfdan.world.sources import load_source, sample_source, source_from_dict
from rfdan.world.sim import sample_episodes
from rfdan.errors import SpecError
from rfdan.world.spec import IntRange
from rfdan.world.spec_file import load_spec, spec_from_dict

SPACE = SearchSpace().as_spec(20, 100, 1)


def test_single_spec_draws_as_before():
    spec = load_spec("A")
    a = sample_source(spec, 20, np.random.default_rng(3))
    b = sample_episodes(spec, 20, np.random.default_rng(3))
    assert np.array_equal(a.state, b.state) and a.origin is None


def test_pool_draws_with_its_weights_and_is_deterministic():
    pool = parse_pool_args(["A:0.7", "F1:0.3"])
    assert pool.weights == pytest.approx((0.7, 0.3))
    batch = pool.sample(4000, np.random.default_rng(0))
    assert abs((batch.origin == 0).mean() - 0.7) < 0.03
    again = pool.sample(4000, np.random.default_rng(0))
    assert batch.state.tobytes() == again.state.tobytes()
    # Episodes from F1 hold one width-3 pair; those from A two width-2 pairs.
    assert set(batch.params.count[batch.origin == 1]) == {1}
    assert set(batch.params.width[batch.origin == 1, 0]) == {3}
    assert set(batch.params.count[batch.origin == 0]) == {2}
    assert (batch.state[batch.origin == 1].sum(axis=2) == 1).all()


def test_pool_file_relative_paths_inline_specs_and_round_trip(tmp_path):
    (tmp_path / "est.yaml").write_text(load_spec("F1").to_yaml())
    (tmp_path / "pool.yaml").write_text(yaml.safe_dump({"name": "mix", "pool": [
        {"spec": "est.yaml", "weight": 2}, {"spec": "A", "weight": 1},
        {"spec": load_spec("F2").to_dict(), "weight": 1}]}))
    pool = load_source(tmp_path / "pool.yaml")
    assert isinstance(pool, SpecPool) and pool.name == "mix"
    assert [s.name for s in pool.specs] == ["F1", "A", "F2"]
    assert pool.weights == pytest.approx((0.5, 0.25, 0.25))
    assert source_from_dict(pool.to_dict()) == pool
    assert pool.cover.number == IntRange(1, 2) and pool.cover.width == IntRange(2, 3)


@pytest.mark.parametrize("data, message", [
    ({"pool": []}, "pool: must be a list"),
    ({"pool": [{"spec": "A"}]}, "exactly the keys spec and weight"),
    ({"pool": [{"spec": "A", "weight": -1}]}, "weight: must be a positive, finite number"),
    ({"pool": [{"spec": "A", "weight": 1}], "extra": 1}, "extra: unknown key"),
    ({"pool": [{"spec": "A", "weight": 1}, {"spec": {**load_spec("A").to_dict(), "bands": 30},
                                             "weight": 1}]}, "pool: bands: every spec"),
])
def test_bad_pools_are_refused_with_one_line(data, message):
    with pytest.raises(SpecError, match=message) as info:
        source_from_dict(data, source="p.yaml")
    assert "\n" not in str(info.value) and str(info.value).startswith("p.yaml")


def test_pool_arguments_are_checked():
    with pytest.raises(SpecError, match="expected SPEC:WEIGHT"):
        parse_pool_args(["A"])
    with pytest.raises(SpecError, match="is not a number"):
        parse_pool_args(["A:lots"])


def test_ml_range():
    exact = [np.array([v]) for v in (4, 6, 5)]
    assert ml_range(exact, 0, 10) == (4, 6)
    # Censored: [0, 3] (the values every set holds) explains them as well as any single
    # one of them, and claims no more: ties go to the widest.
    assert ml_range([np.arange(0, 4), np.arange(0, 8)], 0, 10) == (0, 3)
    # Every pair ambiguous between widths 2 and 3: [2, 3], not the arbitrary [2, 2].
    assert ml_range([np.array([2, 3])] * 5, 2, 3) == (2, 3)
    # Every pair ambiguous between period 5 and periods 8, 9 (an alias): [5, 5] and
    # [8, 9] explain the data equally well; the wider one wins, whatever comes first.
    assert ml_range([np.array([5, 8, 9])] * 4, 4, 12) == (8, 9)
    # A value outside a set that others hold still costs likelihood.
    assert ml_range([np.array([3])] * 5 + [np.array([2, 3])], 2, 3) == (3, 3)
    # Two disjoint sets: [2, 8] holds both whole, (2/7)^2 > [3, 7]'s (1/5)^2.
    assert ml_range([np.array([2, 3]), np.array([7, 8])], 0, 10) == (2, 8)
    assert range_overlap(IntRange(5, 10), IntRange(6, 8)) == pytest.approx(0.5)


@pytest.mark.parametrize("field", ["F1", "F3"])
def test_expert_deployment_estimates_the_field_spec(field):
    truth = load_spec(field)
    records = deploy(make_controller("expert", SPACE), truth, 20, seed=1)  # 15 suffice here
    estimate = estimate_spec(records)
    accuracy = compare_specs(estimate.spec, truth)
    for key in ("number", "width", "period", "duty_cycle"):
        assert accuracy[key]["overlap"] == 1.0, (key, accuracy[key])
    assert estimate.spec.start.lo >= truth.start.lo and estimate.spec.start.hi <= truth.start.hi


def test_records_alone_give_the_estimate(tmp_path):
    """Nothing of the field spec reaches the estimator: its inputs are the records."""
    assert list(inspect.signature(estimate_spec).parameters) == ["records", "space", "name",
                                                                 "if_nothing"]
    records = deploy(make_controller("scan"), load_spec("F2"), 12, seed=4)
    assert set(vars(records)) == {"actions", "observed", "predictions", "bands", "controller"}
    records.save(tmp_path / "r.npz")
    loaded = DeploymentRecords.load(tmp_path / "r.npz")
    assert estimate_spec(loaded).spec == estimate_spec(records).spec
    # A field of another spec that happens to produce the same records: same estimate.
    other = DeploymentRecords(loaded.actions, loaded.observed, np.zeros_like(loaded.predictions),
                              loaded.bands, "someone else")
    assert estimate_spec(other).spec.to_dict() | {"description": ""} == \
        estimate_spec(records).spec.to_dict() | {"description": ""}


def test_records_keep_only_the_window():
    spec = load_spec("A")
    records = deploy(make_controller("random"), spec, 5, seed=0)
    batch = sample_episodes(spec, 5, np.random.default_rng(
        np.random.SeedSequence(0).spawn(2)[0]))
    t = 17
    seen = records.observed_bands(t)
    rows = np.arange(5)
    assert np.array_equal(seen[rows, records.actions[:, t]], batch.state[rows, t, records.actions[:, t]])
    assert seen.sum() == seen[rows, records.actions[:, t]].sum()


def test_estimate_without_any_detection_is_a_clear_error():
    empty = spec_from_dict({"number": 0, "width": 2, "period": 4, "duty_cycle": 2,
                            "freq": "rand", "start": 0})
    records = deploy(make_controller("scan"), empty, 3, seed=0)
    with pytest.raises(Exception, match="found no signal pair"):
        estimate_spec(records)
    # Inside an experiment the loop goes on: the broadest samplable spec of the search
    # space, said in a note (a bootstrap chain whose DAN looks nowhere useful).
    broad = estimate_spec(records, name="nothing", if_nothing="prior")
    assert broad.tracks == 0 and "no signal pair found" in broad.notes[0]
    spec = broad.spec
    assert (spec.name, spec.number, spec.width, spec.period, spec.duty_cycle) == (
        "nothing", IntRange(1, 3), IntRange(2, 3), IntRange(4, 12), IntRange(1, 3))
    assert sample_episodes(spec, 4, np.random.default_rng(0)).state.any()  # it samples


def test_feedback_cli_estimate_retrain_and_errors(run_cli, tmp_path):
    r = run_cli("feedback", "estimate", "--field", "F1", "--episodes", "10", "--out",
                tmp_path / "est.yaml")
    assert r.code == 0 and "overlap 1.00" in r.out
    assert load_spec(tmp_path / "est.yaml").width == IntRange(3, 3)
    r = run_cli("feedback", "retrain", "--model", tmp_path / "missing.pt", "--pool", "A:1")
    assert r.code == 2 and "no such model" in r.err and "Traceback" not in r.err
    r = run_cli("feedback", "retrain", "--model", tmp_path / "m.pt", "--pool", "A:x")
    assert r.code == 2 and "is not a number" in r.err
    r = run_cli("feedback", "experiment", "figure9", "--budget", "quick", "--out", tmp_path / "w")
    assert r.code == 2 and "unknown experiment 'figure9'" in r.err


def test_train_on_a_pool_and_retrain_from_a_parent(run_cli, tmp_path):
    import torch
    from tiny import QUICK, TINY
    from rfdan.dan.checkpoint import read_checkpoint
    from rfdan.dan.config import TrainConfig
    from rfdan.feedback.retrain import retrain
    from rfdan.dan.train import train
    one = spec_from_dict(TINY)
    two = spec_from_dict({**TINY, "width": 3, "name": "wide"})
    pool = make_pool([one, two], [0.5, 0.5], "tiny-pool")
    config = TrainConfig().replace(**{**QUICK, "episodes": 32})
    train(pool, config, tmp_path / "lab")
    assert load_source(tmp_path / "lab" / "spec.yaml") == pool
    retrain(tmp_path / "lab" / "model.pt", one, tmp_path / "re", episodes=16, seed=1)
    saved = yaml.safe_load((tmp_path / "re" / "config.yaml").read_text())
    assert saved["train"]["parent"] == str(tmp_path / "lab" / "model.pt")
    assert saved["train"]["episodes"] == 16 and saved["train"]["epsilon_start"] == 0.3
    # With no steps of its own yet, a child starts from exactly the parent's weights.
    from rfdan.dan.learner import DANLearner
    child = DANLearner(one, TrainConfig(**saved["train"]))
    assert saved["train"]["stream"] == 1  # not the parent's draws again
    parent = read_checkpoint(tmp_path / "lab" / "model.pt", "model")["state_dict"]
    for k, v in child.net.state_dict().items():
        assert torch.equal(v, parent[k])
    # The CLI: a pool of SPEC:WEIGHT entries.
    (tmp_path / "tiny.yaml").write_text(one.to_yaml())
    (tmp_path / "wide.yaml").write_text(two.to_yaml())
    r = run_cli("feedback", "retrain", "--model", tmp_path / "lab" / "model.pt", "--pool",
                f"{tmp_path / 'tiny.yaml'}:0.7", f"{tmp_path / 'wide.yaml'}:0.3",
                "--episodes", "16", "--out", tmp_path / "cli")
    assert r.code == 0 and "tiny-pool" not in r.out and "0.70" in r.out


def test_retraining_does_not_repeat_the_parents_warm_ups():
    from rfdan.dan.config import TrainConfig
    from rfdan.feedback.retrain import retrain_config
    parent = TrainConfig(m_warmup_episodes=96, q_warmup_episodes=32, episodes=400).__dict__
    child = retrain_config(parent, "lab/model.pt", episodes=64, seed=3)
    assert (child.m_warmup_episodes, child.q_warmup_episodes) == (0, 0)
    assert (child.episodes, child.seed, child.parent) == (64, 3, "lab/model.pt")
    # ... so the field's partial supervision, which admits no warm-up, can follow it.
    child.replace(supervision="looked", q_targets="taken")


@pytest.mark.slow
def test_quick_experiments_run_resume_and_repeat(tmp_path):
    lines: list[str] = []
    first = run_feedback_experiments(["estimate"], "quick", tmp_path / "w", log=lines.append)
    assert any("train lab-A-seed0" in line for line in lines)
    table = first[0].read_text()
    assert "5 Expert on Field (scan-and-dwell, search space)" in table  # the paper's row 5
    assert "extra: expert, exact field ranges (rfdan)" in table
    assert (tmp_path / "w" / "estimate" / "results.json").is_file()
    # The paper's agent and rule by default (section 4.3), named in the table.
    assert "Agent: Predictive-DAN (`predictive`), Q rule: the paper's taken-action DQN" in table
    lab = (tmp_path / "w" / "runs" / "lab-A-seed0" / "config.yaml").read_text()
    assert "agent: predictive" in lab and "q_targets: taken" in lab
    lines.clear()
    again = run_feedback_experiments(["estimate"], "quick", tmp_path / "w", log=lines.append)
    assert again[0].read_text() == table and not any("train" in line for line in lines)
    with pytest.raises(Exception, match="holds an experiment run"):
        run_feedback_experiments(["estimate"], "default", tmp_path / "w", log=lines.append)
    with pytest.raises(Exception, match="holds an experiment run"):  # nor another agent's
        run_feedback_experiments(["estimate"], "quick", tmp_path / "w", agent="convlstm",
                                 log=lines.append, q_targets="all")


def test_feedback_experiments_default_to_the_papers_agent_and_say_which_they_ran():
    from rfdan.cli import cli
    from rfdan.experiments.figure7_8 import (BUDGETS, PAPER_AGENT, PAPER_Q_TARGETS, Context)
    from rfdan.experiments.workspace import Workspace
    assert (PAPER_AGENT, PAPER_Q_TARGETS) == ("predictive", "taken")
    for path in (["feedback", "experiment"], ["feedback", "bootstrap"], ["reproduce"]):
        command = cli
        for name in path:
            command = command.commands[name]
        defaults = {p.name: p.default for p in command.params}
        assert (defaults["agent"], defaults["q_targets"]) == (PAPER_AGENT, PAPER_Q_TARGETS), path
    ws = Workspace("unused", 0)
    paper = Context(ws, BUDGETS["default"], PAPER_AGENT)
    assert (paper.config(1).agent, paper.config(1).q_targets) == ("predictive", "taken")
    assert "(the paper's agent and rule)" in paper.describe()
    other = Context(ws, BUDGETS["default"], "convlstm", "all")
    assert (other.config(1).agent, other.config(1).q_targets) == ("convlstm", "all")
    assert other.describe().startswith("Agent: ConvLSTM-DAN (`convlstm`), Q rule: rfdan's "
                                       "all-action targets (not the paper's agent and rule)")
    assert "2,304 training and 928 retraining episodes" in other.describe()


def test_bootstrap_cli_quick(run_cli, tmp_path):
    r = run_cli("feedback", "bootstrap", "--lab", "A", "--field", "F1", "F2", "--budget", "quick",
                "--out", tmp_path / "boot")
    assert r.code == 0, r.err
    assert "| bootstrapped |" in r.out and "F2" in r.out
    assert (tmp_path / "boot" / "estimates" / "boot-estimated-2-F2-seed0.yaml").is_file()
    r = run_cli("feedback", "bootstrap", "--field", "F1", "--budget", "huge", "--out", tmp_path / "b2")
    assert r.code == 2 and "'huge' is not one of 'quick', 'default', 'long'" in r.err


def test_train_and_eval_take_a_pool_file(run_cli, tmp_path):
    (tmp_path / "pool.yaml").write_text("pool:\n  - {spec: A, weight: 1}\n  - {spec: F1, weight: 1}\n")
    r = run_cli("eval", "--controller", "scan", "--spec", tmp_path / "pool.yaml", "--episodes", "20")
    assert r.code == 0 and "on spec pool" in r.out
    (tmp_path / "bad.yaml").write_text("pool:\n  - {spec: A, weight: 1}\n  - {spec: multiclass, weight: 1}\n")
    r = run_cli("eval", "--spec", tmp_path / "bad.yaml")
    assert r.code == 2 and "every spec of a pool needs the same bands" in r.err
