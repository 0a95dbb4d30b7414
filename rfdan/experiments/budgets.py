"""Budgets: how much each experiment command trains, by name, and the workspace's claim.

Not a paper concept (the paper gives no training budgets). Every experiment command has
the budgets ``quick`` (a smoke run of seconds), ``default`` (what one session here runs)
and ``long`` (the paper's level, hours of CPU); each command's budget is a frozen
dataclass of its own numbers. :func:`claim_workspace` writes those numbers into the
workspace, so that a workspace made under other numbers is refused, never silently reused.
"""
from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

from rfdan.atomic import atomic_write_json, claim_folder, read_json
from rfdan.dan.config import TrainConfig, apply_settings, parse_settings
from rfdan.errors import ConfigError, RfdanError
from rfdan.grid import Grid

BUDGET_NAMES = ("quick", "default", "long")  # every experiment command has these three


# The trainer's overrides at the experiments' default budgets (2,000 episodes a cell): at
# budgets this short, 16-episode batches learn more per CPU second than 64, and lr 0.005
# lets M leave the all-off prior within the budget's 125 gradient steps, where 0.002 left
# 2 of 3 seeds staring at one band (docs/notebook/learning-per-cpu-minute.md,
# "learning rate"). lr 0.005 is now the
# trainer's default too; it stays named here so the budgets' headers and workspaces keep it.
SHORT_BUDGET = (("batch_episodes", 16), ("learn_batch", 16), ("eval_every", 25),
                ("epsilon_decay_episodes", 1000), ("lr", 0.005))


def overrides_text(config: tuple[tuple[str, Any], ...]) -> str:
    """A budget's trainer overrides as a table header says them: ``batch_episodes 16, ...``."""
    return ", ".join(f"{key} {value}" for key, value in config) or "none"


Settings = tuple[tuple[str, Any], ...]  # trainer overrides, (key, value) in order

# What an experiment sets itself, cell by cell (its rows, budget, seeds, fine-tuning): a
# grid command's --set may not change it.
OWNED_KEYS = ("agent", "reward", "q_targets", "episodes", "long_episodes", "seed", "stream",
              "parent", "threads", "supervision")


def grid_settings(settings: tuple[str, ...] | list[str]) -> Settings:
    """A grid command's ``--set KEY=VALUE`` settings, checked as ``rfdan train --set``
    checks them (each value as the same key in a config file) and refusing the keys an
    experiment sets itself (:data:`OWNED_KEYS`)."""
    changes = parse_settings(settings)
    for key in changes:
        if key in OWNED_KEYS:
            raise ConfigError(f"--set: {key}: set by the experiment itself, cell by cell (its "
                              f"rows, budget and seeds); --set takes the trainer's other keys")
    apply_settings(TrainConfig(), changes)  # checked as a config file's keys are
    return tuple(changes.items())


def with_settings(budget: Any, settings: Settings) -> Any:
    """``budget`` with ``settings`` appended to each of its trainer overrides (``config``,
    ``multiclass_config``): the last word on those keys in every cell it trains, named in
    its tables' headers and in its workspace's claim."""
    if not settings:
        return budget
    return dataclasses.replace(budget, **{
        f.name: tuple(getattr(budget, f.name)) + tuple(settings)
        for f in dataclasses.fields(budget) if f.name == "config" or f.name.endswith("_config")})


def pick_budget(budgets: dict[str, Any], name: str, settings: Settings = ()) -> Any:
    """A named budget of an experiment command, with ``settings`` (``--set``) applied; an
    unknown name is a one-line error."""
    if name not in budgets:
        raise RfdanError(f"--budget: unknown budget {name!r} (choose from {', '.join(budgets)})")
    return with_settings(budgets[name], settings)


def budget_settings(budget: Any) -> dict[str, Any]:
    """A budget's numbers, so a workspace made under other numbers is never reused."""
    return {k: list(v) if isinstance(v, tuple) else v for k, v in budget.__dict__.items()}


def claim_workspace(root: Path, settings: dict[str, Any]) -> None:
    """Refuse to mix budgets or agents in one workspace: cached steps would be reused."""
    settings = json.loads(json.dumps(settings))  # tuples to lists, as read back
    claim_folder(root, "--out")  # never someone else's files
    path = root / "settings.json"
    if path.is_file():
        saved = read_json(path, "the experiment's settings file")
        if saved != settings:
            raise RfdanError(f"--out: {root} holds an experiment run with {saved}; this one "
                             f"asks for {settings} (choose another --out)")
    else:
        atomic_write_json(path, settings)


def open_experiment(budgets: dict[str, Any], name: str, out: str | Path | None,
                    default_out: str, grid: Grid | None, log: Callable[[str], None],
                    settings: Settings = (), **claim: Any) -> tuple[Any, Grid, Path]:
    """What every table and figure runner does first: the named budget with ``settings``
    (an unknown name is one line), the grid (one job in this process unless given), the
    results folder, and the workspace's claim on the budget's numbers and ``claim``."""
    budget = pick_budget(budgets, name, settings)
    grid = grid or Grid(jobs=1, log=log)
    root = Path(out or default_out)
    claim_workspace(root, {"budget": name, **claim, **budget_settings(budget)})
    return budget, grid, root
