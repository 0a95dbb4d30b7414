"""Table 4's reconstructor (rfdan/experiments/reconstruction.py): the rule and the verdict,
by hand on made-up scores."""
from __future__ import annotations

import json

import pytest

from rfdan.experiments.reconstruction import BASELINES, CANDIDATES, choose, results_table, verdict


def scores(**iou: float) -> dict[str, dict[str, float]]:
    names = {"h": "hindsight", "hu": "hindsight+undiscovered", "b": "birnn",
             "p": "persistent state", "e": "elimination (causal)"}
    return {names[k]: {"iou_unobserved": v, "iou_all": v, "brier_unobserved": 0.1}
            for k, v in iou.items()}


def test_the_rule_takes_the_best_and_a_tie_goes_to_the_earlier():
    assert choose(scores(h=0.40, hu=0.45, b=0.30, p=0.5, e=0.5)) == "hindsight+undiscovered"
    # 0.445 is within 0.01 of 0.45: the earlier candidate, no added term.
    assert choose(scores(h=0.445, hu=0.45, b=0.30, p=0.5, e=0.5)) == "hindsight"
    assert choose(scores(h=0.30, hu=0.31, b=0.33, p=0.5, e=0.5)) == "birnn"
    # The baselines are not candidates, however well they score.
    assert choose(scores(h=0.2, hu=0.2, b=0.1, p=0.9, e=0.9)) == "hindsight"


def test_the_verdict_counts_seeds_and_the_mean():
    # Seed 0 and 2 won; seed 1 lost to the persistent state. Means: 0.5 against 0.433 / 0.3.
    per_seed = [scores(h=0.6, p=0.4, e=0.3), scores(h=0.3, p=0.5, e=0.3),
                scores(h=0.6, p=0.4, e=0.3)]
    assert verdict(per_seed, "hindsight") == {"seeds_won": 2, "in_mean": True, "passes": True}
    # Two seeds won but the mean lost (seed 1 far behind): no pass.
    per_seed[1] = scores(h=0.0, p=0.9, e=0.3)
    assert verdict(per_seed, "hindsight") == {"seeds_won": 2, "in_mean": False, "passes": False}
    # A tie with a baseline is not a win.
    assert verdict([scores(h=0.4, p=0.4, e=0.1)], "hindsight")["seeds_won"] == 0


def test_the_table_reads_its_results():
    sel = scores(h=0.5, hu=0.5, b=0.2, p=0.3, e=0.35)
    summary = {n: {k: {"mean": 0.5, "std": 0.0, "n": 1, "values": [0.5]}
                   for k in ("iou_unobserved", "brier_unobserved", "iou_all")} for n in sel}
    text = results_table({"seeds": [0], "rule": "the rule", "selection": sel,
                          "chosen": "hindsight", "table4_reconstructor": "hindsight",
                          "test": {"S-test": summary, "C2": summary},
                          "verdict": {"S-test": {"seeds_won": 1, "in_mean": True, "passes": True},
                                      "C2": {"seeds_won": 0, "in_mean": False, "passes": False}}})
    assert "| hindsight | 0.500 | 0.500 | 0.1000 |" in text and "Chosen: hindsight." in text
    assert "in 1 of 1 seeds, and in the mean: passes." in text
    assert "in 0 of 1 seeds, but not in the mean: does not pass." in text


@pytest.mark.slow
def test_the_quick_budget_runs_every_cell_and_writes_the_choice(run_cli, tmp_path):
    out = tmp_path / "r"
    r = run_cli("table", "4-reconstruction", "--budget", "quick", "--jobs", "1", "--out", out)
    assert r.code == 0, r.err
    results = json.loads((out / "results.json").read_text())
    assert results["chosen"] in CANDIDATES and set(results["test"]) == {"S-test", "C2"}
    for world in ("S-test", "C2"):   # every estimate scored, one seed at this budget
        assert set(results["test"][world]) == {*CANDIDATES, *BASELINES}
        assert results["test"][world]["hindsight"]["iou_unobserved"]["n"] == 1
    assert f"Chosen: {results['chosen']}." in r.out
    # The learned candidate was trained as Table 4 trains its learned reconstructor.
    assert (out / "reconstructor-seed0" / "reconstructor.pt").is_file()
