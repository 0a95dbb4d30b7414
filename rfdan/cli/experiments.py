"""The experiment commands: ``rfdan table``, ``rfdan reproduce`` and ``rfdan demo``
(paper section 4). Each runs its cells through the grid runner and prints its report.
"""
from __future__ import annotations

from pathlib import Path

import click

from rfdan.cli.options import (
    BUDGET_HELP,
    CONFIG_HELP,
    COUNT,
    EXPERIMENT_BUDGETS,
    TABLE_BUDGETS,
    THREADS,
    budget_option,
    feedback_agent_options,
    force_option,
    grid_options,
    make_grid,
    settings_option,
)


def _table_numbers() -> list[str]:
    from rfdan.experiments import paper
    return [a.table for a in paper.ARTEFACTS if a.table is not None]


@click.command("table")
@click.argument("number", metavar="NUMBER")
@budget_option(TABLE_BUDGETS, help="quick (a smoke test), default (the documented figures), "
               "long; table 4 also long-warmup (long with rfdan's M warm-up in rows 1 and 5); "
               "4-settings quick, default and long-warmup; 4-reconstruction quick and default")
@click.option("--rows", default=None, metavar="1,6",
              help="table 4 only: run only these rows (1-6, G, 1F, 5F; comma-separated) and the "
              "stages they need; the table lists those rows [default: all]")
@grid_options
@settings_option
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="results folder [default: results/tableNUMBER-BUDGET]")
def table_command(number: str, budget: str, rows: str | None, backend: str,
                  address: str | None, jobs: int | None, wait_for_workers: float, threads: int,
                  keep: Path | None, tensorboard: bool, settings: tuple[str, ...],
                  out: Path | None) -> None:
    """Reproduce a table of the paper (2: dense vs ConvLSTM DANs; 3: four DAN
    configurations x three environments; 4: field state estimation; 4-settings: how
    table 4's settings are chosen on a simulated world that is not the field;
    4-reconstruction: which reconstructor table 4 uses, chosen there and tested on three
    seeds). Resumable."""
    from rfdan.experiments import paper
    from rfdan.experiments.artefact import RunRequest
    from rfdan.experiments.budgets import grid_settings
    from rfdan.log import logger
    changes = grid_settings(settings)
    artefact = next((a for a in paper.ARTEFACTS if a.table == number), None)
    if artefact is None:
        raise click.BadParameter(f"{number!r} is not one of {', '.join(map(repr, _table_numbers()))}.",
                                 param_hint="'NUMBER'")
    if rows is not None and "rows" not in artefact.options:
        owners = [a.table for a in paper.ARTEFACTS if "rows" in a.options and a.table]
        raise click.UsageError(f"--rows: only table {' and '.join(owners)} has rows to choose")
    picked = None if rows is None else tuple(r.strip() for r in rows.split(",") if r.strip())
    with make_grid(backend, address, jobs, threads, wait_for_workers, keep,
                   tensorboard) as grid:
        paths = artefact.run(RunRequest(budget, out, grid, logger("experiments"), rows=picked,
                                        settings=changes))
    click.echo(paths[0].read_text())


@click.command("demo")
@click.option("--episodes", type=COUNT, default=None,
              help="DAN training episodes [default: 14400, about 3.5 minutes here]")
@click.option("--config", "config_ref", default="convlstm-warmup", show_default=True,
              help=f"the DAN's config (convlstm: the paper's DAN): {CONFIG_HELP}")
@click.option("--threads", type=THREADS, default=None,
              help="torch threads of the training (the demo runs alone) [default: 2, or 1 "
                   "on a machine of one core]")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path),
              default=Path("results/demo"), show_default=True, help="results folder")
@click.option("--tensorboard", is_flag=True,
              help="the DAN's run also writes OUT/runs/RUN/tensorboard/ (extra [tb])")
@settings_option
def demo_command(episodes: int | None, config_ref: str, threads: int | None, out: Path,
                 tensorboard: bool, settings: tuple[str, ...]) -> None:
    """Train a ConvLSTM-DAN on A and test it beside random, scan and expert (Figure 6a)."""
    from rfdan.experiments.budgets import grid_settings
    from rfdan.experiments.demo import EPISODES, run_demo
    from rfdan.limits import max_threads
    path = run_demo(out, episodes or EPISODES, threads or min(2, max_threads()),
                    config_ref=config_ref, settings=grid_settings(settings),
                    tensorboard=tensorboard)
    click.echo(path.read_text())


@click.command("reproduce")
@click.argument("targets", nargs=-1, metavar="[all|TARGET]...")
@budget_option(EXPERIMENT_BUDGETS, help=BUDGET_HELP)
@feedback_agent_options
@grid_options
@settings_option
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="results folder [default: results/reproduce-BUDGET]")
def reproduce_command(targets: tuple[str, ...], budget: str, agent: str, q_targets: str,
                      backend: str, address: str | None, jobs: int | None,
                      wait_for_workers: float, threads: int, keep: Path | None,
                      tensorboard: bool, settings: tuple[str, ...], out: Path | None) -> None:
    """The paper's tables and figures in one report (report.md, results.json, PNGs).

    TARGET: table2, table3, table4, fig6, fig7, fig8 (rfdan/experiments/paper.py lists
    them). Every cell runs through one grid runner, on this machine or a Dask cluster; resumable.
    --agent and --q-targets choose the DAN of Figures 7-8 (the other targets name theirs).
    """
    from rfdan.experiments.budgets import grid_settings
    from rfdan.experiments.reproduce import check_request, reproduce
    targets = tuple(check_request(list(targets), budget))
    changes = grid_settings(settings)
    with make_grid(backend, address, jobs, threads, wait_for_workers, keep,
                   tensorboard) as grid:
        path = reproduce(list(targets) or ["all"], budget, out, grid, agent=agent,
                         q_targets=q_targets, settings=changes)
    click.echo(str(path))


@click.command("kept-report")
@click.argument("keep", type=click.Path(file_okay=False, path_type=Path))
@budget_option(TABLE_BUDGETS, help="the budget the kept grid ran (its cells and episodes; "
                                   "long-warmup: a Table 4 run's)")
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="write the report here (atomically) [default: print it]")
@force_option("--out")
def kept_report_command(keep: Path, budget: str, out: Path | None, force: bool) -> None:
    """Tables 2-4 and Figures 7-8 from a grid's kept cells (--keep KEEP): scores so far,
    whether each run had flattened, and the cost (Table 4 where a run of it keeps its
    cells there)."""
    from rfdan.experiments.kept_report import kept_report, write_kept_report
    if out is None:
        click.echo(kept_report(keep, budget), nl=False)
    else:
        click.echo(str(write_kept_report(keep, out, budget, force)))
