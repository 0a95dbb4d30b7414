"""The options and helpers the ``rfdan`` commands share (every module of ``rfdan/cli/``).

One vocabulary on the command line: the same thing has the same option name and type in
every command (``tests/cli/test_vocabulary.py`` walks them all).

- ``--spec`` / ``--field`` / ``--lab`` / ``--assume-spec``: a spec (file or shipped name;
  the help lists the shipped ones, and the shell completes them).
- ``--controller``: what looks, by name or model file.
- ``--model``: a model file a command reads (a DAN to retrain, a reconstructor to score).
- ``--looks``: the controller whose looks are used.
- ``--budget``: a ``click.Choice`` of the command's budgets.
- ``--seed``: a whole number >= 0.
- ``--episodes``, ``--jobs``, ``--threads``: whole numbers >= 1.
- ``--out``: where results go.
- ``--config``: a training config (file or shipped preset, listed).
- ``--force``: replace a named output file rfdan did not write (:func:`force_option`).
- ``--vecnormalize``: an SB3 model's VecNormalize statistics (:func:`vecnormalize_option`).

Old spellings users may have in scripts (``--from``, ``--png``) give one line naming the
new one (:func:`renamed`).
"""
from __future__ import annotations

import contextlib
import sys
from collections.abc import Callable, Iterator
from pathlib import Path

import click

from rfdan.shipped import CONFIG_DIR, SPEC_DIR, shipped_names


@contextlib.contextmanager
def progress_bar(length: int, label: str) -> Iterator[Callable[..., None]]:
    """A progress bar on stderr when it is a terminal; silent otherwise (logs, CI).

    Yields ``update(done, info=None)``; ``info`` is shown beside the bar.
    """
    if not sys.stderr.isatty():
        yield lambda done, info=None: None
        return
    with click.progressbar(length=length, label=label, file=sys.stderr,
                           item_show_func=lambda info: info) as bar:
        yield bar.update


SEED = click.IntRange(min=0)  # seeds feed numpy's SeedSequence, which takes no negatives
COUNT = click.IntRange(min=1)  # episodes, jobs, iterations


class Threads(click.ParamType):
    """``--threads``: a whole number from 1 to the machine's cores (more only thrashes, or
    makes the OpenMP runtime fail to start its threads)."""
    name = "integer"

    def convert(self, value, param, ctx):
        from rfdan.limits import max_threads
        n = COUNT.convert(value, param, ctx)
        if n > max_threads():
            self.fail(f"{n} threads on a machine of {max_threads()} cores; more threads than "
                      "cores only slow torch and numba down", param, ctx)
        return n


THREADS = Threads()

SHIPPED_SPECS = shipped_names(SPEC_DIR)
SHIPPED_CONFIGS = shipped_names(CONFIG_DIR)
SPEC_HELP = ("spec file, pool file, or the name of a shipped spec ("
             + ", ".join(SHIPPED_SPECS) + ")")
CONFIG_HELP = "a config file or a shipped preset (" + ", ".join(SHIPPED_CONFIGS) + ")"

# Each command's budgets (the experiment modules' BUDGETS keys; a test holds them equal,
# so that the CLI need not import torch to list them).
EXPERIMENT_BUDGETS = ("quick", "default", "long")
TABLE_BUDGETS = (*EXPERIMENT_BUDGETS, "long-warmup")  # table 4 and 4-settings add it
TRAIN_BUDGETS = ("default", "long")
BUDGET_HELP = "quick (a smoke test, minutes), default (the documented figures) or long"


def complete_specs(ctx: click.Context, param: click.Parameter, incomplete: str) -> list:
    """Shell completion of a spec option: the shipped names, then files."""
    from click.shell_completion import CompletionItem
    names = [CompletionItem(n) for n in SHIPPED_SPECS if n.startswith(incomplete)]
    return names + [CompletionItem(incomplete, type="file")]


def spec_option(*names: str, help: str, **kwargs) -> Callable:
    """A spec option (``--spec``, ``--field``, ...): the shipped specs in its help."""
    return click.option(*names, help=f"{help}: {SPEC_HELP}", shell_complete=complete_specs,
                        **kwargs)


def budget_option(choices: tuple[str, ...], help: str = BUDGET_HELP) -> Callable:
    return click.option("--budget", type=click.Choice(choices), default="default",
                        show_default=True, help=help)


def force_option(option: str) -> Callable:
    """``--force``: replace what ``option`` names though rfdan did not write it (the output
    policy, ``rfdan/atomic.py``)."""
    return click.option("--force", is_flag=True,
                        help=f"replace {option}'s file even if rfdan did not write it (a "
                             "link there is replaced, never followed)")


def vecnormalize_option(command: Callable) -> Callable:
    """``--vecnormalize``: an SB3 model's VecNormalize statistics (``rfdan/envs/external.py``)."""
    return click.option("--vecnormalize", "vecnormalize", default=None,
                        type=click.Path(dir_okay=False),
                        help="the VecNormalize statistics a MODEL.zip was trained with "
                             "[default: vecnormalize.pkl beside it, or in rl-zoo3's "
                             "RUN/ENV/ folder]")(command)


def renamed(old: str, new: str) -> Callable:
    """An old spelling kept only to say, in one line, what it is called now."""
    def refuse(ctx: click.Context, param: click.Parameter, value: object) -> None:
        if value is not None:
            raise click.UsageError(f"{old} is now {new} (same meaning); write {new} "
                                   f"{value if value is not True else ''}".rstrip(), ctx)
    # A name of its own: the new option may keep the old one's parameter name.
    return click.option(old, "renamed_" + old.strip("-").replace("-", "_"), hidden=True,
                        expose_value=False, default=None,
                        callback=refuse, is_eager=True, help=f"old spelling of {new}")


def grid_options(command: Callable) -> Callable:
    """The grid runner's options (``rfdan/grid/runner.py``), shared by every experiment command."""
    options = [
        click.option("--backend", type=click.Choice(["local", "dask"]), default="local",
                     show_default=True, help="local process pool, or Dask distributed"),
        click.option("--address", default=None,
                     help="a running Dask scheduler (tcp://HOST:8786) [default with dask: "
                          "start a LocalCluster]"),
        click.option("--jobs", type=COUNT, default=None,
                     help="cells run side by side [default: the cores this process may use, "
                          "e.g. a SLURM job's allocation]"),
        click.option("--wait-for-workers", type=click.FloatRange(min=1, max=7 * 86400),
                     default=600, show_default=True, metavar="SECONDS",
                     help="with --address: how long to wait for the first worker to join "
                          "(queued batch jobs may take long)"),
        click.option("--threads", type=THREADS, default=1, show_default=True,
                     help="torch and numba threads per cell"),
        click.option("--keep", type=click.Path(file_okay=False, path_type=Path), default=None,
                     help="also copy each finished cell (its result, its runs' final and best "
                          "weights and curves; no checkpoints) to DIR/OUT-NAME as it finishes, "
                          "a folder to commit; cells kept there are restored, not rerun"),
        click.option("--tensorboard", is_flag=True,
                     help="each training run also writes OUT/runs/RUN/tensorboard/ (extra "
                          "[tb]; view with: tensorboard --logdir OUT/runs); not part of a "
                          "cell's identity, so kept and finished cells stay valid"),
    ]
    for option in reversed(options):
        command = option(command)
    return command


def make_grid(backend: str, address: str | None, jobs: int | None, threads: int,
              wait_for_workers: float = 600.0, keep: Path | None = None,
              tensorboard: bool = False):
    from rfdan.grid import Grid
    if tensorboard:  # a missing extra is one line before any cell runs (the grid knows no DAN)
        from rfdan.dan.tensorboard import check_tensorboard
        check_tensorboard()
    return Grid(backend=backend, address=address, jobs=jobs, threads=threads,
                wait_for_workers=wait_for_workers, keep=None if keep is None else str(keep),
                tensorboard=tensorboard)


def settings_option(command: Callable) -> Callable:
    """``--set KEY=VALUE`` of the grid commands: a trainer setting of every cell they train
    (``rfdan/experiments/budgets.py``'s ``grid_settings`` checks it)."""
    return click.option(
        "--set", "settings", multiple=True, metavar="KEY=VALUE",
        help="change one trainer setting in every cell, checked as in a config file; the "
             "last word over the budget's own overrides, named in the tables' headers "
             "(repeatable: --set updates_per_iteration=2 --set lr=0.0025; not the keys the "
             "experiment sets: agent, reward, q_targets, episodes, seed, threads, ...)")(command)


def feedback_agent_options(command: Callable) -> Callable:
    """``--agent`` and ``--q-targets`` of the Figures 7-8 experiments; the defaults are
    the paper's (``PAPER_AGENT``, ``PAPER_Q_TARGETS`` in rfdan/experiments/figure7_8.py)."""
    from rfdan.dan.config import AGENTS, Q_TARGETS
    options = [
        click.option("--agent", type=click.Choice(AGENTS), default="predictive",
                     show_default=True,
                     help="the DAN of Figures 7-8 (the paper's: predictive, section 4.3)"),
        click.option("--q-targets", type=click.Choice(Q_TARGETS), default="taken",
                     show_default=True,
                     help="its Q rule: taken (the paper's one-step DQN) or all (rfdan's "
                          "all-action targets)"),
    ]
    for option in reversed(options):
        command = option(command)
    return command
