"""``rfdan reproduce`` and the experiment commands on the grid runner, both backends."""
from __future__ import annotations

import json
import time

import pytest

TABLES = ["table2", "table3", "table4", "figure6", "feedback/estimate", "feedback/retrain",
          "feedback/bootstrap"]


def without_times(value):
    """A results tree without its wall-clock fields, which no two runs share."""
    if isinstance(value, dict):
        return {k: without_times(v) for k, v in value.items() if k not in ("wall_s", "cpu_s")}
    if isinstance(value, list):
        return [without_times(v) for v in value]
    return value


def rows(out, table):
    return without_times(json.loads((out / table / "results.json").read_text())["rows"])


@pytest.mark.slow
def test_reproduce_quick_in_this_process_and_on_a_local_cluster_agree(run_cli, tmp_path):
    # --jobs 1 runs the cells in this process: the suite's other worker keeps the second
    # core (a local pool of two is tested on Table 2 in tests/cli/test_hostile.py).
    local, cluster = tmp_path / "local", tmp_path / "cluster"
    r = run_cli("reproduce", "all", "--budget", "quick", "--jobs", "1", "--out", local)
    assert r.code == 0, r.err
    report = (local / "report.md").read_text()
    for heading in ("## Table 2", "## Table 3", "## Table 4", "## Figure 6", "(Figure 7a)",
                    "(Figure 7b)", "## Bootstrapping (Figure 8)"):
        assert heading in report
    assert "| 0.75 / 0.39 / 0.52 |" in report and "| 0.35 |" in report  # the paper's beside ours
    for png in ("figure6/figure6a.png", "figure6/figure6b.png", "feedback/estimate/curves.png"):
        assert f"]({png})" in report and (local / png).stat().st_size > 1000
    everything = json.loads((local / "results.json").read_text())
    assert sorted(everything["results"]) == sorted(TABLES)
    table3 = (local / "table3" / "table.md").read_text()  # every row of both Q rules
    assert table3.startswith("# Table 3")
    for row in ("ConvLSTM-DAN w/ db_iou", "InfoMax-DAN", "scan", "expert",
                "| Predictive-DAN | taken-action DQN (paper's rule) |",
                "| Predictive-DAN | all-action (rfdan's) |", "| InfoMax-DAN | supervised (no RL) |"):
        assert row in table3, row

    # Two targets on the cluster keep the suite short: a table of trained cells and a
    # figure of hand-coded ones (no staged table runs on a cluster in the suite; the
    # grid's own cluster runs are in tests/grid/test_runner.py).
    r = run_cli("reproduce", "table2", "fig6", "--budget", "quick", "--backend", "dask",
                "--jobs", "2", "--out", cluster)
    assert r.code == 0, r.err
    assert "dask, 2 at a time" in r.err
    for table in ("table2", "figure6"):  # same seeds, same numbers, either backend
        assert rows(cluster, table) == rows(local, table), table

    r = run_cli("reproduce", "table3", "--budget", "quick", "--out", local)
    assert r.code == 0 and "cells to run" not in r.err  # every cell read back
    assert not any(line.lstrip().startswith("train ") for line in r.err.splitlines())


def test_reproduce_refusals_are_one_line(run_cli, tmp_path):
    cases = [(("reproduce", "figure9"), "unknown target 'figure9'"),
             (("reproduce", "table2", "--budget", "huge"), "Invalid value for '--budget': 'huge' is not one of"),
             (("reproduce", "table2", "--address", "tcp://127.0.0.1:1"),
              "--address: only with --backend dask"),
             (("table", "3", "--jobs", "0"), "Invalid value for '--jobs'"),
             (("table", "4", "--wait-for-workers", "0"), "Invalid value for '--wait-for-workers'"),
             (("reproduce", "table2", "--wait-for-workers", "nan"),
              "--wait-for-workers: must be a positive number of seconds, got nan"),
             (("feedback", "experiment", "all", "--backend", "slurm"),
              "Invalid value for '--backend'")]
    for args, message in cases:
        r = run_cli(*args, "--out", tmp_path / "never")
        assert r.code == 2 and message in r.err and len(r.err.strip().splitlines()) == 1, (args, r.err)
    assert not (tmp_path / "never").exists()


def test_the_cli_waits_30_s_for_a_scheduler_and_10_minutes_for_a_worker(tmp_path):
    # The refusals themselves are tested with short timeouts in tests/grid/test_runner.py.
    from rfdan.cli.options import make_grid
    grid = make_grid("dask", "tcp://127.0.0.1:1", None, 1)
    assert grid.settings.connect_timeout == 30 and grid.settings.wait_for_workers == 600
    assert make_grid("dask", None, None, 1, 3600).settings.wait_for_workers == 3600


@pytest.mark.slow
def test_ctrl_c_stops_the_grid_in_one_line_and_the_same_command_finishes_it(run_cli, tmp_path):
    import os
    import signal
    import subprocess
    import sys
    out = tmp_path / "t2"
    # Table 2's three cells on the pool: the shortest grid still running a second after its
    # first cell started (jobs == 1 runs them in this process: test_grid.py).
    args = ["table", "2", "--budget", "quick", "--jobs", "2", "--out", str(out)]
    # A terminal's Ctrl-C meets SIGINT's default handler; a suite started in the background
    # by a non-interactive shell inherits SIGINT ignored, which would make this test moot.
    p = subprocess.Popen([sys.executable, "-m", "rfdan.cli", *args], start_new_session=True,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    while not (out / "runs").exists() and p.poll() is None:
        time.sleep(0.05)
    time.sleep(0.5)  # a cell under way (its run folder is made as it starts)
    os.killpg(p.pid, signal.SIGINT)  # what Ctrl-C does: the command and its workers
    _, err = p.communicate(timeout=60)
    last = err.strip().splitlines()[-1]
    assert p.returncode == 130 and last.startswith("rfdan table 2: grid: stopped by Ctrl-C "
                                                   "after 0 of 3 cells; its workers were stopped")
    assert "Traceback" not in err  # the idle worker ignored Ctrl-C; the client stopped it
    assert not (out / "table.md").exists()
    r = run_cli(*args)
    assert r.code == 0 and "| Shared Conv. |" in r.out


def test_a_cell_stopped_inside_its_first_save_trains_afresh(tmp_path):
    # The race of the Ctrl-C test above: model.pt written, checkpoint.pt not yet.
    from rfdan.dan.config import NetSize, TrainConfig
    from rfdan.experiments.workspace import Workspace
    from rfdan.world.spec_file import load_spec
    config = TrainConfig(episodes=32, batch_episodes=16, learn_batch=8, eval_every=1,
                         eval_episodes=4, net=NetSize(channels=4, layers=1))
    ws = Workspace(tmp_path / "w", 1, log=lambda line: None)
    out = tmp_path / "w" / "runs" / "cell"
    out.mkdir(parents=True)
    (out / "model.pt").write_bytes(b"half a save")
    assert ws.train("cell", load_spec("A"), config) == out / "best.pt"
    assert (out / "done.json").is_file() and (out / "checkpoint.pt").is_file()
