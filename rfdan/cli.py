"""The ``rfdan`` command line: each command parses its options and calls one library function.

Bad input (a malformed spec, an unknown controller, a wrong flag) prints one line,
``rfdan <command>: error: ...``, and exits with code 2, never a traceback.
"""
from __future__ import annotations

import sys
from pathlib import Path

import click

from rfdan.atomic import atomic_write_json, check_writable
from rfdan.cli_field import reconstruct_group, store_group
from rfdan.cli_options import SEED, SPEC_HELP, grid_options, make_grid, progress_bar
from rfdan.evaluate import evaluate
from rfdan.registry import make_controller
from rfdan.show import show_episode
from rfdan.config import AGENTS, DEVICES, REWARDS, resolve_train_config
from rfdan.pool import cover_of, load_source
from rfdan.errors import Interrupted, RfdanError
from rfdan.spec_file import load_spec

@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="rfdan")
def cli() -> None:
    """rfdan: learned sensor control for RF spectrum monitoring (Deep Anticipatory Networks)."""


@cli.command("eval")
@click.option("--controller", "controller_name", default="scan", show_default=True,
              help="random, scan, scan-and-dwell, expert, a trained runs/NAME/model.pt, "
                   "zoo:NAME (shipped, see 'rfdan zoo'), a stable-baselines3 MODEL.zip, "
                   "or a MODULE:NAME policy")
@click.option("--spec", "spec_ref", default="A", show_default=True, help=SPEC_HELP)
@click.option("--assume-spec", "assume_ref", default=None,
              help="the spec scan-and-dwell and expert assume [default: --spec]")
@click.option("--episodes", default=100, show_default=True, type=int)
@click.option("--seed", default=0, show_default=True, type=SEED)
@click.option("--block", default=5, show_default=True, type=int, help="block IoU length, steps")
@click.option("--late-from", default=None, type=int,
              help="first step of the late block-IoU average [default: 40% of the episode]")
@click.option("--json", "json_path", type=click.Path(dir_okay=False, path_type=Path),
              help="also write the results as JSON here")
@click.option("--looks", "looks_name", default=None,
              help="diagnostic: look where this controller looks, predict with --controller")
def eval_command(controller_name: str, spec_ref: str, assume_ref: str | None, episodes: int,
                 seed: int, block: int, late_from: int | None, json_path: Path | None,
                 looks_name: str | None) -> None:
    """Evaluate a controller on fresh episodes of a spec and print the IoU table."""
    if json_path is not None:
        check_writable(json_path, "--json")  # before the evaluation, not after it
    spec = load_source(spec_ref)
    assumed = load_spec(assume_ref) if assume_ref else cover_of(spec)
    controller = make_controller(controller_name, assumed, looks=looks_name)
    label = controller_name if looks_name is None else controller.name
    with progress_bar(episodes, "evaluating") as update:
        result = evaluate(controller, spec, episodes=episodes, seed=seed, block=block,
                          late_from=late_from, label=label, progress=update)
    click.echo(result.table())
    if json_path is not None:
        atomic_write_json(json_path, result.to_json())
        click.echo(f"wrote {json_path}")


@cli.command("train")
@click.option("--spec", "spec_ref", default="A", show_default=True, help=SPEC_HELP)
@click.option("--agent", type=click.Choice(AGENTS), default=None,
              help="which DAN [default: the config's, convlstm]")
@click.option("--config", "config_ref", default=None,
              help="training config file or shipped preset [default: the agent's preset]")
@click.option("--reward", type=click.Choice(REWARDS), default=None, help="Q's IoU reward")
@click.option("--budget", type=click.Choice(["default", "long"]), default="default",
              show_default=True, help="training episodes: the config's episodes or long_episodes")
@click.option("--episodes", type=int, default=None, help="training episodes (overrides --budget)")
@click.option("--seed", type=SEED, default=None, help="[default: the config's, 0]")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="run directory [default: runs/SPEC-AGENT-seedN]")
@click.option("--threads", type=click.IntRange(min=1), default=None,
              help="torch threads [default: the config's, 1]")
@click.option("--device", type=click.Choice(DEVICES), default=None,
              help="where torch computes: auto picks CUDA when present [default: the config's, "
                   "auto]")
@click.option("--resume", is_flag=True,
              help="continue the run in --out from its checkpoint, with its saved config "
                   "(with --episodes N: extend it to N episodes)")
def train_command(spec_ref: str, agent: str | None, config_ref: str | None, reward: str | None,
                  budget: str, episodes: int | None, seed: int | None, threads: int | None,
                  device: str | None, out: Path | None, resume: bool) -> None:
    """Train a DAN agent; writes config, metrics, timing and checkpoints to --out."""
    from rfdan.train import train  # torch loads only for the commands that need it

    config = resolve_train_config(config_ref, agent, reward, budget, episodes, seed, threads,
                                  device)
    spec = load_source(spec_ref)
    if resume and out is None:
        raise RfdanError("--resume: needs --out, the run directory to continue")
    out = out or Path("runs") / f"{spec.name}-{config.agent}-seed{config.seed}"
    given = click.get_current_context().get_parameter_source
    expect = {key: value for key, param, value in (("spec", "spec_ref", spec),
                                                    ("agent", "agent", agent),
                                                    ("reward", "reward", reward),
                                                    ("seed", "seed", seed))
              if given(param) == click.core.ParameterSource.COMMANDLINE}
    with progress_bar(config.episodes, "training") as update:
        def show(done: int, row: dict) -> None:
            rate = f"{row['env_steps_per_s']} env-steps/s"
            if row["collapsed"]:  # say why a run slowed down, instead of only being slow
                rate += (f" (under a third of this run's best, {row['peak_env_steps_per_s']}: "
                         "is another job using the cores?)")
            # a warm-up iteration has no train IoU: the expert chose its looks
            what = (f"train IoU {row['train_iou']:.3f}" if "train_iou" in row else
                    f"{'Q' if 'loss_q' in row else 'M'} warm-up on the expert's looks")
            update(done, f"{what}, {rate}")
            if "eval_cumulative_iou" in row and not sys.stderr.isatty():
                click.echo(f"episodes {row['episodes']}: eval cumulative IoU "
                           f"{row['eval_cumulative_iou']}, block IoU late "
                           f"{row['eval_block_iou_late']} ({row['wall_s']:.0f} s, {rate})",
                           err=True)
        summary = train(spec, config, out, resume=resume, progress=show,
                        extend_to=episodes if resume else None, expect=expect,
                        threads=threads if resume else None,
                        device=device if resume else None)
    click.echo(f"trained {summary['episodes']} episodes in {summary['wall_s']:.0f} s "
               f"on {summary['device']}; "
               f"eval cumulative IoU {summary['eval_cumulative_iou']}, block IoU late "
               f"{summary['eval_block_iou_late']}; model: {out / 'model.pt'}")


@cli.command("show")
@click.option("--controller", "controller_name", default="scan", show_default=True)
@click.option("--spec", "spec_ref", default="A", show_default=True, help=SPEC_HELP)
@click.option("--assume-spec", "assume_ref", default=None,
              help="the spec scan-and-dwell and expert assume [default: --spec]")
@click.option("--seed", default=0, show_default=True, type=SEED)
@click.option("--png", type=click.Path(dir_okay=False, path_type=Path),
              help="also draw the episode as an image (needs matplotlib)")
def show_command(controller_name: str, spec_ref: str, assume_ref: str | None, seed: int,
                 png: Path | None) -> None:
    """Draw one episode: signals, sampled bands, predictions and errors over time."""
    if png is not None:
        if png.suffix.lower() != ".png":
            raise RfdanError(f"--png: {png}: the file name must end in .png (the image is a PNG)")
        check_writable(png, "--png")
    spec = load_spec(spec_ref)
    controller = make_controller(controller_name, load_spec(assume_ref) if assume_ref else spec)
    click.echo(show_episode(controller, spec, seed, png))
    if png is not None:
        click.echo(f"wrote {png}")


@cli.group("spec")
def spec_group() -> None:
    """Spec files: validate and describe."""


@spec_group.command("check")
@click.argument("files", nargs=-1, required=True)
def spec_check_command(files: tuple[str, ...]) -> None:
    """Validate spec and pool files and print what each describes."""
    bad = []
    for ref in files:
        try:
            click.echo(load_source(ref).describe())
        except RfdanError as exc:
            bad.append(str(exc))
    if bad:
        raise RfdanError("; ".join(bad) if len(bad) > 1 else bad[0])


@cli.group("feedback")
def feedback_group() -> None:
    """Experience feedback: deploy in a field, estimate its spec, retrain, bootstrap."""


@feedback_group.command("estimate")
@click.option("--controller", "controller_name", default="expert", show_default=True,
              help="the deployed controller: random, scan, scan-and-dwell, expert, or a model.pt")
@click.option("--field", "field_ref", required=True, help="the field spec (simulates the field only)")
@click.option("--assume-spec", "assume_ref", default=None,
              help="what scan-and-dwell and expert assume [default: the search space, since "
                   "the field spec is hidden]")
@click.option("--episodes", default=50, show_default=True, type=click.IntRange(min=1),
              help="field episodes")
@click.option("--seed", default=0, show_default=True, type=SEED)
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), required=True,
              help="the estimated spec file to write")
@click.option("--records", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="also keep the deployment records (.npz) here")
@click.option("--force", is_flag=True, help="replace --out and --records if they exist")
def feedback_estimate_command(controller_name: str, field_ref: str, assume_ref: str | None,
                              episodes: int, seed: int, out: Path, records: Path | None,
                              force: bool) -> None:
    """Deploy a controller in the field and estimate the field spec from what it saw."""
    from rfdan.feedback import deploy_and_estimate
    click.echo(deploy_and_estimate(controller_name, field_ref, assume_ref, episodes, seed,
                                   out, records, force))


@feedback_group.command("retrain")
@click.option("--from", "parent", required=True, type=click.Path(path_type=Path),
              help="the trained model.pt to continue")
@click.option("--pool", "pool_items", multiple=True, required=True,
              help="SPEC:WEIGHT entries, for example --pool est.yaml:0.7 specs/A.yaml:0.3")
@click.argument("more_pool_items", nargs=-1)
@click.option("--episodes", default=4000, show_default=True, type=int)
@click.option("--seed", default=0, show_default=True, type=SEED)
@click.option("--threads", type=int, default=None, help="torch threads [default: the parent's]")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="run directory [default: runs/PARENT-retrained-seedN]")
@click.option("--resume", is_flag=True, help="continue the run in --out from its checkpoint")
def feedback_retrain_command(parent: Path, pool_items: tuple[str, ...],
                             more_pool_items: tuple[str, ...], episodes: int, seed: int,
                             threads: int | None, out: Path | None, resume: bool) -> None:
    """Fine-tune a trained model on a weighted pool of specs, as a new run naming its parent."""
    from rfdan.feedback import retrain
    from rfdan.pool import parse_pool_args
    pool = parse_pool_args([*pool_items, *more_pool_items])
    out = out or Path("runs") / f"{parent.parent.name}-retrained-seed{seed}"
    summary = retrain(parent, pool, out, episodes, seed, threads, resume)
    click.echo(f"retrained {summary['episodes']} episodes in {summary['wall_s']:.0f} s on "
               f"{pool.name} ({', '.join(f'{s.name} {w:.2f}' for s, w in zip(pool.specs, pool.weights))}); "
               f"eval cumulative IoU {summary['eval_cumulative_iou']}; model: {out / 'model.pt'}")


BUDGET_HELP = "quick (a smoke test), default (the documented figures) or long"


@feedback_group.command("bootstrap")
@click.option("--lab", "lab_ref", default="A", show_default=True, help="the lab spec")
@click.option("--field", "field_refs", multiple=True, required=True,
              help="field specs, in the order deployed")
@click.argument("more_fields", nargs=-1)
@click.option("--from", "start", default=None, help="start from this model.pt [default: "
              "train one on the lab spec]")
@click.option("--budget", default="default", show_default=True, help=BUDGET_HELP)
@click.option("--agent", type=click.Choice(AGENTS), default="convlstm", show_default=True)
@click.option("--seed", default=0, show_default=True, type=SEED)
@click.option("--out", type=click.Path(file_okay=False, path_type=Path),
              default=Path("results/bootstrap-loop"), show_default=True)
def feedback_bootstrap_command(lab_ref: str, field_refs: tuple[str, ...],
                               more_fields: tuple[str, ...], start: str | None, budget: str,
                               agent: str, seed: int, out: Path) -> None:
    """The whole loop for each field in turn: deploy, estimate, pool, retrain, redeploy."""
    from rfdan.feedback_experiments import run_bootstrap
    path = run_bootstrap(lab_ref, [*field_refs, *more_fields], out, budget, agent, start, seed,
                         log=lambda line: click.echo(line, err=True))
    click.echo(path.read_text())


@feedback_group.command("experiment")
@click.argument("names", nargs=-1, required=True)
@click.option("--budget", default="default", show_default=True, help=BUDGET_HELP)
@click.option("--agent", type=click.Choice(AGENTS), default="convlstm", show_default=True)
@grid_options
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="workspace [default: results/feedback-BUDGET]")
def feedback_experiment_command(names: tuple[str, ...], budget: str, agent: str, backend: str,
                                address: str | None, jobs: int | None, threads: int,
                                out: Path | None) -> None:
    """The paper's experiments: estimate (Fig. 7a), retrain (Fig. 7b), bootstrap (Fig. 8), all.

    Resumable: run it again after an interruption and finished steps are kept.
    """
    from rfdan.feedback_experiments import run_feedback_experiments
    with make_grid(backend, address, jobs, threads) as grid:
        paths = run_feedback_experiments(list(names), budget,
                                         out or Path(f"results/feedback-{budget}"), agent, grid,
                                         log=lambda line: click.echo(line, err=True))
    for path in paths:
        click.echo(path.read_text())


cli.add_command(store_group)        # rfdan/cli_field.py
cli.add_command(reconstruct_group)


@cli.command("table")
@click.argument("number", type=click.Choice(["2", "3", "4"]), metavar="NUMBER")
@click.option("--budget", default="default", show_default=True,
              help="quick (a smoke test), default (the documented figures), long; "
              "table 4 also long-warmup (long with rfdan's M warm-up in rows 1 and 5)")
@grid_options
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="results folder [default: results/tableNUMBER-BUDGET]")
def table_command(number: str, budget: str, backend: str, address: str | None,
                  jobs: int | None, threads: int, out: Path | None) -> None:
    """Reproduce a table of the paper (2: dense vs ConvLSTM DANs; 3: four DAN
    configurations x three environments; 4: field state estimation). Resumable."""
    if number == "2":
        from rfdan.table2 import run_table2 as run
    elif number == "3":
        from rfdan.table3 import run_table3 as run
    else:
        from rfdan.table4 import run_table4 as run
    with make_grid(backend, address, jobs, threads) as grid:
        path = run(budget, out, grid, log=lambda line: click.echo(line, err=True))
    click.echo(path.read_text())


@cli.command("demo")
@click.option("--episodes", type=click.IntRange(min=1), default=None,
              help="DAN training episodes [default: 14400, about 3.5 minutes here]")
@click.option("--config", "config_ref", default="convlstm-warmup", show_default=True,
              help="the DAN's config: a preset (convlstm: the paper's DAN) or a file")
@click.option("--threads", type=click.IntRange(min=1), default=2, show_default=True,
              help="torch threads of the training (the demo runs alone)")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path),
              default=Path("results/demo"), show_default=True, help="results folder")
def demo_command(episodes: int | None, config_ref: str, threads: int, out: Path) -> None:
    """Train a ConvLSTM-DAN on A and test it beside random, scan and expert (Figure 6a)."""
    from rfdan.demo import EPISODES, run_demo
    path = run_demo(out, episodes or EPISODES, threads,
                    log=lambda line: click.echo(line, err=True), config_ref=config_ref)
    click.echo(path.read_text())


@cli.command("zoo")
def zoo_command() -> None:
    """List the trained agents shipped with rfdan (--controller zoo:NAME) and their commands."""
    from rfdan.zoo import listing
    rows = listing()
    if not rows:
        click.echo("no trained agents are shipped in this version")
    for row in rows:
        click.echo(f"{row['name']}  {row['about']}{'' if row['present'] else '  [file missing]'}\n"
                   f"    made by: {row['command']}")


@cli.command("reproduce")
@click.argument("targets", nargs=-1, metavar="[all|table2|table3|table4|fig6|fig7|fig8]...")
@click.option("--budget", default="default", show_default=True,
              help="quick (a smoke test, minutes), default (the documented figures) or long")
@grid_options
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="results folder [default: results/reproduce-BUDGET]")
def reproduce_command(targets: tuple[str, ...], budget: str, backend: str, address: str | None,
                      jobs: int | None, threads: int, out: Path | None) -> None:
    """The paper's tables and figures in one report (report.md, results.json, PNGs).

    Every cell runs through one grid runner, on this machine or a Dask cluster; resumable.
    """
    from rfdan.reproduce import check_request, reproduce
    targets = tuple(check_request(list(targets), budget))
    with make_grid(backend, address, jobs, threads) as grid:
        path = reproduce(list(targets) or ["all"], budget, out, grid,
                         log=lambda line: click.echo(line, err=True))
    click.echo(str(path))


def _interrupted(exc: BaseException) -> bool:
    """Whether ``exc`` is, or wraps, a Ctrl-C (numba wraps one that lands mid-compile)."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, (KeyboardInterrupt, click.exceptions.Abort)):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False


def _command_name(argv: list[str] | None) -> str:
    args = sys.argv[1:] if argv is None else argv
    words = [a for a in args[:2] if not a.startswith("-")]
    if words[:1] in (["spec"], ["feedback"], ["table"], ["store"], ["reconstruct"]):
        return " ".join(["rfdan", *words])
    return " ".join(["rfdan", *words[:1]])


def main(argv: list[str] | None = None) -> None:
    """Console-script entry: runs the CLI, turning user errors into one line and exit code 2,
    and an interrupt into one line and exit code 130."""
    try:
        code = cli.main(args=argv, prog_name="rfdan", standalone_mode=False)
    except Interrupted as exc:
        click.echo(f"{_command_name(argv)}: {exc}", err=True)
        sys.exit(130)
    except click.ClickException as exc:
        where = exc.ctx.command_path if getattr(exc, "ctx", None) else "rfdan"
        hint = f" (see '{where} --help')" if isinstance(exc, click.UsageError) else ""
        click.echo(f"{where}: error: {exc.format_message()}{hint}", err=True)
        sys.exit(2)
    except RfdanError as exc:
        click.echo(f"{_command_name(argv)}: error: {exc}", err=True)
        sys.exit(2)
    except BaseException as exc:
        if not _interrupted(exc):
            raise
        click.echo(f"{_command_name(argv)}: interrupted", err=True)
        sys.exit(130)
    sys.exit(code if isinstance(code, int) else 0)


if __name__ == "__main__":
    main()
