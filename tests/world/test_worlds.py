"""Harder worlds: non-stationary changes, the multi-class world, their agents, Tables 2 and 3."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from rfdan.world import metrics
from rfdan.world.nonstationary import sample_changes
from rfdan.dan.config import TrainConfig
from rfdan.dan.counterfactual import action_inputs
from rfdan.world.observation import StepEncoder
from rfdan.dan.inputs import episode_inputs
from rfdan.control.evaluate import evaluate
from rfdan.registry import make_controller
from rfdan.world.metrics import class_intersection_union, per_class_cumulative_iou
from rfdan.world.multiclass import score_table
from rfdan.world.sim import sample_episodes
from rfdan.world.streams import VALIDATION_TAG
from rfdan.errors import SpecError
from rfdan.world.spec_file import load_spec, spec_from_dict

BASE = {"number": [1, 2], "width": [2, 3], "period": [4, 7], "duty_cycle": [1, 3],
        "freq": "rand", "start": [0, 3], "bands": 12, "steps": 40}
CHANGING = {**BASE, "changes": {"every": [3, 9], "redraw": ["period", "duty_cycle", "freq"]}}
MULTI = {**BASE, "bands": 30, "number": [1, 2], "start": 0, "receiver_bands": 2,
         "classes": {"burst": {"number": [1, 3], "p_on": 0.2, "p_off": 0.4},
                     "hopper": {"number": [0, 2], "span": [3, 5], "dwell": [2, 4]}},
         "classifier": {"confusion": [[0.8, 0.1, 0.1], [0.2, 0.7, 0.1], [0.0, 0.0, 1.0]],
                        "confidence": 0.6}}


@pytest.mark.parametrize("name", ["stationary", "nonstationary", "multiclass"])
def test_shipped_worlds_validate_and_round_trip(name):
    spec = load_spec(name)
    assert spec_from_dict(spec.to_dict()) == spec
    batch = sample_episodes(spec, 8, np.random.default_rng(0))
    assert batch.state.shape == (8, spec.steps, spec.bands)


@pytest.mark.parametrize("change, message", [
    ({"changes": {"every": 5}}, "changes.redraw: missing"),
    ({"changes": {"every": 0, "redraw": ["freq"]}}, "changes.every: must be at least 1"),
    ({"changes": {"every": 5, "redraw": ["width"]}}, "changes.redraw: must be a non-empty list"),
    ({"changes": {"every": 5, "redraw": ["freq"], "often": 1}}, "changes.often: unknown key"),
    ({"changes": {"every": 5, "redraw": ["freq"]}, "freq": 0, "number": 1}, "needs freq: rand"),
    ({"classifier": {"confidence": 0.5}}, "only a spec with classes"),
])
def test_bad_changes_are_refused(change, message):
    with pytest.raises(SpecError, match=message):
        spec_from_dict({**BASE, **change}, source="w.yaml")


@pytest.mark.parametrize("change, message", [
    ({"classifier": {"confusion": [[1, 0, 0], [0, 1, 0]]}}, "classifier.confusion: must be 3 rows"),
    ({"classifier": {"confusion": [[0.5, 0, 0], [0, 1, 0], [0, 0, 1]]}}, r"confusion\[0\]: a row must sum to 1"),
    ({"classes": {"burst": {"number": 1, "p_on": 0, "p_off": 0.5},
                  "hopper": {"number": 0, "span": 2, "dwell": 1}}}, "p_on: must be a number in"),
    ({"classes": {"burst": {"number": 40, "p_on": 0.5, "p_off": 0.5},
                  "hopper": {"number": 0, "span": 2, "dwell": 1}}}, "need .* bands, more than"),
    ({"p_miss": 0.1}, "ideal detector"),
    ({"changes": {"every": 5, "redraw": ["freq"]}}, "cannot also change"),
])
def test_bad_classes_are_refused(change, message):
    with pytest.raises(SpecError, match=message) as info:
        spec_from_dict({**MULTI, **change}, source="m.yaml")
    assert str(info.value).startswith("m.yaml: ")


def test_changing_kernel_equals_its_twin():
    spec = spec_from_dict(CHANGING)
    a = sample_episodes(spec, 300, np.random.default_rng(7), backend="numba")
    b = sample_episodes(spec, 300, np.random.default_rng(7), backend="numpy")
    assert a.state.tobytes() == b.state.tobytes()


def test_changing_pairs_keep_their_rules_and_do_change():
    spec = spec_from_dict({**CHANGING, "number": 2, "width": 2, "start": 0, "bands": 10})
    batch = sample_episodes(spec, 400, np.random.default_rng(1))
    # Two pairs, one member each on at every step, never on the same band.
    assert (batch.state.sum(axis=2) == 2).all()
    # Locations change: the set of lit bands in an episode exceeds two pairs' spans.
    spans = [len(set(np.nonzero(batch.state[e])[1])) for e in range(batch.n)]
    assert max(spans) > 4
    static = spec_from_dict({k: v for k, v in CHANGING.items() if k != "changes"})
    assert max(len(set(np.nonzero(s)[1])) for s in sample_episodes(
        static, 200, np.random.default_rng(1)).state) <= 6


def test_changes_draw_enough_for_every_change():
    spec = spec_from_dict(CHANGING)
    draws = sample_changes(spec, 2, 5, np.random.default_rng(0))
    # Every change is at least every.lo steps apart: steps // lo + 1 slots are enough.
    assert draws.every.shape == (5, 2, spec.steps // 3 + 1) and draws.every.min() >= 3


def test_multiclass_kernels_equal_their_twins():
    spec = spec_from_dict(MULTI)
    a = sample_episodes(spec, 300, np.random.default_rng(3), backend="numba")
    b = sample_episodes(spec, 300, np.random.default_rng(3), backend="numpy")
    for key in ("state", "classes", "reports"):
        assert getattr(a, key).tobytes() == getattr(b, key).tobytes(), key


def test_multiclass_world_follows_its_spec():
    spec = spec_from_dict(MULTI)
    batch = sample_episodes(spec, 3000, np.random.default_rng(0))
    e = batch.emitters
    rows = np.arange(batch.n)
    # Bursts: on a fraction p_on / (p_on + p_off) of the time, at their own band.
    live = 0 < e.burst_count
    on = batch.classes[rows[live], :, e.burst_band[live, 0]] == 2
    assert abs(on.mean() - 0.2 / 0.6) < 0.02
    # Hoppers: exactly one band of the span on at each step, class 3.
    live = 0 < e.hopper_count
    for r in rows[live][:50]:
        lo, span = e.hopper_lo[r, 0], e.hopper_span[r, 0]
        assert ((batch.classes[r, :, lo:lo + span] == 3).sum(axis=1) == 1).all()
    # Reports follow the confusion matrix.
    for true, row in enumerate(spec.classes.confusion, start=1):
        reported = batch.reports[batch.classes == true]
        for j, p in enumerate(row, start=1):
            assert abs((reported == j).mean() - p) < 0.02
    assert ((batch.reports > 0) == (batch.classes > 0)).all()
    assert (batch.state == (batch.classes > 0)).all()


def test_class_iou_reduces_to_iou_and_counts_wrong_classes_as_misses():
    spec = spec_from_dict(MULTI)
    batch = sample_episodes(spec, 20, np.random.default_rng(2))
    p_on = batch.state.astype(np.float32)
    right = np.eye(3, dtype=np.float32)[np.clip(batch.classes.astype(int) - 1, 0, None)]
    inter, union = class_intersection_union(batch.classes, p_on, right)
    plain = metrics.intersection_union(batch.state, p_on)
    assert np.allclose(inter, plain[0]) and np.allclose(union, plain[1])
    wrong = np.roll(right, 1, axis=-1)
    inter, union = class_intersection_union(batch.classes, p_on, wrong)
    assert inter.sum() == 0 and np.allclose(union, 2 * batch.state.sum(axis=2))
    assert np.allclose(per_class_cumulative_iou(batch.classes, p_on, right), 1.0)


def test_multiclass_encoding_step_equals_sequence_and_counterfactual_row():
    spec = spec_from_dict(MULTI)
    batch = sample_episodes(spec, 4, np.random.default_rng(5))
    table = torch.from_numpy(score_table(spec))
    actions = torch.from_numpy(np.random.default_rng(0).integers(0, spec.n_actions, (4, spec.steps)))
    scores = table[torch.from_numpy(batch.reports.copy()).long()]           # (B, T, F, C)
    seq = episode_inputs(torch.from_numpy(batch.detections.copy()), actions, spec.receiver_bands, scores)
    enc = StepEncoder(4, spec.bands, 3)
    assert torch.equal(torch.from_numpy(enc.blank_features()), seq[:, 0])
    for t in range(spec.steps):
        sampled, observed = batch.observe(t, actions[:, t].numpy())
        step_scores = table[torch.from_numpy(batch.observe_reports(t, sampled)).long()].numpy()
        x = torch.from_numpy(enc.features(sampled, observed, step_scores))
        assert torch.allclose(x, seq[:, t + 1]), t
        every = action_inputs(torch.from_numpy(batch.detections[:, t].copy()), seq[:, t],
                              spec.receiver_bands, scores[:, t])
        rows = torch.arange(4) * spec.n_actions + actions[:, t]
        assert torch.allclose(every[rows], seq[:, t + 1]), t


def test_baselines_run_in_every_world_and_beat_random_looks():
    for name in ("stationary", "nonstationary", "multiclass"):
        spec = load_spec(name)
        random = evaluate(make_controller("random"), spec, episodes=10, seed=0).cumulative_iou
        for controller in ("scan", "expert"):
            r = evaluate(make_controller(controller, spec), spec, episodes=10, seed=0)
            assert r.cumulative_iou > random, (name, controller)
            if name == "multiclass":
                assert set(r.extra["class_cumulative_iou"]) == {"pair", "burst", "hopper"}
                assert r.cumulative_iou <= r.extra["objectness_cumulative_iou"] + 1e-9


QUICK = dict(episodes=32, batch_episodes=16, learn_batch=8, replay_episodes=64, channels=8,
             layers=1, eval_every=2, eval_episodes=8, threads=1)


@pytest.mark.parametrize("agent, extra", [("convlstm", {"counterfactual_actions": 5}),
                                          ("convlstm", {"q_targets": "taken", "reward": "db_iou"}),
                                          ("predictive", {}), ("infomax", {"counterfactual_actions": 4})])
def test_agents_train_on_the_multiclass_world_and_resume(tmp_path, agent, extra):
    from rfdan.dan.agent import load_agent
    from rfdan.dan.train import train
    spec = spec_from_dict(MULTI)
    config = TrainConfig().replace(agent=agent, **{**QUICK, "episodes": 64}, **extra)
    summary = train(spec, config, tmp_path / "full")
    train(spec, config.replace(episodes=32), tmp_path / "half")  # stopped at an evaluation
    train(spec, config, tmp_path / "half", resume=True, extend_to=64)
    full = (tmp_path / "full" / "metrics.csv").read_text()
    assert full == (tmp_path / "half" / "metrics.csv").read_text()
    header, first = full.splitlines()[:2]
    assert first.split(",")[header.split(",").index("loss_c")] != ""  # the class loss ran
    # model.pt holds the final network: on the run's validation episodes it scores what the
    # run's last validation said
    r = evaluate(load_agent(tmp_path / "full" / "model.pt"), spec,
                 episodes=config.eval_episodes, seed=VALIDATION_TAG + config.seed)
    assert round(r.cumulative_iou, 6) == summary["eval_cumulative_iou"]
    assert "class_cumulative_iou" in r.extra


def test_table3_multiclass_cells_take_the_multiclass_preset():
    from rfdan.dan.config import load_config
    from rfdan.experiments.table3 import BUDGETS, cell_config
    preset = load_config("multiclass")
    cell = cell_config(BUDGETS["default"], "Predictive-DAN", "multiclass", 1, None)
    assert (cell.agent, cell.reward, cell.seed, cell.episodes) == ("predictive", "in_iou", 1, 1504)
    for key in ("counterfactual_actions", "batch_episodes", "learn_batch", "eval_episodes"):
        assert getattr(cell, key) == getattr(preset, key)
    assert (cell.epsilon_decay_episodes, cell.eval_every) == (752, 25)  # the budget's, stated


def test_table3_rows_of_both_q_rules_train_with_their_rule():
    from rfdan.experiments.table3 import AGENTS, BUDGETS, TAKEN, cell_config, cell_name, paper_figure
    b = BUDGETS["default"]
    for row, (agent, reward, q_targets) in AGENTS.items():
        for env in ("stationary", "multiclass"):
            config = cell_config(b, row, env, 0)
            assert (config.agent, config.reward, config.q_targets) == (agent, reward, q_targets)
        assert paper_figure(row) is not None
    assert cell_name("Predictive-DAN", "stationary", 2) == "stationary-predictive-in_iou-seed2"
    assert cell_name("Predictive-DAN" + TAKEN, "stationary", 2) == \
        "stationary-predictive-in_iou-taken-seed2"
    assert sum(q == "taken" for _, _, q in AGENTS.values()) == 3  # every RL row, not InfoMax
    assert len({cell_name(row, "stationary", 0) for row in AGENTS}) == len(AGENTS)


def test_table2_models_match_the_papers_counts_and_order(tmp_path):
    from rfdan.experiments.table2 import BUDGETS, MODELS, PAPER, parameters, run_table2
    counts = {row: parameters(row, BUDGETS["default"]) for row in MODELS}
    for row, count in counts.items():
        assert abs(count - PAPER[row][1]) <= 0.1 * PAPER[row][1], (row, count)
    assert counts["Shared Dense"] > counts["Sep. Dense"] > counts["Shared Conv."]
    from rfdan.dan.networks import NetConfig, build_network

    def layers(kind: str, layers: int) -> int:  # dense and LSTM layers of the network
        net = build_network(NetConfig(kind=kind, channels=8, layers=layers))
        return sum(isinstance(m, (torch.nn.Linear, torch.nn.LSTMCell)) for m in net.modules())
    shared = layers("dense-shared", 3)
    separate = layers("dense-separate", 2) // 2  # per network (M-net, Q-net)
    assert shared > separate  # "Both shared models have more layers than Sep.Dense"
    path = run_table2("quick", tmp_path / "t2", log=lambda line: None)
    table = path.read_text()
    assert table.startswith("# Table 2") and "82,216" in table and "39,234" in table
    for row in MODELS:
        assert row in table


def test_table_cli_refuses_unknown_tables(run_cli):
    r = run_cli("table", "5")
    assert r.code == 2 and "'5' is not one of '2', '3', '4'" in r.err
