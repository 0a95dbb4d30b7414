"""Episodes as Minari datasets: the offline-RL exchange format, for rfdan's controllers and stores.

Paper section 3.1's episodes (act, observe, report) written the way offline-RL users share
them: a `Minari <https://minari.farama.org>`_ dataset (the Farama standard; extra
``[minari]``). Each episode is the Gymnasium environment's (``rfdan/envs/spectrum_monitor.py``):
``steps + 1`` observations (the blank step first), ``steps`` looks, rewards (the IoU of the
persistent report, the environment's default ``in_iou``), terminations (the last step) and
no truncations. The dataset's ``env_spec`` remakes the environment
(``dataset.recover_environment()``), and rfdan's own metadata (``rfdan_*`` keys) says which
world, which controller and what the rewards are.

Two ways in:

- :func:`record_dataset`: a controller (expert, scan, a zoo agent, a ``model.pt``) plays
  ``episodes`` fresh episodes of a spec. Episode ``i`` is what ``env.reset(seed=seed + i)``
  draws, and its seed is stored with it, so it replays on the environment step for step.
  A spec can be an episode set file (stored full-state episodes), played once each in order.
- :func:`export_dataset`: a store's collection (``rfdan/world/store.py``). Full-state
  collections are played by a controller in a spec's geometry, as above. Partial (field)
  collections carry their own looks and what was seen, but no truth: they get observations
  and actions, and NaN rewards, and their metadata says so.

Minari writes a dataset in place; here it is written under a temporary root beside the
target and renamed into it, so an interrupted run leaves no half dataset.
"""
from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import shutil
import tempfile
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium.utils import seeding

from rfdan.control.controllers import Controller
from rfdan.control.rollout import rollout
from rfdan.envs.spectrum_monitor import SpectrumMonitor, SpectrumMonitorEnv
from rfdan.errors import RfdanError
from rfdan.log import logger
from rfdan.world.episode_set import EpisodeSet
from rfdan.world.observation import StepEncoder
from rfdan.world.sim import EpisodeBatch
from rfdan.world.sources import Source, cover_of, sample_source
from rfdan.world.store import EpisodeStore

NO_TRUTH = ("none: partial field episodes carry no truth, so there is no IoU to reward; "
            "every reward is NaN")
REWARD = "in_iou: the IoU of the persistent report at each step (the environment's default)"


def _minari() -> Any:
    try:
        import minari
    except ImportError:
        raise RfdanError("Minari datasets need the minari extra: "
                         "pip install -c constraints.txt -e '.[minari]'") from None
    return minari


def dataset_root(root: str | Path | None = None) -> Path:
    """Where datasets go: ``root``, else Minari's own (``MINARI_DATASETS_PATH`` or
    ``~/.minari/datasets``)."""
    # Absolute: Minari joins a relative root onto paths it has already joined (a relative
    # --root or MINARI_DATASETS_PATH always failed, naming a doubled path).
    if root is not None:
        return Path(root).absolute()
    # Minari's rule (minari/storage/datasets_root_dir.py), whose signature changed in 0.5
    default = Path.home() / ".minari" / "datasets"
    return Path(os.environ.get("MINARI_DATASETS_PATH") or default).absolute()


def check_dataset_id(dataset_id: str, root: Path) -> None:
    """A new Minari id (``[namespace/]name-vN``) not taken under ``root``."""
    from minari.dataset.minari_dataset import parse_dataset_id
    try:
        parse_dataset_id(dataset_id)
        if "-v" not in dataset_id:
            raise ValueError
    except Exception:
        raise RfdanError(f"DATASET_ID: {dataset_id!r} is not a Minari dataset id "
                         "([namespace/]name-vN, e.g. rfdan/A-expert-v0)") from None
    if (root / dataset_id).exists():
        raise RfdanError(f"DATASET_ID: {root / dataset_id} exists; choose a new version "
                         "(-v1, -v2, ...) rather than overwrite a dataset")


def episode_buffer(batch: EpisodeBatch, looks: np.ndarray, seed: int | None,
                   index: int) -> Any:
    """One episode of a one-episode ``batch`` played with ``looks`` (steps,), as the
    environment gives it: the observations, the rewards of its persistent report, and its
    infos (``step``, ``truth``, ``report``). Minari keeps one info row per observation, the
    reset's first; the environment's reset reports nothing, so that row holds step -1 and
    zeros."""
    from minari.data_collector import EpisodeBuffer
    engine = SpectrumMonitor(batch.spec)
    observations = [engine.start(batch.state, batch.detections, batch.classes, batch.reports)[0].copy()]
    bands = batch.spec.bands
    infos: dict[str, list] = {"step": [np.int64(-1)], "truth": [np.zeros(bands, np.uint8)],
                              "report": [np.zeros(bands, np.uint8)]}
    rewards = []
    for look in looks:
        obs, reward, _, info = engine.step(np.array([look]))
        observations.append(obs[0].copy())
        rewards.append(float(reward[0]))
        for key in infos:
            infos[key].append(np.asarray(info[key][0], infos[key][0].dtype))
    steps = len(looks)
    return EpisodeBuffer(id=index, seed=seed, observations=observations,
                         actions=[int(a) for a in looks], rewards=rewards,
                         terminations=[t == steps - 1 for t in range(steps)],
                         truncations=[False] * steps,
                         infos={key: np.stack(rows) for key, rows in infos.items()})


def partial_buffer(actions: np.ndarray, observed: np.ndarray, bands: int, index: int) -> Any:
    """A partial (field) episode: observations rebuilt from its looks and what was seen in
    each window (the environment's encoding), NaN rewards (no truth)."""
    from minari.data_collector import EpisodeBuffer
    steps, k = observed.shape
    encoder = StepEncoder(1, bands)
    observations = [encoder.blank_features()[0]]
    for t, look in enumerate(actions):
        sampled = np.zeros((1, bands), bool)
        sampled[0, look:look + k] = True
        seen = np.zeros((1, bands), np.float32)
        seen[0, look:look + k] = observed[t]
        observations.append(encoder.features(sampled, seen)[0])
    return EpisodeBuffer(id=index, observations=observations, actions=[int(a) for a in actions],
                         rewards=[float("nan")] * steps,
                         terminations=[t == steps - 1 for t in range(steps)],
                         truncations=[False] * steps)


@contextlib.contextmanager
def _staged(root: Path) -> Iterator[Path]:
    """A temporary Minari root beside ``root``: Minari writes there (it reads the root
    from ``MINARI_DATASETS_PATH`` at each call), the caller moves the finished dataset."""
    root.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(prefix=".rfdan-minari-", dir=root))
    before = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(stage)
    try:
        yield stage
    finally:
        if before is None:
            os.environ.pop("MINARI_DATASETS_PATH", None)
        else:
            os.environ["MINARI_DATASETS_PATH"] = before
        shutil.rmtree(stage, ignore_errors=True)


def reference_scores(batches: list[tuple[Any, int | None]], spec: Any,
                     seed: int) -> tuple[float, float]:
    """Minari's reference scores for a dataset of ``batches`` (one episode each): the mean
    return, on the environment's reward, of the random controller's looks and of the
    expert's on the same episodes, so ``minari.get_normalized_score`` gives 0 for random
    and 1 for the expert (on the persistent report's reward the expert looks no better than
    a sweep: its strength is its own report, which this reward does not score)."""
    from rfdan.control.controllers import RandomController
    from rfdan.control.expert import ExpertController
    means = []
    for controller in (RandomController(), ExpertController(spec)):
        rng = np.random.default_rng(seed)
        returns = [sum(episode_buffer(batch, rollout(controller, batch, rng).actions[0],
                                      None, 0).rewards) for batch, _ in batches]
        means.append(float(np.mean(returns)))
    return means[0], means[1]


def write_dataset(dataset_id: str, buffers: list, env_kwargs: dict[str, Any],
                  metadata: dict[str, Any], algorithm: str, description: str,
                  root: str | Path | None = None,
                  scores: tuple[float, float] | None = None) -> Path:
    """``buffers`` as the Minari dataset ``dataset_id`` under ``root``, staged and renamed;
    ``scores``: Minari's reference (min, max) scores (:func:`reference_scores`)."""
    minari = _minari()
    root = dataset_root(root)
    check_dataset_id(dataset_id, root)
    env = SpectrumMonitorEnv(**env_kwargs)  # its kwargs must be JSON: a name, a path, a mapping
    # No max_episode_steps in the stored spec: remade, the env fills in its own (and no
    # TimeLimit marks the last step truncated as well as terminated).
    spec = dataclasses.replace(env.spec, max_episode_steps=None)
    with _staged(root) as stage:
        with warnings.catch_warnings():  # Minari asks for a contact and a code link: none here
            warnings.filterwarnings("ignore", message=".*(author_email|code_permalink).*")
            import rfdan
            references = {} if scores is None else {"ref_min_score": scores[0],
                                                    "ref_max_score": scores[1]}
            dataset = minari.create_dataset_from_buffers(
                dataset_id, buffers, env=spec, eval_env=spec, algorithm_name=algorithm,
                author="rfdan", description=description,
                requirements=[f"rfdan=={rfdan.__version__}"], **references)
        dataset.storage.update_metadata({f"rfdan_{k}": (v if isinstance(v, str) else json.dumps(v))
                                         for k, v in metadata.items()})
        target = root / dataset_id
        target.parent.mkdir(parents=True, exist_ok=True)
        made = stage / dataset_id
        namespace = stage / dataset_id.rpartition("/")[0] / "namespace_metadata.json"
        if "/" in dataset_id and namespace.is_file() and \
                not (target.parent / "namespace_metadata.json").exists():
            os.replace(namespace, target.parent / "namespace_metadata.json")
        try:
            os.replace(made, target)
        except OSError as exc:  # another process wrote the same id since it was checked
            raise RfdanError(f"{target}: the Minari dataset {dataset_id} was written by "
                             f"another process meanwhile ({exc.strerror}); this one is "
                             "discarded") from None
    return target


def record_dataset(controller: Controller, source: Source, spec_ref: str, dataset_id: str,
                   episodes: int = 100, seed: int = 0, root: str | Path | None = None,
                   log: Callable[[str], None] | None = None) -> Path:
    """``controller`` playing ``episodes`` episodes of ``source`` into a Minari dataset;
    episode ``i`` is ``env.reset(seed=seed + i)``'s (an episode set: its episodes in order).
    ``log`` gets a line at each tenth of the episodes (default: rfdan's log)."""
    log = log or logger("envs")
    _minari()  # the extra, before any work
    check_dataset_id(dataset_id, dataset_root(root))  # a taken id before the episodes
    rng = np.random.default_rng(seed)  # the controller's own draws (random, epsilon)
    if isinstance(source, EpisodeSet):
        if episodes > source.n:
            raise RfdanError(f"--episodes: the set {source.name} has {source.n} episodes, "
                             f"asked for {episodes}")
        batches: list[tuple[Any, int | None]] = [(source.take(i, i + 1, rng), None)
                                                 for i in range(episodes)]
    else:
        batches = [(sample_source(source, 1, seeding.np_random(seed + i)[0]), seed + i)
                   for i in range(episodes)]
    buffers = []
    for i, (batch, episode_seed) in enumerate(batches):
        looks = rollout(controller, batch, rng).actions[0]
        buffers.append(episode_buffer(batch, looks, episode_seed, i))
        if (i + 1) % max(1, episodes // 10) == 0 or i + 1 == episodes:
            log(f"recorded {i + 1}/{episodes} episodes of {controller.name}")
    spec = cover_of(source)
    metadata = {"spec": spec_ref, "world": spec.to_dict(), "controller": controller.name,
                "rewards": REWARD, "episodes_seed": seed,
                "episodes": "episode i is env.reset(seed=episodes_seed + i)"
                            if not isinstance(source, EpisodeSet) else
                            f"the first {episodes} episodes of the set {source.name}, in order"}
    # Remade from the dataset, the env is the spec's (a name, a file) or, for an episode
    # set, fresh episodes of its geometry's spec: the stored episodes stay in the dataset.
    remade = spec_ref if not isinstance(source, EpisodeSet) else spec.to_dict()
    return write_dataset(dataset_id, buffers, {"spec": remade}, metadata, controller.name,
                         f"rfdan: {controller.name} looking in {spec_ref}, {episodes} episodes",
                         root, reference_scores(batches, spec, seed))


def export_dataset(store: EpisodeStore, collection: str, dataset_id: str,
                   controller: Controller | None = None, geometry: Source | None = None,
                   spec_ref: str | None = None, root: str | Path | None = None) -> Path:
    """A store collection as a Minari dataset: partial episodes as they were, full-state
    ones played by ``controller`` in ``geometry``'s shape (a spec)."""
    _minari()
    check_dataset_id(dataset_id, dataset_root(root))  # a taken id before the episodes
    stored = list(store.episodes(collection))
    if not stored:
        raise RfdanError(f"{store.path}: no collection {collection!r} to export")
    kinds = {e.kind for e in stored}
    if kinds == {"partial"}:
        looks = [(e.actions, e.observed) for e in stored if e.actions is not None
                 and e.observed is not None]  # every partial record has both
        shapes = {(e.steps, e.bands, observed.shape[1]) for e, (_, observed) in zip(stored, looks)}
        if len(shapes) > 1:
            raise RfdanError(f"{store.path}: collection {collection!r} mixes episode shapes {shapes}")
        steps, bands, k = shapes.pop()
        buffers = [partial_buffer(actions, observed, bands, i)
                   for i, (actions, observed) in enumerate(looks)]
        from rfdan.world.spec_file import spec_from_dict
        # The field's world is what is unknown; the env remade from the dataset has the
        # field's geometry and a placeholder world of one pair (its metadata says so).
        shape = spec_from_dict({"name": "field-geometry", "number": 1, "width": 2, "period": 2,
                                "duty_cycle": 1, "freq": "rand", "start": 0, "bands": bands,
                                "steps": steps, "receiver_bands": k})
        metadata = {"store": str(store.path), "collection": collection, "kind": "partial",
                    "rewards": NO_TRUTH, "geometry": {"bands": bands, "steps": steps,
                                                      "receiver_bands": k},
                    "env_spec": "the field's geometry with a placeholder world (one pair): "
                                "the field's own world is unknown",
                    "provenance": [e.provenance for e in stored[:1]]}
        logger("envs")(f"writing {len(buffers):,} partial episodes of {collection} as the "
                       f"Minari dataset {dataset_id}")
        return write_dataset(dataset_id, buffers, {"spec": shape.to_dict()}, metadata, "field looks",
                             f"rfdan: partial field episodes of {collection} (no truth, NaN rewards)",
                             root)
    if "partial" in kinds:
        raise RfdanError(f"{store.path}: collection {collection!r} mixes partial and full episodes")
    if controller is None or geometry is None:
        raise RfdanError(f"--controller: collection {collection!r} holds full states, not looks: "
                         "name the controller that plays them (--controller) and the geometry "
                         "(--spec)")
    spec = cover_of(geometry)
    states = np.stack([e.state for e in stored if e.state is not None])  # full records
    if states.shape[1:] != (spec.steps, spec.bands):
        raise RfdanError(f"--spec: collection {collection!r} has episodes of {states.shape[1]} "
                         f"steps x {states.shape[2]} bands, the spec {spec.steps} x {spec.bands}")
    episode_set = EpisodeSet(collection, spec, str(store.path), (collection,), states)
    return record_dataset(controller, episode_set, spec_ref or spec.name, dataset_id,
                          episodes=len(stored), seed=0, root=root)
