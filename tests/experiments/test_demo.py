"""The demo (rfdan/experiments/demo.py): a DAN beside random, scan and expert, one table and Figure 6a."""
from __future__ import annotations

import json

import yaml


def test_demo_tables_four_controllers_on_the_same_episodes_and_reads_back(run_cli, tmp_path):
    out = tmp_path / "demo"
    r = run_cli("demo", "--episodes", "64", "--threads", "1", "--out", out)
    assert r.code == 0, r.err
    rows = [line for line in r.out.splitlines() if line.startswith("| ") and "---" not in line]
    names = [row.split("|")[1].strip() for row in rows[1:]]
    assert names == ["random", "scan", "expert",
                     "ConvLSTM-DAN (convlstm-warmup, 64 training episodes)",
                     "ConvLSTM-DAN, shipped (zoo:A-convlstm, 40,000 episodes)"]
    results = json.loads((out / "results.json").read_text())["rows"]
    assert {r["episodes"] for r in results.values()} == {100}
    assert {r["seed"] for r in results.values()} == {0}
    # The ratio column is each late block IoU over scan's: computed, not copied.
    ratio = float(rows[3].split("|")[4].strip().rstrip("x"))
    assert abs(ratio - results["expert"]["block_iou_late"] / results["scan"]["block_iou_late"]) < 0.006
    assert rows[2].split("|")[4].strip() == "1.00x"
    assert results["expert"]["block_iou_late"] > results["scan"]["block_iou_late"]
    shipped = results["ConvLSTM-DAN, shipped (zoo:A-convlstm, 40,000 episodes)"]
    assert shipped["block_iou_late"] > results["scan"]["block_iou_late"]  # it learned
    assert (out / "figure6a.png").stat().st_size > 1000
    again = run_cli("demo", "--episodes", "64", "--threads", "1", "--out", out)
    assert again.code == 0 and "train ConvLSTM-DAN" not in again.err
    assert again.out.split("This invocation")[1].split("\n", 1)[1] == \
        r.out.split("This invocation")[1].split("\n", 1)[1]  # the same table, read back


def test_demo_refuses_another_budget_in_the_same_folder(run_cli, tmp_path):
    out = tmp_path / "demo"
    assert run_cli("demo", "--episodes", "64", "--threads", "1", "--out", out).code == 0
    r = run_cli("demo", "--episodes", "128", "--out", out)
    assert r.code == 2 and "--out" in r.err and len(r.err.strip().splitlines()) == 1


def test_demo_trains_the_config_it_is_given_and_says_which(run_cli, tmp_path):
    out = tmp_path / "demo"
    r = run_cli("demo", "--config", "convlstm", "--episodes", "64", "--threads", "1",
                "--out", out)
    assert r.code == 0, r.err
    assert "| ConvLSTM-DAN (convlstm, 64 training episodes) |" in r.out
    assert "M warm-up" not in r.out          # the paper's DAN: no warm-up to name
    saved = yaml.safe_load((out / "runs" / "ConvLSTM-DAN-A" / "config.yaml").read_text())["train"]
    assert saved["m_warmup_episodes"] == 0 and saved["episodes"] == 64
    warm = run_cli("demo", "--episodes", "64", "--threads", "1", "--out", tmp_path / "warm")
    assert "the expert looks at the first 9,600 episodes" in warm.out
    again = run_cli("demo", "--episodes", "64", "--threads", "1", "--out", out)
    assert again.code == 2 and "--out" in again.err      # another config, same folder
    bad = run_cli("demo", "--config", "infomax", "--out", tmp_path / "bad")
    assert bad.code == 2 and bad.err.strip() == (
        "rfdan demo: error: --config: infomax: the demo trains a ConvLSTM-DAN (agent: "
        "convlstm), this config's agent is infomax")
