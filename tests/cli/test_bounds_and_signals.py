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


def _terminated(args: list[str], after: float, cwd: Path,
                started: Path | None = None) -> subprocess.CompletedProcess:
    """SIGTERM ``after`` seconds (once ``started`` exists, where given: a fresh clone
    compiles its kernels first, for longer than a fixed wait)."""
    process = subprocess.Popen([*RFDAN, *args], cwd=cwd, stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 300
    while started is not None and not started.exists() and time.monotonic() < deadline \
            and process.poll() is None:
        time.sleep(0.1)
    time.sleep(after)
    process.send_signal(signal.SIGTERM)
    out, err = process.communicate(timeout=180)
    return subprocess.CompletedProcess(args, process.returncode, out, err)


@pytest.mark.slow
def test_sigterm_to_a_training_run_of_endless_gradient_steps(tmp_path):
    spec = write(tmp_path / "tiny.yaml", TINY)
    config = write(tmp_path / "c.yaml", {**QUICK, "updates_per_iteration": 10 ** 9})
    # The loop has begun once the run's first checkpoint is written (before iteration 1).
    done = _terminated(["train", "--spec", str(spec), "--config", str(config), "--out",
                        str(tmp_path / "run")], 2, tmp_path, tmp_path / "run" / "checkpoint.pt")
    assert done.returncode == 130, done.stderr
    last = done.stderr.strip().splitlines()[-1]
    assert "gradient steps (1,000,000,000 an iteration)" in last and "resumes" in last


@pytest.mark.slow
@pytest.mark.parametrize("args", [
    ["eval", "--controller", "scan", "--episodes", "100000000"],
    ["store", "sample", "s.sqlite", "c", "--episodes", "1000000"],
])
def test_sigterm_to_any_command_is_one_line_and_exit_130(tmp_path, args):
    done = _terminated(args, 6, tmp_path)
    assert done.returncode == 130, done.stderr
    lines = done.stderr.strip().splitlines()
    # One line: the command unwound (or, had the exception been swallowed, the backstop).
    command = " ".join(args[:2] if args[0] == "store" else args[:1])
    assert len(lines) == 1 and lines[0].startswith(f"rfdan {command}: interrupted by SIGTERM")
    if (tmp_path / "s.sqlite").exists():  # the store's one transaction, undone
        from rfdan.world.store import EpisodeStore
        with EpisodeStore(tmp_path / "s.sqlite", readonly=True) as store:
            assert store.count() == 0


@pytest.mark.slow
def test_sigterm_to_record_leaves_no_staging_folder(tmp_path):
    pytest.importorskip("minari")
    done = _terminated(["record", "rfdan/A-scan-v0", "--controller", "scan", "--episodes",
                        "20000", "--root", "datasets"], 8, tmp_path)
    assert done.returncode == 130, done.stderr
    assert not [p for p in tmp_path.rglob(".rfdan-minari-*")]


def test_a_swallowed_sigterm_still_ends_the_command(tmp_path):
    # The backstop (rfdan/stop.py): a process whose Terminated was caught ends anyway.
    script = tmp_path / "swallow.py"
    script.write_text(
        "import os, signal, time\n"
        "from rfdan.stop import terminate_raises\n"
        "with terminate_raises(1.0, 'rfdan x: ended by the backstop'):\n"
        "    try:\n"
        "        os.kill(os.getpid(), signal.SIGTERM)\n"
        "        time.sleep(5)\n"
        "    except BaseException:\n"
        "        pass  # swallowed, as a finalizer or a compiler might\n"
        "    time.sleep(30)\n")
    started = time.perf_counter()
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == 130 and done.stderr.strip() == "rfdan x: ended by the backstop"
    assert time.perf_counter() - started < 20
