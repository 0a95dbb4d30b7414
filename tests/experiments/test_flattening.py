"""Flattening (rfdan/experiments/flattening.py): the measured rule and the budget proposal,
each by hand on a tiny case."""
from __future__ import annotations

import math

import pytest

from rfdan.experiments.flattening import (SaturationFit, fit_saturation, fitted_change,
                                          flattening, is_flat, pooled_curve, proposed_budget)


def test_flattening_is_the_change_of_the_median_over_the_last_fifth_by_hand():
    # Budget 100 episodes: the fifth before is (60, 80], the last fifth (80, 100].
    curve = [{"episodes": e, "eval_cumulative_iou": v} for e, v in [
        (40, 0.0), (60, 0.99),                 # outside both windows (60 is not in (60, 80])
        (65, 0.30), (70, 0.31), (80, 0.50),    # before: median 0.31 (mean 0.37)
        (85, 0.32), (90, 0.325), (100, 0.90),  # last: median 0.325 (mean 0.515)
    ]]
    change = flattening(curve, episodes=100)
    assert change == pytest.approx(0.015)
    assert is_flat(change)
    rising = curve[:-3] + [{"episodes": e, "eval_cumulative_iou": 0.40} for e in (85, 90, 100)]
    assert flattening(rising, 100) == pytest.approx(0.09) and not is_flat(0.09)
    assert not is_flat(-0.03) and is_flat(-0.019)  # a fall counts as not flat too


def test_flattening_without_a_validation_in_a_window_is_unknown():
    curve = [{"episodes": e, "eval_cumulative_iou": 0.5} for e in (20, 40, 90, 100)]
    assert flattening(curve, 100) is None and not is_flat(None)


def test_the_fitted_change_is_the_curve_at_the_two_windows_middles_by_hand():
    fit = SaturationFit(plateau=0.6, rise=1.0, tau=20_000, bend_seen=True)
    # budget 40,000: the middles are 36,000 and 28,000 episodes
    assert fitted_change(fit, 40_000) == pytest.approx(math.exp(-1.4) - math.exp(-1.8))


def test_the_proposed_budget_is_the_first_step_whose_fitted_last_fifth_moves_under_002():
    # rise 1, tau 20,000; at budget E the change is exp(-0.7E/tau) - exp(-0.9E/tau):
    # 98,000: exp(-3.43) - exp(-4.41) = 0.032383 - 0.012155 = 0.020228 (not yet)
    # 100,000: exp(-3.5) - exp(-4.5) = 0.030197 - 0.011109 = 0.019088 (flat)
    fit = SaturationFit(plateau=0.6, rise=1.0, tau=20_000, bend_seen=True)
    assert proposed_budget(fit, 40_000) == 100_000  # in steps of 2,000 from 40,000
    assert proposed_budget(SaturationFit(0.6, 1.0, 2_000, True), 40_000) == 40_000
    assert proposed_budget(SaturationFit(0.6, 1.0, 20_000, False), 40_000) is None


def test_the_fit_recovers_a_saturating_curve_and_sees_no_bend_in_a_line():
    episodes = [float(e) for e in range(8_000, 40_001, 2_000)]
    exact = [0.6 - 1.0 * math.exp(-e / 20_000) for e in episodes]
    fit = fit_saturation(episodes, exact, budget=40_000)
    assert fit.bend_seen
    assert (fit.plateau, fit.rise, fit.tau) == pytest.approx((0.6, 1.0, 20_000), rel=1e-6)
    line = [0.1 + e / 400_000 for e in episodes]  # rising 0.02 every 8,000 episodes
    straight = fit_saturation(episodes, line, budget=40_000)
    assert not straight.bend_seen and proposed_budget(straight, 40_000) is None
    with pytest.raises(ValueError):
        fit_saturation(episodes[:2], exact[:2], budget=40_000)


def test_the_pooled_curve_is_the_seeds_mean_after_the_first_fifth_where_all_validated():
    a = [{"episodes": e, "eval_cumulative_iou": v} for e, v in
         [(10, 0.9), (30, 0.2), (40, 0.4), (50, 0.6)]]
    b = [{"episodes": e, "eval_cumulative_iou": v} for e, v in [(10, 0.0), (30, 0.4), (50, 0.2)]]
    episodes, iou = pooled_curve([a, b], budget=50)  # 10 is in the first fifth; 40 not in b
    assert episodes == [30, 50] and iou == pytest.approx([0.3, 0.4])
