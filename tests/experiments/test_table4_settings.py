"""Table 4's settings chosen on the selection world (rfdan/experiments/table4_settings.py)."""
from __future__ import annotations

import json

import pytest

from rfdan.experiments.table4 import LOOKS
from rfdan.experiments.table4_settings import BUDGETS, choose, selection_spec
from rfdan.feedback.estimate import SearchSpace
from rfdan.world.spec_file import load_spec


def test_selection_world_is_drawn_from_the_search_space_and_is_not_the_field():
    spec, again = selection_spec(), selection_spec()
    assert spec.to_yaml() == again.to_yaml()                      # a fixed draw
    space, c2 = SearchSpace(), load_spec("C2")
    assert 1 <= spec.number.lo <= spec.number.hi <= space.max_pairs
    assert space.width[0] <= spec.width.lo <= spec.width.hi <= space.width[1]
    assert space.period[0] <= spec.period.lo <= spec.period.hi <= space.period[1]
    assert 1 <= spec.duty_cycle.lo <= spec.duty_cycle.hi < spec.period.lo
    assert (spec.bands, spec.steps, spec.receiver_bands) == (c2.bands, c2.steps, c2.receiver_bands)
    for name in ("C1", "C2"):
        other = load_spec(name)
        assert (spec.number, spec.width, spec.period, spec.duty_cycle) != \
            (other.number, other.width, other.period, other.duty_cycle)
    assert selection_spec(5).to_yaml() != spec.to_yaml()


def test_choose_follows_the_stated_rules_by_hand():
    b = BUDGETS["quick"]                                  # birnn / unet, 4 iterations, 2 lrs, seed 0
    recon = {f"recon-{a}-4-{k}": {"reconstructor": {"iou_unobserved": v}}
             for (a, k), v in zip([(a, k) for a in b.architectures for k in LOOKS],
                                  [0.30, 0.41, 0.40, 0.10])}
    lrs = {"lr0.005-seed0": {"block_iou_last33": 0.2}, "lr0.01-seed0": {"block_iou_last33": 0.3}}
    chosen = choose({**recon, **lrs}, b)
    assert chosen == {"reconstructor": ("birnn", 4, "lab+scan+random"), "lr": 0.01}
    # The long budget chooses a length only: its lr is the trainer's.
    long = BUDGETS["long-warmup"]
    recon = {f"recon-birnn-{i}-lab+scan+random": {"reconstructor": {"iou_unobserved": v}}
             for i, v in zip(long.iterations, [0.2, 0.3, 0.25])}
    assert choose(recon, long) == {"reconstructor": ("birnn", 1500, "lab+scan+random"), "lr": None}


@pytest.mark.slow
def test_settings_quick_runs_writes_its_choice_and_resumes(run_cli, tmp_path):
    out = tmp_path / "s"
    r = run_cli("table", "4-settings", "--budget", "quick", "--jobs", "1", "--out", out)
    assert r.code == 0, r.err
    assert "No C2 episode is used" in r.out and "| persistent state (baseline) |" in r.out
    results = json.loads((out / "results.json").read_text())
    assert set(results["reconstructor"]) == {f"{a}-4-{k}" for a in ("birnn", "unet") for k in LOOKS}
    assert results["chosen"]["lr"] in (0.005, 0.01)
    assert load_spec(str(out / "S.yaml")).to_yaml() == selection_spec().to_yaml()
    r = run_cli("table", "4-settings", "--budget", "quick", "--jobs", "1", "--out", out)
    assert r.code == 0 and "ran 0 cells" in r.out
