"""Moving stored episodes: an episode store to an ``.npz`` file and back.

Paper section 3.3.2 keeps field episodes in a database (``rfdan/world/store.py``); this is
how they travel between machines. ``rfdan store export`` writes every episode of a store
(or of one collection) to one compressed ``.npz`` (an ``index`` of JSON: collection, kind,
provenance, shape; the arrays by episode), atomically; ``rfdan store import`` checks a
whole file before it touches a store, then adds its episodes with new ids, one
transaction per run of one collection and kind.
"""
from __future__ import annotations

import io
import json
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from rfdan.atomic import WRITTEN_BY, atomic_write_bytes
from rfdan.errors import RfdanError, brief
from rfdan.log import logger
from rfdan.world.store import FORMAT, KINDS, EpisodeStore

PROGRESS_EVERY = 1000  # episodes between progress lines (a store of field records is large)


def export_npz(store: EpisodeStore, path: str | Path, collection: str | None = None,
               log: Callable[[str], None] | None = None) -> int:
    """Every episode (of one collection) to an ``.npz``, written atomically; returns the
    count. ``log`` (default: rfdan's ``world`` logger; ``-q`` silences it) gets a line every
    ``PROGRESS_EVERY`` episodes read and one before compressing."""
    log = log or logger("world")
    arrays: dict[str, np.ndarray] = {}
    index = []
    for i, e in enumerate(store.episodes(collection)):
        if i and i % PROGRESS_EVERY == 0:
            log(f"read {i:,} episodes of {store.path}")
        index.append({"id": e.id, "collection": e.collection, "kind": e.kind,
                      "provenance": e.provenance, "steps": e.steps, "bands": e.bands})
        for name in ("actions", "observed", "state", "probability"):
            value = getattr(e, name)
            if value is not None:
                arrays[f"{i}.{name}"] = value
    if not index:
        raise RfdanError(f"{store.path}: nothing to export"
                         + (f" in collection {collection!r}" if collection else ""))
    log(f"compressing {len(index):,} episodes into {path}")
    buffer = io.BytesIO()
    # rfdan's signature first: its member name leads the file (atomic.written_by_rfdan)
    np.savez_compressed(buffer, written_by_rfdan=np.array(WRITTEN_BY),
                        index=np.array(json.dumps({"format": FORMAT, "episodes": index})),
                        **arrays)  # type: ignore[arg-type]  # numpy's stub: **kwds as allow_pickle
    atomic_write_bytes(path, buffer.getvalue())
    return len(index)


def import_npz(store: EpisodeStore, path: str | Path) -> int:
    """The episodes of an exported ``.npz`` into ``store`` (new ids); returns the count."""
    return add_export(store, read_export(path))


def read_export(path: str | Path) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """An exported ``.npz``: its index and arrays (checked before any store is touched)."""
    try:
        with np.load(path) as data:
            index = json.loads(str(data["index"]))
            arrays = {k: data[k] for k in data.files if k not in ("index", "written_by_rfdan")}
    except (OSError, EOFError, ValueError, KeyError, zipfile.BadZipFile) as exc:
        raise RfdanError(f"{path}: not an rfdan episode export ({exc})") from None
    if not isinstance(index, dict) or index.get("format") != FORMAT:
        raise RfdanError(f"{path}: not an rfdan episode export")
    _checked(index, arrays, str(path))  # every episode, before any store is touched
    return index, arrays


def add_export(store: EpisodeStore, export: tuple[dict[str, Any], dict[str, np.ndarray]]) -> int:
    """Insert what :func:`read_export` read, all of it or (on any error) nothing, after
    checking every episode; returns the count."""
    index, arrays = export
    episodes = _checked(index, arrays, "the export")
    # Runs of episodes of one collection, kind and shape, in the file's order; one transaction.
    def key(i: int) -> tuple:
        e = episodes[i]
        shapes = tuple(arrays[k].shape for k in (f"{i}.observed", f"{i}.state") if k in arrays)
        return e["collection"], e["kind"], e["bands"], shapes

    runs: list[list[int]] = []
    for i in range(len(episodes)):
        if runs and key(i) == key(runs[-1][0]):
            runs[-1].append(i)
        else:
            runs.append([i])
    try:
        _insert_runs(store, episodes, arrays, runs)
    except ValueError as exc:  # add_partial / add_states refused one: nothing was kept
        raise RfdanError(f"the export's episodes cannot be stored ({exc}); nothing was "
                         "imported") from None
    return len(episodes)


def _insert_runs(store: EpisodeStore, episodes: list[dict[str, Any]],
                 arrays: dict[str, np.ndarray], runs: list[list[int]]) -> None:
    with store.transaction():  # one, whole: a fault in the last run keeps none of the first
        for run in runs:
            first = episodes[run[0]]
            provenance = [episodes[i]["provenance"] for i in run]
            stack = lambda name, run=run: np.stack([arrays[f"{i}.{name}"] for i in run])
            if first["kind"] == "partial":
                store.add_partial(first["collection"], stack("actions"), stack("observed"),
                                  first["bands"], provenance)
            else:
                has_p = all(f"{i}.probability" in arrays for i in run)
                store.add_states(first["collection"], first["kind"], stack("state"), provenance,
                                 stack("probability") if has_p else None)


def _checked(index: dict[str, Any], arrays: dict[str, np.ndarray],
             source: str) -> list[dict[str, Any]]:
    """The index's episodes, each checked against its arrays; the first fault is one line."""
    episodes = index.get("episodes")
    if not isinstance(episodes, list) or not episodes:
        raise RfdanError(f"{source}: the export lists no episodes")
    for i, e in enumerate(episodes):
        where = f"{source}: episode {i} of the export"
        if not isinstance(e, dict) or not {"collection", "kind", "provenance", "steps",
                                           "bands"} <= set(e):
            raise RfdanError(f"{where}: its index entry lacks collection, kind, provenance, "
                             "steps or bands")
        steps, bands, kind = e["steps"], e["bands"], e["kind"]
        if kind not in KINDS or not all(isinstance(v, int) and v >= 1 for v in (steps, bands)):
            raise RfdanError(f"{where}: kind {brief(kind)}, {brief(steps)} steps x "
                             f"{brief(bands)} bands: not an episode")
        need = ("actions", "observed") if kind == "partial" else ("state",)
        for name in need:
            if f"{i}.{name}" not in arrays:
                raise RfdanError(f"{where}: a {kind} episode without its {name}")
        shapes = {"actions": (steps,), "state": (steps, bands), "probability": (steps, bands)}
        if kind == "partial":
            shapes["observed"] = (steps, arrays[f"{i}.observed"].shape[-1])
        for name, shape in shapes.items():
            got = arrays.get(f"{i}.{name}")
            if got is not None and got.shape != shape:
                raise RfdanError(f"{where}: {name} is {got.shape}; its index says {shape}")
    return episodes
