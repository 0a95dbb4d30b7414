"""Nothing a user does loses work or shows a traceback (issue: fidelity, section 5), and
controllers see only what a receiver sees (section 4), and the core loads without torch."""
from __future__ import annotations

import os
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from rfdan.atomic import atomic_write_json, atomic_write_text
from rfdan.control.controllers import Controller
from rfdan.errors import RfdanError
from rfdan.control.evaluate import evaluate
from rfdan.registry import make_controller
from rfdan.world.spec import Geometry
from rfdan.world.spec_file import load_spec, spec_from_dict
from rfdan.world.streams import VALIDATION_TAG
from tiny import QUICK, TINY

RFDAN = [sys.executable, "-m", "rfdan.cli"]


def one_line_exit_2(res, message):
    assert res.code == 2, res.err
    assert message in res.err and len(res.err.strip().splitlines()) == 1, res.err
    assert "Traceback" not in res.err


# -- 4. controllers see what a receiver sees ------------------------------------------------
class Spy(Controller):
    name = "spy"

    def reset(self, geometry, n, rng):
        super().reset(geometry, n, rng)
        self.told = geometry

    def act(self, t):
        return np.zeros(self.n, np.int64)

    def observe(self, t, actions, sampled, observed):
        return np.zeros((self.n, self.geometry.bands), np.float32)


def test_a_controller_is_told_only_the_geometry():
    spy = Spy()
    b1 = load_spec("B1")
    evaluate(spy, b1, episodes=3, seed=0)
    assert spy.told == Geometry(bands=20, steps=100, receiver_bands=1, n_classes=0)
    for key in ("period", "duty_cycle", "number", "width", "start", "name", "source"):
        assert not hasattr(spy.told, key)
    assert not any(isinstance(v, type(b1)) for v in vars(spy).values())
    # The estimating controllers bring their own assumed spec, and must be given one.
    with pytest.raises(RfdanError, match="needs the spec it assumes"):
        make_controller("expert")
    expert = make_controller("expert", load_spec("A"))
    evaluate(expert, b1, episodes=2, seed=0)
    assert expert.assume_spec.name == "A"


def test_the_core_imports_without_torch():
    code = ("import sys, rfdan.world.spec, rfdan.world.sim, rfdan.world.metrics, rfdan.control.controllers, "
            "rfdan.control.rollout, rfdan.control.evaluate, rfdan.registry, rfdan.world.pool, rfdan.control.expert; "
            "sys.exit('torch' in sys.modules)")
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0


def test_a_misspelled_backend_is_refused_everywhere():
    from rfdan.control.elimination import EliminationEstimator
    from rfdan.world.sim import sample_episodes
    for name in ("A", "nonstationary", "multiclass"):
        with pytest.raises(ValueError, match="backend must be"):
            sample_episodes(load_spec(name), 2, np.random.default_rng(0), backend="numpyy")
    with pytest.raises(ValueError, match="backend must be"):
        EliminationEstimator(load_spec("A"), "Numba")


# -- 5. one line and exit 2 -------------------------------------------------------------------
@pytest.mark.parametrize("command", [["eval"], ["show"], ["train", "--episodes", "16"]])
def test_negative_seed(run_cli, command):
    one_line_exit_2(run_cli(*command, "--seed", "-1"), "-1 is not in the range x>=0")


def test_a_spec_file_that_is_not_utf8(run_cli, tmp_path):
    bad = tmp_path / "latin1.yaml"
    bad.write_bytes("name: caf\xe9\nnumber: 1\n".encode("latin-1"))
    for command in (["eval", "--spec", bad], ["spec", "check", bad], ["train", "--spec", bad]):
        one_line_exit_2(run_cli(*command), f"{bad}: not a UTF-8 text file")


def yaml_files(tmp_path):
    """One file of each kind rfdan reads as YAML: spec, pool, episode set, training config."""
    from rfdan.world.episode_set import store_spec_episodes
    store_spec_episodes(tmp_path / "s.sqlite", "lab-A", load_spec("A"), 4, seed=0)
    return {"spec": (load_spec("A").to_yaml(), "eval", "--spec"),
            "pool": ("pool:\n  - {spec: A, weight: 0.5}\n  - {spec: B1, weight: 0.5}\n",
                     "eval", "--spec"),
            "set": ("episodes:\n  store: s.sqlite\n  collections: [lab-A]\n  spec: A\n",
                    "eval", "--spec"),
            "config": ("agent: convlstm\nreward: in_iou\n", "train", "--config")}


@pytest.mark.parametrize("kind", ["spec", "pool", "set", "config"])
def test_every_yaml_file_refuses_a_key_written_twice_and_non_utf8(run_cli, tmp_path, kind):
    text, command, option = yaml_files(tmp_path)[kind]
    good = tmp_path / f"{kind}.yaml"
    good.write_text(text)
    def extra(out):
        return ["--episodes", "1", "--out", tmp_path / out] if command == "train" else [
            "--episodes", "2"]
    assert run_cli(command, option, good, *extra("run")).code == 0  # the file itself is good
    first = text.splitlines()[0]
    twice = tmp_path / f"{kind}-twice.yaml"
    twice.write_text(text + (first if ":" in first.split()[0] else first + ": 1") + "\n")
    one_line_exit_2(run_cli(command, option, twice, *extra("never")),
                    f"{twice}: duplicated key at line")
    latin = tmp_path / f"{kind}-latin1.yaml"
    latin.write_bytes(("# caf\xe9\n" + text).encode("latin-1"))
    one_line_exit_2(run_cli(command, option, latin, *extra("never")),
                    f"{latin}: not a UTF-8 text file")
    assert not (tmp_path / "never").exists()


def test_a_key_written_twice_inside_a_nested_mapping_is_refused(tmp_path):
    from rfdan.shipped import parse_yaml
    path = tmp_path / "nested.yaml"
    path.write_text("pool:\n  - {spec: A, weight: 0.5, weight: 0.3}\n")
    with pytest.raises(RfdanError, match=r"line 2, column 28: key 'weight' is written twice"):
        parse_yaml(path)
    path.write_text("a: {b: 1}\nc: [1, 1]\n")  # equal values in a list are not keys
    assert parse_yaml(path) == {"a": {"b": 1}, "c": [1, 1]}


def test_unwritable_outputs_are_refused_before_the_work(run_cli, tmp_path):
    afile = tmp_path / "file.txt"
    afile.write_text("x")
    one_line_exit_2(run_cli("eval", "--json", afile / "out.json"), "is not a folder")
    one_line_exit_2(run_cli("eval", "--json", tmp_path), "is a directory")
    one_line_exit_2(run_cli("show", "--out", tmp_path / "x.jpg"), "must end in .png")
    res = run_cli("show", "--out", tmp_path / "new" / "folder" / "x.png")  # made, like --json
    assert res.code == 0 and (tmp_path / "new" / "folder" / "x.png").read_bytes()[:4] == b"\x89PNG"


def test_spec_check_takes_a_pool(run_cli, tmp_path):
    pool = tmp_path / "pool.yaml"
    pool.write_text(yaml.safe_dump({"pool": [{"spec": "A", "weight": 0.3},
                                             {"spec": "F1", "weight": 0.7}]}))
    res = run_cli("spec", "check", pool, "B1")
    assert res.code == 0 and "pool pool: 2 specs" in res.out and "spec B1" in res.out


def test_feedback_estimate_does_not_overwrite(run_cli, tmp_path):
    out = tmp_path / "est.yaml"
    out.write_text("mine\n")
    args = ["feedback", "estimate", "--controller", "scan", "--field", "F1", "--episodes",
            "3", "--out", out]
    one_line_exit_2(run_cli(*args), "exists; pass --force")
    assert out.read_text() == "mine\n"
    assert run_cli(*args, "--force").code == 0 and "number" in out.read_text()


def test_interrupts_inside_numba_are_one_line():
    from rfdan.cli import _interrupted
    try:
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt:
            raise RuntimeError("Failed in nopython mode pipeline")  # what numba wraps it in
    except RuntimeError as exc:
        assert _interrupted(exc)
    assert not _interrupted(RuntimeError("a bug"))


# -- 5. files ------------------------------------------------------------------------------------
def test_written_files_follow_the_umask(tmp_path):
    old = os.umask(0o027)
    try:
        atomic_write_text(tmp_path / "a.txt", "x")
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "a.txt").stat().st_mode) == 0o640
    (tmp_path / "a.txt").chmod(0o604)
    atomic_write_text(tmp_path / "a.txt", "y")  # a replaced file keeps its mode
    assert stat.S_IMODE((tmp_path / "a.txt").stat().st_mode) == 0o604


def test_devices_and_pipes_are_written_through_and_links_to_files_replaced(tmp_path):
    atomic_write_json("/dev/null", {"a": 1})
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode)  # still the device
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    reader = subprocess.Popen(["cat", str(fifo)], stdout=subprocess.PIPE)
    atomic_write_text(fifo, "through the pipe")
    assert reader.communicate(timeout=10)[0] == b"through the pipe"
    assert stat.S_ISFIFO(fifo.stat().st_mode)
    target = tmp_path / "target.json"
    target.write_text("old")
    link = tmp_path / "link.json"
    link.symlink_to(target)
    atomic_write_json(link, {"b": 2})  # a link to a file: the link replaced, never followed
    assert not link.is_symlink() and '"b": 2' in link.read_text()
    assert target.read_text() == "old"
    stdout = tmp_path / "stdout"  # a link to a device (/dev/stdout): written through
    stdout.symlink_to("/dev/null")
    atomic_write_json(stdout, {"c": 3})
    assert stdout.is_symlink()


def test_a_pool_of_multiclass_specs_is_scored_class_aware(tmp_path):
    from rfdan.dan.agent import load_agent
    from rfdan.dan.config import TrainConfig
    from rfdan.world.pool import make_pool
    from rfdan.dan.train import train
    multi = load_spec("multiclass")
    other = spec_from_dict({**multi.to_dict(), "name": "other", "number": 1})
    pool = make_pool([multi, other], [0.5, 0.5], "multi-pool")
    r = evaluate(make_controller("scan"), pool, episodes=6, seed=0)
    assert "class_cumulative_iou" in r.extra
    config = TrainConfig().replace(**{**QUICK, "episodes": 16, "counterfactual_actions": 4,
                                      "q_targets": "all"})
    summary = train(pool, config, tmp_path / "run")
    final = evaluate(load_agent(tmp_path / "run" / "model.pt"), pool,
                     episodes=config.eval_episodes, seed=VALIDATION_TAG + config.seed)
    assert round(final.cumulative_iou, 6) == summary["eval_cumulative_iou"]
    assert "class_cumulative_iou" in final.extra
    wide = spec_from_dict({**load_spec("A").to_dict(), "bands": 100, "receiver_bands": 5})
    with pytest.raises(RfdanError, match="n_classes"):
        make_pool([multi, wide], [1, 1], "mixed")


# -- 5. training runs ------------------------------------------------------------------------
def tiny_files(tmp_path: Path, **changes) -> tuple[Path, Path]:
    spec, config = tmp_path / "tiny.yaml", tmp_path / "quick.yaml"
    spec.write_text(yaml.safe_dump(TINY))
    config.write_text(yaml.safe_dump({**QUICK, **changes}))
    return spec, config


def test_episodes_are_exact_and_resume_refuses_conflicts(run_cli, tmp_path):
    spec, config = tiny_files(tmp_path)
    out = tmp_path / "run"
    res = run_cli("train", "--spec", spec, "--config", config, "--episodes", "40", "--out", out)
    assert res.code == 0 and "trained 40 episodes" in res.out
    saved = yaml.safe_load((out / "config.yaml").read_text())["train"]
    assert saved["episodes"] == 40
    assert (out / "metrics.csv").read_text().splitlines()[-1].split(",")[1] == "40"
    rule = {"all": "taken", "taken": "all"}[saved["q_targets"]]        # the other one
    engine = {"sequence": "step", "step": "sequence"}[saved["engine"]]
    for option, value in (("--seed", "3"), ("--agent", "infomax"), ("--spec", "A"),
                          ("--q-targets", rule), ("--engine", engine)):
        one_line_exit_2(run_cli("train", "--resume", "--out", out, option, value),
                        "--resume continues it with its own")
    one_line_exit_2(run_cli("train", "--resume"), "--resume: needs --out")
    # The Q rule and the engine are options of a new run, saved with it.
    res = run_cli("train", "--spec", spec, "--config", config, "--episodes", "16",
                  "--q-targets", rule, "--engine", engine, "--out", tmp_path / "other")
    assert res.code == 0, res.err
    other = yaml.safe_load((tmp_path / "other" / "config.yaml").read_text())["train"]
    assert (other["q_targets"], other["engine"]) == (rule, engine)
    one_line_exit_2(run_cli("train", "--spec", spec, "--q-targets", "some"), "--q-targets")


def test_a_second_run_on_the_same_out_refuses(tmp_path):
    from rfdan.dan.config import TrainConfig
    from rfdan.dan.rundir import RunDirectory
    from rfdan.dan.train import train
    held = RunDirectory(tmp_path / "run")
    held.claim()
    try:
        with pytest.raises(RfdanError, match="in use by another rfdan train"):
            train(spec_from_dict(TINY), TrainConfig().replace(**QUICK), tmp_path / "run")
    finally:
        held.release()


def _start(args: list, cwd: Path) -> subprocess.Popen:
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    return subprocess.Popen(RFDAN + [str(a) for a in args], cwd=cwd, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_for(path: Path, proc: subprocess.Popen, seconds: float = 60) -> None:
    deadline = time.monotonic() + seconds
    while not path.exists():
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline
        time.sleep(0.02)


@pytest.mark.slow
def test_sigterm_saves_a_resumable_checkpoint(tmp_path):
    spec, config = tiny_files(tmp_path, episodes=320, eval_every=5)
    args = ["train", "--spec", spec, "--config", config]
    whole = _start(args + ["--out", tmp_path / "whole"], tmp_path)
    assert whole.wait(120) == 0
    cut = _start(args + ["--out", tmp_path / "cut"], tmp_path)
    metrics = tmp_path / "cut" / "metrics.csv"
    _wait_for(metrics, cut)
    while len(metrics.read_text().splitlines()) < 6:  # in the loop: 5 of 20 iterations
        assert cut.poll() is None
        time.sleep(0.02)
    cut.send_signal(signal.SIGTERM)
    out, err = cut.communicate(timeout=60)
    assert cut.returncode == 130, err
    last = err.strip().splitlines()[-1]  # the lines before it are the progress log
    assert last.startswith("rfdan train: interrupted after") and "saved a resumable" in last
    resumed = _start(["train", "--resume", "--out", tmp_path / "cut"], tmp_path)
    assert resumed.wait(120) == 0, resumed.communicate()
    from tiny import assert_same_run
    assert_same_run(tmp_path / "whole", tmp_path / "cut")


@pytest.mark.slow
def test_sigkill_at_random_moments_then_resume(tmp_path):
    """Killed at three moments drawn from a seeded generator, the run resumes each time
    with no corrupt file, and ends with the uninterrupted run's files."""
    from tiny import assert_same_run
    spec, config = tiny_files(tmp_path, episodes=192, eval_every=2)
    args = ["train", "--spec", spec, "--config", config]
    assert _start(args + ["--out", tmp_path / "whole"], tmp_path).wait(120) == 0
    rng = np.random.default_rng(11)
    run = tmp_path / "killed"
    proc = _start(args + ["--out", run], tmp_path)
    for delay in rng.uniform(0.0, 1.5, size=3):
        _wait_for(run / "checkpoint.pt", proc)
        time.sleep(delay)
        if proc.poll() is not None:
            break
        proc.kill()
        proc.wait()
        proc = _start(["train", "--resume", "--out", run], tmp_path)
    assert proc.wait(120) == 0, proc.communicate()
    assert_same_run(tmp_path / "whole", run)
