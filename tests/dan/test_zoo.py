"""The model zoo (rfdan/dan/zoo.py): shipped agents load by name, match their recorded weights,
and their commands reproduce the start of the runs that made them."""
from __future__ import annotations

from pathlib import Path

import pytest
import torch

from rfdan.dan import zoo
from rfdan.dan.checkpoint import save_model
from rfdan.dan.networks import NetConfig, build_network
from rfdan.world.spec_file import load_spec

ENTRIES = [pytest.param(e, id=e.name) for e in zoo.ENTRIES]


def test_the_zoo_ships_convlstm_predictive_and_infomax_for_spec_a():
    configs = {e.config for e in zoo.ENTRIES if e.spec == "A"}
    assert {"convlstm", "predictive", "infomax"} <= configs


@pytest.mark.parametrize("e", ENTRIES)
def test_a_shipped_agent_is_the_one_recorded(e):
    assert e.path.is_file() and e.metrics_path.is_file()
    assert zoo.weights_digest(e.path) == e.digest
    assert e.path.stat().st_size < 400_000  # small enough to ship in the repository


@pytest.mark.parametrize("e", ENTRIES)
def test_the_command_reproduces_the_start_of_the_shipped_run(e, run_cli, tmp_path):
    """The first iteration of the entry's own command writes the shipped metrics.csv's
    first row (its first batch's losses after the first gradient step, to every printed
    digit): the run that made the agent is the one stated. One iteration, not two: it
    pins the spec, config, seed and code as well, in half the suite's time."""
    shipped = e.metrics_path.read_text().splitlines()
    header = shipped[0].split(",")
    one_iteration = shipped[1].split(",")[header.index("episodes")]  # one batch's episodes
    args = e.command(out=str(tmp_path / "run")).split()[2:]
    args[args.index("--episodes") + 1] = one_iteration
    result = run_cli("train", *args)
    assert result.code == 0, result.err
    ours = (tmp_path / "run" / "metrics.csv").read_text().splitlines()
    assert len(ours) == 2 and ours == shipped[:2]


def test_a_command_names_the_agent_where_the_config_is_not_the_agents_own():
    e = zoo.ZooEntry("multiclass-predictive", "multiclass", "multiclass", 10_000, 0, 1, "0" * 64,
                     "", q_targets="taken", engine="sequence", reward="in_iou",
                     agent="predictive")
    assert e.command().startswith("rfdan train --spec multiclass --config multiclass "
                                  "--agent predictive --reward in_iou --q-targets taken ")
    assert "--agent" not in zoo.ENTRIES[0].command()


KEPT_TABLE3 = Path(__file__).parents[2] / "docs" / "reproduce-long" / "cells" / "table3" / "runs"
TABLE3_ENTRIES = [pytest.param(e, id=e.name) for e in zoo.ENTRIES if e.weights == "best.pt"]
RUNS_PER_WORLD = {"convlstm": 12, "predictive": 6, "infomax": 3}  # rewards x Q rules x seeds


@pytest.mark.parametrize("world", ["stationary", "nonstationary", "multiclass"])
def test_the_zoo_ships_convlstm_predictive_and_infomax_for_a_finished_table3_world(world):
    assert sorted(e.agent or e.config for e in zoo.ENTRIES if e.spec == world) == \
        sorted(RUNS_PER_WORLD)


@pytest.mark.parametrize("e", TABLE3_ENTRIES)
def test_a_table3_agent_is_the_best_validated_run_of_its_world_and_agent(e):
    """Chosen on validation episodes only, from the long grid's committed cells: of every
    run of that agent in that world, the one whose best validation IoU is highest."""
    from rfdan.dan.curves import read_curve
    agent = e.agent or e.config  # a multi-class entry names its agent beside its config
    runs = sorted(KEPT_TABLE3.glob(f"{e.spec}-{agent}-*"))
    assert len(runs) == RUNS_PER_WORLD[agent]  # the world's cells of this agent are all done
    best = {run: max(p["eval_cumulative_iou"] for p in read_curve(run)) for run in runs}
    chosen = max(best, key=best.get)
    assert zoo.weights_digest(chosen / "best.pt") == e.digest
    assert chosen.name.startswith(f"{e.spec}-{agent}-{e.reward}-")
    assert chosen.name.endswith(f"seed{e.seed}") and ("-taken-" in chosen.name) == \
        (e.q_targets == "taken")
    assert (chosen / "metrics.csv").read_bytes() == e.metrics_path.read_bytes()


@pytest.mark.parametrize("e", ENTRIES[:1])
def test_eval_and_show_load_a_zoo_agent_by_name(e, run_cli):
    result = run_cli("eval", "--controller", f"zoo:{e.name}", "--spec", e.spec, "--episodes", "4")
    assert result.code == 0, result.err
    assert "cumulative" in result.out.lower()
    result = run_cli("show", "--controller", f"zoo:{e.name}", "--spec", e.spec)
    assert result.code == 0, result.err
    listed = run_cli("zoo")
    assert listed.code == 0 and f"zoo:{e.name}" in listed.out and e.command() in listed.out


def test_an_unknown_zoo_name_is_one_line_and_exit_2(run_cli):
    result = run_cli("eval", "--controller", "zoo:no-such-agent", "--episodes", "2")
    assert result.code == 2
    assert len(result.err.strip().splitlines()) == 1
    assert "no-such-agent" in result.err and "zoo" in result.err


def test_weights_digest_depends_on_the_weights_only(tmp_path):
    spec = load_spec("A")
    torch.manual_seed(0)
    net = build_network(NetConfig(bands=spec.bands, channels=4))
    a = save_model(tmp_path / "a.pt", net, {"agent": "convlstm"}, spec)
    b = save_model(tmp_path / "b.pt", net, {"agent": "convlstm", "note": "other"}, spec)
    assert zoo.weights_digest(a) == zoo.weights_digest(b)
    with torch.no_grad():
        next(net.parameters()).view(-1)[0] += 1e-6
    c = save_model(tmp_path / "c.pt", net, {"agent": "convlstm"}, spec)
    assert zoo.weights_digest(c) != zoo.weights_digest(a)


def test_a_missing_zoo_file_is_one_line_naming_the_command_that_remakes_it(run_cli, tmp_path,
                                                                           monkeypatch):
    monkeypatch.setattr(zoo, "ZOO_DIR", tmp_path)  # an installation without the files
    result = run_cli("eval", "--controller", "zoo:A-convlstm", "--episodes", "2")
    assert result.code == 2 and len(result.err.strip().splitlines()) == 1
    assert "missing" in result.err and zoo.entry("A-convlstm").command() in result.err
    listed = run_cli("zoo")
    assert listed.code == 0 and "[file missing]" in listed.out


CROSS_CPU = 0.005  # what torch's other SIMD kernels moved a score by (AVX2 against AVX512)


def _stored_equal_measured(name):
    """Equal to the digit on the kind of CPU the file was measured on; on another (torch
    picks other SIMD kernels, whose float sums round differently, and a few looks flip),
    within CROSS_CPU."""
    scores = zoo.stored_scores()
    stored, measured = scores["agents"][name], zoo.measure_scores(name)
    if scores.get("cpu_capability") == zoo.cpu_capability():
        assert measured == stored, f"{name}: rfdan/zoo/scores.json is stale; run docs/make_zoo.py"
        return
    assert measured.keys() == stored.keys()
    for spec, values in stored.items():
        for key, value in values.items():
            assert abs(measured[spec][key] - value) <= CROSS_CPU, (
                f"{name} {spec} {key}: {measured[spec][key]} measured on "
                f"{zoo.cpu_capability()}, {value} stored from {scores.get('cpu_capability')}")


def test_the_stored_scores_are_what_rfdan_eval_measures():
    _stored_equal_measured("A-infomax")  # one agent here, every agent in the slow suite


@pytest.mark.slow
@pytest.mark.parametrize("e", ENTRIES)
def test_every_stored_score_is_what_rfdan_eval_measures(e):
    _stored_equal_measured(e.name)


def test_rfdan_zoo_prints_the_stored_scores_and_the_page_shows_them(run_cli):
    import subprocess
    import sys
    listed = run_cli("zoo")
    assert listed.code == 0, listed.err
    for e in zoo.ENTRIES:
        for spec, s in zoo.stored_scores()["agents"][e.name].items():
            assert f"on {spec}: cumulative IoU {s['cumulative_iou']:.3f}" in listed.out
    script = Path(__file__).parents[2] / "docs" / "make_zoo.py"
    out = subprocess.run([sys.executable, str(script), "--check"], capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stdout + out.stderr
