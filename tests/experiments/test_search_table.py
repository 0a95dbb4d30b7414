"""The search table of the reports (rfdan/experiments/search_table.py), against figures worked
by hand on two made-up seeds, and on a real evaluation."""
from __future__ import annotations

import pytest

from rfdan.experiments.search_table import search_figures, search_table


def seed(coverage, found, first, by_signals, curve):
    return {"band_coverage": coverage, "block_iou": curve,
            "search": {"signals_found": found, "first_detection_mean": first,
                       "by_signals": {k: {"cumulative_iou": v} for k, v in by_signals.items()}}}


TWO_SEEDS = [seed(0.9, 0.8, 4.0, {"1": 0.7, "2": 0.5}, [0.5] * 10 + [0.7] * 90),
             seed(0.7, 0.6, 6.0, {"1": 0.9, "3": 0.3}, [0.3] * 30 + [0.9] * 70)]


def test_the_figures_are_means_over_seeds_worked_by_hand():
    f = search_figures(TWO_SEEDS)
    assert f["band_coverage"] == pytest.approx(0.8)
    assert f["signals_found"] == pytest.approx(0.7)
    assert f["first_detection_mean"] == pytest.approx(5.0)
    # a split is the mean over the seeds that had such episodes
    assert f["cumulative_iou_by_signals"] == pytest.approx({"1": 0.8, "2": 0.5, "3": 0.3})
    # mean curve: 0.4 on steps 0..9, 0.5 on 10..29, 0.8 from 30: steps 0..19 average 0.45
    assert f["early_block_iou"] == pytest.approx(0.45)
    assert f["first_step_at_level"] == 30


def test_the_time_to_the_level_counts_from_the_curves_trough():
    # 1.0 while no signal has started (an empty union), down to 0.2 at step 3, then rising
    curve = [1.0, 0.9, 0.5, 0.2, 0.4, 0.55, 0.61, 0.7] + [0.7] * 92
    assert search_figures([{"block_iou": curve}])["first_step_at_level"] == 6


def test_a_result_without_diagnostics_shows_dashes_and_a_curve_that_never_reaches_the_level():
    old = [{"cumulative_iou": 0.2, "block_iou": [0.1] * 100}]
    f = search_figures(old)
    assert f["band_coverage"] is None and f["signals_found"] is None
    assert f["first_step_at_level"] is None
    row = [line for line in search_table({"old": old, "two": TWO_SEEDS}).splitlines()
           if line.startswith("| old")][0]
    assert row == "| old | – | – | – | – / – / – | 0.100 | never |"
    two = [line for line in search_table({"two": TWO_SEEDS}).splitlines()
           if line.startswith("| two")][0]
    assert two == "| two | 80% | 70% | 5.0 | 0.800 / 0.500 / 0.300 | 0.450 | 30 |"


def test_on_a_real_evaluation_the_figures_are_its_own():
    from rfdan.control.evaluate import evaluate
    from rfdan.registry import make_controller
    from rfdan.world.spec_file import load_spec
    spec = load_spec("stationary")
    r = evaluate(make_controller("expert", spec), spec, episodes=12, seed=3).to_json()
    f = search_figures([r])
    assert f["band_coverage"] == pytest.approx(r["band_coverage"])
    assert f["signals_found"] == pytest.approx(r["search"]["signals_found"])
    for n, part in r["search"]["by_signals"].items():
        assert f["cumulative_iou_by_signals"][n] == pytest.approx(part["cumulative_iou"])
    assert f["early_block_iou"] == pytest.approx(sum(r["block_iou"][:20]) / 20)
