"""The harness, the Random and Scan baselines, and the CLI around them."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from rfdan.control.controllers import Controller, PersistentState, ScanController, scan_windows
from rfdan.control.evaluate import evaluate
from rfdan.registry import make_controller
from rfdan.control.rollout import rollout
from rfdan.world.sim import sample_episodes
from rfdan.errors import RfdanError
from rfdan.world.spec_file import load_spec, spec_from_dict


class Oracle(Controller):
    """Cheats: reads the full state through a back door; must score 1.0."""

    name = "oracle"

    def __init__(self, batch):
        self.batch = batch

    def act(self, t):
        return np.zeros(self.n, dtype=np.int64)

    def observe(self, t, actions, sampled, observed):
        return self.batch.state[:, t].astype(np.float32)


class Recorder(ScanController):
    """Records the order of calls the harness makes."""

    def reset(self, spec, n, rng):
        super().reset(spec, n, rng)
        self.calls = []

    def act(self, t):
        self.calls.append(("act", t))
        return super().act(t)

    def observe(self, t, actions, sampled, observed):
        self.calls.append(("observe", t, int(actions[0]), bool(sampled[0, actions[0]])))
        return super().observe(t, actions, sampled, observed)


def test_harness_order_and_oracle_scores_one():
    spec = load_spec("A")
    batch = sample_episodes(spec, 8, np.random.default_rng(0))
    rec = Recorder()
    rollout(rec, batch, np.random.default_rng(1))
    assert rec.calls[:4] == [("act", 0), ("observe", 0, 0, True), ("act", 1), ("observe", 1, 1, True)]
    result = rollout(Oracle(batch), batch, np.random.default_rng(1))
    assert np.array_equal(result.predictions, batch.state)


def test_persistent_state_keeps_last_observation():
    p = PersistentState(1, 4)
    s = np.array([[True, False, False, False]])
    assert p.update(s, np.array([[1, 0, 0, 0]], dtype=np.uint8)).tolist() == [[1, 0, 0, 0]]
    s2 = np.array([[False, True, False, False]])
    assert p.update(s2, np.array([[0, 1, 0, 0]], dtype=np.uint8)).tolist() == [[1, 1, 0, 0]]
    assert p.update(s, np.array([[0, 0, 0, 0]], dtype=np.uint8)).tolist() == [[0, 1, 0, 0]]


def test_scan_windows_cover_spectrum():
    assert scan_windows(20, 1).tolist() == list(range(20))
    assert scan_windows(10, 3).tolist() == [0, 3, 6, 7]


def test_scan_visits_every_band_and_random_is_seeded():
    spec = load_spec("A")
    batch = sample_episodes(spec, 4, np.random.default_rng(0))
    actions = rollout(ScanController(), batch, np.random.default_rng(0)).actions
    assert (actions[:, :20] == np.arange(20)).all() and (actions[:, 20:40] == np.arange(20)).all()
    r1 = rollout(make_controller("random"), batch, np.random.default_rng(3)).actions
    r2 = rollout(make_controller("random"), batch, np.random.default_rng(3)).actions
    assert np.array_equal(r1, r2) and r1.min() >= 0 and r1.max() <= 19
    assert len(np.unique(r1)) > 10


def test_scan_beats_random_and_matches_reference_figures():
    """Issue 4's independent reference: scan on A reaches 0.34 cumulative, 0.38 late block."""
    spec = load_spec("A")
    scan = evaluate(make_controller("scan"), spec, episodes=100, seed=0)
    rand = evaluate(make_controller("random"), spec, episodes=100, seed=0)
    assert abs(scan.cumulative_iou - 0.34) < 0.02 and abs(scan.block_iou_late - 0.38) < 0.02
    assert scan.cumulative_iou > rand.cumulative_iou + 3 * rand.cumulative_iou_sem


def test_one_fixed_always_on_band_scan_learns_it():
    """Scan's persistent state is exact once it has seen a band that never changes."""
    spec = spec_from_dict({"number": 1, "width": 2, "period": 2, "duty_cycle": 1, "freq": 0,
                           "start": 0, "phase": 0, "bands": 4, "steps": 12})
    result = evaluate(make_controller("scan"), spec, episodes=3, seed=0)
    assert result.per_step_iou[0] == 1.0  # band 0 on at t=0, seen by the first look


def test_unknown_controller_and_bad_arguments():
    with pytest.raises(RfdanError, match="unknown controller 'nope'"):
        make_controller("nope")
    with pytest.raises(RfdanError, match="--episodes"):
        evaluate(make_controller("scan"), load_spec("A"), episodes=0)
    with pytest.raises(RfdanError, match="--late-from"):
        evaluate(make_controller("scan"), load_spec("A"), late_from=100)


def test_eval_json_same_seed_same_bytes(run_cli, tmp_path):
    a, b, c = tmp_path / "a.json", tmp_path / "b.json", tmp_path / "c.json"
    for path, seed in ((a, 0), (b, 0), (c, 1)):
        res = run_cli("eval", "--controller", "random", "--spec", "B2", "--episodes", "50",
                      "--seed", seed, "--json", path)
        assert res.code == 0, res.err
    assert a.read_bytes() == b.read_bytes() != c.read_bytes()
    data = json.loads(a.read_text())
    for key in ("controller", "spec", "episodes", "seed", "block", "per_step_iou",
                "block_iou", "cumulative_iou"):
        assert key in data
    assert data["controller"] == "random" and data["spec"] == "B2" and data["episodes"] == 50
    assert len(data["per_step_iou"]) == len(data["block_iou"]) == 100
    assert not list(tmp_path.glob(".*tmp"))  # no temporary files left behind


def test_eval_prints_table(run_cli):
    res = run_cli("eval", "--controller", "scan", "--episodes", "20")
    assert res.code == 0
    assert "controller scan on spec A" in res.out and "cumulative IoU over the episode" in res.out
    assert len([l for l in res.out.splitlines() if l.strip()[:2].strip().isdigit()]) == 11


@pytest.mark.parametrize("args, message", [
    (["eval", "--controller", "expert-x"], "unknown controller 'expert-x'"),
    (["eval", "--spec", "missing.yaml"], "missing.yaml: no such spec file"),
    (["eval", "--bogus"], "No such option"),
    (["eval", "--episodes", "many"], "'many' is not a valid integer"),
    (["eval", "--episodes", "0"], "Invalid value for '--episodes': 0 is not in the range x>=1"),
    (["nope"], "No such command"),
    (["spec", "check"], "Missing argument"),
])
def test_bad_input_one_line_exit_2(run_cli, args, message):
    res = run_cli(*args)
    assert res.code == 2
    assert message in res.err and len(res.err.strip().splitlines()) == 1
    assert "Traceback" not in res.err


def test_bad_spec_file_through_cli(run_cli, tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("number: 2\nwidth: 2\nperiod: [9, 8]\nduty_cycle: 4\nfreq: rand\nstart: 0\n")
    res = run_cli("eval", "--spec", bad)
    assert res.code == 2 and res.err.strip() == f"rfdan eval: error: {bad}: period: range [9, 8] has lo > hi"
    res = run_cli("spec", "check", "A", bad)
    assert res.code == 2 and "spec A:" in res.out and "period: range" in res.err


def test_show_draws_an_episode(run_cli):
    res = run_cli("show", "--controller", "scan", "--spec", "A", "--seed", "2")
    assert res.code == 0
    lines = res.out.splitlines()
    assert lines[0].split()[:2] == ["step", "signals,"] and len(lines) == 1 + 100 + 2
    assert lines[1].split()[1][0] in "o@"  # scan samples band 0 first


def test_console_script_runs():
    out = subprocess.run([sys.executable, "-m", "rfdan.cli", "spec", "check", "F3"],
                         capture_output=True, text=True, check=True)
    assert "spec F3" in out.stdout


def test_show_png(run_cli, tmp_path):
    png = tmp_path / "episode.png"
    res = run_cli("show", "--controller", "random", "--spec", "B1", "--out", png)
    assert res.code == 0 and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("spec_name", ["A", "multiclass"])
def test_borrowed_looks_act_like_the_looker_and_predict_like_the_predictor(spec_name):
    spec = load_spec(spec_name)
    batch = sample_episodes(spec, 8, np.random.default_rng(3))
    scan_looks = make_controller("random", looks="scan")
    r = rollout(scan_looks, batch, np.random.default_rng(0))
    windows = scan_windows(spec.bands, spec.receiver_bands)
    assert (r.actions == windows[np.arange(spec.steps) % len(windows)]).all()
    # Random and scan predict alike (the persistent state), so with scan's looks random
    # scores exactly what scan does, and differs from random with its own looks.
    scan = evaluate(make_controller("scan"), spec, episodes=20, seed=1)
    borrowed = evaluate(scan_looks, spec, episodes=20, seed=1)
    alone = evaluate(make_controller("random"), spec, episodes=20, seed=1)
    assert borrowed.cumulative_iou == scan.cumulative_iou != alone.cumulative_iou
    assert "looks of scan" in scan_looks.name
    with pytest.raises(RfdanError, match="--looks: unknown controller"):
        make_controller("scan", looks="nope")


def test_both_readings_of_a_late_block_iou_by_hand():
    """Section 3.2.2's block IoU over the last N steps is one IoU pooled over them; the mean
    of a shorter block's curve there is another number (Table 4 prints both: tests/experiments/test_table4.py)."""
    from types import SimpleNamespace
    from rfdan.control.evaluate import score
    truth = np.array([[[1, 0], [1, 1], [0, 1]]], dtype=np.uint8)   # (1 episode, 3 steps, 2 bands)
    pred = np.array([[[1, 1], [0, 1], [0, 1]]], dtype=np.float32)
    batch = SimpleNamespace(state=truth, classes=None, spec=SimpleNamespace(bands=2,
                                                                            receiver_bands=1))
    result = SimpleNamespace(predictions=pred, actions=np.zeros((1, 3), dtype=np.int64))
    curves = score(batch, result, block=1, last_block=2)
    # Steps: intersection / union 1/2, 1/2, 1/1. The last two pooled: (1 + 1) / (2 + 1).
    assert curves["last_block"].tolist() == pytest.approx([2 / 3])
    assert curves["block"][0, -2:].mean() == pytest.approx((1 / 2 + 1) / 2)  # the other reading
