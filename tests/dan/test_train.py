"""The trainer: checkpoints, resume, determinism, the CLI, and a real learning test."""
from __future__ import annotations

import re

import numpy as np
import pytest
import torch

from rfdan.dan.agent import load_agent
from rfdan.dan.checkpoint import read_checkpoint
from rfdan.dan.config import ConfigError, TrainConfig, config_from_dict, load_config
from rfdan.control.evaluate import evaluate
from rfdan.registry import make_controller
from rfdan.errors import RfdanError
from rfdan.world.spec_file import spec_from_dict
from rfdan.dan.train import train
from rfdan.world.streams import VALIDATION_TAG
from tiny import QUICK, TINY, assert_same_run, learner, quick


@pytest.mark.parametrize("agent", ["convlstm", "predictive", "infomax", "dense-shared",
                                   "dense-separate"])
def test_every_agent_trains_and_evaluates(tmp_path, agent):
    spec = spec_from_dict(TINY)
    config = quick(agent=agent, episodes=32)
    summary = train(spec, config, tmp_path / agent)
    assert summary["episodes"] == 32
    # model.pt is the final network: on the validation episodes it scores the run's figure
    agent_ctrl = load_agent(tmp_path / agent / "model.pt")
    r = evaluate(agent_ctrl, spec, episodes=config.eval_episodes, seed=VALIDATION_TAG + config.seed)
    assert round(r.cumulative_iou, 6) == summary["eval_cumulative_iou"]


def test_taken_action_dqn_and_db_iou_train(tmp_path):
    spec = spec_from_dict(TINY)
    train(spec, quick(q_targets="taken", reward="db_iou", episodes=32), tmp_path / "a")
    train(spec, quick(reward="db_iou", counterfactual_stride=3, episodes=32), tmp_path / "b")
    assert (tmp_path / "a" / "metrics.csv").read_text().count("\n") == 3


def test_same_seed_identical_metrics(tmp_path):
    spec = spec_from_dict(TINY)
    train(spec, quick(), tmp_path / "a")
    train(spec, quick(), tmp_path / "b")
    train(spec, quick(seed=1), tmp_path / "c")
    a, b, c = ((tmp_path / d / "metrics.csv").read_bytes() for d in "abc")
    assert a == b != c


def test_resume_gives_the_uninterrupted_result(tmp_path):
    spec = spec_from_dict(TINY)
    train(spec, quick(), tmp_path / "whole")

    def interrupt(done, row):
        if row["iteration"] == 2:  # just after the checkpoint of iteration 2
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        train(spec, quick(), tmp_path / "cut", progress=interrupt)
    assert read_checkpoint(tmp_path / "cut" / "checkpoint.pt")["counters"][0] == 2
    train(spec, quick(), tmp_path / "cut", resume=True)
    assert_same_run(tmp_path / "whole", tmp_path / "cut")


def test_cpu_seconds_are_carried_across_a_resume_and_unknown_after_an_older_checkpoint(tmp_path):
    spec = spec_from_dict(TINY)

    def interrupt(done, row):
        if row["iteration"] == 2:
            raise KeyboardInterrupt

    def interrupt_before_the_first_save(done, row):
        raise KeyboardInterrupt  # the checkpoint left is the one written at the start

    for name in ("new", "old"):
        with pytest.raises(KeyboardInterrupt):
            train(spec, quick(), tmp_path / name, progress=interrupt)
    with pytest.raises(KeyboardInterrupt):
        train(spec, quick(), tmp_path / "start", progress=interrupt_before_the_first_save)
    saved = read_checkpoint(tmp_path / "new" / "checkpoint.pt")
    assert 0 < saved["cpu_s"]
    summary = train(spec, quick(), tmp_path / "new", resume=True)
    assert saved["cpu_s"] < summary["cpu_s"]
    # A checkpoint made before rfdan counted CPU seconds: the total is unknown, not a part.
    old = torch.load(tmp_path / "old" / "checkpoint.pt", weights_only=False)
    del old["cpu_s"]
    torch.save(old, tmp_path / "old" / "checkpoint.pt")
    assert train(spec, quick(), tmp_path / "old", resume=True)["cpu_s"] is None
    start = torch.load(tmp_path / "start" / "checkpoint.pt", weights_only=False)
    assert start["counters"][0] == 0
    del start["cpu_s"]  # ... but before its first iteration nothing was spent
    torch.save(start, tmp_path / "start" / "checkpoint.pt")
    assert 0 < train(spec, quick(), tmp_path / "start", resume=True)["cpu_s"]


def test_a_stop_request_in_a_worker_thread_saves_and_resumes(tmp_path):
    """Where no signal reaches the loop (a Dask worker thread), rfdan/stop.py's request
    does: the run saves at the end of its iteration, off the validation schedule, and
    resumes to the uninterrupted result."""
    import threading
    from rfdan.errors import Interrupted
    from rfdan.stop import clear_stop, request_stop
    spec = spec_from_dict(TINY)
    train(spec, quick(), tmp_path / "whole")
    caught: list[BaseException] = []

    def ask_at_iteration_3(done, row):
        if row["iteration"] == 3:  # between validations (every 2 iterations)
            request_stop("asked by the test")

    def cut() -> None:
        try:
            train(spec, quick(), tmp_path / "cut", progress=ask_at_iteration_3)
        except BaseException as exc:
            caught.append(exc)
    try:
        thread = threading.Thread(target=cut)
        thread.start()
        thread.join()
    finally:
        clear_stop()
    assert isinstance(caught[0], Interrupted) and "(asked by the test)" in str(caught[0])
    assert read_checkpoint(tmp_path / "cut" / "checkpoint.pt")["counters"][0] == 4
    train(spec, quick(), tmp_path / "cut", resume=True)
    assert_same_run(tmp_path / "whole", tmp_path / "cut")


@pytest.mark.parametrize("first", [32, 48])  # 48: the first run ends off the validation schedule
def test_a_finished_run_extends_to_the_longer_runs_result(tmp_path, first):
    spec = spec_from_dict(TINY)
    train(spec, quick(), tmp_path / "whole")                   # 64 episodes at once
    train(spec, quick(episodes=first), tmp_path / "extended")
    with pytest.raises(RfdanError, match=f"already trained {first} episodes"):
        train(spec, quick(), tmp_path / "extended", resume=True, extend_to=16)
    summary = train(spec, quick(), tmp_path / "extended", resume=True, extend_to=64)
    assert summary["episodes"] == 64
    assert_same_run(tmp_path / "whole", tmp_path / "extended")


def test_run_directory_is_not_overwritten(tmp_path):
    spec = spec_from_dict(TINY)
    train(spec, quick(episodes=16), tmp_path / "run")
    with pytest.raises(RfdanError, match="already holds a run"):
        train(spec, quick(episodes=16), tmp_path / "run")
    with pytest.raises(RfdanError, match="no checkpoint.pt"):
        train(spec, quick(), tmp_path / "other", resume=True)
    files = sorted(p.name for p in (tmp_path / "run").iterdir())
    assert files == [".lock", ".rfdan", "best.pt", "checkpoint.pt", "config.yaml", "curve.png",
                     "metrics.csv", "model.pt", "spec.yaml", "timing.csv"]
    # Without its checkpoint (a kept cell's run) it is not resumable: say so, not "--resume".
    (tmp_path / "run" / "checkpoint.pt").unlink()
    with pytest.raises(RfdanError, match="holds a model.pt but no checkpoint.pt") as refused:
        train(spec, quick(episodes=16), tmp_path / "run")
    assert "--resume" not in str(refused.value)
    assert (tmp_path / "run" / "model.pt").is_file()  # nothing of it lost


def test_config_validation(tmp_path):
    with pytest.raises(ConfigError, match="colour: unknown key"):
        config_from_dict({"colour": 1}, "c.yaml")
    with pytest.raises(ConfigError, match="lr: must be float"):
        config_from_dict({"lr": "fast"}, "c.yaml")
    with pytest.raises(ConfigError, match="gamma: must be in"):
        config_from_dict({"gamma": 1.5}, "c.yaml")
    with pytest.raises(ConfigError, match="agent: must be one of"):
        config_from_dict({"agent": "ppo"}, "c.yaml")
    for agent in ("convlstm", "predictive", "infomax", "dense-shared", "dense-separate"):
        assert load_config(agent=agent).agent == agent
    assert load_config("convlstm-warmup").m_warmup_episodes == 9600
    infomax = load_config("infomax-warmup")
    assert (infomax.agent, infomax.m_warmup_episodes, infomax.m_warmup_batch,
            infomax.q_warmup_episodes) == ("infomax", 3200, 8, 3200)
    bad = tmp_path / "bad.yaml"
    bad.write_text("episodes: 10\nbatch: 3\n")
    with pytest.raises(ConfigError, match=f"{bad}: batch: unknown key"):
        load_config(bad)


def test_numbers_as_people_write_them_and_each_bad_value_blamed_on_its_key(tmp_path):
    written = tmp_path / "sci.yaml"
    written.write_text("lr: 1e-4\nepsilon_end: 5.0e-2\ngrad_clip: 1E1\n")  # YAML 1.1: strings
    config = load_config(written)
    assert (config.lr, config.epsilon_end, config.grad_clip) == (1e-4, 0.05, 10.0)
    for data, message in (
            ({"epsilon_start": 2.0}, "epsilon_start: must be in [0, 1], got 2.0"),
            ({"epsilon_start": 0.1, "epsilon_end": 0.2}, "epsilon_end: must be in [0, epsilon_start]"),
            ({"grad_clip": 0.0}, "grad_clip: must be above 0"),
            ({"grad_clip": -1.0}, "grad_clip: must be above 0"),
            ({"empty_weight": -0.1}, "empty_weight: must be at least 0"),
            ({"infogain_weight": -1.0}, "infogain_weight: must be at least 0"),
            ({"infogain_bands": "seen"}, "infogain_bands: must be one of all, unseen"),
            ({"seed": 2**64}, "seed: must be in 0..2"),
            ({"net": {"kernel_size": -1}}, "net.kernel_size: must be odd and at least 1")):
        with pytest.raises(ConfigError, match=re.escape(f"c.yaml: {message}")):
            config_from_dict(data, "c.yaml")
    with pytest.raises(RfdanError, match="block: must be at most the episode's 24 steps, got 25"):
        learner(block=25)  # TINY's episodes are 24 steps


def test_the_network_block_is_read_nested_or_flat_and_refused_when_written_twice(tmp_path):
    from rfdan.dan.config import NetSize, TrainConfig
    nested, flat, both = (tmp_path / f"{n}.yaml" for n in ("nested", "flat", "both"))
    nested.write_text("agent: dense-shared\nnet: {channels: 81, layers: 3}\n")
    flat.write_text("agent: dense-shared\nchannels: 81\nlayers: 3\n")  # as before 2026-12-24
    both.write_text("net: {channels: 8}\nchannels: 16\n")
    assert load_config(nested) == load_config(flat)
    assert load_config(nested).net == load_config("dense-shared").net  # the preset, nested now
    assert load_config(nested).net == NetSize(channels=81, layers=3)
    with pytest.raises(ConfigError, match=f"{both}: channels: written twice, as net.channels"):
        load_config(both)
    with pytest.raises(ConfigError, match="net.kernel_size: must be odd and at least 1, got 4"):
        config_from_dict({"net": {"kernel_size": 4}}, "c.yaml")
    with pytest.raises(ConfigError, match="net.layer: unknown key"):
        config_from_dict({"net": {"layer": 4}}, "c.yaml")
    config = TrainConfig().replace(channels=8, layers=1)  # overrides may stay flat
    assert config.net == NetSize(channels=8, layers=1) and config.to_dict()["net"]["channels"] == 8
    old = {k: v for k, v in config.to_dict().items() if k != "net"} | {"channels": 8, "layers": 1}
    assert TrainConfig.from_saved(old) == TrainConfig.from_saved(config.to_dict()) == config
    assert TrainConfig(**config.to_dict()) == config  # a saved config.yaml's train block


def test_cli_train_eval_and_bad_checkpoints(run_cli, tmp_path):
    spec = tmp_path / "tiny.yaml"
    spec.write_text("\n".join(f"{k}: {v}" for k, v in TINY.items()) + "\n")
    cfg = tmp_path / "quick.yaml"
    cfg.write_text("\n".join(f"{k}: {v}" for k, v in QUICK.items()) + "\n")
    out = tmp_path / "run"
    res = run_cli("train", "--spec", spec, "--config", cfg, "--episodes", "32", "--out", out)
    assert res.code == 0, res.err
    assert "trained 32 episodes" in res.out
    res = run_cli("eval", "--controller", out / "model.pt", "--spec", spec, "--episodes", "5")
    assert res.code == 0 and "cumulative IoU over the episode" in res.out
    png = tmp_path / "dan.png"
    res = run_cli("show", "--controller", out / "model.pt", "--spec", spec, "--out", png)
    assert res.code == 0 and "Q's next choices" in res.out and png.stat().st_size > 1000
    res = run_cli("train", "--spec", spec, "--config", cfg, "--out", out)
    assert res.code == 2 and "already holds a run" in res.err
    res = run_cli("eval", "--controller", out / "model.pt", "--spec", "A")
    assert res.code == 2 and "model was built for 8" in res.err
    missing = tmp_path / "nope.pt"
    corrupt = tmp_path / "corrupt.pt"
    corrupt.write_bytes(b"not a checkpoint")
    for path, message in ((missing, "no such model"), (corrupt, "not a readable rfdan model")):
        res = run_cli("eval", "--controller", path)
        assert res.code == 2 and message in res.err and len(res.err.strip().splitlines()) == 1
    res = run_cli("train", "--config", tmp_path / "none.yaml")
    assert res.code == 2 and "no such config file" in res.err


@pytest.mark.slow
@pytest.mark.parametrize("q_targets", ["taken", "all"])
def test_learns_a_tiny_spec(tmp_path, q_targets):
    """One fixed pair in 8 bands: the trained agent must clearly beat scan, in the median
    of 3 seeds (one seed is luck: 0.506 for seed 0 of the sequence engine), by each Q
    rule (the paper's, the default, and rfdan's all-action targets)."""
    spec = spec_from_dict(TINY)
    scores = []
    for seed in (0, 1, 2):
        config = TrainConfig().replace(q_targets=q_targets, episodes=3000, batch_episodes=16,
                                       learn_batch=16, channels=16, layers=1, eval_every=1000,
                                       eval_episodes=50, epsilon_decay_episodes=1000,
                                       threads=1, seed=seed)
        train(spec, config, tmp_path / f"run{seed}")
        agent = load_agent(tmp_path / f"run{seed}" / "model.pt")
        scores.append(evaluate(agent, spec, episodes=200, seed=0).cumulative_iou)
    scan = evaluate(make_controller("scan"), spec, episodes=200, seed=0)
    # measured (2026-12-25, learn_batch 16): seeds 0 / 1 / 2 taken 0.678 / 0.763 / 0.713,
    # all 0.733 / 0.666 / 0.703, against scan's 0.324, 24-27 s a seed beside a busy core
    # (learn_batch 32 until then: taken 0.748 / 0.599 / 0.763, all 0.672 / 0.733 / 0.682,
    # 31-39 s a seed)
    assert np.median(scores) > scan.cumulative_iou + 0.2, (scores, scan.cumulative_iou)


def test_set_changes_one_setting_checked_as_in_a_file():
    from rfdan.dan.config import resolve_train_config
    config = resolve_train_config(None, None, None, settings=(
        "lr=1e-4", "net.channels=8", "soft_reward=false", "q_targets=all", "layers=1"))
    assert (config.lr, config.net.channels, config.net.layers, config.soft_reward,
            config.q_targets) == (1e-4, 8, 1, False, "all")
    assert resolve_train_config(None, None, None).lr == 0.005  # untouched without --set
    # --set episodes wins over --budget long, as --episodes does
    assert resolve_train_config(None, None, None, "long", settings=("episodes=64",)).episodes == 64
    for settings, message in (
            (("lr=2",), "--set: lr: must be in (0, 1], got 2.0"),
            (("lr=fast",), "--set: lr: must be float, got 'fast'"),
            (("colour=red",), "--set: colour: unknown key"),
            (("net.colour=1",), "--set: net.colour: unknown key"),
            (("lr",), "--set: 'lr': must be KEY=VALUE"),
            (("=3",), "--set: '=3': must be KEY=VALUE"),
            (("lr=",), "--set: lr: needs one value"),
            (("lr=[1, 2]",), "--set: lr: needs one value"),
            (("lr=[1",), "--set: lr: '[1' is not a value"),
            (("lr=0.1", "lr=0.2"), "--set: lr: set twice"),
            (("channels=4", "net.channels=8"), "--set: net.channels: set twice"),
            (("net.kernel_size=4",), "--set: net.kernel_size: must be odd")):
        with pytest.raises(ConfigError, match=re.escape(message)):
            resolve_train_config(None, None, None, settings=settings)
    with pytest.raises(ConfigError, match=re.escape("--set: seed: also given as --seed")):
        resolve_train_config(None, None, None, seed=3, settings=("seed=4",))


def test_train_set_on_the_command_line(tmp_path, run_cli):
    result = run_cli("train", "--spec", "A", "--set", "lr=2", "--out", tmp_path / "r")
    assert result.code == 2 and result.err.count("\n") == 1
    assert "rfdan train: error: --set: lr: must be in (0, 1], got 2.0" in result.err
    assert not (tmp_path / "r").exists()
    result = run_cli("train", "--spec", "A", "--set", "lr=0.1", "--resume", "--out", tmp_path)
    assert result.code == 2 and "--set: a resumed run keeps the config it saved" in result.err
