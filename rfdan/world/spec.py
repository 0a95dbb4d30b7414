"""Environment specs: a YAML file that describes a population of RF environments.

Paper section 3.1 ("Environment Spec Details") and Table 1. A spec gives, for each
parameter of a signal pair, a fixed value or an integer range; every episode draws
its own values from these (see ``rfdan/world/sim.py``). The keys:

=================  ===========================================================
``number``         signal pairs per episode
``width``          bands spanned by a pair: 2 = two adjacent bands, 3 = one band
                   between the two members
``period``         steps per cycle of the pair's interaction
``duty_cycle``     steps the lower member transmits in each cycle; the upper one
                   transmits the rest, so once started exactly one member is on
``freq``           lowest band of the pair; ``rand`` = uniform over the placements
                   in which no two pairs share a band
``start``          first active step of the pair
``phase``          (extension) offset within the period at the start step;
                   default ``rand`` = uniform on 0..period-1
``bands``          spectrum size, default 20
``steps``          episode length, default 100
``receiver_bands`` (extension) adjacent bands the receiver sees per step, default 1
``p_miss``         (extension) probability the detector misses an active band
``p_false_alarm``  (extension) probability it reports an idle band as active
``changes``        (section 4.2, non-stationary) a mapping: ``every`` (steps
                   between a pair's changes, drawn per change) and ``redraw`` (a
                   list of ``period``, ``duty_cycle``, ``freq``): at each change the
                   pair redraws these from their ranges (and its phase), see
                   ``rfdan/world/nonstationary.py``
``classes``        (section 4.2, multi-class) other signal classes besides the
                   pairs: ``burst`` (``number``, ``p_on``, ``p_off``) and
                   ``hopper`` (``number``, ``span``, ``dwell``); see
                   ``rfdan/world/multiclass.py``
``classifier``     with ``classes``: ``confusion`` (3x3 rows: true class pair,
                   burst, hopper; columns: the class reported) and ``confidence``
                   (the reported class's share of the score vector)
=================  ===========================================================

A scalar means fixed and ``[a, b]`` means uniform on the integers a..b inclusive, as
in the paper. This file is the data model; reading and validating spec files is
``rfdan/world/spec_file.py`` (:func:`~rfdan.world.spec_file.load_spec`), which refuses anything else
with a :class:`~rfdan.errors.SpecError` whose message is one line naming the file, the
key and the problem.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import yaml

from rfdan.world import window

PAIR_KEYS = ("number", "width", "period", "duty_cycle", "freq", "start")
OPTIONAL_KEYS = {
    "name": None, "description": "", "bands": 20, "steps": 100, "phase": "rand",
    "receiver_bands": 1, "p_miss": 0.0, "p_false_alarm": 0.0, "changes": None,
    "classes": None, "classifier": None,
}
REDRAWABLE = ("period", "duty_cycle", "freq")
CLASS_NAMES = ("pair", "burst", "hopper")  # class codes 1, 2, 3; 0 is "no signal"


@dataclass(frozen=True)
class IntRange:
    """Integers ``lo..hi`` inclusive, drawn uniformly; ``lo == hi`` is a fixed value."""

    lo: int
    hi: int

    @property
    def fixed(self) -> bool:
        return self.lo == self.hi

    def values(self) -> range:
        return range(self.lo, self.hi + 1)

    def to_yaml(self) -> int | list[int]:
        return self.lo if self.fixed else [self.lo, self.hi]

    def __str__(self) -> str:
        return str(self.lo) if self.fixed else f"[{self.lo}, {self.hi}]"


@dataclass(frozen=True)
class Changes:
    """Non-stationarity: a pair changes every ``every`` steps, redrawing ``redraw``."""

    every: IntRange
    redraw: tuple[str, ...]

    def to_yaml(self) -> dict[str, Any]:
        return {"every": self.every.to_yaml(), "redraw": list(self.redraw)}


@dataclass(frozen=True)
class Classes:
    """The multi-class world's other emitters and its simulated classifier."""

    burst_number: IntRange
    burst_p_on: float          # P(off -> on) per step
    burst_p_off: float         # P(on -> off) per step
    hopper_number: IntRange
    hopper_span: IntRange      # contiguous bands a hopper hops over
    hopper_dwell: IntRange     # steps on one band before a hop
    confusion: tuple[tuple[float, ...], ...]  # (3, 3): P(reported class | true class)
    confidence: float          # the reported class's share of the score vector

    @property
    def count(self) -> int:
        return len(CLASS_NAMES)

    def to_yaml(self) -> tuple[dict[str, Any], dict[str, Any]]:
        classes = {"burst": {"number": self.burst_number.to_yaml(), "p_on": self.burst_p_on,
                             "p_off": self.burst_p_off},
                   "hopper": {"number": self.hopper_number.to_yaml(),
                              "span": self.hopper_span.to_yaml(),
                              "dwell": self.hopper_dwell.to_yaml()}}
        return classes, {"confusion": [list(r) for r in self.confusion],
                         "confidence": self.confidence}


@dataclass(frozen=True)
class Spec:
    """A validated environment spec. ``freq`` and ``phase`` are ``None`` for ``rand``."""

    name: str
    number: IntRange
    width: IntRange
    period: IntRange
    duty_cycle: IntRange
    freq: IntRange | None
    start: IntRange
    phase: IntRange | None = None
    bands: int = 20
    steps: int = 100
    receiver_bands: int = 1
    p_miss: float = 0.0
    p_false_alarm: float = 0.0
    description: str = ""
    changes: Changes | None = None
    classes: Classes | None = None
    source: str = dataclasses.field(default="<dict>", compare=False)

    @property
    def n_classes(self) -> int:
        """Signal classes to tell apart: 0 for the single-class (binary) world."""
        return 0 if self.classes is None else self.classes.count

    @property
    def max_pairs(self) -> int:
        return self.number.hi

    @property
    def n_actions(self) -> int:
        """Actions are the lowest band of the receiver's window: 0..bands-receiver_bands."""
        return window.n_actions(self.bands, self.receiver_bands)

    def required_classes(self) -> Classes:
        """The ``classes`` block, where code that only a multi-class world reaches needs it."""
        if self.classes is None:
            raise ValueError(f"{self.name}: not a multi-class spec (no classes block)")
        return self.classes

    def required_changes(self) -> Changes:
        """The ``changes`` block, where code that only a non-stationary world reaches needs it."""
        if self.changes is None:
            raise ValueError(f"{self.name}: not a non-stationary spec (no changes block)")
        return self.changes

    @property
    def geometry(self) -> Geometry:
        """What a receiver knows before it looks (see :class:`Geometry`)."""
        return Geometry(self.bands, self.steps, self.receiver_bands, self.n_classes)

    @property
    def noisy(self) -> bool:
        return self.p_miss > 0 or self.p_false_alarm > 0

    def to_dict(self) -> dict[str, Any]:
        """The spec as YAML-ready data; ``spec_from_dict(spec.to_dict())`` gives it back."""
        out: dict[str, Any] = {"name": self.name}
        if self.description:
            out["description"] = self.description
        out.update(bands=self.bands, steps=self.steps)
        for key in PAIR_KEYS + ("phase",):
            value = getattr(self, key)
            out[key] = "rand" if value is None else value.to_yaml()
        out.update(receiver_bands=self.receiver_bands, p_miss=self.p_miss,
                   p_false_alarm=self.p_false_alarm)
        if self.changes is not None:
            out["changes"] = self.changes.to_yaml()
        if self.classes is not None:
            out["classes"], out["classifier"] = self.classes.to_yaml()
        return out

    def to_yaml(self) -> str:
        return yaml.safe_dump(self.to_dict(), sort_keys=False, default_flow_style=None)

    def describe(self) -> str:
        """A few readable lines on what the spec draws."""
        def show(r: IntRange | None) -> str:
            return "rand" if r is None else str(r)
        lines = [
            f"spec {self.name}: {self.bands} bands x {self.steps} steps, "
            f"{self.number} signal pair(s) per episode",
            f"  pair: width {self.width}, period {self.period}, duty cycle {self.duty_cycle}, "
            f"lowest band {show(self.freq)}, start {self.start}, phase {show(self.phase)}",
            f"  receiver: {self.receiver_bands} band(s) per step; detector "
            + ("ideal" if not self.noisy else
               f"p_miss {self.p_miss:g}, p_false_alarm {self.p_false_alarm:g}"),
        ]
        if self.changes is not None:
            lines.append(f"  non-stationary: each pair changes every {self.changes.every} "
                         f"steps, redrawing {', '.join(self.changes.redraw)}")
        if self.classes is not None:
            c = self.classes
            lines.append(f"  bursts: {c.burst_number} (p_on {c.burst_p_on:g}, p_off "
                         f"{c.burst_p_off:g}); hoppers: {c.hopper_number} (span "
                         f"{c.hopper_span}, dwell {c.hopper_dwell}); classifier confidence "
                         f"{c.confidence:g}")
        if self.description:
            lines.insert(1, f"  {self.description}")
        return "\n".join(lines)


@dataclass(frozen=True)
class Geometry:
    """What a controller is told about the world: the shape of the spectrum and of its
    receiver, and nothing of the signals. Every controller gets this at ``reset`` (section
    3.1: the agent knows only its history of actions and observations); an estimating
    controller brings its own *assumed* spec, given when it is built."""

    bands: int
    steps: int
    receiver_bands: int
    n_classes: int = 0   # signal classes in the multi-class world; 0 = single class

    @property
    def n_actions(self) -> int:
        """Actions are the lowest band of the receiver's window: 0..bands-receiver_bands."""
        return window.n_actions(self.bands, self.receiver_bands)
