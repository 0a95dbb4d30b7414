"""Sources of episodes: a spec, a pool of specs, or a stored episode set, behind one interface.

Paper section 3.3 (training "from the spec pool"; Table 4's rows train on stored and
reconstructed episodes). Wherever rfdan takes a spec (``rfdan train --spec``, ``rfdan eval
--spec``, the trainer, the evaluation harness) it takes a :data:`Source`:
:func:`load_source` reads any of the three files, :func:`sample_source` draws a batch from
any of them with the caller's generator, and :func:`cover_of` gives the shape (bands,
steps, window, classes) that controllers and networks are built for. A plain spec draws
exactly as ``sample_episodes`` does.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from rfdan.shipped import parse_yaml
from rfdan.world.episode_set import EpisodeSet, set_from_dict
from rfdan.world.pool import SpecPool, pool_from_dict
from rfdan.world.sim import EpisodeBatch, sample_episodes
from rfdan.world.spec import Spec
from rfdan.world.spec_file import load_spec, resolve_spec_path, spec_from_dict

Source = Spec | SpecPool | EpisodeSet


def cover_of(source: Source) -> Spec:
    """The spec that gives a source's shape (a spec is its own)."""
    return source if isinstance(source, Spec) else source.cover


def sample_source(source: Source, n: int, rng: np.random.Generator,
                  backend: str = "numba") -> EpisodeBatch:
    """``n`` episodes of a spec, a pool or an episode set, every draw from ``rng``."""
    if isinstance(source, Spec):
        return sample_episodes(source, n, rng, backend=backend)
    return source.sample(n, rng, backend)


def source_from_dict(data: Any, source: str = "<dict>", default_name: str = "spec",
                     base: Path | None = None) -> Source:
    """A spec or, when the mapping has a ``pool`` key, a pool (``rfdan/world/pool.py``),
    or with an ``episodes`` key an episode set (``rfdan/world/episode_set.py``)."""
    if isinstance(data, dict) and "episodes" in data:
        return set_from_dict(data, source, base)
    if not (isinstance(data, dict) and "pool" in data):
        return spec_from_dict(data, source=source, default_name=default_name)
    return pool_from_dict(data, source, default_name, base)


def load_source(ref: str | Path) -> Source:
    """Read a spec file or a pool file (a path, or the name of a shipped spec)."""
    path = resolve_spec_path(ref)
    data = parse_yaml(path)
    if isinstance(data, dict) and ("pool" in data or "episodes" in data):
        return source_from_dict(data, str(path), path.stem, base=path.parent)
    return load_spec(path)
