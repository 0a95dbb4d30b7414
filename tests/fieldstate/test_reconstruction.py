"""The reconstructor (rfdan/fieldstate/reconstructor.py) and its training and scoring (rfdan/fieldstate/train_reconstructor.py)."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from rfdan.errors import ConfigError
from rfdan.registry import make_controllers
from rfdan.fieldstate.generator import StateGenerator
from rfdan.fieldstate.train_reconstructor import (persistent_state, score_reconstruction, train_reconstructor)
from rfdan.fieldstate.reconstructor import (BiConvLSTMReconstructor, ReconConfig, UNetReconstructor,
                                 look_grid)


def test_look_grid_by_hand():
    actions = np.array([[0, 2, 1]])                      # one episode, 3 steps, 4 bands, k = 2
    observed = np.array([[[1, 0], [0, 1], [0, 0]]], np.uint8)
    grid = look_grid(actions, observed, 4)
    assert grid[0, 0].tolist() == [[1, 1, 0, 0], [0, 0, 1, 1], [0, 1, 1, 0]]  # looked at
    assert grid[0, 1].tolist() == [[1, 0, 0, 0], [0, 0, 0, 1], [0, 0, 0, 0]]  # detected


def test_persistent_state_by_hand():
    actions = np.array([[0, 1, 0, 2]])                   # k = 1, 3 bands
    observed = np.array([[[1], [1], [0], [0]]], np.uint8)
    p = persistent_state(actions, observed, 3)
    assert p[0].tolist() == [[1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 1, 0]]


def test_scores_by_hand():
    truth = np.array([[[1, 0], [1, 1]]])                 # one episode, 2 steps, 2 bands
    p = np.array([[[0.9, 0.6], [0.2, 0.8]]])
    looked = np.array([[[1, 0], [0, 1]]])
    s = score_reconstruction(p, truth, looked)
    # on = [[1, 1], [0, 1]]: all cells inter 2 (cells 00, 11), union 4; unlooked (01, 10): 0 / 2
    assert s["iou_all"] == pytest.approx(2 / 4) and s["iou_unobserved"] == pytest.approx(0.0)
    errors = np.array([0.1, 0.6, 0.8, 0.2]) ** 2
    assert s["brier_all"] == pytest.approx(errors.mean())
    assert s["brier_unobserved"] == pytest.approx((0.6 ** 2 + 0.8 ** 2) / 2)


@pytest.mark.parametrize("architecture", [BiConvLSTMReconstructor, UNetReconstructor])
def test_both_architectures_see_both_ways_in_time(architecture):
    torch.manual_seed(0)  # before the weights are drawn: the test may not depend on luck
    net = architecture(4)
    grid = torch.rand(2, 2, 7, 5, requires_grad=True)    # odd steps and bands
    out = net(grid)
    assert out.shape == (2, 7, 5)
    out[:, 0].sum().backward()                          # the first step's estimate ...
    assert grid.grad[:, :, 6].abs().sum() > 0           # ... depends on the last step's looks
    torch.manual_seed(0)
    causal = StateGenerator(4)                          # (the generator, by contrast, is causal)
    states = torch.rand(2, 7, 5, requires_grad=True)
    causal(states)[0][:, 0].sum().backward()
    assert states.grad[:, 1:].abs().sum() == 0


def test_config_refuses_unknown_keys_and_bad_values():
    with pytest.raises(ConfigError, match="colour: unknown key"):
        ReconConfig.from_dict({"colour": "red"})
    with pytest.raises(ConfigError, match="architecture: unknown 'transformer'"):
        ReconConfig(architecture="transformer")
    config = ReconConfig(iterations=7, looks=("scan",))
    assert ReconConfig.from_dict(config.to_dict()) == config


TINY_TRAIN = dict(iterations=60, batch_episodes=4, channels=4, looks=("scan", "random"),
                  train_specs=(("A", 0.5), ("search-space", 0.5)))


def test_training_repeats_and_resumes_byte_for_byte(tmp_path):
    config = ReconConfig(architecture="unet", **TINY_TRAIN)
    looks = lambda geometry: make_controllers(config.looks, geometry)  # noqa: E731
    a = train_reconstructor(config, tmp_path / "a", looks, log=lambda line: None)
    b = train_reconstructor(config, tmp_path / "b", looks, log=lambda line: None)

    def stop_at_50(line):
        if line.startswith("iteration 50/"):
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        train_reconstructor(config, tmp_path / "cut", looks, log=stop_at_50)
    lines = []
    c = train_reconstructor(config, tmp_path / "cut", looks, log=lines.append)
    assert lines[0] == "resumed at iteration 50"
    weights = [torch.load(p, weights_only=True) for p in (a, b, c)]
    for w in weights[1:]:
        assert w["losses"] == weights[0]["losses"]
        assert all(torch.equal(w["state_dict"][k], weights[0]["state_dict"][k])
                   for k in w["state_dict"])


def test_bad_reconstructor_files_are_one_line(run_cli, tmp_path):
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    for path, message in ((tmp_path / "missing.pt", "no such reconstructor"),
                          (tmp_path / "junk.pt", "not a readable rfdan reconstructor")):
        r = run_cli("reconstruct", "score", "--model", path)
        assert r.code == 2 and message in r.err and len(r.err.strip().splitlines()) == 1
