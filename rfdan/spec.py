"""Environment specs: a YAML file that describes a population of RF environments.

Paper section 3.1 ("Environment Spec Details") and Table 1. A spec gives, for each
parameter of a signal pair, a fixed value or an integer range; every episode draws
its own values from these (see ``rfdan/sim.py``). The keys:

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
                   ``rfdan/changes.py``
``classes``        (section 4.2, multi-class) other signal classes besides the
                   pairs: ``burst`` (``number``, ``p_on``, ``p_off``) and
                   ``hopper`` (``number``, ``span``, ``dwell``); see
                   ``rfdan/multiclass.py``
``classifier``     with ``classes``: ``confusion`` (3x3 rows: true class pair,
                   burst, hopper; columns: the class reported) and ``confidence``
                   (the reported class's share of the score vector)
=================  ===========================================================

A scalar means fixed and ``[a, b]`` means uniform on the integers a..b inclusive, as
in the paper. Loading refuses anything else with a :class:`SpecError` whose message
is one line naming the file, the key and the problem.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from rfdan.errors import SpecError

SHIPPED_DIR = Path(__file__).parent / "specs"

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
        return self.bands - self.receiver_bands + 1

    @property
    def geometry(self) -> "Geometry":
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
        return self.bands - self.receiver_bands + 1


def shipped_specs() -> list[str]:
    """Names of the specs that ship with rfdan (``specs/*.yaml``)."""
    return sorted(p.stem for p in SHIPPED_DIR.glob("*.yaml"))


def resolve_spec_path(ref: str | Path) -> Path:
    """A path to a spec file, or the name of a shipped spec (``"B1"``), to a path."""
    path = Path(ref)
    if path.is_file():
        return path
    # A bare name ("B1", "B1.yaml") or "specs/B1.yaml" from outside the repository.
    if path.parent in (Path("."), Path("specs")):
        shipped = SHIPPED_DIR / (path.name if path.suffix == ".yaml" else f"{path.name}.yaml")
        if shipped.is_file():
            return shipped
    raise SpecError(f"{ref}: no such spec file, and no shipped spec of that name "
                    f"(shipped: {', '.join(shipped_specs())})")


def read_text(path: Path, error: type[RfdanError] = SpecError) -> str:
    """A spec, pool or config file's text; unreadable or non-UTF-8 files are one-line errors."""
    try:
        return path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise error(f"{path}: not a UTF-8 text file (byte {exc.start}: "
                    f"{exc.object[exc.start:exc.start + 1]!r})") from None
    except OSError as exc:
        raise error(f"{path}: cannot read: {exc.strerror}") from None


def parse_yaml(path: Path, error: type[RfdanError] = SpecError) -> Any:
    """A YAML file's data; a syntax error names the line and column."""
    try:
        return yaml.safe_load(read_text(path, error))
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or "invalid YAML"
        raise error(f"{path}: YAML syntax error{where}: {problem}") from None


def load_spec(ref: str | Path) -> Spec:
    """Read and validate a spec file (a path, or the name of a shipped spec)."""
    path = resolve_spec_path(ref)
    data = parse_yaml(path)
    if data is None:
        raise SpecError(f"{path}: the file is empty")
    return spec_from_dict(data, source=str(path), default_name=path.stem)


class _Reader:
    """Reads typed values out of a spec mapping; every problem is a one-line SpecError."""

    def __init__(self, values: dict[str, Any], source: str):
        self.values, self.source = values, source

    def fail(self, key: str, problem: str) -> SpecError:
        return SpecError(f"{self.source}: {key}: {problem}")

    def integer(self, key: str, value: Any, minimum: int) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(key, f"must be an integer, got {value!r}")
        if value < minimum:
            raise self.fail(key, f"must be at least {minimum}, got {value}")
        return value

    def int_range_of(self, key: str, value: Any, minimum: int,
                     allow_rand: bool = False) -> IntRange | None:
        """A scalar (fixed), ``[lo, hi]`` or, with ``allow_rand``, ``rand`` (None)."""
        if allow_rand and value == "rand":
            return None
        if isinstance(value, list):
            if len(value) != 2:
                raise self.fail(key, f"a range is [lo, hi], got {value!r}")
            lo, hi = (self.integer(key, v, minimum) for v in value)
            if lo > hi:
                raise self.fail(key, f"range [{lo}, {hi}] has lo > hi")
            return IntRange(lo, hi)
        if isinstance(value, str):
            what = "rand, an integer or [lo, hi]" if allow_rand else "an integer or [lo, hi]"
            raise self.fail(key, f"must be {what}, got {value!r}")
        v = self.integer(key, value, minimum)
        return IntRange(v, v)

    def int_range(self, key: str, minimum: int, allow_rand: bool = False) -> IntRange | None:
        return self.int_range_of(key, self.values[key], minimum, allow_rand)

    def probability(self, key: str) -> float:
        value = self.values[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(key, f"must be a number, got {value!r}")
        if not 0.0 <= value < 1.0:
            raise self.fail(key, f"must be in [0, 1), got {value}")
        return float(value)

    def text(self, key: str, value: Any, non_empty: bool) -> str:
        if not isinstance(value, str) or (non_empty and not value):
            raise self.fail(key, f"must be a {'non-empty ' if non_empty else ''}string, "
                                 f"got {value!r}")
        return value


def _check_keys(data: Any, source: str) -> dict[str, Any]:
    """The mapping with the defaults filled in; unknown and missing keys are refused."""
    if not isinstance(data, dict):
        raise SpecError(f"{source}: a spec must be a mapping of keys to values, "
                        f"got {type(data).__name__}")
    allowed = set(PAIR_KEYS) | set(OPTIONAL_KEYS)
    for key in data:
        if key not in allowed:
            raise SpecError(f"{source}: {key}: unknown key (allowed: {', '.join(sorted(allowed))})")
    for key in PAIR_KEYS:
        if key not in data:
            raise SpecError(f"{source}: {key}: missing (required: {', '.join(PAIR_KEYS)})")
    return {**OPTIONAL_KEYS, **data}


def _read_pairs(r: _Reader) -> dict[str, Any]:
    """The spectrum, the pair ranges and the receiver, each checked on its own."""
    return dict(bands=r.integer("bands", r.values["bands"], 2),
                steps=r.integer("steps", r.values["steps"], 1),
                number=r.int_range("number", 0), width=r.int_range("width", 2),
                period=r.int_range("period", 2), duty_cycle=r.int_range("duty_cycle", 1),
                freq=r.int_range("freq", 0, allow_rand=True), start=r.int_range("start", 0),
                phase=r.int_range("phase", 0, allow_rand=True),
                receiver_bands=r.integer("receiver_bands", r.values["receiver_bands"], 1),
                p_miss=r.probability("p_miss"), p_false_alarm=r.probability("p_false_alarm"))


def _check_pairs_fit(r: _Reader, v: dict[str, Any]) -> None:
    """The pair ranges together: every allowed pair fits, and pairs never share a band."""
    bands, width, number, freq = v["bands"], v["width"], v["number"], v["freq"]
    period, duty, phase = v["period"], v["duty_cycle"], v["phase"]
    if width.hi > bands:
        raise r.fail("width", f"a pair of width {width.hi} does not fit in {bands} bands")
    if duty.hi >= period.lo:
        raise r.fail("duty_cycle", f"{duty.hi} is not below period {period.lo} "
                                   "(every allowed pair needs duty_cycle < period)")
    if number.hi * width.hi > bands:
        raise r.fail("number", f"{number.hi} pairs of width {width.hi} cannot be placed in "
                               f"{bands} bands without sharing a band")
    if freq is not None:
        if number.hi > 1:
            raise r.fail("freq", "a fixed band or band range needs number: 1 "
                                 "(several pairs would share it); use rand")
        if freq.hi + width.hi > bands:
            raise r.fail("freq", f"a pair of width {width.hi} at band {freq.hi} "
                                 f"runs past the last band ({bands - 1})")
    if v["start"].hi >= v["steps"]:
        raise r.fail("start", f"{v['start'].hi} is not before the episode's end "
                              f"(steps: {v['steps']})")
    if phase is not None and phase.hi >= period.lo:
        raise r.fail("phase", f"{phase.hi} is not below period {period.lo}")
    if v["receiver_bands"] > bands:
        raise r.fail("receiver_bands", f"{v['receiver_bands']} is more than the {bands} bands")


def _check_multiclass(r: _Reader, v: dict[str, Any]) -> None:
    """A ``classes`` block excludes ``changes`` and a noisy detector, and must fit."""
    classes, number, width = v["classes"], v["number"], v["width"]
    if classes is None:
        if r.values["classifier"] is not None:
            raise r.fail("classifier", "only a spec with classes has a classifier")
        return
    if v["changes"] is not None:
        raise r.fail("changes", "a multi-class spec (classes) cannot also change; "
                                "use one or the other")
    if v["p_miss"] or v["p_false_alarm"]:
        raise r.fail("classes", "the multi-class world assumes an ideal detector "
                                "(set p_miss and p_false_alarm to 0)")
    room = (number.hi * width.hi + classes.burst_number.hi
            + classes.hopper_number.hi * classes.hopper_span.hi)
    if room > v["bands"]:
        raise r.fail("classes", f"at most {number.hi} pairs, {classes.burst_number.hi} "
                                f"bursts and {classes.hopper_number.hi} hoppers need "
                                f"{room} bands, more than the {v['bands']} there are")
    if v["freq"] is not None:
        raise r.fail("freq", "a multi-class spec needs freq: rand")


def spec_from_dict(data: Any, source: str = "<dict>", default_name: str = "spec") -> Spec:
    """Validate a spec given as data (the parsed YAML); see the module docstring."""
    r = _Reader(_check_keys(data, source), source)
    name = r.values["name"] if r.values["name"] is not None else default_name
    v = _read_pairs(r)
    _check_pairs_fit(r, v)
    v["changes"] = _changes(r.values["changes"], r, v["freq"])
    v["classes"] = _classes(r.values["classes"], r.values["classifier"], r)
    _check_multiclass(r, v)
    return Spec(name=r.text("name", name, non_empty=True),
                description=r.text("description", r.values["description"], non_empty=False),
                source=source, **v)


def _mapping(value: Any, key: str, allowed: tuple[str, ...], required: tuple[str, ...],
             r: _Reader) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise r.fail(key, f"must be a mapping with keys {', '.join(allowed)}, got {value!r}")
    for k in value:
        if k not in allowed:
            raise r.fail(f"{key}.{k}", f"unknown key (allowed: {', '.join(allowed)})")
    for k in required:
        if k not in value:
            raise r.fail(f"{key}.{k}", "missing")
    return value


def _changes(value: Any, r: _Reader, freq: IntRange | None) -> Changes | None:
    if value is None:
        return None
    value = _mapping(value, "changes", ("every", "redraw"), ("every", "redraw"), r)
    every = r.int_range_of("changes.every", value["every"], 1)
    redraw = value["redraw"]
    if not isinstance(redraw, list) or not redraw or any(x not in REDRAWABLE for x in redraw):
        raise r.fail("changes.redraw", f"must be a non-empty list of {', '.join(REDRAWABLE)}, "
                                     f"got {redraw!r}")
    if len(set(redraw)) != len(redraw):
        raise r.fail("changes.redraw", f"lists a key twice: {redraw!r}")
    if "freq" in redraw and freq is not None:
        raise r.fail("changes.redraw", "redrawing freq needs freq: rand")
    return Changes(every, tuple(x for x in REDRAWABLE if x in redraw))


def _classes(value: Any, classifier: Any, r: _Reader) -> Classes | None:
    if value is None:
        return None
    value = _mapping(value, "classes", ("burst", "hopper"), ("burst", "hopper"), r)
    burst = _mapping(value["burst"], "classes.burst", ("number", "p_on", "p_off"),
                     ("number", "p_on", "p_off"), r)
    hopper = _mapping(value["hopper"], "classes.hopper", ("number", "span", "dwell"),
                      ("number", "span", "dwell"), r)

    def unit(key: str, v: Any, open_low: bool) -> float:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not (
                (0 < v if open_low else 0 <= v) and v <= 1):
            raise r.fail(key, f"must be a number in {'(0' if open_low else '[0'}, 1], got {v!r}")
        return float(v)

    classifier = {} if classifier is None else _mapping(
        classifier, "classifier", ("confusion", "confidence"), (), r)
    n = len(CLASS_NAMES)
    confusion = classifier.get("confusion", [[float(i == j) for j in range(n)] for i in range(n)])
    if (not isinstance(confusion, list) or len(confusion) != n
            or any(not isinstance(row, list) or len(row) != n for row in confusion)):
        raise r.fail("classifier.confusion", f"must be {n} rows of {n} numbers (true class "
                                           f"{', '.join(CLASS_NAMES)} by reported class)")
    rows = []
    for i, row in enumerate(confusion):
        values = [unit(f"classifier.confusion[{i}]", v, False) for v in row]
        if abs(sum(values) - 1) > 1e-6:
            raise r.fail(f"classifier.confusion[{i}]", f"a row must sum to 1, got {sum(values):g}")
        rows.append(tuple(values))
    span = r.int_range_of("classes.hopper.span", hopper["span"], 2)
    return Classes(
        burst_number=r.int_range_of("classes.burst.number", burst["number"], 0),
        burst_p_on=unit("classes.burst.p_on", burst["p_on"], True),
        burst_p_off=unit("classes.burst.p_off", burst["p_off"], True),
        hopper_number=r.int_range_of("classes.hopper.number", hopper["number"], 0),
        hopper_span=span, hopper_dwell=r.int_range_of("classes.hopper.dwell", hopper["dwell"], 1),
        confusion=tuple(rows),
        confidence=unit("classifier.confidence", classifier.get("confidence", 1.0), True))
