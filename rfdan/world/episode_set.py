"""Episode sets: a finite set of stored full-state episodes, used wherever a spec is.

Paper section 4.4 (Table 4): the controller is retrained on *N estimated field episodes
mixed with as many lab episodes*, and rows 1 and 5 train on "1,000 unique episodes" of a
spec. Both are finite sets of full-state episodes replayed for training, not a spec that
draws fresh ones. An episode set is one or more collections of an episode store
(``rfdan/world/store.py``: reconstructed, generated or full episodes), played in the geometry of
a spec: its ``bands``, ``steps`` and ``receiver_bands``, and its detector (``p_miss``,
``p_false_alarm``: the detections are drawn from the stored states as the simulator draws
them). A set file is YAML::

    name: est-C2-100+lab-C1-100
    episodes:
      store: field.sqlite                 # relative to this file
      collections: [recon-C2, lab-C1]     # one or more; their union is the set
      spec: C2                            # the geometry (a shipped name, a file, a mapping)
      first: 100                          # optional: the first N of each collection

Wherever rfdan takes a spec it takes a set file (``load_source`` in ``rfdan/world/sources.py``):

- **training** draws each batch's episodes uniformly, with replacement, from the set, with
  the trainer's generator: "N + N episodes" is a union of two collections;
- **evaluation** plays each episode of the set once, in order (``--episodes`` at most its
  size), so that every row of a table is scored on the same held-out episodes.

:func:`store_spec_episodes` writes ``n`` episodes of a spec into a store as a ``full``
collection: a finite "unique episodes" set of the lab or of the field.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from rfdan.errors import RfdanError, SpecError, brief, file_name
from rfdan.world.sim import EpisodeBatch, PairParams, detect, sample_episodes
from rfdan.world.spec import Spec
from rfdan.world.spec_file import load_spec, spec_from_dict
from rfdan.world.store import EpisodeStore
from rfdan.world.streams import generators


@dataclass(frozen=True)
class EpisodeSet:
    """The stored episodes of ``collections`` in ``store``, played in ``geometry``'s shape."""
    name: str
    geometry: Spec
    store: str
    collections: tuple[str, ...]
    state: np.ndarray = field(repr=False, compare=False)  # (n, steps, bands) uint8
    first: int | None = None  # the first N of each collection, or all of them

    @property
    def cover(self) -> Spec:
        """The shape controllers and networks are built for (as a pool's ``cover``)."""
        return self.geometry

    @property
    def n(self) -> int:
        return int(self.state.shape[0])

    def sample(self, n: int, rng: np.random.Generator, backend: str = "numba") -> EpisodeBatch:
        """``n`` episodes drawn uniformly with replacement (training)."""
        return self.batch(rng.integers(0, self.n, size=n), rng)

    def take(self, lo: int, hi: int, rng: np.random.Generator) -> EpisodeBatch:
        """Episodes ``lo..hi-1`` in order (evaluation: each once)."""
        return self.batch(np.arange(lo, hi), rng)

    def batch(self, rows: np.ndarray, rng: np.random.Generator) -> EpisodeBatch:
        state = self.state[rows]
        detections = detect(state, self.geometry, rng)  # the simulator's detector, same draws
        state.setflags(write=False)
        detections.setflags(write=False)
        n = len(rows)
        none = np.full((n, 0), -1, np.int64)  # stored episodes carry no emitter parameters
        params = PairParams(np.zeros(n, np.int64), none, none, none, none, none, none)
        return EpisodeBatch(self.geometry, state, detections, params, origin=np.asarray(rows))

    def to_dict(self) -> dict[str, Any]:
        body: dict[str, Any] = {"store": self.store, "collections": list(self.collections),
                "spec": self.geometry.to_dict()}
        if self.first is not None:
            body["first"] = self.first
        return {"name": self.name, "episodes": body}

    def to_yaml(self) -> str:
        return yaml.safe_dump(self.to_dict(), sort_keys=False, default_flow_style=None)

    def describe(self) -> str:
        first = f"the first {self.first} of each of " if self.first else ""
        return (f"episode set {self.name}: {self.n} episodes: {first}{', '.join(self.collections)} "
                f"in {self.store}\n  played as: " + self.geometry.describe().replace("\n", "\n  "))


def _read_states(store: str, collections: tuple[str, ...], first: int | None) -> np.ndarray:
    with EpisodeStore(store, readonly=True) as s:  # a grid cell only reads (store.py)
        parts = [s.states(c) for c in collections]
    if first is not None:
        short = [c for c, p in zip(collections, parts) if len(p) < first]
        if short:
            raise SpecError(f"{store}: collection {short[0]!r} holds fewer than {first} episodes")
    return np.concatenate([p[:first] for p in parts])


def set_from_dict(data: Any, source: str = "<dict>", base: Path | None = None) -> EpisodeSet:
    """An episode set from its YAML data (the mapping with an ``episodes`` key)."""
    unknown = set(data) - {"name", "description", "episodes"}
    if unknown:
        raise SpecError(f"{source}: {sorted(unknown)[0]}: unknown key in an episode set file "
                        "(allowed: name, description, episodes)")
    body = data["episodes"]
    if not isinstance(body, dict) or not {"store", "collections", "spec"} <= set(body) or \
            not set(body) <= {"store", "collections", "spec", "first"}:
        raise SpecError(f"{source}: episodes: needs the keys store, collections and spec "
                        f"(and optionally first), got {brief(body)}")
    first = body.get("first")
    if first is not None and (not isinstance(first, int) or isinstance(first, bool) or first < 1):
        raise SpecError(f"{source}: episodes.first: must be a whole number of at least 1, "
                        f"got {brief(first)}")
    collections = body["collections"]
    if isinstance(collections, str):
        collections = [collections]
    if not isinstance(collections, list) or not collections or \
            not all(isinstance(c, str) for c in collections):
        raise SpecError(f"{source}: episodes.collections: must be a name or a list of names")
    ref = body["spec"]
    geometry = (spec_from_dict(ref, source=f"{source}: episodes.spec") if isinstance(ref, dict)
                else load_spec(ref))
    if geometry.classes is not None:
        raise SpecError(f"{source}: episodes.spec: episode sets hold binary states; "
                        f"{geometry.name} is a multi-class spec")
    store = Path(body["store"])
    if base is not None and not store.is_absolute():
        store = base / store
    store = store.resolve()
    if not store.is_file():
        raise SpecError(f"{source}: episodes.store: {store}: no such episode store")
    state = _read_states(str(store), tuple(collections), first)
    if state.shape[1:] != (geometry.steps, geometry.bands):
        raise SpecError(f"{source}: episodes: the stored episodes are {state.shape[1]} steps x "
                        f"{state.shape[2]} bands; spec {geometry.name} has {geometry.steps} x "
                        f"{geometry.bands}")
    name = file_name(str(data.get("name") or "+".join(collections)), f"{source}: name", SpecError)
    return EpisodeSet(name, geometry, str(store), tuple(collections), state, first)


def store_spec_episodes(store_path: str | Path, collection: str, spec: Spec, n: int,
                        seed: int) -> list[int]:
    """``n`` episodes of ``spec`` (with their truth) into a store as a ``full`` collection."""
    (rng,) = generators(seed, 1)
    batch = sample_episodes(spec, n, rng)
    with EpisodeStore(store_path, create=True) as store:
        # The same spec and seed again would store the same episodes again, under the same
        # provenance: a set of "unique" episodes with repeats.
        if any(e.provenance.get("spec") == spec.name and e.provenance.get("seed") == seed
               for e in store.episodes(collection)):
            raise RfdanError(f"{store_path}: collection {collection!r} already holds episodes "
                             f"of {spec.name} drawn with seed {seed}; these would repeat them "
                             "(another --seed, or another collection)")
        return store.add_states(collection, "full", batch.state,
                                [{"spec": spec.name, "seed": seed, "episode": e} for e in range(n)])
