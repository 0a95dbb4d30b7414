"""``rfdan feedback``: experience feedback by field spec estimation (paper section 3.3.1):
estimate, retrain, bootstrap, and the Figures 7a, 7b and 8 experiments.
"""
from __future__ import annotations

from pathlib import Path

import click

from rfdan.cli.options import (
    COUNT,
    EXPERIMENT_BUDGETS,
    SEED,
    THREADS,
    budget_option,
    feedback_agent_options,
    grid_options,
    make_grid,
    renamed,
    settings_option,
    spec_option,
)
from rfdan.feedback.estimate import deploy_and_estimate
from rfdan.registry import make_controller
from rfdan.world.pool import parse_pool_args


@click.group("feedback")
def feedback_group() -> None:
    """Experience feedback: deploy in a field, estimate its spec, retrain, bootstrap."""


@feedback_group.command("estimate")
@click.option("--controller", "controller_name", default="expert", show_default=True,
              help="the deployed controller: random, scan, scan-and-dwell, expert, or a model.pt")
@spec_option("--field", "field_ref", required=True,
             help="the field spec (simulates the field only)")
@spec_option("--assume-spec", "assume_ref", default=None,
              help="what scan-and-dwell and expert assume [default: the search space, since "
                   "the field spec is hidden]")
@click.option("--episodes", default=50, show_default=True, type=COUNT, help="field episodes")
@click.option("--seed", default=0, show_default=True, type=SEED, help="the deployment's seed")
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), required=True,
              help="the estimated spec file to write")
@click.option("--records", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="also keep the deployment records (.npz) here")
@click.option("--force", is_flag=True, help="replace --out and --records if they exist")
def feedback_estimate_command(controller_name: str, field_ref: str, assume_ref: str | None,
                              episodes: int, seed: int, out: Path, records: Path | None,
                              force: bool) -> None:
    """Deploy a controller in the field and estimate the field spec from what it saw."""
    click.echo(deploy_and_estimate(lambda assume: make_controller(controller_name, assume),
                                   field_ref, assume_ref, episodes, seed, out, records, force))


@feedback_group.command("retrain")
@click.option("--model", "parent", required=True, type=click.Path(path_type=Path),
              help="the trained model.pt to continue")
@renamed("--from", "--model")
@click.option("--pool", "pool_items", multiple=True, required=True,
              help="SPEC:WEIGHT entries, for example --pool est.yaml:0.7 specs/A.yaml:0.3")
@click.argument("more_pool_items", nargs=-1)
@click.option("--episodes", default=4000, show_default=True, type=COUNT, help="retraining episodes")
@click.option("--seed", default=0, show_default=True, type=SEED, help="the retraining's seed")
@click.option("--threads", type=THREADS, default=None, help="torch threads [default: the parent's]")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="run directory [default: runs/PARENT-retrained-seedN]")
@click.option("--resume", is_flag=True, help="continue the run in --out from its checkpoint")
def feedback_retrain_command(parent: Path, pool_items: tuple[str, ...],
                             more_pool_items: tuple[str, ...], episodes: int, seed: int,
                             threads: int | None, out: Path | None, resume: bool) -> None:
    """Fine-tune a trained model on a weighted pool of specs, as a new run naming its parent."""
    from rfdan.feedback.retrain import retrain
    pool = parse_pool_args([*pool_items, *more_pool_items])
    out = out or Path("runs") / f"{parent.parent.name}-retrained-seed{seed}"
    summary = retrain(parent, pool, out, episodes, seed, threads, resume)
    click.echo(f"retrained {summary['episodes']} episodes in {summary['wall_s']:.0f} s on "
               f"{pool.name} ({', '.join(f'{s.name} {w:.2f}' for s, w in zip(pool.specs, pool.weights))}); "
               f"eval cumulative IoU {summary['eval_cumulative_iou']}; model: {out / 'model.pt'}")


@feedback_group.command("bootstrap")
@spec_option("--lab", "lab_ref", default="A", show_default=True, help="the lab spec")
@spec_option("--field", "field_refs", multiple=True, required=True,
             help="field specs, in the order deployed")
@click.argument("more_fields", nargs=-1)
@click.option("--model", "start", default=None, type=click.Path(path_type=Path),
              help="start from this model.pt [default: train one on the lab spec]")
@renamed("--from", "--model")
@budget_option(EXPERIMENT_BUDGETS)
@feedback_agent_options
@click.option("--seed", default=0, show_default=True, type=SEED, help="the loop's seed")
@settings_option
@click.option("--out", type=click.Path(file_okay=False, path_type=Path),
              default=Path("results/bootstrap-loop"), show_default=True,
              help="the loop's results folder")
def feedback_bootstrap_command(lab_ref: str, field_refs: tuple[str, ...],
                               more_fields: tuple[str, ...], start: Path | None, budget: str,
                               agent: str, q_targets: str, seed: int,
                               settings: tuple[str, ...], out: Path) -> None:
    """The whole loop for each field in turn: deploy, estimate, pool, retrain, redeploy."""
    from rfdan.experiments.budgets import grid_settings
    from rfdan.experiments.figure7_8 import run_bootstrap
    path = run_bootstrap(lab_ref, [*field_refs, *more_fields], out, budget, agent,
                         None if start is None else str(start), seed,
                         q_targets=q_targets, settings=grid_settings(settings))
    click.echo(path.read_text())


@feedback_group.command("experiment")
@click.argument("names", nargs=-1, required=True)
@budget_option(EXPERIMENT_BUDGETS)
@feedback_agent_options
@grid_options
@settings_option
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="workspace [default: results/feedback-BUDGET]")
def feedback_experiment_command(names: tuple[str, ...], budget: str, agent: str,
                                q_targets: str, backend: str,
                                address: str | None, jobs: int | None,
                                wait_for_workers: float, threads: int, keep: Path | None,
                                tensorboard: bool, settings: tuple[str, ...],
                                out: Path | None) -> None:
    """The paper's experiments: estimate (Fig. 7a), retrain (Fig. 7b), bootstrap (Fig. 8), all.

    Resumable: run it again after an interruption and finished steps are kept.
    """
    from rfdan.experiments.budgets import grid_settings
    from rfdan.experiments.figure7_8 import run_feedback_experiments
    changes = grid_settings(settings)
    with make_grid(backend, address, jobs, threads, wait_for_workers, keep,
                   tensorboard) as grid:
        paths = run_feedback_experiments(list(names), budget,
                                         out or Path(f"results/feedback-{budget}"), agent, grid,
                                         q_targets=q_targets, settings=changes)
    for path in paths:
        click.echo(path.read_text())
