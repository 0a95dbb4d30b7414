"""Bounds checked before the work starts, and one signal policy (issue 51, classes 3 and 6).

A setting whose size cannot fit is refused in one line before anything is allocated (a
network of 10^12 layers, an evaluation of 10^12 episodes, an episode of 3 x 10^8 steps);
a stop is honoured between gradient steps, not only between iterations; SIGTERM to any
command ends it in one line with exit code 130, its half-done work undone."""
from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from tiny import QUICK, TINY, learner

RFDAN = [sys.executable, "-m", "rfdan.cli"]


def one_line(res, message: str) -> None:
    assert res.code == 2, (res.code, res.err)
    assert message in res.err and len(res.err.strip().splitlines()) == 1, res.err


def write(path: Path, data) -> Path:
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize("setting", [{"layers": 10 ** 12}, {"channels": 10 ** 12},
                                     {"eval_episodes": 10 ** 12}])
def test_a_network_or_validation_that_cannot_fit_is_refused_at_once(run_cli, tmp_path, setting):
    spec = write(tmp_path / "tiny.yaml", TINY)
    config = write(tmp_path / "c.yaml", {**QUICK, **setting})
    started = time.perf_counter()
    one_line(run_cli("train", "--spec", spec, "--config", config, "--out", tmp_path / "run"),
             "would need")
    assert time.perf_counter() - started < 30  # the meta build of 10^12 layers never ended


def test_reconstructor_channels_are_sized_before_its_folder_is_made(run_cli, tmp_path):
    one_line(run_cli("reconstruct", "train", "--channels", 10 ** 9, "--out", tmp_path / "r"),
             "the reconstructor (at least")
    assert not (tmp_path / "r").exists()


def test_an_evaluation_is_sized_before_its_first_episode(run_cli, tmp_path):
    one_line(run_cli("eval", "--controller", "scan", "--episodes", 10 ** 12),
             "--episodes: evaluating 1,000,000,000,000 episodes")
    huge = {**yaml.safe_load((Path(__file__).parents[2] / "specs" / "A.yaml").read_text()),
            "name": "huge", "steps": 10 ** 10}
    one_line(run_cli("eval", "--controller", "scan", "--episodes", 1, "--spec",
                     write(tmp_path / "huge.yaml", huge)), "would need")


def test_a_stop_is_honoured_between_gradient_steps():
    from rfdan.dan.learner import IterationAbandoned
    run = learner(updates_per_iteration=5)
    asked = []

    def abandon() -> bool:  # the third gradient step finds the stop
        asked.append(1)
        return len(asked) > 2
    run.abandon = abandon
    with pytest.raises(IterationAbandoned):
        run.iterate(run.next_batch(16))
    assert len(asked) == 3 and run.iteration == 0 and run.episodes == 0  # nothing counted


def test_a_stop_waits_its_grace_before_giving_an_iteration_up(monkeypatch):
    from rfdan.dan import train
    clock = [100.0]
    monkeypatch.setattr(train.time, "monotonic", lambda: clock[0])
    stopping = [False]
    abandon = train._abandon_after(10.0, lambda: stopping[0])
    assert not abandon()
    stopping[0] = True
    assert not abandon()  # the stop is first seen now
    clock[0] += 9.5
    assert not abandon()
    clock[0] += 1.0
    assert abandon()


def _terminated(args: list[str], after: float, cwd: Path) -> subprocess.CompletedProcess:
    process = subprocess.Popen([*RFDAN, *args], cwd=cwd, stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True)
    time.sleep(after)
    process.send_signal(signal.SIGTERM)
    out, err = process.communicate(timeout=120)
    return subprocess.CompletedProcess(args, process.returncode, out, err)


@pytest.mark.slow
def test_sigterm_to_a_training_run_of_endless_gradient_steps(tmp_path):
    spec = write(tmp_path / "tiny.yaml", TINY)
    config = write(tmp_path / "c.yaml", {**QUICK, "updates_per_iteration": 10 ** 9})
    started = time.perf_counter()
    done = _terminated(["train", "--spec", str(spec), "--config", str(config), "--out",
                        str(tmp_path / "run")], 8, tmp_path)
    assert done.returncode == 130, done.stderr
    assert time.perf_counter() - started < 60
    last = done.stderr.strip().splitlines()[-1]
    assert "gradient steps (1,000,000,000 an iteration)" in last and "resumes" in last


@pytest.mark.slow
@pytest.mark.parametrize("args", [
    ["eval", "--controller", "scan", "--episodes", "100000000"],
    ["store", "sample", "s.sqlite", "c", "--episodes", "3000000"],
])
def test_sigterm_to_any_command_is_one_line_and_exit_130(tmp_path, args):
    done = _terminated(args, 6, tmp_path)
    assert done.returncode == 130, done.stderr
    assert done.stderr.strip().splitlines() == [
        f"rfdan {' '.join(args[:2] if args[0] == 'store' else args[:1])}: interrupted by "
        "SIGTERM; what it had finished is kept, nothing half-written"]
    assert not list(tmp_path.glob("s.sqlite*"))  # the store's one transaction, undone


@pytest.mark.slow
def test_sigterm_to_record_leaves_no_staging_folder(tmp_path):
    pytest.importorskip("minari")
    done = _terminated(["record", "rfdan/A-scan-v0", "--controller", "scan", "--episodes",
                        "20000", "--root", "datasets"], 8, tmp_path)
    assert done.returncode == 130, done.stderr
    assert not [p for p in tmp_path.rglob(".rfdan-minari-*")]
