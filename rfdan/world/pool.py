"""Spec pools: episodes drawn from several specs with weights.

Paper section 3.3 ("add the resulting estimated field spec to a pool of training specs
(including original lab spec)", "train from the spec pool with sample rates: estimated
field spec = 0.7, lab spec = 0.3"). A pool is a YAML file::

    name: field-and-lab          # optional
    pool:
      - {spec: est.yaml, weight: 0.7}   # a path (relative to this file) or a shipped name
      - {spec: A, weight: 0.3}          # ... or an inline spec mapping

Every episode of a batch first draws which spec it comes from (with the weights,
normalised to sum to 1), then is drawn from that spec, all with the caller's generator.
The specs of a pool must agree on ``bands``, ``steps``, ``receiver_bands`` and the number
of signal classes, the shape every controller and network is built for; a pool of
multi-class specs keeps each episode's class map and classifier reports, so it is scored
class-aware like a single multi-class spec.

Wherever rfdan takes a spec (``rfdan train --spec``, ``rfdan eval --spec``, the trainer,
the evaluation harness) it takes a pool, or an episode set: ``rfdan/world/sources.py``
reads and draws from any of them. A plain spec draws exactly as before, so runs on one
spec are unchanged by the existence of pools.
"""
from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from rfdan.errors import SpecError, brief, file_name
from rfdan.shipped import parse_yaml
from rfdan.world.sim import EpisodeBatch, PairParams, sample_episodes
from rfdan.world.spec import IntRange, Spec
from rfdan.world.spec_file import load_spec, spec_from_dict

GEOMETRY = ("bands", "steps", "receiver_bands", "n_classes")


@dataclass(frozen=True)
class SpecPool:
    """Specs with sampling weights (normalised to sum to 1)."""

    name: str
    specs: tuple[Spec, ...]
    weights: tuple[float, ...]
    source: str = dataclasses.field(default="<pool>", compare=False)

    @functools.cached_property
    def cover(self) -> Spec:
        """The pool's shape as a spec: the smallest spec covering every member (see
        :func:`cover_spec`); what controllers and networks are built for."""
        return cover_spec(self.specs, self.name)

    def sample(self, n: int, rng: np.random.Generator, backend: str = "numba") -> EpisodeBatch:
        """``n`` episodes; ``batch.origin[e]`` is the index of the spec episode ``e`` came from."""
        origin = rng.choice(len(self.specs), size=n, p=np.array(self.weights))
        first = self.specs[0]
        shape = (n, first.steps, first.bands)
        state = np.zeros(shape, np.uint8)
        detections = np.zeros(shape, np.uint8)
        multiclass = first.n_classes > 0
        classes = np.zeros(shape, np.uint8) if multiclass else None
        reports = np.zeros(shape, np.uint8) if multiclass else None
        pairs = max(s.number.hi for s in self.specs)
        keys = ("freq", "width", "period", "duty_cycle", "phase", "start")
        params = {k: np.full((n, pairs), -1, np.int64) for k in keys}
        count = np.zeros(n, np.int64)
        for i, spec in enumerate(self.specs):
            rows = np.nonzero(origin == i)[0]
            if len(rows) == 0:
                continue
            part = sample_episodes(spec, len(rows), rng, backend=backend)
            state[rows], detections[rows] = part.state, part.detections
            if classes is not None and reports is not None:  # the multi-class world
                assert part.classes is not None and part.reports is not None
                classes[rows], reports[rows] = part.classes, part.reports
            count[rows] = part.params.count
            for k in keys:
                params[k][rows, :spec.number.hi] = getattr(part.params, k)
        for a in (state, detections, classes, reports):
            if a is not None:
                a.setflags(write=False)
        return EpisodeBatch(self.cover, state, detections, PairParams(count, **params),
                            origin=origin, classes=classes, reports=reports)

    def to_dict(self) -> dict[str, Any]:
        """Self-contained YAML data: every member spec inline."""
        return {"name": self.name,
                "pool": [{"spec": s.to_dict(), "weight": w} for s, w in zip(self.specs, self.weights)]}

    def to_yaml(self) -> str:
        return yaml.safe_dump(self.to_dict(), sort_keys=False, default_flow_style=None)

    def describe(self) -> str:
        lines = [f"pool {self.name}: {len(self.specs)} specs"]
        for s, w in zip(self.specs, self.weights):
            lines.append(f"  weight {w:.3f}: " + s.describe().replace("\n", "\n    "))
        return "\n".join(lines)


def _cover(ranges: list[IntRange | None]) -> IntRange | None:
    """The smallest range holding them all; None (rand) if any is."""
    known = [r for r in ranges if r is not None]
    if len(known) < len(ranges):
        return None
    return IntRange(min(r.lo for r in known), max(r.hi for r in known))


def cover_spec(specs: tuple[Spec, ...] | list[Spec], name: str) -> Spec:
    """The smallest spec whose every range holds the members' ranges.

    It is what an estimating controller assumes when it must cover a pool. It is built
    without validation: it may pair a duty cycle with a shorter period, which the
    hypothesis enumeration skips, so it is for assuming, not for sampling.
    """
    first = specs[0]
    if len(specs) == 1:
        return dataclasses.replace(first, name=name)
    covered: dict[str, Any] = {k: _cover([getattr(s, k) for s in specs])
               for k in ("number", "width", "period", "duty_cycle", "freq", "start", "phase")}
    return dataclasses.replace(first, name=name, description="", **covered,
                               p_miss=max(s.p_miss for s in specs),
                               p_false_alarm=max(s.p_false_alarm for s in specs))


def make_pool(specs: list[Spec], weights: list[float], name: str, source: str = "<pool>") -> SpecPool:
    """Check a pool's members and weights; problems raise :class:`SpecError`."""
    if not specs:
        raise SpecError(f"{source}: pool: needs at least one spec")
    for w in weights:
        if isinstance(w, bool) or not isinstance(w, (int, float)) or not 0 < w < math.inf:
            raise SpecError(f"{source}: weight: must be a positive, finite number, got "
                            f"{brief(w)}")
    for key in GEOMETRY:
        values = {getattr(s, key) for s in specs}
        if len(values) > 1:
            names = ", ".join(f"{s.name} has {getattr(s, key)}" for s in specs)
            raise SpecError(f"{source}: pool: {key}: every spec of a pool needs the same "
                            f"{key} ({names})")
    confidences = {s.classes.confidence for s in specs if s.classes is not None}
    if len(confidences) > 1:  # one score table serves the whole pool
        raise SpecError(f"{source}: pool: classifier.confidence: every multi-class spec of a "
                        f"pool needs the same ({', '.join(map(str, sorted(confidences)))})")
    total = float(sum(weights))
    return SpecPool(name, tuple(specs), tuple(float(w) / total for w in weights), source)


def pool_from_dict(data: dict[str, Any], source: str = "<dict>", default_name: str = "pool",
                   base: Path | None = None) -> SpecPool:
    """A pool file's mapping (see the module docstring) to a pool; relative spec paths are
    found beside the file (``base``)."""
    unknown = set(data) - {"name", "description", "pool"}
    if unknown:
        raise SpecError(f"{source}: {sorted(unknown)[0]}: unknown key in a pool file "
                        "(allowed: name, description, pool)")
    entries = data["pool"]
    if not isinstance(entries, list) or not entries:
        raise SpecError(f"{source}: pool: must be a list of {{spec: ..., weight: ...}} entries")
    specs, weights = [], []
    for i, entry in enumerate(entries):
        where = f"{source}: pool[{i}]"
        if not isinstance(entry, dict) or set(entry) != {"spec", "weight"}:
            raise SpecError(f"{where}: each entry needs exactly the keys spec and weight, "
                            f"got {brief(entry)}")
        ref = entry["spec"]
        if isinstance(ref, dict):
            if "pool" in ref:
                raise SpecError(f"{where}: spec: a pool cannot hold another pool")
            specs.append(spec_from_dict(ref, source=f"{where}.spec", default_name=f"spec{i}"))
        elif isinstance(ref, str):
            path = Path(ref)
            if base is not None and not path.is_absolute() and (base / path).is_file():
                path = base / path
            if path.is_file() and str(source) != "<dict>" and \
                    path.resolve() == Path(source).resolve():
                raise SpecError(f"{where}: spec: {ref} is this pool file itself; a pool "
                                "lists spec files")
            if path.is_file() and path.suffix in (".yaml", ".yml"):
                held = parse_yaml(path)
                if isinstance(held, dict) and ("pool" in held or "episodes" in held):
                    raise SpecError(f"{where}: spec: {ref} is a pool or an episode set, not a "
                                    "spec; a pool cannot hold another pool")
            specs.append(load_spec(path))
        else:
            raise SpecError(f"{where}: spec: must be a spec file, a shipped name or a mapping, "
                            f"got {brief(ref)}")
        weights.append(entry["weight"])
    name = file_name(str(data.get("name") or default_name), f"{source}: name", SpecError)
    return make_pool(specs, weights, name, source)


def parse_pool_args(items: list[str] | tuple[str, ...], name: str = "pool") -> SpecPool:
    """``["est.yaml:0.7", "specs/A.yaml:0.3"]`` (a weight after the last colon) to a pool."""
    specs, weights = [], []
    for item in items:
        ref, sep, weight = item.rpartition(":")
        if not sep or not ref:
            raise SpecError(f"--pool: {item}: expected SPEC:WEIGHT, for example est.yaml:0.7")
        try:
            value = float(weight)
        except ValueError:
            raise SpecError(f"--pool: {item}: weight {weight!r} is not a number") from None
        specs.append(load_spec(ref))
        weights.append(value)
    return make_pool(specs, weights, name, "--pool")
