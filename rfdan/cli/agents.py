"""The commands that run, train and look at controllers (paper sections 3.1 and 3.2): ``rfdan eval``,
``train``, ``plot``, ``show``, ``zoo``, ``record`` and ``spec check``. Each parses its options and calls one library function.
"""
from __future__ import annotations

import sys
from pathlib import Path

import click

from rfdan.atomic import WRITTEN_BY, atomic_write_json, claim_file
from rfdan.cli.options import (
    CONFIG_HELP,
    COUNT,
    SEED,
    THREADS,
    TRAIN_BUDGETS,
    budget_option,
    force_option,
    progress_bar,
    renamed,
    spec_option,
    vecnormalize_option,
)
from rfdan.control.evaluate import evaluate
from rfdan.control.show import show_episode
from rfdan.dan.config import AGENTS, DEVICES, ENGINES, Q_TARGETS, REWARDS, resolve_train_config
from rfdan.errors import RfdanError
from rfdan.log import logger
from rfdan.registry import make_controller
from rfdan.world.sources import cover_of, load_source
from rfdan.world.spec_file import load_spec


@click.command("eval")
@click.option("--controller", "controller_name", default="scan", show_default=True,
              help="random, scan, scan-and-dwell, expert, a trained runs/NAME/model.pt, "
                   "zoo:NAME (shipped, see 'rfdan zoo'), a stable-baselines3 MODEL.zip, "
                   "or a MODULE:NAME policy")
@spec_option("--spec", "spec_ref", default="A", show_default=True, help="the world to score in")
@spec_option("--assume-spec", "assume_ref", default=None,
             help="the spec scan-and-dwell and expert assume [default: --spec]")
@click.option("--episodes", default=100, show_default=True, type=COUNT, help="test episodes")
@click.option("--seed", default=0, show_default=True, type=SEED, help="the test episodes' seed")
@click.option("--block", default=5, show_default=True, type=COUNT, help="block IoU length, steps")
@click.option("--late-from", default=None, type=click.IntRange(min=0),
              help="first step of the late block-IoU average [default: 40% of the episode]")
@click.option("--json", "json_path", type=click.Path(dir_okay=False, path_type=Path),
              help="also write the results as JSON here")
@click.option("--looks", "looks_name", default=None,
              help="the controller whose looks are used (a diagnostic: it looks, --controller "
                   "predicts) [default: --controller's own]")
@vecnormalize_option
@force_option("--json")
def eval_command(controller_name: str, spec_ref: str, assume_ref: str | None, episodes: int,
                 seed: int, block: int, late_from: int | None, json_path: Path | None,
                 looks_name: str | None, vecnormalize: str | None, force: bool) -> None:
    """Evaluate a controller on fresh episodes of a spec and print the IoU table."""
    if json_path is not None:
        claim_file(json_path, "--json", force)  # before the evaluation, not after it
    spec = load_source(spec_ref)
    assumed = load_spec(assume_ref) if assume_ref else cover_of(spec)
    controller = make_controller(controller_name, assumed, looks=looks_name,
                                 vecnormalize=vecnormalize)
    label = controller_name if looks_name is None else controller.name
    with progress_bar(episodes, "evaluating") as update:
        result = evaluate(controller, spec, episodes=episodes, seed=seed, block=block,
                          late_from=late_from, label=label, progress=update)
    click.echo(result.table())
    if json_path is not None:
        atomic_write_json(json_path, {"written_by": WRITTEN_BY, **result.to_json()})
        click.echo(f"wrote {json_path}")


@click.command("train")
@spec_option("--spec", "spec_ref", default="A", show_default=True, help="the world to train in")
@click.option("--agent", type=click.Choice(AGENTS), default=None,
              help="which DAN [default: the config's, convlstm]")
@click.option("--config", "config_ref", default=None,
              help=f"training config: {CONFIG_HELP} [default: the agent's preset]")
@click.option("--reward", type=click.Choice(REWARDS), default=None, help="Q's IoU reward")
@click.option("--q-targets", type=click.Choice(Q_TARGETS), default=None,
              help="Q's rule: taken (the paper's one-step DQN) or all (rfdan's all-action "
                   "targets) [default: the config's]")
@click.option("--engine", type=click.Choice(ENGINES), default=None,
              help="how the losses are computed: sequence (batched over time) or step (one "
                   "step at a time, the engine of runs before 2026-12-18) "
                   "[default: the config's]")
@budget_option(TRAIN_BUDGETS, help="training episodes: the config's episodes or long_episodes")
@click.option("--episodes", type=COUNT, default=None, help="training episodes (overrides --budget)")
@click.option("--seed", type=SEED, default=None, help="the run's seed [default: the config's, 0]")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="run directory [default: runs/SPEC-AGENT-seedN]")
@click.option("--threads", type=THREADS, default=None,
              help="torch threads [default: the config's, 1]")
@click.option("--device", type=click.Choice(DEVICES), default=None,
              help="where torch computes: auto picks CUDA when present [default: the config's, "
                   "auto]")
@click.option("--resume", is_flag=True,
              help="continue the run in --out from its checkpoint, with its saved config "
                   "(with --episodes N: extend it to N episodes)")
@click.option("--tensorboard", is_flag=True,
              help="also write losses, epsilon, validation IoU and env-steps/s to "
                   "OUT/tensorboard/ (extra [tb]; view with: tensorboard --logdir runs)")
@click.option("--set", "settings", multiple=True, metavar="KEY=VALUE",
              help="change one setting of the config, checked as in a config file "
                   "(repeatable: --set lr=0.002 --set net.channels=8)")
def train_command(spec_ref: str, agent: str | None, config_ref: str | None, reward: str | None,
                  q_targets: str | None, engine: str | None, budget: str,
                  episodes: int | None, seed: int | None, threads: int | None,
                  device: str | None, out: Path | None, resume: bool, tensorboard: bool,
                  settings: tuple[str, ...]) -> None:
    """Train a DAN agent; writes config, metrics, timing and checkpoints to --out."""
    from rfdan.dan.train import train  # torch loads only for the commands that need it

    if resume and settings:
        raise RfdanError("--set: a resumed run keeps the config it saved (to change one, "
                         "train a new run)")
    config = resolve_train_config(config_ref, agent, reward, budget, episodes, seed, threads,
                                  device, q_targets=q_targets, engine=engine,
                                  settings=settings)
    spec = load_source(spec_ref)
    if resume and out is None:
        raise RfdanError("--resume: needs --out, the run directory to continue")
    out = out or Path("runs") / f"{spec.name}-{config.agent}-seed{config.seed}"
    given = click.get_current_context().get_parameter_source
    expect = {key: value for key, param, value in (("spec", "spec_ref", spec),
                                                    ("agent", "agent", agent),
                                                    ("reward", "reward", reward),
                                                    ("q_targets", "q_targets", q_targets),
                                                    ("engine", "engine", engine),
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
                # through logging, so that -q silences it (rfdan/log.py)
                logger("train")(f"episodes {row['episodes']}: eval cumulative IoU "
                                f"{row['eval_cumulative_iou']}, block IoU late "
                                f"{row['eval_block_iou_late']} ({row['wall_s']:.0f} s, {rate})")
        summary = train(spec, config, out, resume=resume, progress=show,
                        extend_to=episodes if resume else None, expect=expect,
                        threads=threads if resume else None,
                        device=device if resume else None, tensorboard=tensorboard)
    click.echo(f"trained {summary['episodes']} episodes in {summary['wall_s']:.0f} s "
               f"on {summary['device']}; "
               f"eval cumulative IoU {summary['eval_cumulative_iou']}, block IoU late "
               f"{summary['eval_block_iou_late']}; model: {out / 'model.pt'}")


@click.command("plot")
@click.argument("runs", nargs=-1, required=True,
                type=click.Path(file_okay=False, path_type=Path))
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path),
              default=Path("curves.png"), show_default=True, help="the PNG to write")
@click.option("--reference", default="scan", show_default=True,
              help="scan (its score on the first run's spec), zoo:NAME (a shipped agent's "
                   "curve) or none")
@force_option("--out")
def plot_command(runs: tuple[Path, ...], out: Path, reference: str, force: bool) -> None:
    """Draw the learning curves of training runs (validation IoU against episodes and
    against wall time) to one PNG; needs matplotlib (the [plot] extra)."""
    from rfdan.dan.curves import draw_runs
    if out.suffix.lower() != ".png":
        raise RfdanError(f"--out: {out}: the file name must end in .png (the image is a PNG)")
    claim_file(out, "--out", force)
    click.echo(f"wrote {draw_runs(list(runs), out, reference)}")


@click.command("show")
@click.option("--controller", "controller_name", default="scan", show_default=True,
              help="what looks: a controller name, a model.pt, zoo:NAME, an SB3 MODEL.zip")
@spec_option("--spec", "spec_ref", default="A", show_default=True, help="the world")
@spec_option("--assume-spec", "assume_ref", default=None,
             help="the spec scan-and-dwell and expert assume [default: --spec]")
@click.option("--seed", default=0, show_default=True, type=SEED, help="the episode's seed")
@click.option("--out", "png", type=click.Path(dir_okay=False, path_type=Path),
              help="also draw the episode as an image, FILE.png (needs matplotlib)")
@renamed("--png", "--out")
@vecnormalize_option
@force_option("--out")
def show_command(controller_name: str, spec_ref: str, assume_ref: str | None, seed: int,
                 png: Path | None, vecnormalize: str | None, force: bool) -> None:
    """Draw one episode: signals, sampled bands, predictions and errors over time."""
    if png is not None:
        if png.suffix.lower() != ".png":
            raise RfdanError(f"--out: {png}: the file name must end in .png (the image is a PNG)")
        claim_file(png, "--out", force)
    spec = load_spec(spec_ref)
    controller = make_controller(controller_name, load_spec(assume_ref) if assume_ref else spec,
                                 vecnormalize=vecnormalize)
    click.echo(show_episode(controller, spec, seed, png))
    if png is not None:
        click.echo(f"wrote {png}")


@click.group("spec")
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


@click.command("zoo")
def zoo_command() -> None:
    """List the trained agents shipped with rfdan (--controller zoo:NAME), their scores and
    the commands that made them."""
    from rfdan.dan.zoo import SCORE_EPISODES, SCORE_SEED, listing
    rows = listing()
    if not rows:
        click.echo("no trained agents are shipped in this version")
    for row in rows:
        click.echo(f"{row['name']}  {row['about']}{'' if row['present'] else '  [file missing]'}")
        for spec, s in row["scores"].items():
            click.echo(f"    on {spec}: cumulative IoU {s['cumulative_iou']:.3f} "
                       f"+- {s['cumulative_iou_sem']:.3f}, late block IoU {s['block_iou_late']:.3f}"
                       f"  ({SCORE_EPISODES} fresh episodes, rfdan eval seed {SCORE_SEED})")
        click.echo(f"    made by: {row['command']}"
                   + (f"  (shipped: its {row['weights']})" if row["weights"] != "model.pt" else ""))


@click.command("record")
@click.argument("dataset_id")
@click.option("--controller", "controller_name", default="expert", show_default=True,
              help="who looks: a controller name, a model.pt, zoo:NAME, an SB3 MODEL.zip")
@spec_option("--spec", "spec_ref", default="A", show_default=True,
             help="the world played (an episode set file: its episodes, in order)")
@click.option("--episodes", default=100, show_default=True, type=COUNT, help="episodes recorded")
@click.option("--seed", default=0, show_default=True, type=SEED,
              help="episode i is the environment's reset(seed=SEED + i)")
@click.option("--root", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="datasets folder [default: Minari's: MINARI_DATASETS_PATH or ~/.minari/datasets]")
@vecnormalize_option
def record_command(dataset_id: str, controller_name: str, spec_ref: str, episodes: int,
                   seed: int, root: Path | None, vecnormalize: str | None) -> None:
    """Record a controller's episodes as a Minari dataset DATASET_ID (e.g. rfdan/A-expert-v0)."""
    from rfdan.envs.minari_datasets import record_dataset
    source = load_source(spec_ref)
    path = record_dataset(make_controller(controller_name, cover_of(source),
                                          vecnormalize=vecnormalize), source, spec_ref,
                          dataset_id, episodes=episodes, seed=seed, root=root)
    click.echo(f"recorded {episodes} episodes of {controller_name} in {spec_ref} as {path}")
