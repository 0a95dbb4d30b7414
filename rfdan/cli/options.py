"""The options and helpers the ``rfdan`` commands share (every module of ``rfdan/cli/``):
seeds, spec help, the progress bar, the grid runner's options, the feedback agent's.
"""
from __future__ import annotations

import contextlib
import sys
from collections.abc import Callable, Iterator

import click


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

SPEC_HELP = ("spec file, pool file, or the name of a shipped spec "
             "(A, B1, B2, C1, C2, F1, F2, F3)")


def grid_options(command: Callable) -> Callable:
    """The grid runner's options (``rfdan/experiments/grid.py``), shared by every experiment command."""
    options = [
        click.option("--backend", type=click.Choice(["local", "dask"]), default="local",
                     show_default=True, help="local process pool, or Dask distributed"),
        click.option("--address", default=None,
                     help="a running Dask scheduler (tcp://HOST:8786) [default with dask: "
                          "start a LocalCluster]"),
        click.option("--jobs", type=click.IntRange(min=1), default=None,
                     help="cells run side by side [default: the cores this process may use, "
                          "e.g. a SLURM job's allocation]"),
        click.option("--wait-for-workers", type=click.FloatRange(min=1, max=7 * 86400),
                     default=600, show_default=True, metavar="SECONDS",
                     help="with --address: how long to wait for the first worker to join "
                          "(queued batch jobs may take long)"),
        click.option("--threads", type=click.IntRange(min=1), default=1, show_default=True,
                     help="torch and numba threads per cell"),
    ]
    for option in reversed(options):
        command = option(command)
    return command


def make_grid(backend: str, address: str | None, jobs: int | None, threads: int,
              wait_for_workers: float = 600.0):
    from rfdan.experiments.grid import Grid
    return Grid(backend=backend, address=address, jobs=jobs, threads=threads,
                wait_for_workers=wait_for_workers)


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
