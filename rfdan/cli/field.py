"""The field-state commands of the ``rfdan`` CLI (paper 3.3.2, 4.4): ``rfdan store`` (the
episode store) and ``rfdan reconstruct`` (the reconstructor). Registered on the main group in
``rfdan/cli/__init__.py``; each command parses its options and calls one library function.
"""
from __future__ import annotations

from pathlib import Path

import click

from rfdan.atomic import claim_file
from rfdan.cli.options import COUNT, SEED, force_option, spec_option
from rfdan.errors import RfdanError
from rfdan.registry import make_controller, make_controllers
from rfdan.world.episode_set import store_spec_episodes
from rfdan.world.sources import cover_of, load_source
from rfdan.world.spec_file import load_spec
from rfdan.world.store import EpisodeStore, episode_text, listing
from rfdan.world.store_export import add_export, export_npz, read_export


@click.group("store")
def store_group() -> None:
    """Episode stores (SQLite): partial field episodes, reconstructed and generated states."""


@store_group.command("ls")
@click.argument("store", type=click.Path(path_type=Path))
def store_ls_command(store: Path) -> None:
    """List a store's collections: kind, episodes, shape, ids."""
    with EpisodeStore(store, readonly=True) as s:
        click.echo(listing(s))


@store_group.command("show")
@click.argument("store", type=click.Path(path_type=Path))
@click.argument("episode_id", type=int, metavar="ID")
def store_show_command(store: Path, episode_id: int) -> None:
    """One stored episode as a time x band picture, with its provenance."""
    with EpisodeStore(store, readonly=True) as s:
        click.echo(episode_text(s.episode(episode_id)))


@store_group.command("sample")
@click.argument("store", type=click.Path(path_type=Path))
@click.argument("collection")
@spec_option("--spec", "spec_ref", default="A", show_default=True, help="the world sampled")
@click.option("--episodes", default=1000, show_default=True, type=COUNT, help="episodes to store")
@click.option("--seed", default=0, show_default=True, type=SEED, help="the episodes' seed")
def store_sample_command(store: Path, collection: str, spec_ref: str, episodes: int,
                         seed: int) -> None:
    """Store episodes of a spec with their truth: a finite set ("1,000 unique episodes")."""
    ids = store_spec_episodes(store, collection, load_spec(spec_ref), episodes, seed)
    click.echo(f"stored {len(ids)} episodes of {spec_ref} as {collection} (ids {ids[0]}-{ids[-1]}) "
               f"in {store}")


@store_group.command("export")
@click.argument("store", type=click.Path(path_type=Path))
@click.argument("target")
@click.option("--collection", default=None,
              help="only this collection [default: all; one is needed with minari]")
@click.option("--format", "fmt", type=click.Choice(("npz", "minari")), default="npz",
              show_default=True,
              help="npz: rfdan's own file, TARGET a path; minari: a Minari dataset, TARGET its id")
@click.option("--controller", "controller_name", default=None,
              help="minari, full-state collections: who looks (expert, scan, zoo:NAME, ...)")
@spec_option("--spec", "spec_ref", default=None,
             help="minari, full-state collections: the geometry they are played in")
@click.option("--root", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="minari: datasets folder [default: Minari's: MINARI_DATASETS_PATH or "
                   "~/.minari/datasets]")
@force_option("TARGET")
def store_export_command(store: Path, target: str, collection: str | None, fmt: str,
                         controller_name: str | None, spec_ref: str | None,
                         root: Path | None, force: bool) -> None:
    """Write a store's episodes (or one collection's) to an .npz, or one collection to a
    Minari dataset (full states played by --controller; partial episodes as they are, with
    NaN rewards: they have no truth)."""
    if fmt == "npz":
        claim_file(Path(target), "TARGET", force)
        with EpisodeStore(store, readonly=True) as s:
            click.echo(f"exported {export_npz(s, target, collection)} episodes to {target}")
        return
    from rfdan.envs.minari_datasets import export_dataset
    if collection is None:
        raise RfdanError("--collection: a Minari dataset holds one collection; name it")
    geometry = load_source(spec_ref) if spec_ref else None
    controller = (make_controller(controller_name, cover_of(geometry)) if controller_name
                  and geometry is not None else None)
    with EpisodeStore(store, readonly=True) as s:
        path = export_dataset(s, collection, target, controller, geometry, spec_ref, root)
    click.echo(f"exported collection {collection} of {store} as the Minari dataset {path}")


@store_group.command("import")
@click.argument("store", type=click.Path(path_type=Path))
@click.argument("npz", type=click.Path(exists=True, dir_okay=False, path_type=Path))
def store_import_command(store: Path, npz: Path) -> None:
    """Add the episodes of an exported .npz to a store (made if missing)."""
    export = read_export(npz)  # a bad file is refused before the store is made
    with EpisodeStore(store, create=True) as s:
        click.echo(f"imported {add_export(s, export)} episodes into {store}")


@click.group("reconstruct")
def reconstruct_group() -> None:
    """The reconstructor: full spectra from partial looks (field state estimation)."""


@reconstruct_group.command("train")
@click.option("--architecture", type=click.Choice(["birnn", "unet"]), default="birnn",
              show_default=True, help="bidirectional ConvLSTM or U-net (the paper names both)")
@click.option("--iterations", default=400, show_default=True, type=COUNT,
              help="training iterations")
@click.option("--channels", default=16, show_default=True, type=COUNT,
              help="hidden channels")
@click.option("--looks", multiple=True, default=("scan", "random"), show_default=True,
              help="the controller whose looks are used (a name or model.pt); repeat it "
                   "for several, taken in turn")
@click.option("--train-spec", "train_specs", multiple=True, default=("C1:0.5", "search-space:0.5"),
              show_default=True, help="SPEC:WEIGHT; search-space is the estimator's broad space")
@click.option("--seed", default=0, show_default=True, type=SEED, help="the training's seed")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), required=True,
              help="the reconstructor's folder")
def reconstruct_train_command(architecture: str, iterations: int, channels: int,
                              looks: tuple[str, ...], train_specs: tuple[str, ...], seed: int,
                              out: Path) -> None:
    """Train a reconstructor offline on simulated episodes (resumable: run it again)."""
    from rfdan.fieldstate.reconstructor import ReconConfig
    from rfdan.fieldstate.train_reconstructor import train_reconstructor
    pairs = []
    for item in train_specs:
        ref, sep, weight = item.rpartition(":")
        try:
            pairs.append((ref, float(weight)))
        except ValueError:
            raise RfdanError(f"--train-spec: {item}: expected SPEC:WEIGHT") from None
    config = ReconConfig(architecture=architecture, iterations=iterations, channels=channels,
                         looks=tuple(looks), train_specs=tuple(pairs), seed=seed)
    path = train_reconstructor(config, out,
                               lambda geometry: make_controllers(looks, geometry, "looks"))
    click.echo(str(path))


@reconstruct_group.command("score")
@click.option("--model", type=click.Path(path_type=Path), required=True,
              help="a reconstructor.pt")
@spec_option("--field", "field_ref", default="C2", show_default=True, help="the field scored")
@click.option("--looks", default="scan", show_default=True,
              help="the controller whose looks are used (a name or a model.pt)")
@click.option("--episodes", default=100, show_default=True, type=COUNT, help="test episodes")
@click.option("--seed", default=0, show_default=True, type=SEED, help="the test episodes' seed")
def reconstruct_score_command(model: Path, field_ref: str, looks: str, episodes: int,
                              seed: int) -> None:
    """Score a reconstructor beside the persistent state, the elimination estimator and
    the hindsight reconstructor (which needs no training)."""
    from rfdan.fieldstate.train_reconstructor import score_against_baselines
    field = load_source(field_ref)
    controller = make_controller(looks, cover_of(field), option="looks")
    scores = score_against_baselines(model, field, controller, episodes, seed)
    click.echo(f"{'estimate':<28} {'IoU all':>8} {'IoU unobs.':>10} {'Brier all':>9} "
               f"{'Brier unobs.':>12}")
    for name, s in scores.items():
        click.echo(f"{name:<28} {s['iou_all']:>8.3f} {s['iou_unobserved']:>10.3f} "
                   f"{s['brier_all']:>9.4f} {s['brier_unobserved']:>12.4f}")
