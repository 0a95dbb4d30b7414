"""A hostile-input pass (issue 33, item 7): what a careless or hostile user tries, kept as tests.

Each bad input is one line and exit code 2 (or, from Python, one RfdanError), and nothing
is written or lost: names that would become paths outside their folder, --out folders
holding someone else's files, non-finite or absurd settings, sizes that cannot fit,
YAML alias bombs, empty and damaged files, mismatched imports, unwritable places, the
env from Python, and SIGTERM to a grid.
"""
from __future__ import annotations

import io
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from rfdan.errors import RfdanError, brief
from tiny import QUICK, TINY

RFDAN = [sys.executable, "-m", "rfdan.cli"]
A = yaml.safe_load((Path(__file__).parents[2] / "specs" / "A.yaml").read_text())


def one_line(res, message: str) -> None:
    assert res.code == 2, (res.code, res.err)
    assert message in res.err and len(res.err.strip().splitlines()) == 1, res.err


def write(path: Path, data) -> Path:
    path.write_text(yaml.safe_dump(data) if not isinstance(data, str) else data)
    return path


# -- names that become paths -------------------------------------------------------------
@pytest.mark.parametrize("name", ["../../escape", "a/b", ".hidden", "x" * 101, "tab\there"])
def test_a_spec_name_that_would_leave_its_folder_is_one_line(run_cli, tmp_path, name,
                                                             monkeypatch):
    monkeypatch.chdir(tmp_path)
    spec = write(tmp_path / "evil.yaml", {**A, "name": name})
    one_line(run_cli("train", "--spec", spec, "--episodes", "8"), "evil.yaml: name:")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["evil.yaml"]
    assert not (tmp_path.parent / "escape-convlstm-seed0").exists()


def test_pool_and_episode_set_names_are_held_to_the_same_rule(run_cli, tmp_path):
    pool = write(tmp_path / "pool.yaml", {"name": "../up", "pool": [{"spec": "A", "weight": 1}]})
    one_line(run_cli("spec", "check", pool), "pool.yaml: name: '../up' holds '/'")


@pytest.mark.parametrize("weight", ["nan", "inf", "-1"])
def test_a_pool_weight_that_is_not_a_positive_finite_number_is_one_line(run_cli, tmp_path,
                                                                        weight):
    pool = write(tmp_path / "pool.yaml", {"name": "p", "pool": [{"spec": "A",
                                                                 "weight": float(weight)}]})
    one_line(run_cli("spec", "check", pool), "weight: must be a positive, finite number")
    one_line(run_cli("reconstruct", "train", "--iterations", "1", "--train-spec",
                     f"A:{weight}", "--out", tmp_path / "r"),
             "weight: must be a positive, finite number")
    assert not (tmp_path / "r").exists()


# -- --out holding someone else's files -----------------------------------------------------
@pytest.mark.parametrize("command", [
    ("train", "--episodes", "8"),
    ("table", "2", "--budget", "quick", "--jobs", "1"),
    ("reconstruct", "train", "--iterations", "1"),
    ("reproduce", "table2", "--budget", "quick", "--jobs", "1"),
    ("demo", "--episodes", "8"),
    ("feedback", "bootstrap", "--field", "F1", "--budget", "quick"),
], ids=lambda c: " ".join(c[:2]))
def test_an_out_folder_of_foreign_files_is_refused_and_left_alone(run_cli, tmp_path, command):
    out = tmp_path / "mine"
    out.mkdir()
    mine = {"table.md": "my notes", "notes.txt": "a,b", "report.md": "mine",
            "checkpoint.pt": "not rfdan's"}
    for name, text in mine.items():
        (out / name).write_text(text)
    one_line(run_cli(*command, "--out", out), "holds files rfdan did not write")
    assert {p.name: p.read_text() for p in out.iterdir()} == mine


def test_an_out_folder_rfdan_made_is_used_again(run_cli, tmp_path):
    spec = write(tmp_path / "tiny.yaml", TINY)
    config = write(tmp_path / "quick.yaml", {**QUICK, "episodes": 16})
    out = tmp_path / "run"
    assert run_cli("train", "--spec", spec, "--config", config, "--out", out).code == 0
    assert (out / ".rfdan").is_file()
    assert run_cli("train", "--resume", "--episodes", "24", "--out", out).code == 0
    # Without the mark, a folder of config.yaml and spec.yaml could be anyone's: refused,
    # with how to claim it; the empty mark a user adds makes it rfdan's again.
    (out / ".rfdan").unlink()
    one_line(run_cli("train", "--resume", "--episodes", "32", "--out", out),
             "holds files rfdan did not write")
    (out / ".rfdan").write_text("")
    assert run_cli("train", "--resume", "--episodes", "32", "--out", out).code == 0


def test_a_folder_whose_marking_was_cut_off_is_rfdans(run_cli, tmp_path):
    # A grid's worker stopped by SIGTERM inside its cell's first save left only the mark's
    # temporary file: the grid's next run must train that cell there, not refuse it.
    spec = write(tmp_path / "tiny.yaml", TINY)
    config = write(tmp_path / "quick.yaml", {**QUICK, "episodes": 16})
    out = tmp_path / "run"
    out.mkdir()
    (out / "..rfdan.a5q11okv.tmp").write_bytes(b"")
    assert run_cli("train", "--spec", spec, "--config", config, "--out", out).code == 0
    assert (out / ".rfdan").is_file() and (out / "metrics.csv").is_file()
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / ".rfdan.txt").write_text("a user's file, not the mark's")
    one_line(run_cli("train", "--spec", spec, "--config", config, "--out", tmp_path / "mine"),
             "holds files rfdan did not write")


# -- settings that are not numbers, or absurd --------------------------------------------
@pytest.mark.parametrize("setting, message", [
    ({"lr": float("inf")}, "lr: must be a finite number, got inf"),
    ({"lr": float("nan")}, "lr: must be a finite number, got nan"),
    ({"lr": 1e30}, "lr: must be in (0, 1], got 1e+30"),
    ({"gamma": float("nan")}, "gamma: must be a finite number"),
    ({"epsilon_start": float("inf")}, "epsilon_start: must be a finite number"),
    ({"threads": 100_000}, "100000 threads on a machine of"),
])
def test_a_non_finite_or_absurd_setting_is_one_line(run_cli, tmp_path, setting, message):
    config = write(tmp_path / "c.yaml", {**QUICK, **setting})
    spec = write(tmp_path / "tiny.yaml", TINY)
    one_line(run_cli("train", "--spec", spec, "--config", config, "--out", tmp_path / "o"),
             message)
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("args, message", [
    (("train", "--threads", "100000"), "100000 threads on a machine of"),
    (("table", "2", "--threads", "100000"), "100000 threads on a machine of"),
    (("table", "3", "--budget", "quick", "--jobs", "100000"), "--jobs: 100000 jobs x 1 thread(s)"),
])
def test_thread_and_job_counts_beyond_the_cores_are_one_line(run_cli, tmp_path, args, message):
    one_line(run_cli(*args, "--out", tmp_path / "o"), message)
    assert not (tmp_path / "o").exists()


def test_a_run_whose_loss_stops_being_a_number_stops_with_one_line(tmp_path, monkeypatch):
    from rfdan.dan.checkpoint import read_checkpoint
    from rfdan.dan.learner import DANLearner
    from rfdan.dan.train import train
    from rfdan.world.spec_file import spec_from_dict
    from tiny import quick
    iterate = DANLearner.iterate

    def diverging(self, n):
        row = iterate(self, n)
        return {**row, "loss_q": float("nan")} if self.iteration == 3 else row
    monkeypatch.setattr(DANLearner, "iterate", diverging)
    with pytest.raises(RfdanError, match="training diverged at iteration 3: loss_q is nan"):
        train(spec_from_dict(TINY), quick(), tmp_path / "run")
    # What is on disk is the last validation's (iteration 2), nothing of the bad one.
    assert read_checkpoint(tmp_path / "run" / "checkpoint.pt")["counters"][0] == 2


# -- sizes that cannot fit are refused before allocating ---------------------------------
@pytest.mark.parametrize("what, message", [
    ({"spec": {"bands": 10**9}}, "would need"),
    ({"spec": {"steps": 10**9}}, "would need"),
    ({"config": {"channels": 10**8}}, "parameters"),
    ({"config": {"replay_episodes": 10**12}}, "a replay buffer of 1,000,000,000,000 episodes"),
])
def test_a_size_that_cannot_fit_is_refused_with_what_it_would_need(run_cli, tmp_path, what,
                                                                   message):
    spec = write(tmp_path / "s.yaml", {**TINY, **what.get("spec", {})})
    config = write(tmp_path / "c.yaml", {**QUICK, **what.get("config", {})})
    start = time.perf_counter()
    res = run_cli("train", "--spec", spec, "--config", config, "--out", tmp_path / "o")
    one_line(res, message)
    assert "this machine has" in res.err and "GiB available" in res.err
    assert time.perf_counter() - start < 30  # refused, not tried


# -- messages never echo their whole input -------------------------------------------------
def test_a_yaml_alias_bomb_is_one_short_line(run_cli, tmp_path):
    names = "abcdefgh"
    bomb = "{a: &a [x, x, x, x, x, x, x, x, x, x]" + "".join(
        f", {n}: &{n} [" + ", ".join([f"*{p}"] * 10) + "]" for p, n in zip(names, names[1:]))
    spec = tmp_path / "bomb.yaml"
    spec.write_text(yaml.safe_dump(A).replace("period:", f"period: {bomb}}}\nx_period:", 1))
    for args in (("spec", "check", spec), ("train", "--spec", spec), ("train", "--config", spec)):
        start = time.perf_counter()
        res = run_cli(*args)
        one_line(res, "alias at line")
        assert len(res.err) < 400 and time.perf_counter() - start < 10


def test_a_huge_value_is_echoed_cut_short(run_cli, tmp_path):
    spec = write(tmp_path / "big.yaml", {**A, "freq": "x" * 1_000_000})
    res = run_cli("spec", "check", spec)
    assert res.code == 2 and len(res.err) < 500, len(res.err)
    assert brief("y" * 10_000).endswith("...'") or len(brief("y" * 10_000)) <= 80


# -- empty and damaged files -----------------------------------------------------------------
def test_empty_files_are_named_never_taken_as_defaults_or_as_an_interrupt(run_cli, tmp_path):
    empty = tmp_path / "empty.yaml"
    empty.touch()
    (tmp_path / "empty.npz").touch()
    (tmp_path / "empty.pt").touch()
    one_line(run_cli("train", "--config", empty, "--out", tmp_path / "o"),
             "empty.yaml: the file is empty")
    one_line(run_cli("spec", "check", empty), "empty.yaml: the file is empty")
    res = run_cli("store", "import", tmp_path / "s.sqlite", tmp_path / "empty.npz")
    one_line(res, "empty.npz: not an rfdan episode export")
    assert "interrupted" not in res.err and not (tmp_path / "s.sqlite").exists()
    one_line(run_cli("eval", "--controller", tmp_path / "empty.pt"), "not a readable rfdan model")
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("damage", ["settings.json", "cells"])
def test_an_empty_result_file_in_a_grid_folder_is_one_line(run_cli, tmp_path, damage):
    out = tmp_path / "t"
    args = ("table", "2", "--budget", "quick", "--jobs", "1", "--out", out)
    assert run_cli(*args).code == 0
    target = out / "settings.json" if damage == "settings.json" else \
        sorted(p for p in (out / "cells").glob("*.json") if ".outputs" not in p.name)[0]
    target.write_text("")
    res = run_cli("-q", *args)  # -q: the error line alone, no progress lines before it
    one_line(res, f"{target.name}: ")
    assert "is empty; delete it to make it again" in res.err and target.read_text() == ""


# -- imports that do not match ----------------------------------------------------------------
def _export(path: Path, episodes: list[dict], arrays: dict) -> Path:
    index = json.dumps({"format": "rfdan-episode-store", "episodes": episodes})
    buffer = io.BytesIO()
    np.savez(buffer, index=np.array(index), **arrays)
    path.write_bytes(buffer.getvalue())
    return path


def test_a_mismatched_import_is_one_line_and_stores_nothing(run_cli, tmp_path):
    from rfdan.world.store import EpisodeStore
    good = {"collection": "a", "kind": "full", "provenance": {}, "steps": 4, "bands": 3}
    state = np.zeros((4, 3), np.uint8)
    shaped = _export(tmp_path / "shape.npz", [good, {**good, "collection": "b"}],
                     {"0.state": state, "1.state": np.zeros((5, 3), np.uint8)})
    one_line(run_cli("store", "import", tmp_path / "s.sqlite", shaped),
             "episode 1 of the export: state is (5, 3); its index says (4, 3)")
    assert not (tmp_path / "s.sqlite").exists()
    # The second run of episodes is refused inside the store: the first is not kept.
    with EpisodeStore(tmp_path / "s.sqlite", create=True) as store:
        store.add_states("kept", "full", state[None], {})
    late = _export(tmp_path / "late.npz", [good, {**good, "collection": "b"}],
                   {"0.state": state, "1.state": np.full((4, 3), 7, np.uint8)})
    one_line(run_cli("store", "import", tmp_path / "s.sqlite", late), "nothing was imported")
    with EpisodeStore(tmp_path / "s.sqlite") as store:
        assert [c["collection"] for c in store.collections()] == ["kept"]


# -- places that cannot be written -------------------------------------------------------------
def test_an_out_or_a_file_under_a_file_is_one_line(run_cli, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("mine")
    one_line(run_cli("table", "2", "--budget", "quick", "--out", blocker / "sub"),
             "cannot write there (Not a directory)")
    one_line(run_cli("train", "--out", blocker / "sub"), "cannot write there (Not a directory)")
    one_line(run_cli("feedback", "estimate", "--field", "F1", "--episodes", "2", "--out",
                     blocker / "est.yaml"), "file")
    assert blocker.read_text() == "mine"


# -- the environment from Python ------------------------------------------------------------
def test_the_env_refuses_bad_constructors_and_actions_in_one_line():
    from rfdan.envs.spectrum_monitor import SpectrumMonitorEnv
    for kwargs, message in (({"spec": 12}, "spec: must be a shipped spec's name"),
                            ({"block": True}, "block: must be a whole number"),
                            ({"spec": "nope"}, "no shipped spec of that name")):
        with pytest.raises(RfdanError, match=message):
            SpectrumMonitorEnv(**kwargs)
    env = SpectrumMonitorEnv("A")
    with pytest.raises(RfdanError, match="no episode has begun; call reset first"):
        env.step(0)
    env.reset(seed=0)
    for action in (2.5, True, "3", None, -1, 10**9, [1, 2]):
        with pytest.raises(RfdanError, match="action: looks must be"):
            env.step(action)
    env.step(np.int32(3))  # an integer of any width is a band


# -- SIGTERM to a grid ----------------------------------------------------------------------------
def _children(pid: int) -> set[int]:
    found = set()
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                if int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1]) == pid:
                    found.add(int(entry.name))
            except (OSError, IndexError, ValueError):
                pass
    return found


@pytest.mark.slow
def test_sigterm_to_a_grid_stops_its_workers_and_the_grid_resumes(tmp_path):
    # Table 2's three cells on two workers: when the first result lands, the third cell has
    # only begun (a training run of seconds), so the signal finds the grid still working.
    out = tmp_path / "t2"
    args = [*RFDAN, "table", "2", "--budget", "quick", "--jobs", "2", "--out", str(out)]
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).parents[1])}
    client = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                              env=env, cwd=tmp_path)
    deadline = time.monotonic() + 120
    workers: set[int] = set()
    while time.monotonic() < deadline and not any((out / "cells").glob("*.json")):
        workers |= _children(client.pid)
        assert client.poll() is None, client.communicate()
        time.sleep(0.1)
    workers |= _children(client.pid)
    assert len(workers) >= 2  # the pool's workers (and the resource tracker)
    client.send_signal(signal.SIGTERM)
    _, err = client.communicate(timeout=120)
    assert client.returncode == 130, err
    assert err.strip().splitlines()[-1].startswith("rfdan table 2: grid: stopped by SIGTERM")
    time.sleep(1.0)
    alive = {pid for pid in workers if Path(f"/proc/{pid}").exists()
             and "(Z)" not in Path(f"/proc/{pid}/stat").read_text()[:200]
             and " Z " not in Path(f"/proc/{pid}/stat").read_text()[:200]}
    assert not alive, alive
    finished = len([p for p in (out / "cells").glob("*.json")
                    if not p.name.endswith(".outputs.json")])  # results, not outputs lists
    again = subprocess.run(args, capture_output=True, text=True, env=env, cwd=tmp_path,
                           timeout=600)
    assert again.returncode == 0, again.stderr
    assert f"({finished} read back)" in again.stderr


def test_grid_cell_and_workspace_step_names_stay_inside_their_folder(tmp_path):
    from rfdan.grid.cells import Cell
    from rfdan.grid import Grid
    from rfdan.experiments.workspace import Workspace
    import grid_cells
    with pytest.raises(RfdanError, match=r"grid: a cell's name: '\.\./x' holds '/'"):
        Grid(jobs=1, log=lambda line: None).run(tmp_path / "g", [
            Cell("../x", grid_cells.square, {"x": 2})])
    with pytest.raises(RfdanError, match="a workspace step: 'a/b' holds '/'"):
        Workspace(tmp_path / "w", 0).evaluate("a/b", None, None, 1, 0, "x")
    assert not (tmp_path / "x.json").exists() and not (tmp_path / "g").exists()
