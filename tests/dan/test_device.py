"""--device auto|cpu|cuda: the plumbing, tested on the CPU (no test needs a GPU).

The learning path is also run with every network and replayed tensor on PyTorch's "meta"
device, where tensors have shapes but no data: any tensor the code makes on the CPU
instead of on its inputs' device fails there as it would on CUDA.
"""
from __future__ import annotations

import csv

import numpy as np
import pytest
import torch

from rfdan.dan.checkpoint import read_checkpoint
from rfdan.dan.config import TrainConfig
from rfdan.dan.learner import DANLearner, resolve_device
from rfdan.world.spec_file import load_spec, spec_from_dict
from tiny import QUICK as TINY_QUICK, TINY

QUICK = {**TINY_QUICK, "episodes": 32}  # tiny.py's config, half its episodes
HERE = "cuda" if torch.cuda.is_available() else "cpu"


def test_auto_picks_what_the_machine_has():
    assert resolve_device("auto").type == HERE
    assert resolve_device("cpu").type == "cpu"


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has CUDA")
def test_cuda_without_a_gpu_is_one_line_and_touches_nothing(tmp_path, run_cli):
    result = run_cli("train", "--spec", "A", "--device", "cuda", "--episodes", "16",
                     "--out", tmp_path / "run")
    assert result.code == 2
    assert result.err.strip() == ("rfdan train: error: --device: cuda: this machine has no "
                                  "CUDA device torch can use (choose auto or cpu)")
    assert not (tmp_path / "run").exists()


def test_the_run_records_its_device_and_its_files_load_on_the_cpu(tmp_path, run_cli):
    spec = tmp_path / "tiny.yaml"
    spec.write_text("\n".join(f"{k}: {v}" for k, v in TINY.items()))
    config = tmp_path / "quick.yaml"
    config.write_text("\n".join(f"{k}: {v}" for k, v in QUICK.items()))
    result = run_cli("train", "--spec", spec, "--config", config, "--device", "auto",
                     "--out", tmp_path / "run")
    assert result.code == 0, result.err
    assert f"on {HERE};" in result.out
    with open(tmp_path / "run" / "timing.csv") as f:
        assert {row["device"] for row in csv.DictReader(f)} == {HERE}
    for name in ("model.pt", "checkpoint.pt"):
        data = read_checkpoint(tmp_path / "run" / name)
        assert all(v.device.type == "cpu" for v in data["state_dict"].values())
    # A resumed run may compute elsewhere; what it computes is unchanged.
    result = run_cli("train", "--resume", "--out", tmp_path / "run", "--episodes", "48",
                     "--device", "cpu")
    assert result.code == 0, result.err
    with open(tmp_path / "run" / "timing.csv") as f:
        assert [row["device"] for row in csv.DictReader(f)][-1] == "cpu"


def test_a_config_refuses_an_unknown_device():
    from rfdan.dan.config import ConfigError, config_from_dict
    with pytest.raises(ConfigError, match="device: must be one of auto, cpu, cuda"):
        config_from_dict({"device": "tpu"}, "x.yaml")


@pytest.mark.parametrize("changes,spec", [
    ({}, None),
    ({"q_targets": "all"}, None),
    ({"q_targets": "taken", "reward": "db_iou"}, None),
    ({"agent": "predictive", "reward": "db_iou", "q_targets": "all"}, None),
    ({"agent": "predictive"}, None),
    ({"agent": "infomax"}, None),
    ({"counterfactual_actions": 3, "q_targets": "all"}, "multiclass"),
    ({}, "multiclass"),
])
def test_the_learning_path_keeps_every_tensor_on_the_networks_device(changes, spec):
    source = spec_from_dict(TINY) if spec is None else load_spec(spec)
    config = TrainConfig().replace(**{**QUICK, "batch_episodes": 4, "learn_batch": 2,
                                      "device": "cpu", **changes})
    learner = DANLearner(source, config)
    learner.iterate()  # collect on the CPU: the replay holds episodes
    meta = torch.device("meta")
    learner.device = meta
    learner.net.to(meta)
    learner.target.to(meta)
    if learner.score_table is not None:
        learner.score_table = learner.score_table.to(meta)
    losses = learner.losses(np.arange(2))
    assert losses and all(v.device.type == "meta" for v in losses.values())
    sum(losses.values()).backward()
