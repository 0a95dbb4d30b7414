"""TensorBoard event files of a training run (rfdan/dan/tensorboard.py, rfdan train --tensorboard)."""
from __future__ import annotations

import csv

import pytest

from rfdan.errors import RfdanError
from rfdan.dan.train import train
from rfdan.world.spec_file import spec_from_dict
from tiny import TINY, quick

pytest.importorskip("tensorboard")  # the tb extra; the dev extra installs it


def read_events(folder):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
    events = EventAccumulator(str(folder)).Reload()
    return {tag: [(e.step, e.value) for e in events.Scalars(tag)]
            for tag in events.Tags()["scalars"]}


def test_a_run_writes_the_numbers_of_its_csvs_to_tensorboard(run_cli, tmp_path):
    out = tmp_path / "tiny"
    r = run_cli("train", "--spec", "A", "--episodes", "32", "--config",
                write_config(tmp_path), "--tensorboard", "--out", out)
    assert r.code == 0, r.err
    scalars = read_events(out / "tensorboard")
    with (out / "metrics.csv").open() as f:
        metrics = list(csv.DictReader(f))
    with (out / "timing.csv").open() as f:
        timing = list(csv.DictReader(f))
    # The x axis is environment steps, as SB3's: episodes x A's 100 steps.
    at = [int(m["episodes"]) * 100 for m in metrics]
    for column, tag in (("loss_m", "loss/m"), ("loss_q", "loss/q"), ("epsilon", "train/epsilon"),
                        ("train_iou", "train/iou"), ("epsilon", "rollout/exploration_rate"),
                        ("loss_q", "train/loss"), ("episodes", "time/episodes")):
        assert [s for s, _ in scalars[tag]] == at, tag
        assert [v for _, v in scalars[tag]] == pytest.approx([float(m[column]) for m in metrics],
                                                             rel=1e-6), tag
    for tag in ("speed/env_steps_per_s", "time/fps"):
        assert [v for _, v in scalars[tag]] == [float(t["env_steps_per_s"]) for t in timing]
    validated = [(int(m["episodes"]) * 100, float(m["eval_cumulative_iou"])) for m in metrics
                 if m["eval_cumulative_iou"]]
    assert validated and [(s, pytest.approx(v)) for s, v in scalars["validation/cumulative_iou"]] \
        == validated
    # The run's config, as text: every setting as config.yaml holds it.
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
    events = EventAccumulator(str(out / "tensorboard")).Reload()
    text = events.Tensors("config/text_summary")[0].tensor_proto.string_val[0].decode()
    import yaml
    saved = yaml.safe_load((out / "config.yaml").read_text())["train"]
    assert yaml.safe_load(text.replace("\n    ", "\n").strip()) == saved
    # ... and its scalar settings as hyperparameters, in the run's own event file.
    from tensorboard.plugins.hparams import plugin_data_pb2
    from tensorboard.backend.event_processing import plugin_event_multiplexer
    multiplexer = plugin_event_multiplexer.EventMultiplexer({"run": str(out / "tensorboard")})
    multiplexer.Reload()
    content = multiplexer.PluginRunToTagToContent("hparams")["run"]
    start = plugin_data_pb2.HParamsPluginData.FromString(
        content["_hparams_/session_start_info"]).session_start_info
    assert start.hparams["lr"].number_value == pytest.approx(saved["lr"])
    assert start.hparams["agent"].string_value == saved["agent"] == "convlstm"


def write_config(tmp_path):
    path = tmp_path / "tiny.yaml"
    path.write_text("agent: convlstm\nbatch_episodes: 8\nlearn_batch: 8\nreplay_episodes: 32\n"
                    "channels: 4\nlayers: 1\neval_every: 2\neval_episodes: 8\n")
    return path


def test_without_the_extra_it_is_one_line_and_nothing_is_written(run_cli, tmp_path, monkeypatch):
    monkeypatch.setitem(__import__("sys").modules, "tensorboard", None)
    with pytest.raises(RfdanError, match=r"--tensorboard: needs the tb extra"):
        train(spec_from_dict(TINY), quick(), tmp_path / "run", tensorboard=True)
    assert not (tmp_path / "run").exists()
    r = run_cli("train", "--episodes", "8", "--tensorboard", "--out", tmp_path / "cli")
    assert r.code == 2 and "--tensorboard: needs the tb extra" in r.err
    assert len(r.err.strip().splitlines()) == 1 and not (tmp_path / "cli").exists()
