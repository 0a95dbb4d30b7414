"""--set KEY=VALUE on the grid commands (rfdan/experiments/budgets.py): checked like a config
file, the last word in every cell a budget trains, claimed by the workspace, and refused in one
line for the keys an experiment sets itself."""
from __future__ import annotations

import re

import pytest

from rfdan.errors import ConfigError, RfdanError
from rfdan.experiments import table3
from rfdan.experiments.budgets import grid_settings, open_experiment, with_settings


def test_settings_reach_every_cell_of_every_world_over_the_budgets_own_overrides():
    changes = grid_settings(["lr=0.001", "net.channels=4", "updates_per_iteration=2"])
    assert changes == (("lr", 0.001), ("channels", 4), ("updates_per_iteration", 2))
    quick = table3.BUDGETS["quick"]  # names channels 8 itself
    budget = with_settings(quick, changes)
    for env in table3.WORLDS:
        config = table3.cell_config(budget, "Predictive-DAN", env, 1)
        assert (config.lr, config.net.channels, config.updates_per_iteration) == (0.001, 4, 2)
        # everything else as the budget had it
        plain = table3.cell_config(quick, "Predictive-DAN", env, 1)
        assert config.replace(lr=plain.lr, channels=plain.net.channels,
                              updates_per_iteration=1) == plain
    assert with_settings(quick, ()) is quick


@pytest.mark.parametrize("setting, message", [
    ("episodes=10", "--set: episodes: set by the experiment itself"),
    ("seed=3", "--set: seed: set by the experiment itself"),
    ("lr=fast", "--set: lr: must be float, got 'fast'"),
    ("gamma=1.5", "--set: gamma: must be in [0, 1)"),
    ("bogus=1", "--set: bogus: unknown key"),
    ("lr", "--set: 'lr': must be KEY=VALUE"),
])
def test_bad_settings_are_one_line_naming_the_key(setting, message):
    with pytest.raises(ConfigError, match="^" + re.escape(message)):
        grid_settings([setting])


def test_the_workspace_claims_its_settings(tmp_path):
    out = tmp_path / "t3"
    b, _, _ = open_experiment(table3.BUDGETS, "quick", out, "unused", None, print,
                              settings=(("lr", 0.001),), table=3)
    assert dict(b.config)["lr"] == 0.001
    with pytest.raises(RfdanError, match="--out: .* holds an experiment run with"):
        open_experiment(table3.BUDGETS, "quick", out, "unused", None, print, table=3)
    open_experiment(table3.BUDGETS, "quick", out, "unused", None, print,  # the same: reused
                    settings=(("lr", 0.001),), table=3)


def test_the_commands_refuse_a_bad_setting_before_any_work(run_cli, tmp_path):
    for command in (["table", "3", "--budget", "quick"], ["reproduce", "table3"],
                    ["feedback", "experiment", "all"], ["demo"]):
        out = tmp_path / command[0]
        r = run_cli(*command, "--set", "lr=-1", "--out", out)
        assert r.code == 2, r.err
        assert r.err.strip().endswith("--set: lr: must be in (0, 1], got -1.0")
        assert len(r.err.strip().splitlines()) == 1 and not r.out
        assert not out.exists()
