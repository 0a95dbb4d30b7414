"""rfdan's log (rfdan/log.py): the library reports through logging; the CLI maps -q / -v."""
from __future__ import annotations

import ast
import logging
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[2] / "rfdan"


def test_no_print_in_library_code():
    offenders = []
    for path in PACKAGE.rglob("*.py"):
        if "cli" in path.relative_to(PACKAGE).parts:
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Name) and node.id == "print":
                offenders.append(f"{path.relative_to(PACKAGE)}:{node.lineno}")
    assert not offenders, offenders


def train_twice(run_cli, tmp_path, *flags):
    return run_cli(*flags, "reconstruct", "train", "--iterations", "2", "--channels", "4",
                   "--out", tmp_path / f"r{len(flags)}{''.join(flags)}")


def test_the_cli_keeps_todays_lines_and_q_silences_them(run_cli, tmp_path):
    r = train_twice(run_cli, tmp_path)
    assert r.code == 0, r.err
    assert "iteration 2/2: loss" in r.err                      # INFO: the line as before
    r = train_twice(run_cli, tmp_path, "-q")
    assert r.code == 0 and r.err == "" and r.out.strip().endswith("reconstructor.pt")
    r = run_cli("-q", "reconstruct", "train", "--iterations", "0", "--out", tmp_path / "x")
    assert r.code == 2 and "--iterations" in r.err             # errors still say what is wrong


def test_a_python_user_can_redirect_and_silence_the_library(tmp_path):
    from rfdan.fieldstate.reconstructor import ReconConfig
    from rfdan.fieldstate.train_reconstructor import train_reconstructor
    from rfdan.registry import make_controllers
    records: list[logging.LogRecord] = []

    class Keep(logging.Handler):
        def emit(self, record):
            records.append(record)

    rfdan_log, keep = logging.getLogger("rfdan"), Keep()
    level = rfdan_log.level
    rfdan_log.addHandler(keep)
    try:
        config = ReconConfig(iterations=2, channels=4)
        rfdan_log.setLevel(logging.INFO)
        train_reconstructor(config, tmp_path / "a", lambda g: make_controllers(config.looks, g, "looks"))
        assert [r.name for r in records] == ["rfdan.fieldstate"]
        assert records[0].getMessage().startswith("iteration 2/2: loss")
        records.clear()
        rfdan_log.setLevel(logging.WARNING)                    # silenced
        train_reconstructor(config, tmp_path / "b", lambda g: make_controllers(config.looks, g, "looks"))
        assert records == []
    finally:
        rfdan_log.removeHandler(keep)
        rfdan_log.setLevel(level)


@pytest.mark.parametrize("flags, level", [((), logging.INFO), (("-q",), logging.WARNING),
                                          (("-qq",), logging.ERROR), (("-v",), logging.DEBUG)])
def test_q_and_v_set_the_level_for_this_process_and_its_workers(run_cli, flags, level):
    import os
    r = run_cli(*flags, "spec", "check", "A")
    assert r.code == 0, r.err
    assert logging.getLogger("rfdan").level == level
    assert os.environ["RFDAN_LOG_LEVEL"] == logging.getLevelName(level)


def test_train_validation_lines_follow_q_and_v_adds_the_config(run_cli, tmp_path):
    tiny = ("--set", "episodes=8", "--set", "batch_episodes=4", "--set", "learn_batch=4",
            "--set", "eval_every=1", "--set", "eval_episodes=2", "--set", "net.channels=4")
    r = run_cli("train", "--spec", "A", *tiny, "--out", tmp_path / "a")
    assert r.code == 0, r.err
    assert "episodes 4: eval cumulative IoU" in r.err and "config (beside" not in r.err
    r = run_cli("-q", "train", "--spec", "A", *tiny, "--out", tmp_path / "b")
    assert r.code == 0 and r.err == "", r.err
    assert r.out.startswith("trained 8 episodes")
    r = run_cli("-v", "train", "--spec", "A", *tiny, "--out", tmp_path / "c")
    assert r.code == 0, r.err
    assert "config (beside the defaults): {'episodes': 8, 'batch_episodes': 4" in r.err
    assert "'net': {'channels': 4," in r.err
