"""One vocabulary on the command line (rfdan/cli/options.py): every command's options walked.

The same thing has the same option name and type in every command; budgets are choices
equal to the experiment modules' budgets; spec and config options list what ships; every
option says what it is; old spellings give one line naming the new one; completion works.
"""
from __future__ import annotations

import os
import subprocess
import sys

import click
import pytest

from rfdan.cli import cli
from rfdan.cli.options import (EXPERIMENT_BUDGETS, TABLE_BUDGETS, TRAIN_BUDGETS,
                               complete_specs)
from rfdan.shipped import CONFIG_DIR, SPEC_DIR, shipped_names


def commands(command: click.Command = cli, path: tuple[str, ...] = ("rfdan",)):
    """Every leaf command, with its words."""
    if isinstance(command, click.Group):
        for name, sub in sorted(command.commands.items()):
            yield from commands(sub, (*path, name))
    else:
        yield " ".join(path), command


def options():
    """Every visible option of every command: (command words, its long name, the option)."""
    for where, command in commands():
        for param in command.params:
            if isinstance(param, click.Option) and not param.hidden:
                long = max(param.opts, key=len)
                if long != "--help":
                    yield where, long, param


ALL = list(options())
SPEC_OPTIONS = {"--spec", "--field", "--lab", "--assume-spec"}


def test_the_walk_sees_every_command():
    names = {where for where, _ in commands()}
    assert {"rfdan train", "rfdan eval", "rfdan table", "rfdan feedback retrain",
            "rfdan store sample", "rfdan reconstruct score", "rfdan show"} <= names
    assert len(ALL) > 80


@pytest.mark.parametrize("where, name, option", ALL, ids=[f"{w} {n}" for w, n, _ in ALL])
def test_every_option_says_what_it_is(where, name, option):
    assert option.help and len(option.help) > 8, f"{where} {name}: no help"


def _kind(option: click.Option) -> tuple:
    t = option.type
    if isinstance(t, click.IntRange):
        return ("int", t.min, t.max)
    if isinstance(t, click.Choice):
        return ("choice",)
    if isinstance(t, click.Path):
        return ("path",)
    if isinstance(t, click.types.FloatRange):
        return ("float", t.min, t.max)
    return (t.name,)


# The type each shared name has wherever it appears.
KINDS = {"--seed": ("int", 0, None), "--episodes": ("int", 1, None), "--jobs": ("int", 1, None),
         "--threads": ("integer",), "--iterations": ("int", 1, None),
         "--block": ("int", 1, None), "--budget": ("choice",), "--agent": ("choice",),
         "--q-targets": ("choice",), "--backend": ("choice",), "--out": ("path",),
         "--model": ("path",), "--controller": ("text",), "--looks": ("text",),
         "--config": ("text",), "--wait-for-workers": ("float", 1, 7 * 86400),
         **{name: ("text",) for name in SPEC_OPTIONS}}


@pytest.mark.parametrize("name", sorted(KINDS))
def test_a_name_has_one_type_in_every_command(name):
    seen = {where: _kind(option) for where, n, option in ALL if n == name}
    assert seen, f"{name}: in no command"
    assert set(seen.values()) == {KINDS[name]}, (name, seen)


def test_no_two_names_for_a_model_or_a_picture():
    names = {n for _, n, _ in ALL}
    assert not names & {"--from", "--png", "--parent", "--start"}


def test_budgets_are_the_experiment_modules_budgets():
    from rfdan.experiments import figure6, figure7_8, reproduce, table2, table3, table4, table4_settings
    budgets = {where: tuple(option.type.choices) for where, n, option in ALL if n == "--budget"}
    assert set(budgets["rfdan table"]) == {*table2.BUDGETS, *table3.BUDGETS, *table4.BUDGETS,
                                           *table4_settings.BUDGETS} == set(TABLE_BUDGETS)
    assert set(budgets["rfdan reproduce"]) == set(reproduce.BUDGET_NAMES) == \
        set(figure6.BUDGETS) == set(EXPERIMENT_BUDGETS)
    for where in ("rfdan feedback bootstrap", "rfdan feedback experiment"):
        assert set(budgets[where]) == set(figure7_8.BUDGETS)
    assert budgets["rfdan train"] == TRAIN_BUDGETS
    assert {option.default for where, n, option in ALL if n == "--budget"} == {"default"}


def test_spec_and_config_options_list_what_ships():
    specs, configs = shipped_names(SPEC_DIR), shipped_names(CONFIG_DIR)
    assert {"A", "C2", "multiclass"} <= set(specs) and "predictive" in configs
    for where, name, option in ALL:
        if name in SPEC_OPTIONS:
            assert all(s in option.help for s in specs), (where, name)
            assert option._custom_shell_complete is complete_specs, (where, name)
        if name == "--config":
            assert all(c in option.help.replace("-\n", "-") for c in configs), where


@pytest.mark.parametrize("args, old, new", [
    (("feedback", "retrain", "--from", "lab.pt", "--pool", "A:1"), "--from", "--model"),
    (("feedback", "bootstrap", "--field", "F1", "--from", "lab.pt"), "--from", "--model"),
    (("show", "--png", "x.png"), "--png", "--out"),
])
def test_an_old_spelling_is_one_line_naming_the_new(run_cli, tmp_path, args, old, new):
    r = run_cli(*args)
    assert r.code == 2 and len(r.err.strip().splitlines()) == 1, r.err
    assert f"{old} is now {new}" in r.err
    assert not list(tmp_path.iterdir())


def test_version(run_cli):
    import rfdan
    r = run_cli("--version")
    assert r.code == 0 and rfdan.__version__ in r.out


def _complete(words: str, env_var: str = "bash_complete") -> str:
    env = {**os.environ, "COMP_WORDS": words, "COMP_CWORD": str(len(words.split()) - 1),
           "_RFDAN_COMPLETE": env_var}
    return subprocess.run([sys.executable, "-m", "rfdan.cli"], env=env, capture_output=True,
                          text=True, timeout=120).stdout


def test_shell_completion_completes_commands_choices_and_shipped_specs():
    assert "_rfdan_completion" in _complete("rfdan", "bash_source")
    assert "plain,table" in _complete("rfdan tab").splitlines()
    assert {"plain,C1", "plain,C2"} <= set(_complete("rfdan train --spec C").splitlines())
    assert "plain,long-warmup" in _complete("rfdan table 4 --budget l").splitlines()


def test_python_dash_m_rfdan_is_the_console_script():
    import subprocess
    import sys
    done = subprocess.run([sys.executable, "-m", "rfdan", "--version"], capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0 and "version" in done.stdout, done.stderr
    bad = subprocess.run([sys.executable, "-m", "rfdan", "eval", "--controller", "nobody"],
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and bad.stderr.startswith("rfdan eval: error:"), bad.stderr
